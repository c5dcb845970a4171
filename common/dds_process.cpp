#include "common/dds_process.hpp"
#include "common/dds_loop.hpp"

#include "common/dds_security.hpp"

#include <unistd.h>

#include <pthread.h>
#include <sched.h>
#include <sys/prctl.h>
#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <thread>

#include "common/cli_args.hpp"
#include "common/dds_contract.hpp"
#include "common/realtime_setup.hpp"
#include "common/roles.hpp"
#include "common/topics.hpp"
#include <spdlog/spdlog.h>

namespace ncs {
namespace {

std::atomic<bool>* g_stop = nullptr;
volatile std::sig_atomic_t g_signal = 0;  // the signal that stopped the process, 0 if none
volatile std::sig_atomic_t g_fast_stop = 0;
volatile std::sig_atomic_t g_run_over = 0;  // SIGUSR2: "the run is over" (stop, not a failure)
// SIGTERM/SIGINT: stop, publishing final reports (flushes within 2 s). SIGUSR1: the launcher's
// stop of a failed run (peers are dead or stopped and will not acknowledge): flushes within 0.3 s.
// A process still alive this long after its first stop signal ends itself (SIGALRM, _exit): its
// main thread may be blocked behind a thread that never yields (a SCHED_FIFO middleware thread of a
// peer pinned to the same CPU), and then it would never see the stop. The launcher's stop and a
// killed launcher's PR_SET_PDEATHSIG (SIGTERM) both rely on the process ending. Units flush within
// 2 s of a stop; the recorder (an observer) may write a large run's files for longer.
unsigned g_self_exit_s = 10;
volatile std::sig_atomic_t g_self_exit_armed = 0;
char g_self_exit_msg[200];
std::size_t g_self_exit_len = 0;
void on_alarm(int) {
  if (g_self_exit_len > 0) (void)!::write(STDERR_FILENO, g_self_exit_msg, g_self_exit_len);
  ::_exit(3);
}
bool g_ignore_stop = false;    // negative controls (NCS_TEST_HOOKS builds only): a stop never seen,
bool g_no_self_exit = false;   // and no self-exit (tests/integration/test_stop_backstop.py)
bool g_never_matched = false;  // and a plant whose start never matches (test_secure_start.py)
void arm_self_exit() {
  if (g_self_exit_armed || g_no_self_exit) return;
  g_self_exit_armed = 1;
  ::alarm(g_self_exit_s);
}
void on_signal(int sig) {
  arm_self_exit();
  if (g_ignore_stop) return;
  if (sig == SIGUSR1) g_fast_stop = 1;
  if (sig == SIGUSR2) {
    g_run_over = 1;
    if (g_stop) g_stop->store(true);
    return;
  }
  if (g_signal == 0) g_signal = sig;
  if (g_stop) g_stop->store(true);
}
std::int64_t flush_budget_ns() { return g_fast_stop ? 300000000LL : 2000000000LL; }

// Liveness records to the launcher (NCS_ALIVE_FD, the write end of one pipe shared by every
// process of a run, non-blocking): 16 bytes {pid, kind, arg, 0}, kind 'A' alive (from the main
// thread, so a stopped or stuck process goes silent) and 'E' (the process is ending: its final
// flushes may be silent for a while). A write that would block is dropped.
int g_alive_fd = -2;
void alive_record(std::int32_t kind) {
  if (g_alive_fd == -2) {
    const char* v = std::getenv("NCS_ALIVE_FD");
    g_alive_fd = v && *v ? std::atoi(v) : -1;
  }
  if (g_alive_fd < 0) return;
  const std::int32_t rec[4] = {static_cast<std::int32_t>(getpid()), kind, 0, 0};
  if (::write(g_alive_fd, rec, sizeof rec) < 0 && errno == EBADF) g_alive_fd = -1;
}
constexpr std::int64_t kAliveNs = 100000000LL;  // alive record period

// The final heartbeats (DONE, FAILED) of a process wait for every reader's acknowledgment, all
// of them together at most this long: a busy recorder may be seconds behind, and the sample
// would die with the participant (the recorder then never hears that the plant finished).
constexpr std::int64_t kFinalBeatWaitNs = 1500000000LL;
std::int64_t g_final_beat_deadline_ns = 0;

constexpr std::int64_t kBeatNs = 250000000LL;      // RUNNING heartbeat period
constexpr std::int64_t kPollNs = 5000000LL;        // reader poll (safety net) period
constexpr std::int64_t kRematchNs = 2000000000LL;  // a match lost before the start, not made again: rejoin
const std::string kRejoin = "\x01rejoin";          // NodeSet::run's answer for "join the domain again"

}  // namespace

std::vector<std::string> loop_peer_roles(const Scenario& s, const LoopConfig* loop) {
  std::vector<std::string> roles;
  for (const char* r : kMiddleRoles)
    if (!loop || !unit_external(*loop, r)) roles.emplace_back(r);  // external: readiness from matched endpoints
  if (s.recording.enabled) roles.push_back("recorder");
  if (loop)
    for (const auto& m : s.networks) {
      const auto on = medium_loops(s, m.name);
      if (std::find(on.begin(), on.end(), loop->name) != on.end()) roles.push_back("medium:" + m.name);
    }
  return roles;
}

HeartbeatLink::HeartbeatLink(ProcessContext& ctx, const LoopConfig& loop, Node& node, bool gates)
    : ctx_(ctx),
      loop_(loop.name),
      clock_role_(loop.plant_process),
      node_(node),
      gates_clock_(gates),
      gates_(gates ? loop_peer_roles(ctx.scenario, &loop) : std::vector<std::string>{}),
      check_(sample_rules(ctx.scenario.clock, loop.name, topic::kHeartbeat)) {
  const auto topic = dds::topic_name(loop_, topic::kHeartbeat);
  writer_ = ctx.participant->writer<msg::Heartbeat>(topic, dds::TopicClass::Status);
  reader_ = ctx.participant->reader<msg::Heartbeat>(topic, dds::TopicClass::Status,
                                                    [this](const msg::Heartbeat& h) { on_heartbeat(h); });
}

void HeartbeatLink::on_heartbeat(const msg::Heartbeat& h) {
  std::string failed;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!check_.begin(h.loop().c_str()).accept()) return;  // another loop's (its FAILED stops nothing here)
    const std::string role = h.role().to_string();
    const auto seen = std::find_if(seen_.begin(), seen_.end(), [&](const auto& s) { return s.first == role; });
    if (seen != seen_.end())
      seen->second = h.state();
    else
      seen_.emplace_back(role, h.state());
    if (h.state() >= msg::STATE_READY && h.state() != msg::STATE_FAILED &&
        std::find(ready_.begin(), ready_.end(), role) == ready_.end())
      ready_.push_back(role);
    if (gates_clock_ && h.state() == msg::STATE_FAILED && role != ctx_.beat_role())
      failed = role + " of loop " + loop_ + " failed: " + h.detail().to_string();
  }
  if (!failed.empty()) node_.peer_failed(failed);
}

void HeartbeatLink::publish(short state, std::uint64_t k, std::uint64_t misses, std::uint64_t timeouts,
                            const std::string& detail) {
  msg::Heartbeat h;
  h.loop(loop_);
  h.role(ctx_.beat_role());
  h.pid(static_cast<int32_t>(getpid()));
  h.state(state);
  h.k(k);
  h.deadline_misses(misses);
  h.timeouts(timeouts);
  h.detail(detail.substr(0, 255));
  writer_->publish(h);
  if (state == msg::STATE_DONE || state == msg::STATE_FAILED) {
    const auto now = dds::monotonic_ns();
    if (g_final_beat_deadline_ns == 0) g_final_beat_deadline_ns = now + (g_fast_stop ? 300000000LL : kFinalBeatWaitNs);
    if (now < g_final_beat_deadline_ns) writer_->flush(static_cast<double>(g_final_beat_deadline_ns - now) * 1e-9);
  }
}

short HeartbeatLink::state_of(const std::string& role) const {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [r, s] : seen_)
    if (r == role) return s;
  return -1;
}

std::vector<std::string> HeartbeatLink::missing_roles() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::string> m;
  for (const auto& r : gates_)
    if (std::find(ready_.begin(), ready_.end(), r) == ready_.end()) m.push_back(r);
  return m;
}

std::string HeartbeatLink::peers_missing() const {
  std::string s;
  for (const auto& r : missing_roles()) s += (s.empty() ? "" : ", ") + r;
  return s;
}

std::string HeartbeatLink::waiting_for() const {
  const std::string m = peers_missing();
  return m.empty() ? std::string() : "peers not READY on the heartbeats: " + m;
}

std::vector<std::string> HeartbeatLink::peers_unheard() const {
  return dds::unmatched_roles(*ctx_.participant, reader_->status.writers, missing_roles());
}

void HeartbeatLink::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  check_.report_pending();
}

namespace {

struct CommandLine {
  std::string scenario_file;
  std::vector<std::string> overrides;
  bool all_loops{false};
  int domain{-1};
  std::string level{"info"};
};

// --scenario FILE [--domain N] [--loop NAME]... [--all-loops] [--role R] [--out DIR] [--set P=V]...
// Returns -1 when the process goes on, else its exit code (--help, a parse error).
int parse_command_line(ProcessContext& ctx, const std::string& default_role, int argc, char** argv, CommandLine& cl) {
  CLI::App app{"ncs-" + default_role + ": one unit of the networked control loop (paper Fig. 1) over DDS"};
  app.add_option("--scenario", cl.scenario_file, "scenario YAML (normally the resolved copy the launcher writes)")
      ->required();
  app.add_option("--domain", cl.domain, "DDS domain id (default: the scenario's)");
  app.add_option("--loop", ctx.loops, "loop name to serve (repeatable)");
  app.add_flag("--all-loops", cl.all_loops, "serve every loop of the scenario");
  app.add_option("--role", ctx.role, "role (channel: uplink or downlink)");
  app.add_option("--medium", ctx.medium, "ncs-medium: the shared medium to serve (a name under networks:)");
  app.add_option("--out", ctx.out_dir, "output folder (recorder)");
  app.add_option("--set", cl.overrides, "override PATH=VALUE (repeatable)");
  app.add_option("--log-level", cl.level, "trace, debug, info, warn, error");
  if (const int code = parse_args(app, argc, argv); code >= 0) return code;
  spdlog::set_level(spdlog::level::from_str(cl.level));
  spdlog::set_pattern("[%H:%M:%S.%e] [ncs-" + ctx.beat_role() + "] [%l] %v");
  return -1;
}

// Loads the scenario and checks what the command line asks of it; throws with the reason.
void load_and_check(ProcessContext& ctx, const std::string& default_role, const CommandLine& cl,
                    const ProcessTraits& traits) {
  ctx.scenario = load_scenario(cl.scenario_file, cl.overrides);
  if (!traits.roles.empty() && std::find(traits.roles.begin(), traits.roles.end(), ctx.role) == traits.roles.end()) {
    std::string choices;
    for (const auto& r : traits.roles) choices += (choices.empty() ? "--role " : " or --role ") + r;
    throw ScenarioError("ncs-" + default_role + " needs " + choices);
  }
  ctx.domain = cl.domain >= 0 ? cl.domain : ctx.scenario.dds.domain;
  if (ctx.domain < 0)
    throw ScenarioError(cl.scenario_file + ": dds.domain is -1 (chosen by the launcher); pass --domain N");
  if (!ctx.medium.empty()) {  // ncs-medium: the loops with a channel on it (docs/NETWORKS.md)
    if (!find_medium(ctx.scenario, ctx.medium))
      throw ScenarioError(cl.scenario_file + ": --medium " + ctx.medium +
                          ": expected the name of a medium under 'networks:'");
    if (medium_loops(ctx.scenario, ctx.medium).empty())
      throw ScenarioError(cl.scenario_file + ": networks." + ctx.medium +
                          ": no channel is attached to this medium (network.medium)");
    if (cl.all_loops || ctx.loops.empty()) ctx.loops = medium_loops(ctx.scenario, ctx.medium);
  }
  if (cl.all_loops || ctx.loops.empty()) {
    ctx.loops.clear();
    for (const auto& l : ctx.scenario.loops) ctx.loops.push_back(l.name);
  }
  for (const auto& name : ctx.loops) find_loop(ctx.scenario, name);  // throws on unknown names
  if (records_locally(ctx.scenario) && !traits.observer && ctx.out_dir.empty())
    throw ScenarioError(cl.scenario_file +
                        ": recording.collect is local (the default): every unit writes the "
                        "rows it publishes and needs the run's folder, --out DIR (the recorder's); or set "
                        "recording.collect: observer, or recording.enabled: false");
}

// Scheduling, before any middleware thread exists (threads inherit it; common/realtime_setup.hpp):
// the loop's processes run SCHED_FIFO clock.realtime_priority (default 50 in real time), locked in
// memory (clock.lock_memory) and pinned (clock.cpus), so every thread on the control path, the
// middleware's own included, runs above anything at normal scheduling; what is refused is said in
// the process's log and the run goes on unprivileged (the launcher says it once on the terminal).
// The recorder (an observer) stays below the loop: niced in real time (recording.nice). (Not niced
// in lockstep, where the plant may wait for the recorder's acknowledgments.) The units' own file
// writers run at normal scheduling (dds::LocalRecords::start_writer).
void set_scheduling(const ProcessContext& ctx, const ProcessTraits& traits) {
  // Timers fire within a microsecond of their due time instead of the default 50 us slack.
  prctl(PR_SET_TIMERSLACK, 1000UL, 0, 0, 0);
  const Scenario& s = ctx.scenario;
  if (traits.observer) {
    if (s.clock.mode == ClockMode::Realtime && setpriority(PRIO_PROCESS, 0, s.recording.nice) != 0)
      spdlog::warn("recording.nice = {}: setpriority failed: {}", s.recording.nice, std::strerror(errno));
    return;
  }
  std::vector<int> cpus;
  try {
    cpus = ClockConfig::parse_cpus(s.clock.cpus);
  } catch (const std::exception&) {  // checked when the scenario was read
  }
  const RealtimeSetup r = apply_realtime_setup(s.clock.realtime_priority, s.clock.lock_memory, cpus);
  if (!r.notes.empty())
    spdlog::warn("real-time setup: {}; going on with {}", r.notes, r.describe());
  else if (s.clock.realtime_priority > 0 || s.clock.lock_memory || !cpus.empty())
    spdlog::info("real-time setup: {}", r.describe());
}

// The main thread (the nodes' timers: sampling instants, anchored deliveries, the watchdogs, the
// heartbeats and alive records) one priority above the middleware's threads, once every endpoint
// exists: a middleware thread that busy-waits (e.g. on a peer stopped with SIGSTOP) cannot starve
// the process's clock or its signs of life.
void raise_main_thread() {
  sched_param sp{};
  int policy = 0;
  if (pthread_getschedparam(pthread_self(), &policy, &sp) != 0 || policy != SCHED_FIFO || sp.sched_priority >= 98)
    return;
  if (!set_thread_fifo(pthread_self(), sp.sched_priority + 1))
    spdlog::warn("real-time setup: the main thread stays at SCHED_FIFO {}: {}", sp.sched_priority,
                 std::strerror(errno));
}

// Secured runs: when a process's endpoints have not all matched this long after its start, it
// joins the domain again with a new participant (at 5 s, 11 s and 17 s for a run of up to 7
// processes, within clock.startup_timeout). Fast DDS 2.9.1 leaves about one secured UDP start in
// four with a pair of participants of which one completed the authentication handshake and the
// other never does (docs/SECURITY.md, "Start-up"); a new participant is a new handshake with every
// peer. The handshakes of a run grow with the square of its processes, and so do the times (a
// secured run of 20 processes takes longer than 5 s to match on 2 cores; rejoining then only
// restarts its handshakes): scaled by (P / 7)^2, P the run's processes. An unsecured start has no
// handshake, and never rejoins. Returns 0 for no rejoin.
std::int64_t rejoin_at(const Scenario& s, std::int64_t t_start, int attempt) {
  static constexpr double kRejoinAfter[] = {5.0, 11.0, 17.0};
  if (!s.dds.security.enabled.value_or(false) || attempt >= 3) return 0;
  const std::size_t processes = dds::run_identities(s).size();  // every process the launcher starts
  const double scale = std::max(1.0, std::pow(static_cast<double>(processes) / 7.0, 2.0));
  const double at = kRejoinAfter[attempt] * scale;
  if (at > s.clock.startup_timeout - 2.0) return 0;
  return t_start + static_cast<std::int64_t>(at * 1e9);
}

// The nodes of one process (one per loop it serves) with their heartbeat links, and the main
// thread's loop over them: start gating, ticks, heartbeats, alive records, final reports.
class NodeSet {
 public:
  NodeSet(ProcessContext& ctx, const NodeFactory& factory, std::shared_ptr<dds::LocalRecords> records)
      : ctx_(ctx), records_(std::move(records)) {
    for (const auto& name : ctx.loops) {
      const LoopConfig& loop = find_loop(ctx.scenario, name);
      if (unit_external(loop, ctx.role)) continue;  // served by the user's own program (docs/EXTERNAL.md)
      auto node = factory(ctx, loop);
      if (!node) continue;  // the role does not apply to this loop
      node->set_waker([&ctx] { ctx.wake(); });
      // The loop's clock (its plant or bridge) is gated on its peers' heartbeats: the runtime's.
      beats_.push_back(std::make_unique<HeartbeatLink>(ctx, loop, *node, loop.plant_process == ctx.role));
      node->set_heartbeats(beats_.back().get());
      nodes_.push_back(std::move(node));
      alive_record('A');  // building many loops' endpoints takes a while: still alive
    }
    if (nodes_.empty()) throw ScenarioError("ncs-" + ctx.role + ": none of the requested loops has a " + ctx.role);
    frozen_misses_.assign(nodes_.size(), -1);
  }

  // Publishes STARTING, waits until every node matched (within clock.startup_timeout from t0),
  // publishes READY and starts the nodes. Returns false, started nothing, when not every node
  // matched by `rejoin_at` (> 0): the caller joins the domain again with a new participant.
  bool start(std::int64_t t0, std::int64_t rejoin_at) {
    beat_all(msg::STATE_STARTING);
    alive();
    const auto startup_ns = static_cast<std::int64_t>(ctx_.scenario.clock.startup_timeout * 1e9);
    while (!ctx_.stop && !(all_ready() && !g_never_matched) && first_failure().empty()) {
      if (rejoin_at > 0 && dds::monotonic_ns() > rejoin_at && should_rejoin()) {
        spdlog::warn("not every endpoint matched after {:.1f} s ({}): joining the domain again with a new participant",
                     static_cast<double>(dds::monotonic_ns() - t0) * 1e-9, not_ready());
        return false;
      }
      if (dds::monotonic_ns() - t0 > startup_ns)
        throw dds::Error("peers did not match within clock.startup_timeout = " +
                         std::to_string(ctx_.scenario.clock.startup_timeout) + " s: " + not_ready());
      if (dds::monotonic_ns() - last_alive_ >= kAliveNs) alive();
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    // Stopped while waiting (the launcher stops the run) or failed (a peer said FAILED): not ready,
    // nothing starts (a plant would otherwise publish its first state on the way out).
    if (ctx_.stop || !first_failure().empty()) return true;
    started_ = true;
    spdlog::info("ready: every endpoint matched after {:.2f} s", static_cast<double>(dds::monotonic_ns() - t0) * 1e-9);
    beat_all(msg::STATE_READY);
    for (auto& n : nodes_) n->start();
    dds::arm_deadlines();
    return true;
  }

  // The main thread sleeps until the earliest timer of its nodes, the next heartbeat or the next
  // reader poll, or until a middleware thread wakes it; it never spins. Returns the first failure,
  // or kRejoin: `may_rejoin` (a secured run with a rejoin left) and, before the loop's clock has
  // started, an endpoint of this process that had matched lost its match (a peer joined the
  // domain again) and has not matched the peer's new participant within kRematchNs. Fast DDS
  // 2.9.1 leaves such a pair one-sided now and then, and the peer's own rejoins do not mend it
  // (a plant that rejoined three times, each time unmatched by the READY actuator); a new
  // participant of this side does.
  std::string run(bool may_rejoin = false) {
    std::int64_t last_beat = dds::monotonic_ns();
    std::int64_t last_poll = last_beat;
    std::int64_t unmatched_since = 0;
    std::string failure;
    if (!started_) return first_failure();  // failed before the start (or stopped)
    while (!ctx_.stop) {
      const auto now = dds::monotonic_ns();
      if (may_rejoin && clock_started()) may_rejoin = false;  // once: nothing on the loop's path after the start
      if (may_rejoin) {
        if (all_ready()) {
          unmatched_since = 0;
        } else if (unmatched_since == 0) {
          unmatched_since = now;
        } else if (now - unmatched_since > kRematchNs) {
          spdlog::warn(
              "a match was lost before the loop started and not made again within {:.1f} s ({}): joining "
              "the domain again with a new participant",
              static_cast<double>(kRematchNs) * 1e-9, not_ready());
          return kRejoin;
        }
      }
      bool all_done = true;
      for (std::size_t i = 0; i < nodes_.size(); ++i) misses(i);  // freeze as soon as the plant is done
      std::int64_t next = now + Node::kIdleTickNs;
      for (auto& n : nodes_) {
        n->tick(now);
        if (failure.empty()) failure = n->failure();
        all_done = all_done && n->done();
        next = std::min(next, n->next_tick(now));
      }
      if (!failure.empty() || all_done) break;
      if (now - last_poll >= kPollNs) {  // safety net for coalesced data-available notifications
        ctx_.participant->poll_readers();
        last_poll = now;
      }
      if (now - last_beat >= kBeatNs) {
        beat_all(msg::STATE_RUNNING);
        last_beat = now;
      }
      if (now - last_alive_ >= kAliveNs) {
        alive();
        if (!records_ || !records_->has_writer()) flush_records();  // lockstep: rows reach the files every 100 ms
      }
      sleep_until(std::min({next, last_poll + kPollNs, last_beat + kBeatNs, last_alive_ + kAliveNs}));
    }
    return failure;
  }

  // The run is over for a node when it is done itself or its loop's plant (or bridge) is DONE:
  // a middle unit stopped after that (the launcher's orderly end) exits 0.
  bool run_over() const {
    if (g_run_over) return true;
    for (std::size_t i = 0; i < nodes_.size(); ++i)
      if (!nodes_[i]->done() && !beats_[i]->clock_done()) return false;
    return true;
  }

  // Final samples and statistics: every node's flush together within 2 s. A failure is announced
  // before the final flushes, so peers stop at once (a bridge must not see the loop resume on a
  // sample flushed by a unit that is going away).
  void finish(const std::string& failure) {
    dds::set_flush_deadline(dds::monotonic_ns() + flush_budget_ns());
    if (!failure.empty()) {
      spdlog::error("{}", failure);
      beat_all(msg::STATE_FAILED, failure);
    }
    for (auto& n : nodes_) n->finish();
    for (auto& b : beats_) b->finish();
    flush_records();                       // before DONE: the recorder summarizes the files once every unit is DONE
    if (records_) records_->close_mcap();  // and merges the MCAP fragments: this one complete
    if (failure.empty()) beat_all(msg::STATE_DONE);
    // Let reliable peers receive the final reports before the participant goes away.
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    close();
  }
  ~NodeSet() { close(); }

 private:
  // Every node's endpoints matched, and the loops' clocks heard their peers READY.
  bool all_ready() const {
    for (std::size_t i = 0; i < nodes_.size(); ++i)
      if (!nodes_[i]->ready() || !beats_[i]->peers_ready()) return false;
    return true;
  }
  std::string first_failure() const {
    for (const auto& n : nodes_) {
      std::string f = n->failure();
      if (!f.empty()) return f;
    }
    return {};
  }
  // Whether the clock of every loop of this process (its plant or bridge) has said READY or later:
  // from then on the loop may be running, and nothing rejoins. The clock itself has started once
  // it runs (it said READY when its start() returned).
  bool clock_started() const {
    for (const auto& b : beats_)
      if (b->clock_role() != ctx_.role && !b->clock_at_least(msg::STATE_READY)) return false;
    return true;
  }
  // A new participant can help when one of this process's endpoints is not matched, or the
  // heartbeat writer of a peer whose READY it waits for was never matched: a handshake with this
  // participant that did not complete (on either side). A peer whose heartbeats come but say
  // STARTING waits for something of its own, and rejoins itself if that is a handshake.
  bool should_rejoin() const {
    bool waiting = false;
    for (const auto& n : nodes_) waiting = !n->ready() || waiting;  // every node notes its endpoints
    for (const auto& b : beats_) waiting = waiting || !b->peers_ready();
    if (!waiting) return false;
    if (ctx_.participant->any_waiting()) return true;
    for (const auto& b : beats_)
      if (!b->peers_unheard().empty()) return true;
    return false;
  }
  // What the start-up waits for: every endpoint not matched (all nodes asked, so that each notes
  // its own), or the peers whose READY heartbeat has not come.
  std::string not_ready() const {
    std::string peers;
    for (const auto& b : beats_) {
      const std::string w = b->waiting_for();
      if (!w.empty()) peers += (peers.empty() ? "" : "; ") + w;
    }
    return ctx_.participant->waiting_report() + (peers.empty() ? "" : "; " + peers);
  }
  // Deadline misses count while the loop runs: once its plant is DONE, the silence of the
  // readers until this process is stopped is not a miss, so the count is frozen there.
  std::uint64_t misses(std::size_t i) {
    if (frozen_misses_[i] < 0 && beats_[i]->clock_done())
      frozen_misses_[i] = static_cast<std::int64_t>(nodes_[i]->deadline_misses());
    return frozen_misses_[i] >= 0 ? static_cast<std::uint64_t>(frozen_misses_[i]) : nodes_[i]->deadline_misses();
  }
  void beat_all(short state, const std::string& detail = {}) {
    for (std::size_t i = 0; i < nodes_.size(); ++i)
      beats_[i]->publish(state, nodes_[i]->last_k(), misses(i), nodes_[i]->timeouts(),
                         detail.empty() ? nodes_[i]->detail() : detail);
  }
  void alive() {
    alive_record('A');
    last_alive_ = dds::monotonic_ns();
  }
  void flush_records() {
    if (records_) records_->flush();
  }
  // Every node's endpoints first (no callback into a node being destroyed), then the nodes.
  void close() {
    for (auto& n : nodes_) n->close_endpoints();
    beats_.clear();
    nodes_.clear();
  }
  void sleep_until(std::int64_t next) {
    std::unique_lock<std::mutex> lock(ctx_.wake_mutex);
    if (!ctx_.woken && next > dds::monotonic_ns())
      ctx_.wake_cv.wait_until(lock, std::chrono::steady_clock::time_point(std::chrono::nanoseconds(next)),
                              [&] { return ctx_.woken || ctx_.stop; });
    ctx_.woken = false;
  }

  ProcessContext& ctx_;
  std::shared_ptr<dds::LocalRecords> records_;
  std::vector<std::unique_ptr<Node>> nodes_;
  std::vector<std::unique_ptr<HeartbeatLink>> beats_;
  std::vector<std::int64_t> frozen_misses_;
  std::int64_t last_alive_{dds::monotonic_ns()};
  bool started_{false};
};

// The stop signals (on_signal) and the self-exit after one (on_alarm, 10 s; the recorder 60 s),
// with the negative controls of NCS_TEST_HOOKS builds.
void arm_stop_handling(const ProcessContext& ctx, const ProcessTraits& traits) {
  g_self_exit_s = traits.observer ? 60 : 10;
  g_self_exit_len = static_cast<std::size_t>(std::snprintf(g_self_exit_msg, sizeof g_self_exit_msg,
                                                           "ncs-%s: error: still running %u s after the stop signal (a "
                                                           "thread blocked, or starved at its CPU): exiting now\n",
                                                           ctx.role.c_str(), g_self_exit_s));
  g_self_exit_len = std::min(g_self_exit_len, sizeof g_self_exit_msg - 1);
  std::signal(SIGALRM, on_alarm);
#ifdef NCS_TEST_HOOKS
  g_ignore_stop = std::getenv("NCS_TEST_BREAK_IGNORE_STOP") != nullptr;
  g_no_self_exit = std::getenv("NCS_TEST_BREAK_NO_SELF_EXIT") != nullptr;
  // A plant's first start never matches (the launcher's restart of a secured start): the marker
  // file NCS_TEST_BREAK_PLANT_UNMATCHED_ONCE names is made by the first plant, which then waits
  // out clock.startup_timeout; a plant that finds it starts normally.
  if (const char* marker = std::getenv("NCS_TEST_BREAK_PLANT_UNMATCHED_ONCE"); marker && ctx.role == "plant")
    if (std::FILE* f = std::fopen(marker, "wx")) {
      std::fclose(f);
      g_never_matched = true;
    }
#endif
  for (const int sig : {SIGINT, SIGTERM, SIGUSR1, SIGUSR2}) std::signal(sig, on_signal);
}

}  // namespace

void end_process(int code) {
  spdlog::shutdown();  // flushes every logger
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  std::_Exit(code);
}

int run_process(const std::string& default_role, int argc, char** argv, const NodeFactory& factory,
                const ProcessTraits& traits) {
  ProcessContext ctx;
  ctx.role = default_role;
  CommandLine cl;
  if (const int code = parse_command_line(ctx, default_role, argc, argv, cl); code >= 0) return code;
  try {
    load_and_check(ctx, default_role, cl, traits);
  } catch (const std::exception& e) {
    std::cerr << "ncs-" << ctx.role << ": error: " << e.what() << "\n";
    return 2;
  }
  set_scheduling(ctx, traits);
  g_stop = &ctx.stop;
  arm_stop_handling(ctx, traits);

  int code = 0;
  bool run_over = false;
  try {
    alive_record('A');
    // Local recording: this process writes the rows of the samples it publishes (real time: from a
    // writer thread of its own, below the loop, niced 5; lockstep: from the main thread).
    std::shared_ptr<dds::LocalRecords> records;
    if (records_locally(ctx.scenario) && !traits.observer && !ctx.out_dir.empty()) {
      // Its MCAP fragment is named after the role and the loop it serves (all: a process of several loops).
      records = std::make_shared<dds::LocalRecords>(ctx.scenario, ctx.out_dir,
                                                    ctx.role + "-" + (ctx.loops.size() == 1 ? ctx.loops[0] : "all"));
      if (ctx.scenario.clock.mode == ClockMode::Realtime) records->start_writer(5);
    }
    const auto t_start = dds::monotonic_ns();
    for (int attempt = 0;; ++attempt) {
      // Replaces the participant of an attempt that gave up (its nodes are gone by now).
      ctx.participant = std::make_unique<dds::Participant>(ctx.scenario, ctx.domain,
                                                           "ncs-" + ctx.role + "/" +
                                                               (!ctx.medium.empty()     ? ctx.medium
                                                                : ctx.loops.size() == 1 ? ctx.loops[0]
                                                                                        : std::string("*")),
                                                           static_cast<int>(ctx.loops.size()), !traits.observer,
                                                           dds::identity_name(ctx.role, ctx.loops, ctx.medium));
      if (records) ctx.participant->record_locally(records);
      ctx.participant->keep_endpoints_to(
          [role = ctx.role](const std::string& topic, bool writer) { dds::check_role_endpoint(role, topic, writer); });
      NodeSet nodes(ctx, factory, records);
      raise_main_thread();
      if (!nodes.start(t_start, rejoin_at(ctx.scenario, t_start, attempt))) continue;
      std::string failure = nodes.run(rejoin_at(ctx.scenario, t_start, attempt + 1) > 0);
      if (failure == kRejoin) continue;
      run_over = nodes.run_over();
      // A signal before the run ended is a failure of this unit: its peers hear FAILED at once (the
      // plant and the bridge then fail too, and the bridge keeps the base stopped).
      if (failure.empty() && g_signal != 0 && !run_over)
        failure = std::string("stopped by SIG") + sigabbrev_np(g_signal) + " before the run ended";
      alive_record('E');
      nodes.finish(failure);
      if (!failure.empty()) code = 1;
      break;
    }
    ctx.participant.reset();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    code = 1;
  }
  alive_record('E');
  // A signal from outside the launcher's orderly end: the exit status says which (128 + signal).
  if (g_signal != 0 && (code != 0 || !run_over)) {
    std::cerr << "ncs-" << ctx.role << ": stopped by SIG" << sigabbrev_np(g_signal) << "\n";
    return 128 + g_signal;
  }
  return code;
}

}  // namespace ncs
