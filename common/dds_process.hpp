// What every ncs-<role> process shares: command line, scenario loading, one participant,
// one node per served loop, heartbeats, start gating, signals and exit codes.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "common/dds_participant.hpp"
#include "common/sample_check.hpp"
#include "common/scenario.hpp"

namespace ncs {

class HeartbeatLink;

// One unit of Fig. 1 serving one loop inside a process.
class Node {
 public:
  virtual ~Node() = default;
  // True when every reader and writer of the node has matched its peers.
  virtual bool ready() const = 0;
  // The loop's clock (plant, bridge) only: a peer of its loop said FAILED on the loop's
  // heartbeats (from a middleware thread). The default fails the node; the run stops.
  virtual void peer_failed(const std::string& why) { fail(why); }
  // Called once when the process is ready (all of its nodes ready).
  virtual void start() {}
  // Called from the main thread: timers, timeouts, watchdogs. The main thread sleeps between
  // ticks until the earliest next_tick() of its nodes (or a wake() from a middleware thread).
  virtual void tick(std::int64_t /*now_ns*/) {}
  // Monotonic time [ns] by which tick() must run next; the default is an idle check.
  virtual std::int64_t next_tick(std::int64_t now_ns) const { return now_ns + kIdleTickNs; }
  static constexpr std::int64_t kIdleTickNs = 20000000LL;  // 20 ms
  // True when the node has finished its run by itself (plant after the duration).
  virtual bool done() const { return false; }
  // Non-empty when the node failed; the process exits non-zero with this reason.
  virtual std::string failure() const {
    std::lock_guard<std::mutex> lock(failure_mutex_);
    return failure_;
  }
  // Called on stop (signal or done): publish final reports.
  virtual void finish() {}
  virtual std::uint64_t last_k() const { return 0; }
  virtual std::uint64_t deadline_misses() const { return 0; }
  virtual std::uint64_t timeouts() const { return 0; }
  // Free text for the heartbeat (counters worth reporting), empty by default.
  virtual std::string detail() const { return {}; }

 protected:
  // Records the first failure (callable from middleware threads) and wakes the main thread.
  void fail(const std::string& why) {
    {
      std::lock_guard<std::mutex> lock(failure_mutex_);
      if (failure_.empty()) failure_ = why;
    }
    if (waker_) waker_();
  }

  // Takes a reader or writer the node created: the runtime closes every endpoint of a node
  // (close_endpoints) before the node is destroyed, so no middleware callback can run on a
  // destroyed member whatever the order the members are declared in. nullptr stays nullptr.
  template <typename E>
  E* own(std::unique_ptr<E> e) {
    E* raw = e.get();
    if (e) endpoints_.emplace_back(std::move(e));
    return raw;
  }
  // Called by close_endpoints before the endpoints go (e.g. a last report on an own writer).
  virtual void before_close() {}

 public:
  // Deletes the node's endpoints, the newest first (the runtime calls it before destroying the node).
  void close_endpoints() {
    if (endpoints_.empty()) return;
    before_close();
    while (!endpoints_.empty()) endpoints_.pop_back();
  }
  // Set by the process runtime: wakes its main thread (see ProcessContext::wake).
  void set_waker(std::function<void()> w) { waker_ = std::move(w); }
  // Set by the process runtime: the loop's heartbeats (it outlives the node's endpoints).
  void set_heartbeats(const HeartbeatLink* h) { heartbeats_ = h; }

 protected:
  // The runtime's link to the loop's heartbeats: its input check (for the node's detail, the
  // rejection counts) and, for the loop's clock, the peers it gated the start on.
  const HeartbeatLink& heartbeats() const { return *heartbeats_; }

 private:
  std::function<void()> waker_;
  const HeartbeatLink* heartbeats_{nullptr};
  std::vector<std::shared_ptr<void>> endpoints_;  // see own()
  mutable std::mutex failure_mutex_;
  std::string failure_;
};

struct ProcessContext {
  std::string role;    // plant, sensor, uplink, controller, downlink, actuator, recorder, bridge, medium
  std::string medium;  // ncs-medium: the medium of `networks:` it serves (--medium NAME)
  Scenario scenario;
  int domain{0};
  std::string out_dir;             // recorder output folder
  std::vector<std::string> loops;  // loop names this process serves
  std::unique_ptr<dds::Participant> participant;
  std::atomic<bool> stop{false};
  // The role in heartbeats and logs: the role, or "medium:NAME" for a medium's process.
  std::string beat_role() const { return medium.empty() ? role : role + ":" + medium; }

  // Wakes the main thread now (a node finished, failed or has a new timer due sooner).
  void wake() {
    {
      std::lock_guard<std::mutex> lock(wake_mutex);
      woken = true;
    }
    wake_cv.notify_one();
  }
  std::mutex wake_mutex;
  std::condition_variable wake_cv;
  bool woken{false};
};

using NodeFactory = std::function<std::unique_ptr<Node>(ProcessContext&, const LoopConfig&)>;

// What the runtime needs to know of a process, instead of its role's name.
struct ProcessTraits {
  bool observer{false};            // reads the loop, publishes no samples (the recorder): keeps the middleware's
                                   // listener threads, writes no local records, and in real time yields the
                                   // CPU (recording.nice) instead of running SCHED_FIFO
  std::vector<std::string> roles;  // one executable, several roles: --role must name one of these (the channels)
};

// Ends the process with `code` after run_process has returned (every participant of the process
// is deleted by then, its shared-memory segments with it): the logs and the standard streams
// flushed, then _exit, without the middleware's static teardown. In Fast DDS 2.9.1 that teardown
// (the participant factory's destructor, RTPSDomainImpl::stopAll) only sleeps 100 ms once no
// participant is left: a tenth of a second of every process's end, every run. Each process's
// main ends with it.
[[noreturn]] void end_process(int code);

// Parses: --scenario FILE [--domain N] [--loop NAME]... [--all-loops] [--role R] [--medium M] [--out DIR] [--set
// P=V]... and runs the process. `role` is the default role (with traits.roles, a placeholder that --role must replace
// by one of them).
int run_process(const std::string& role, int argc, char** argv, const NodeFactory& factory,
                const ProcessTraits& traits = {});

// Publishes heartbeats of one (loop, role) and tracks the heartbeats of the loop's peers, checked
// (another loop's heartbeat on this loop's topic is counted and ignored). For the loop's clock
// (its plant, or the bridge in its place: `gates`) it is the runtime's peer gating: the clock
// starts once every peer of loop_peer_roles was heard READY (or later, not FAILED), and a peer's
// FAILED calls the clock's Node::peer_failed.
class HeartbeatLink {
 public:
  HeartbeatLink(ProcessContext& ctx, const LoopConfig& loop, Node& node, bool gates);
  void publish(short state, std::uint64_t k, std::uint64_t deadline_misses, std::uint64_t timeouts,
               const std::string& detail = {});
  short state_of(const std::string& role) const;
  // The loop's clock (its plant, or the bridge in its place) said DONE: the run is over for the loop.
  bool clock_done() const { return state_of(clock_role_) == msg::STATE_DONE; }
  // The loop's clock was last seen in `state` or later (FAILED counts as later).
  bool clock_at_least(short state) const { return state_of(clock_role_) >= state; }
  const std::string& clock_role() const { return clock_role_; }

  // Gating (a link without gates is always ready): every peer heard READY once.
  bool peers_ready() const { return peers_missing().empty(); }
  // The peers not heard READY yet, comma-separated ("" when none).
  std::string peers_missing() const;
  // What the start-up still waits for on the heartbeats, in words ("" when nothing).
  std::string waiting_for() const;
  // The peers not READY yet whose heartbeat writer the loop's heartbeat reader never matched: a
  // handshake that did not complete.
  std::vector<std::string> peers_unheard() const;
  // The rejection counts of the heartbeat check (a node's detail: rejection_detail({..., &check()})).
  const SampleCheck& check() const { return check_; }
  void finish();  // logs the rejections not logged yet

 private:
  void on_heartbeat(const msg::Heartbeat& h);
  std::vector<std::string> missing_roles() const;

  ProcessContext& ctx_;
  std::string loop_;
  std::string clock_role_;  // loop.plant_process
  Node& node_;
  bool gates_clock_;                // this link is the loop's clock's: it gates its start, hears peer failures
  std::vector<std::string> gates_;  // the clock: loop_peer_roles; else empty
  mutable std::mutex mutex_;
  SampleCheck check_;  // under mutex_
  std::vector<std::pair<std::string, short>> seen_;
  std::vector<std::string> ready_;  // heard READY or later (not FAILED) once
  std::unique_ptr<dds::Writer<msg::Heartbeat>> writer_;
  std::unique_ptr<dds::Reader<msg::Heartbeat>> reader_;
};

// The roles that must be READY before a loop's plant publishes its first state. With a loop, its
// external units (docs/EXTERNAL.md) are left out: they publish no heartbeat, their peers are READY
// only once their endpoints matched the external unit's; and the shared media its channels are
// attached to are in ("medium:NAME", docs/NETWORKS.md).
std::vector<std::string> loop_peer_roles(const Scenario& s, const LoopConfig* loop = nullptr);

}  // namespace ncs
