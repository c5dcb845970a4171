// ncs-bench-pingpong: the raw floor of the emulator's middleware. Separate processes that do
// nothing but forward samples, built on exactly the emulator's ncs::dds::Participant, Writer,
// Reader (so the same transport, QoS classes and message types), to compare the emulator with.
//
//   --mode pingpong  two processes, PlantState on two topics; one-hop latency = RTT / 2 per sample
//   --mode ring      K processes in a ring (default 6, the emulator's six lockstep hops), each
//                    forwarding on arrival; closed-loop steps/s and per-hop time
//   --mode pipe-ring the OS floor of the ring: K processes passing a token over pipes (no DDS),
//                    steps/s and per-hop time as for --mode ring
//   --mode chain     hops+1 processes (default 4 hops: sensor -> uplink -> controller ->
//                    downlink -> actuator) with the source publishing at a fixed rate (1 kHz);
//                    source-to-sink latency, as the emulator's sensor-to-actuator latency
//
// One command runs everything: the coordinator (no DDS itself) starts the stage processes
// (this binary with --role stage), waits for them to match, starts the run, collects their
// figures through pipes and reads their peak RSS and CPU time from /proc.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <netinet/in.h>
#include <arpa/inet.h>
#include <unistd.h>

#include <sched.h>
#include <sys/resource.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <atomic>
#include <condition_variable>
#include <functional>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "common/dds_participant.hpp"
#include "common/scenario.hpp"
#include "tools/bench/bench_stats.hpp"

namespace {

using ncs::dds::monotonic_ns;
namespace msg = ncs::msg;
namespace fdds = eprosima::fastdds::dds;

// ------------------------------------------------------------------ options
struct Options {
  std::string mode{"pingpong"};
  int hops{-1};           // ring: processes (= hops); chain: hops (processes = hops + 1)
  long samples{20000};    // measured samples (pingpong, ring)
  long warmup{1000};      // discarded samples first
  double rate{1000.0};    // chain: source rate [Hz]
  double duration{10.0};  // chain: measured seconds
  int shm{1};             // loopback: shared-memory transport
  int data_sharing{1};    // data-sharing delivery
  std::string qos;        // lockstep (KEEP_ALL) | realtime (KEEP_LAST + deadline); default by mode
  double period{-1};      // realtime QoS: period for the deadline (default 1/rate)
  std::string scenario;   // optional: take dds.* and clock.* from this scenario
  int priority{0};        // SCHED_FIFO priority of the stages (0: normal scheduling)
  std::vector<std::string> sets;
  std::string types{
      "emulator"};  // emulator: each hop carries the emulator's type of that hop; plantstate: all PlantState
  std::string affinity{"none"};  // none | spread (stage i on CPU i mod n) | one (every stage on CPU 0)
  int observer{0};               // 1: one more process reading every hop topic, as ncs-record does
  int domain{-1};
  std::string json;
  bool quiet{false};
  // stage (internal)
  std::string role{"coordinator"};
  int index{0};
  int nproc{0};
  std::string tag{"x"};
};

// ------------------------------------------------------------------ stats
using ncs::percentile;
using ncs::bench::num;
using ncs::bench::stats_json;

std::vector<double> to_us(const std::vector<std::int64_t>& ns, double divide = 1.0) {
  std::vector<double> out;
  out.reserve(ns.size());
  for (auto x : ns) out.push_back(static_cast<double>(x) * 1e-3 / divide);
  return out;
}

// ------------------------------------------------------------------ types of the hops
// The emulator's lockstep ring: state, measurement, measurement_q, command, command_q, input.
enum class Ty { PlantState, Measurement, QuantizedSignal, Command, AppliedInput };
const Ty kRing[6] = {Ty::PlantState, Ty::Measurement,     Ty::QuantizedSignal,
                     Ty::Command,    Ty::QuantizedSignal, Ty::AppliedInput};

template <typename T>
struct Tag {
  using type = T;
};
template <typename F>
void with_type(Ty t, F&& f) {
  switch (t) {
    case Ty::PlantState: return f(Tag<msg::PlantState>{});
    case Ty::Measurement: return f(Tag<msg::Measurement>{});
    case Ty::QuantizedSignal: return f(Tag<msg::QuantizedSignal>{});
    case Ty::Command: return f(Tag<msg::Command>{});
    case Ty::AppliedInput: return f(Tag<msg::AppliedInput>{});
  }
}

// Payloads as the emulator fills them for the Section V loop (n = 2, one input).
void fill(msg::PlantState& s) {
  s.x({0.5, 0.1});
  s.pose({0.5, 0.0, 0.0});
  s.u_applied(0.2);
}
void fill(msg::Measurement& m) { m.y({0.5, 0.1}); }
void fill(msg::QuantizedSignal& q) {
  q.value({0.5, 0.1});
  q.sign({1, 1});
  q.level({12, 40});
  q.flags(1);
  q.bits(16);
}
void fill(msg::Command& c) { c.v(0.3); }
void fill(msg::AppliedInput& u) {
  u.u(0.3);
  u.u_requested(0.3);
}

// ------------------------------------------------------------------ stage process
std::mutex g_out_mutex;
void say(const std::string& line) {  // one line to the coordinator
  std::lock_guard<std::mutex> lock(g_out_mutex);
  const std::string l = line + "\n";
  ssize_t off = 0;
  while (off < static_cast<ssize_t>(l.size())) {
    const ssize_t n = ::write(1, l.data() + off, l.size() - static_cast<std::size_t>(off));
    if (n <= 0) return;
    off += n;
  }
}

ncs::Scenario stage_scenario(const Options& o) {
  ncs::Scenario s;
  if (!o.scenario.empty())
    s = ncs::load_scenario(o.scenario, o.sets);
  else if (!o.sets.empty())
    throw std::invalid_argument("--set needs --scenario (the scenario the overrides apply to)");
  s.dds.transport = ncs::Transport::Loopback;
  s.dds.shared_memory = o.shm != 0;
  s.dds.data_sharing = o.data_sharing != 0;
  s.clock.mode = o.qos == "realtime" ? ncs::ClockMode::Realtime : ncs::ClockMode::Lockstep;
  if (o.period > 0) s.clock.period = o.period;
  return s;
}

struct StageState {
  std::mutex m;
  std::condition_variable cv;
  bool go{false}, stop{false};
};

template <typename In, typename Out>
class Stage {
 public:
  Stage(const Options& o, ncs::dds::Participant& p, bool has_in, bool has_out) : o_(o) {
    const int K = o.nproc;
    const int i = o.index;
    const bool chain = o.mode == "chain";
    head_ = !chain && i == 0;
    source_ = chain && i == 0;
    sink_ = chain && i == K - 1;
    // Hop j is written by stage j; in a ring stage 0 reads hop K-1, in a chain stage i reads hop i-1.
    const int in_hop = chain ? i - 1 : (i + K - 1) % K;
    const std::string base = "bench/" + o.tag + "/h";
    if constexpr (!std::is_void_v<Out>)
      if (has_out) {
        out_ = p.writer<Out>(base + std::to_string(i), ncs::dds::TopicClass::Sample);
        fill(out_msg_);
        out_msg_.header().loop("qbot");
      }
    if constexpr (!std::is_void_v<In>)
      if (has_in)
        in_ = p.reader<In>(base + std::to_string(in_hop), ncs::dds::TopicClass::Sample,
                           [this](const In& s) { on_sample(s); });
    total_ = chain ? static_cast<long>(std::llround(o.rate * o.duration)) + o.warmup : o.samples + o.warmup;
    hop_ns_.reserve(static_cast<std::size_t>(total_));
    e2e_ns_.reserve(static_cast<std::size_t>(total_));
  }

  bool ready() const {
    bool r = true;
    if constexpr (!std::is_void_v<In>) r = r && (!in_ || in_->status.matched.load() >= 1);
    if constexpr (!std::is_void_v<Out>) r = r && (!out_ || out_->matched() >= (o_.observer ? 2 : 1));
    return r;
  }

  // Head of a ring: first sample. Source of a chain: the fixed-rate loop (blocks).
  void go() {
    ncs::dds::arm_deadlines();
    if (head_) {
      std::lock_guard<std::mutex> lock(mutex_);
      publish_head(0);
    } else if (source_) {
      run_source();
    }
  }

  // What the middleware says this stage's reader missed (lost-sample reports, sequence gaps).
  std::uint64_t lost() const {
    if constexpr (!std::is_void_v<In>)
      if (in_) return in_->status.lost();
    return 0;
  }

  std::uint64_t deadline_misses() const {
    if constexpr (!std::is_void_v<In>)
      if (in_)
        return misses_snapshot_ >= 0 ? static_cast<std::uint64_t>(misses_snapshot_)
                                     : in_->status.deadline_misses.load();
    return 0;
  }

  std::string result_json() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::ostringstream o;
    o << "{\"index\": " << o_.index << ", \"pid\": " << getpid() << ", \"received\": " << received_
      << ", \"sent\": " << sent_ << ", \"lost\": " << lost() << ", \"deadline_misses\": " << deadline_misses()
      << ", \"hop_us\": " << stats_json(to_us(hop_ns_));
    if (head_) {
      const double secs = static_cast<double>(t_last_ - t_first_) * 1e-9;
      const double steps = static_cast<double>(e2e_ns_.size());
      o << ", \"steps\": " << e2e_ns_.size() << ", \"seconds\": " << num(secs)
        << ", \"steps_per_s\": " << num(secs > 0 ? steps / secs : std::nan(""))
        << ", \"step_us\": " << stats_json(to_us(e2e_ns_))
        << ", \"per_hop_us\": " << stats_json(to_us(e2e_ns_, static_cast<double>(o_.nproc)));
    }
    if (sink_) {
      o << ", \"latency_us\": " << stats_json(to_us(e2e_ns_))
        << ", \"per_hop_us\": " << stats_json(to_us(e2e_ns_, static_cast<double>(o_.nproc - 1)));
    }
    if (source_) o << ", \"late_ticks\": " << late_ticks_ << ", \"max_tick_lateness_us\": " << num(max_late_ns_ * 1e-3);
    o << "}";
    return o.str();
  }

 private:
  template <typename S>
  void on_sample(const S& s) {
    const std::int64_t now = monotonic_ns();
    std::lock_guard<std::mutex> lock(mutex_);
    const std::uint64_t k = s.header().k();
    received_++;
    const bool measured = static_cast<long>(k) >= o_.warmup;
    if (measured && s.header().send_stamp_ns() > 0) hop_ns_.push_back(now - s.header().send_stamp_ns());
    if (head_) {
      if (measured) {
        e2e_ns_.push_back(now - s.header().sensor_stamp_ns());
        if (t_first_ == 0) t_first_ = s.header().sensor_stamp_ns();
        t_last_ = now;
      }
      if (static_cast<long>(k) + 1 < total_) {
        publish_head(k + 1);
      } else if (!done_) {
        done_ = true;
        say("DONE");
      }
      return;
    }
    if (sink_) {
      if (measured) e2e_ns_.push_back(now - s.header().sensor_stamp_ns());
    } else if constexpr (!std::is_void_v<Out>) {
      out_msg_.header() = s.header();
      if (!publish_checked()) return;
      sent_++;
    }
    if (static_cast<long>(k) + 1 >= total_ && misses_snapshot_ < 0)
      misses_snapshot_ = static_cast<long long>(in_deadline_misses());
  }

  std::uint64_t in_deadline_misses() const {
    if constexpr (!std::is_void_v<In>)
      if (in_) return in_->status.deadline_misses.load();
    return 0;
  }

  void publish_head(std::uint64_t k) {
    if constexpr (!std::is_void_v<Out>) {
      auto& h = out_msg_.header();
      h.k(k);
      h.t(static_cast<double>(k) * 0.01);
      h.sensor_stamp_ns(monotonic_ns());
      if (publish_checked()) sent_++;
    }
  }

  // A failed write (e.g. a full KEEP_ALL history that is never acknowledged) ends the run with a
  // FAIL line to the coordinator instead of an exception on a middleware thread.
  bool publish_checked() {
    if constexpr (!std::is_void_v<Out>) {
      if (failed_) return false;
      try {
        out_->publish(out_msg_);
        return true;
      } catch (const std::exception& e) {
        failed_ = true;
        say(std::string("FAIL stage ") + std::to_string(o_.index) + " after " + std::to_string(sent_) +
            " samples: " + e.what());
      }
    }
    return false;
  }

  void run_source() {
    if constexpr (!std::is_void_v<Out>) {
      const auto period_ns = static_cast<std::int64_t>(std::llround(1e9 / o_.rate));
      std::int64_t next = monotonic_ns() + period_ns;
      for (long k = 0; k < total_; ++k) {
        timespec ts{static_cast<time_t>(next / 1000000000LL), static_cast<long>(next % 1000000000LL)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
        }
        const std::int64_t now = monotonic_ns();
        if (now - next > period_ns) late_ticks_++;
        if (k >= o_.warmup) max_late_ns_ = std::max(max_late_ns_, static_cast<double>(now - next));
        bool ok = false;
        {
          std::lock_guard<std::mutex> lock(mutex_);
          auto& h = out_msg_.header();
          h.k(static_cast<std::uint64_t>(k));
          h.t(static_cast<double>(k) / o_.rate);
          h.sensor_stamp_ns(now);
          ok = publish_checked();
          if (ok) sent_++;
        }
        if (!ok) return;
        next += period_ns;
        if (next < monotonic_ns() - 10 * period_ns) next = monotonic_ns() + period_ns;  // fell far behind: resync
      }
      say("DONE");
    }
  }

  struct Void {};
  using InMsg = std::conditional_t<std::is_void_v<In>, Void, In>;
  using OutMsg = std::conditional_t<std::is_void_v<Out>, Void, Out>;
  template <typename T>
  using WriterPtr = std::unique_ptr<ncs::dds::Writer<T>>;
  template <typename T>
  using ReaderPtr = std::unique_ptr<ncs::dds::Reader<T>>;
  struct NoW {};
  const Options& o_;
  std::conditional_t<std::is_void_v<Out>, NoW, WriterPtr<OutMsg>> out_{};
  std::conditional_t<std::is_void_v<In>, NoW, ReaderPtr<InMsg>> in_{};
  OutMsg out_msg_{};
  std::mutex mutex_;
  bool head_{false}, source_{false}, sink_{false}, done_{false}, failed_{false};
  long total_{0};
  std::uint64_t received_{0}, sent_{0};
  std::vector<std::int64_t> hop_ns_, e2e_ns_;
  std::int64_t t_first_{0}, t_last_{0};
  long long misses_snapshot_{-1};
  std::uint64_t late_ticks_{0};
  double max_late_ns_{0};
};

template <typename In, typename Out>
int run_stage_typed(const Options& o, ncs::dds::Participant& p, bool has_in, bool has_out) {
  Stage<In, Out> stage(o, p, has_in, has_out);
  const auto t0 = monotonic_ns();
  while (!stage.ready()) {
    if (monotonic_ns() - t0 > 30000000000LL) {
      std::cerr << "ncs-bench-pingpong: stage " << o.index << ": peers did not match within 30 s\n";
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  say("READY");
  // Commands from the coordinator on stdin: GO (head/source), STOP.
  std::string line;
  std::thread source_thread;
  while (std::getline(std::cin, line)) {
    if (line == "GO") {
      source_thread = std::thread([&stage] { stage.go(); });
    } else if (line == "STOP") {
      break;
    }
  }
  if (source_thread.joinable()) source_thread.join();
  say("RESULT " + stage.result_json());
  return 0;
}

// The observer: a reader on every hop topic keeping a small record per sample (what ncs-record
// does, without its Eigen copies and CSV files).
struct AnyReader {
  virtual ~AnyReader() = default;
  virtual int matched() const = 0;
};
template <typename T>
struct TypedReader : AnyReader {
  std::unique_ptr<ncs::dds::Reader<T>> r;
  int matched() const override { return r->status.matched.load(); }
};
struct Record {
  std::uint64_t k;
  std::int64_t send_ns, recv_ns;
};

// --observer 2: the same readers without listener, taken in batches every 20 ms by one thread
// (what a recorder that writes nothing until the end could do instead of one wake-up per sample).
template <typename T>
struct PolledReader : AnyReader {
  fdds::DataReader* r{nullptr};
  std::vector<Record>* rec{nullptr};
  T sample;
  int matched() const override {
    fdds::SubscriptionMatchedStatus st;
    r->get_subscription_matched_status(st);
    return st.current_count;
  }
  void poll() {
    fdds::SampleInfo info;
    while (r->take_next_sample(&sample, &info) == ReturnCode_t::RETCODE_OK)
      if (info.valid_data) rec->push_back({sample.header().k(), sample.header().send_stamp_ns(), monotonic_ns()});
  }
};

template <typename HopType>
int run_observer(const Options& o, ncs::dds::Participant& p, int hops, HopType hop_type) {
  std::mutex m;
  std::vector<std::vector<Record>> records(static_cast<std::size_t>(hops));
  std::vector<std::unique_ptr<AnyReader>> readers;
  std::vector<std::function<void()>> polls;
  fdds::Subscriber* sub = o.observer == 2 ? p.raw()->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT) : nullptr;
  for (int j = 0; j < hops; ++j) {
    if (o.observer == 2) {
      with_type(hop_type(j), [&](auto tag) {
        using T = typename decltype(tag)::type;
        fdds::TypeSupport type(new typename ncs::dds::PubSubOf<T>::type());
        if (!p.raw()->find_type(type.get_type_name())) type.register_type(p.raw());
        const std::string name = "bench/" + o.tag + "/h" + std::to_string(j);
        fdds::Topic* topic = p.raw()->create_topic(name, type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
        auto pr = std::make_unique<PolledReader<T>>();
        pr->r = sub->create_datareader(topic, p.reader_qos(ncs::dds::TopicClass::Sample, ncs::dds::ReaderRole::Record),
                                       nullptr);
        pr->rec = &records[static_cast<std::size_t>(j)];
        auto* raw = pr.get();
        polls.push_back([raw] { raw->poll(); });
        readers.push_back(std::move(pr));
      });
      continue;
    }
    with_type(hop_type(j), [&](auto tag) {
      using T = typename decltype(tag)::type;
      auto tr = std::make_unique<TypedReader<T>>();
      auto* rec = &records[static_cast<std::size_t>(j)];
      tr->r = p.reader<T>(
          "bench/" + o.tag + "/h" + std::to_string(j), ncs::dds::TopicClass::Sample,
          [&m, rec](const T& smp) {
            std::lock_guard<std::mutex> lock(m);
            rec->push_back({smp.header().k(), smp.header().send_stamp_ns(), monotonic_ns()});
          },
          ncs::dds::ReaderRole::Record);
      readers.push_back(std::move(tr));
    });
  }
  const auto t0 = monotonic_ns();
  for (bool ready = false; !ready;) {
    ready = true;
    for (auto& r : readers) ready = ready && r->matched() >= 1;
    if (monotonic_ns() - t0 > 30000000000LL) {
      std::cerr << "ncs-bench-pingpong: observer: peers did not match within 30 s\n";
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  say("READY");
  std::atomic<bool> stop{false};
  std::thread poller;
  if (o.observer == 2)
    poller = std::thread([&] {
      while (!stop) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        std::lock_guard<std::mutex> lock(m);
        for (auto& f : polls) f();
      }
    });
  std::string line;
  while (std::getline(std::cin, line))
    if (line == "STOP") break;
  stop = true;
  if (poller.joinable()) poller.join();
  for (auto& f : polls) f();
  std::lock_guard<std::mutex> lock(m);
  std::size_t total = 0;
  for (auto& v : records) total += v.size();
  say("RESULT {\"index\": " + std::to_string(o.index) + ", \"observer\": true, \"received\": " + std::to_string(total) +
      ", \"sent\": 0, \"deadline_misses\": 0}");
  if (sub) {
    sub->delete_contained_entities();
    p.raw()->delete_subscriber(sub);
  }
  return 0;
}

// --affinity: spread puts process i on CPU i mod n, one puts every process on CPU 0.
void set_affinity(const Options& o, int index) {
  if (o.affinity == "none") return;
  const long n = sysconf(_SC_NPROCESSORS_ONLN);
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(o.affinity == "one" ? 0 : static_cast<int>(index % std::max(1L, n)), &set);
  if (sched_setaffinity(0, sizeof set, &set) != 0)
    std::fprintf(stderr, "ncs-bench-pingpong: --affinity %s: sched_setaffinity failed: %s\n", o.affinity.c_str(),
                 std::strerror(errno));
}

bool set_fifo(int priority) {
  if (priority <= 0) return true;
  sched_param sp{};
  sp.sched_priority = priority;
  if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0) return true;
  std::fprintf(stderr, "ncs-bench-pingpong: --priority %d: SCHED_FIFO refused: %s\n", priority, std::strerror(errno));
  return false;
}

// --mode pipe-ring: the OS floor. K forked processes in a ring of pipes pass a 16-byte token
// (k, the head's send time); the head times each trip. Nothing but read() and write().
struct Token {
  std::int64_t k, t0;
};
bool read_token(int fd, Token& t) {
  auto* p = reinterpret_cast<char*>(&t);
  std::size_t got = 0;
  while (got < sizeof t) {
    const ssize_t n = ::read(fd, p + got, sizeof t - got);
    if (n <= 0) return false;
    got += static_cast<std::size_t>(n);
  }
  return true;
}
bool write_token(int fd, const Token& t) { return ::write(fd, &t, sizeof t) == static_cast<ssize_t>(sizeof t); }

int run_pipe_ring(const Options& o) {
  const int K = o.hops;
  std::vector<std::array<int, 2>> pipes(static_cast<std::size_t>(K));
  for (auto& p : pipes)
    if (pipe(p.data()) != 0) throw std::runtime_error("pipe failed");
  // Process i reads pipe i and writes pipe (i+1) mod K; process 0 is this one (the head).
  std::vector<pid_t> kids;
  for (int i = 1; i < K; ++i) {
    const pid_t pid = fork();
    if (pid < 0) throw std::runtime_error("fork failed");
    if (pid == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      set_affinity(o, i);
      if (!set_fifo(o.priority)) _exit(1);
      const int in = pipes[static_cast<std::size_t>(i)][0], out = pipes[static_cast<std::size_t>((i + 1) % K)][1];
      Token t{};
      while (read_token(in, t) && t.k >= 0 && write_token(out, t)) {
      }
      if (t.k < 0) write_token(out, t);  // pass the end on
      _exit(0);
    }
    kids.push_back(pid);
  }
  set_affinity(o, 0);
  const bool fifo_ok = set_fifo(o.priority);
  const int in = pipes[0][0], out = pipes[1 % K][1];
  const long total = o.samples + o.warmup;
  std::vector<std::int64_t> step;
  step.reserve(static_cast<std::size_t>(o.samples));
  std::int64_t t_first = 0, t_last = 0;
  bool ok = fifo_ok;
  for (long k = 0; ok && k < total; ++k) {
    Token t{k, monotonic_ns()};
    Token back{};
    ok = write_token(out, t) && read_token(in, back) && back.k == k;
    const std::int64_t now = monotonic_ns();
    if (k >= o.warmup) {
      if (t_first == 0) t_first = t.t0;
      t_last = now;
      step.push_back(now - t.t0);
    }
  }
  write_token(out, Token{-1, 0});
  Token end{};
  read_token(in, end);
  for (pid_t k : kids) {
    int st = 0;
    waitpid(k, &st, 0);
  }
  if (!ok) {
    std::cerr << "ncs-bench-pingpong: pipe-ring: the token was lost\n";
    return 1;
  }
  const double secs = static_cast<double>(t_last - t_first) * 1e-9;
  const double rate = secs > 0 ? static_cast<double>(step.size()) / secs : std::nan("");
  std::ostringstream j;
  j << "{\n  \"mode\": \"pipe-ring\", \"processes\": " << K << ", \"hops\": " << K << ", \"affinity\": \"" << o.affinity
    << "\", \"priority\": " << o.priority << ",\n  \"samples\": " << step.size() << ", \"sent\": " << total
    << ", \"received\": " << total << ",\n  \"steps_per_s\": " << num(rate)
    << ",\n  \"step_us\": " << stats_json(to_us(step))
    << ",\n  \"per_hop_us\": " << stats_json(to_us(step, static_cast<double>(K))) << "\n}\n";
  if (!o.json.empty()) {
    std::ofstream f(o.json);
    f << j.str();
  }
  if (!o.quiet)
    std::printf(
        "ncs-bench-pingpong pipe-ring: %d processes over pipes (affinity %s)\n  closed loop: %.0f steps/s, %.1f us per "
        "hop (mean)\n",
        K, o.affinity.c_str(), rate, 1e6 / rate / K);
  return 0;
}

int run_stage(const Options& o) {
  const ncs::Scenario s = stage_scenario(o);
  set_affinity(o, o.index);
  // Scheduling as the emulator's processes (common/dds_process.cpp), before any DDS thread.
  if (o.observer && o.index == o.nproc) {
    if (s.clock.mode == ncs::ClockMode::Realtime) setpriority(PRIO_PROCESS, 0, s.recording.nice);
  } else if (!set_fifo(o.priority)) {
    return 1;
  }
  ncs::dds::Participant p(s, o.domain, "ncs-bench/" + o.mode + "/" + std::to_string(o.index));
  const int K = o.nproc, i = o.index;
  const bool chain = o.mode == "chain";
  const bool all_plant = o.types == "plantstate";
  // Type of hop j: the emulator's ring sequence (the chain starts at the measurement).
  auto hop_type = [&](int j) { return all_plant ? Ty::PlantState : kRing[((chain ? 1 : 0) + j) % 6]; };
  if (o.observer && i == K) return run_observer(o, p, chain ? K - 1 : K, hop_type);
  const bool has_in = !(chain && i == 0);
  const bool has_out = !(chain && i == K - 1);
  const Ty in_t = has_in ? hop_type(chain ? i - 1 : (i + K - 1) % K) : Ty::PlantState;
  const Ty out_t = has_out ? hop_type(i) : Ty::PlantState;
  int rc = 0;
  with_type(in_t, [&](auto in) {
    with_type(out_t, [&](auto out) {
      using I = typename decltype(in)::type;
      using O = typename decltype(out)::type;
      if (has_in && has_out)
        rc = run_stage_typed<I, O>(o, p, true, true);
      else if (has_in)
        rc = run_stage_typed<I, void>(o, p, true, false);
      else
        rc = run_stage_typed<void, O>(o, p, false, true);
    });
  });
  return rc;
}

// ------------------------------------------------------------------ coordinator
struct Child {
  pid_t pid{-1};
  int to{-1}, from{-1};
  std::string buf;
  std::vector<std::string> lines;
  bool eof{false};
};

void tell(Child& c, const std::string& s) {
  const std::string l = s + "\n";
  if (::write(c.to, l.data(), l.size()) < 0) {
  }
}

// Reads whatever the children wrote within timeout_ms.
void pump(std::vector<Child>& cs, int timeout_ms) {
  std::vector<pollfd> fds;
  for (auto& c : cs) fds.push_back({c.eof ? -1 : c.from, POLLIN, 0});
  if (poll(fds.data(), fds.size(), timeout_ms) <= 0) return;
  for (std::size_t i = 0; i < cs.size(); ++i) {
    if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
    char b[65536];
    const ssize_t n = ::read(cs[i].from, b, sizeof b);
    if (n <= 0) {
      cs[i].eof = true;
      continue;
    }
    cs[i].buf.append(b, static_cast<std::size_t>(n));
    std::size_t pos;
    while ((pos = cs[i].buf.find('\n')) != std::string::npos) {
      cs[i].lines.push_back(cs[i].buf.substr(0, pos));
      cs[i].buf.erase(0, pos + 1);
    }
  }
}

bool has_line(const Child& c, const std::string& prefix) {
  for (const auto& l : c.lines)
    if (l.rfind(prefix, 0) == 0) return true;
  return false;
}
std::string line_with(const Child& c, const std::string& prefix) {
  for (const auto& l : c.lines)
    if (l.rfind(prefix, 0) == 0) return l.substr(prefix.size());
  return "";
}

struct ProcUsage {
  long vm_hwm_kb{-1}, vm_rss_kb{-1};
  double cpu_s{0};
};
ProcUsage usage(pid_t pid) {
  ProcUsage u;
  std::ifstream st("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (st >> key) {
    if (key == "VmHWM:")
      st >> u.vm_hwm_kb;
    else if (key == "VmRSS:")
      st >> u.vm_rss_kb;
    std::string rest;
    std::getline(st, rest);
  }
  std::ifstream sf("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(sf)), std::istreambuf_iterator<char>());
  const auto rp = all.rfind(')');
  if (rp != std::string::npos) {
    std::istringstream is(all.substr(rp + 2));
    std::vector<std::string> f;
    std::string x;
    while (is >> x) f.push_back(x);
    // fields after ')' start at field 3 (state); utime = 14, stime = 15
    if (f.size() > 13) u.cpu_s = (std::stod(f[11]) + std::stod(f[12])) / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  return u;
}

// A free domain, as the launcher picks one: lock file in /tmp/ncs-domains/ and nobody on its ports.
int pick_domain(int& lock_fd) {
  mkdir("/tmp/ncs-domains", 0777);
  std::mt19937 rng(static_cast<unsigned>(getpid() ^ monotonic_ns()));
  std::vector<int> ds;
  for (int d = 1; d < 200; ++d) ds.push_back(d);
  std::shuffle(ds.begin(), ds.end(), rng);
  for (int d : ds) {
    const std::string f = "/tmp/ncs-domains/" + std::to_string(d) + ".lock";
    const int fd = ::open(f.c_str(), O_CREAT | O_RDWR, 0666);
    if (fd < 0) continue;
    if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd);
      continue;
    }
    bool busy = false;
    const int base = 7400 + 250 * d;
    for (int port : {base + 10, base + 12, base + 14, base + 16}) {
      const int s = socket(AF_INET, SOCK_DGRAM, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_port = htons(static_cast<std::uint16_t>(port));
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      if (bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) busy = true;
      ::close(s);
    }
    if (busy) {
      ::close(fd);
      continue;
    }
    lock_fd = fd;
    return d;
  }
  throw std::runtime_error("no free DDS domain found");
}

std::string self_exe() {
  char b[4096];
  const ssize_t n = readlink("/proc/self/exe", b, sizeof b - 1);
  if (n <= 0) return "/proc/self/exe";
  return std::string(b, static_cast<std::size_t>(n));
}

std::vector<std::string> stage_args(const Options& o, int index) {
  std::vector<std::string> a = {self_exe(),
                                "--role",
                                "stage",
                                "--mode",
                                o.mode,
                                "--index",
                                std::to_string(index),
                                "--nproc",
                                std::to_string(o.nproc),
                                "--domain",
                                std::to_string(o.domain),
                                "--samples",
                                std::to_string(o.samples),
                                "--warmup",
                                std::to_string(o.warmup),
                                "--rate",
                                num(o.rate),
                                "--duration",
                                num(o.duration),
                                "--shm",
                                std::to_string(o.shm),
                                "--data-sharing",
                                std::to_string(o.data_sharing),
                                "--qos",
                                o.qos,
                                "--period",
                                num(o.period),
                                "--types",
                                o.types,
                                "--tag",
                                o.tag,
                                "--observer",
                                std::to_string(o.observer),
                                "--priority",
                                std::to_string(o.priority),
                                "--affinity",
                                o.affinity};
  if (!o.scenario.empty()) {
    a.push_back("--scenario");
    a.push_back(o.scenario);
  }
  for (const auto& s : o.sets) {
    a.push_back("--set");
    a.push_back(s);
  }
  return a;
}

Child spawn(const std::vector<std::string>& args) {
  int in[2], out[2];
  if (pipe(in) != 0 || pipe(out) != 0) throw std::runtime_error("pipe failed");
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    if (getppid() != parent) _exit(1);
    dup2(in[0], 0);
    dup2(out[1], 1);
    ::close(in[0]);
    ::close(in[1]);
    ::close(out[0]);
    ::close(out[1]);
    std::vector<char*> argv;
    for (const auto& s : args) argv.push_back(const_cast<char*>(s.c_str()));
    argv.push_back(nullptr);
    execv(args[0].c_str(), argv.data());
    _exit(127);
  }
  ::close(in[0]);
  ::close(out[1]);
  Child c;
  c.pid = pid;
  c.to = in[1];
  c.from = out[0];
  return c;
}

// Extracts a number after "key": in a flat JSON text (the children's result lines).
double json_number(const std::string& j, const std::string& key, std::size_t from = 0) {
  const auto p = j.find("\"" + key + "\": ", from);
  if (p == std::string::npos) return std::nan("");
  return std::strtod(j.c_str() + p + key.size() + 4, nullptr);
}
std::string json_object(const std::string& j, const std::string& key) {
  const auto p = j.find("\"" + key + "\": {");
  if (p == std::string::npos) return "null";
  const auto b = p + key.size() + 4;
  const auto e = j.find('}', b);
  return j.substr(b, e - b + 1);
}

int run_coordinator(Options o) {
  if (o.mode != "pingpong" && o.mode != "ring" && o.mode != "chain" && o.mode != "pipe-ring")
    throw std::invalid_argument("--mode: expected pingpong, ring, pipe-ring or chain, got '" + o.mode + "'");
  if (o.affinity != "none" && o.affinity != "spread" && o.affinity != "one")
    throw std::invalid_argument("--affinity: expected none, spread or one, got '" + o.affinity + "'");
  if (o.hops < 0) o.hops = o.mode == "pingpong" ? 2 : (o.mode == "chain" ? 4 : 6);
  if (o.mode == "pipe-ring") {
    if (o.hops < 2) throw std::invalid_argument("--hops: a ring needs at least 2 processes");
    return run_pipe_ring(o);
  }
  if (o.mode == "pingpong") o.hops = 2;
  if (o.hops < 2 && o.mode != "chain") throw std::invalid_argument("--hops: a ring needs at least 2 processes");
  if (o.hops < 1) throw std::invalid_argument("--hops: expected >= 1");
  o.nproc = o.mode == "chain" ? o.hops + 1 : o.hops;
  if (o.qos.empty()) o.qos = o.mode == "chain" ? "realtime" : "lockstep";
  if (o.qos != "lockstep" && o.qos != "realtime")
    throw std::invalid_argument("--qos: expected lockstep or realtime, got '" + o.qos + "'");
  if (o.mode == "pingpong" && o.types == "emulator") o.types = "plantstate";
  if (o.period <= 0) o.period = o.mode == "chain" ? 1.0 / o.rate : 0.01;
  if (o.rate <= 0 || o.duration <= 0 || o.samples < 1 || o.warmup < 0)
    throw std::invalid_argument("--rate, --duration, --samples: expected > 0");
  int lock_fd = -1;
  if (o.domain < 0) o.domain = pick_domain(lock_fd);
  {
    std::ostringstream t;
    t << getpid();
    o.tag = t.str();
  }
  signal(SIGPIPE, SIG_IGN);

  std::vector<Child> cs;
  const int nchildren = o.nproc + (o.observer ? 1 : 0);
  for (int i = 0; i < nchildren; ++i) cs.push_back(spawn(stage_args(o, i)));
  auto cleanup = [&] {
    for (auto& c : cs) {
      if (c.to >= 0) ::close(c.to);
      c.to = -1;
    }
    for (auto& c : cs) {
      int st = 0;
      for (int w = 0; w < 100; ++w) {  // 5 s, then SIGKILL
        if (waitpid(c.pid, &st, WNOHANG) == c.pid) {
          c.pid = -1;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      if (c.pid > 0) {
        kill(c.pid, SIGKILL);
        waitpid(c.pid, &st, 0);
      }
    }
    if (lock_fd >= 0) ::close(lock_fd);
  };
  auto wait_all = [&](const std::string& what, double seconds, const std::vector<int>& which) {
    const auto t0 = monotonic_ns();
    while (true) {
      bool all = true;
      for (int i : which) all = all && has_line(cs[static_cast<std::size_t>(i)], what);
      if (all) return true;
      for (auto& c : cs)
        if (has_line(c, "FAIL")) return false;
      for (int i : which)  // a child that exited without the line will never send it
        if (cs[static_cast<std::size_t>(i)].eof && !has_line(cs[static_cast<std::size_t>(i)], what)) return false;
      if (static_cast<double>(monotonic_ns() - t0) * 1e-9 > seconds) return false;
      pump(cs, 50);
    }
  };
  std::vector<int> everyone;
  for (int i = 0; i < nchildren; ++i) everyone.push_back(i);
  const auto t_spawn = monotonic_ns();
  if (!wait_all("READY", 40.0, everyone)) {
    std::cerr << "ncs-bench-pingpong: the stage processes did not match within 40 s\n";
    cleanup();
    return 1;
  }
  const double match_s = static_cast<double>(monotonic_ns() - t_spawn) * 1e-9;
  std::vector<ProcUsage> before;
  for (auto& c : cs) before.push_back(usage(c.pid));
  const auto t_go = monotonic_ns();
  tell(cs[0], "GO");
  const double budget = o.mode == "chain" ? o.duration * 3 + 30 : 120.0 + static_cast<double>(o.samples) * 1e-3;
  if (!wait_all("DONE", budget, {0})) {
    std::string why;
    for (auto& c : cs) {
      if (has_line(c, "FAIL "))
        why += line_with(c, "FAIL ") + "; ";
      else if (c.eof)
        why += "a stage process exited; ";
    }
    std::cerr << "ncs-bench-pingpong: the run did not finish"
              << (why.empty() ? " within " + num(budget) + " s (a sample was lost?)" : ": " + why) << "\n";
    for (auto& c : cs) tell(c, "STOP");
    cleanup();
    return 1;
  }
  if (o.mode == "chain")
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the last samples reach the sink
  const double run_s = static_cast<double>(monotonic_ns() - t_go) * 1e-9;
  std::vector<ProcUsage> after;
  for (auto& c : cs) after.push_back(usage(c.pid));
  for (auto& c : cs) tell(c, "STOP");
  wait_all("RESULT ", 20.0, everyone);
  std::vector<std::string> results;
  for (auto& c : cs) results.push_back(line_with(c, "RESULT "));
  cleanup();
  for (std::size_t i = 0; i < results.size(); ++i)
    if (results[i].empty()) {
      std::cerr << "ncs-bench-pingpong: stage " << i << " gave no result\n";
      return 1;
    }

  // ---- report
  std::ostringstream j;
  const bool shm = o.shm != 0, ds = o.data_sharing != 0;
  const std::string transport = ds ? (shm ? "data-sharing+shm+udp" : "data-sharing+udp") : (shm ? "shm+udp" : "udp");
  j << "{\n  \"mode\": \"" << o.mode << "\", \"domain\": " << o.domain << ", \"processes\": " << o.nproc
    << ", \"hops\": " << (o.mode == "chain" ? o.hops : o.nproc) << ", \"observer\": " << o.observer << ", \"qos\": \""
    << o.qos << "\", \"types\": \"" << o.types
    << "\",\n  \"transport\": {\"kind\": \"loopback\", \"shared_memory\": " << (shm ? "true" : "false")
    << ", \"data_sharing\": " << (ds ? "true" : "false") << ", \"label\": \"" << transport << "\"},\n"
    << "  \"affinity\": \"" << o.affinity << "\", \"priority\": " << o.priority << ", \"sets\": [";
  for (std::size_t i = 0; i < o.sets.size(); ++i) j << (i ? ", " : "") << "\"" << o.sets[i] << "\"";
  j << "],\n"
    << "  \"warmup\": " << o.warmup << ", \"match_seconds\": " << num(match_s) << ", \"run_seconds\": " << num(run_s);
  std::uint64_t misses = 0;
  for (const auto& r : results) misses += static_cast<std::uint64_t>(json_number(r, "deadline_misses"));
  if (o.mode == "pingpong") {
    j << ",\n  \"samples\": " << o.samples << ",\n  \"one_hop_us\": " << json_object(results[0], "per_hop_us")
      << ",\n  \"rtt_us\": " << json_object(results[0], "step_us")
      << ",\n  \"round_trips_per_s\": " << num(json_number(results[0], "steps_per_s"));
  } else if (o.mode == "ring") {
    // Losslessness by counting: every stage received what its upstream sent (a strictly
    // sequential ring stops at the first lost sample), and the middleware reports no loss.
    double sent = 0, received = 0, lost = 0;
    for (int i = 0; i < o.nproc; ++i) {
      sent += json_number(results[static_cast<std::size_t>(i)], "sent");
      received += json_number(results[static_cast<std::size_t>(i)], "received");
      lost += json_number(results[static_cast<std::size_t>(i)], "lost");
    }
    j << ",\n  \"sent\": " << num(sent) << ", \"received\": " << num(received) << ", \"lost\": " << num(lost)
      << ", \"lossless\": " << (sent == received && lost == 0 ? "true" : "false");
    j << ",\n  \"samples\": " << o.samples << ",\n  \"steps_per_s\": " << num(json_number(results[0], "steps_per_s"))
      << ",\n  \"step_us\": " << json_object(results[0], "step_us")
      << ",\n  \"per_hop_us\": " << json_object(results[0], "per_hop_us");
  } else {
    const auto& sink = results[static_cast<std::size_t>(o.nproc - 1)];
    const double sent = json_number(results[0], "sent");
    const double recv = json_number(sink, "received");
    j << ",\n  \"rate_hz\": " << num(o.rate) << ", \"duration_s\": " << num(o.duration)
      << ", \"period_s\": " << num(o.period) << ",\n  \"sent\": " << num(sent) << ", \"received\": " << num(recv)
      << ", \"lost\": " << num(sent - recv) << ",\n  \"latency_us\": " << json_object(sink, "latency_us")
      << ",\n  \"per_hop_us\": " << json_object(sink, "per_hop_us")
      << ",\n  \"source_late_ticks\": " << num(json_number(results[0], "late_ticks"))
      << ", \"source_max_tick_lateness_us\": " << num(json_number(results[0], "max_tick_lateness_us"));
  }
  j << ",\n  \"deadline_misses\": " << misses << ",\n  \"hop_latency_us\": [";
  for (std::size_t i = 0; i < results.size(); ++i) {
    const std::string h = json_object(results[i], "hop_us");
    if (h == "null" || json_number(h, "count") == 0) continue;
    j << (j.str().back() == '[' ? "" : ", ") << "\n    {\"stage\": " << i << ", \"us\": " << h << "}";
  }
  j << "],\n  \"resources\": [";
  for (std::size_t i = 0; i < cs.size(); ++i) {
    const double cpu = after[i].cpu_s - before[i].cpu_s;
    j << (i ? ", " : "") << "\n    {\"stage\": " << i << ", \"vm_hwm_kb\": " << after[i].vm_hwm_kb
      << ", \"cpu_s\": " << num(cpu) << ", \"cpu_pct\": " << num(run_s > 0 ? 100.0 * cpu / run_s : std::nan("")) << "}";
  }
  j << "]\n}\n";
  if (!o.json.empty()) {
    std::ofstream f(o.json);
    f << j.str();
  }
  if (!o.quiet) {
    const std::string r0 = results[0];
    std::printf("ncs-bench-pingpong %s: %d processes, %s, qos %s, types %s\n", o.mode.c_str(), o.nproc,
                transport.c_str(), o.qos.c_str(), o.types.c_str());
    auto line = [](const char* what, const std::string& s) {
      std::printf("  %-22s p50 %8.1f  p90 %8.1f  p99 %8.1f  p99.9 %8.1f  max %8.1f us  (n = %.0f)\n", what,
                  json_number(s, "p50"), json_number(s, "p90"), json_number(s, "p99"), json_number(s, "p999"),
                  json_number(s, "max"), json_number(s, "count"));
    };
    if (o.mode == "pingpong") {
      line("one hop (RTT/2)", json_object(r0, "per_hop_us"));
      line("round trip", json_object(r0, "step_us"));
    } else if (o.mode == "ring") {
      std::printf("  closed loop: %.0f steps/s, %.1f us per hop (mean)\n", json_number(r0, "steps_per_s"),
                  1e6 / json_number(r0, "steps_per_s") / o.nproc);
      line("step (ring)", json_object(r0, "step_us"));
      line("per hop (step/K)", json_object(r0, "per_hop_us"));
    } else {
      line("source -> sink", json_object(results[static_cast<std::size_t>(o.nproc - 1)], "latency_us"));
      line("per hop (latency/h)", json_object(results[static_cast<std::size_t>(o.nproc - 1)], "per_hop_us"));
      std::printf("  deadline misses %llu, lost %.0f\n", static_cast<unsigned long long>(misses),
                  json_number(r0, "sent") - json_number(results[static_cast<std::size_t>(o.nproc - 1)], "received"));
    }
    long worst = 0;
    for (auto& u : after) worst = std::max(worst, u.vm_hwm_kb);
    std::printf("  peak RSS (max over processes) %.1f MB\n", static_cast<double>(worst) / 1024.0);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{"ncs-bench-pingpong: raw DDS floor of the emulator (ping-pong, ring, fixed-rate chain)"};
  app.add_option("--mode", o.mode, "pingpong, ring, pipe-ring (the OS floor) or chain");
  app.add_option("--hops", o.hops, "ring: processes (default 6); chain: hops (default 4)");
  app.add_option("--samples", o.samples, "measured samples (pingpong, ring)");
  app.add_option("--warmup", o.warmup, "samples discarded first");
  app.add_option("--rate", o.rate, "chain: source rate [Hz]");
  app.add_option("--duration", o.duration, "chain: measured seconds");
  app.add_option("--shm", o.shm, "1: shared-memory transport (dds.shared_memory); 0: UDPv4 on 127.0.0.1 only");
  app.add_option("--data-sharing", o.data_sharing, "1: data-sharing delivery (dds.data_sharing)");
  app.add_option("--qos", o.qos,
                 "lockstep (KEEP_ALL) or realtime (KEEP_LAST + deadline); default lockstep, chain realtime");
  app.add_option("--period", o.period, "clock.period for the realtime deadline (default chain 1/rate, else 0.01)");
  app.add_option("--scenario", o.scenario, "take dds.* and clock.* from this scenario (then --shm etc. apply)");
  app.add_option("--set", o.sets, "scenario override PATH=VALUE");
  app.add_option("--types", o.types, "emulator (each hop the emulator's type) or plantstate");
  app.add_option("--observer", o.observer,
                 "1: one more process reading every hop topic (as ncs-record, listener); "
                 "2: the same, taking batches every 20 ms without listener");
  app.add_option("--priority", o.priority, "SCHED_FIFO priority of the stages (as clock.realtime_priority; 0: off)");
  app.add_option("--affinity", o.affinity,
                 "CPU affinity of the processes: none, spread (process i on CPU i mod n) or one (all on CPU 0)");
  app.add_option("--domain", o.domain, "DDS domain (default: a free one, as the launcher picks)");
  app.add_option("--json", o.json, "write the figures as JSON here");
  app.add_flag("--quiet", o.quiet, "print nothing");
  app.add_option("--role", o.role, "internal: stage");
  app.add_option("--index", o.index, "internal");
  app.add_option("--nproc", o.nproc, "internal");
  app.add_option("--tag", o.tag, "internal");
  CLI11_PARSE(app, argc, argv);
  try {
    if (o.role == "stage") return run_stage(o);
    return run_coordinator(o);
  } catch (const std::exception& e) {
    std::cerr << "ncs-bench-pingpong: error: " << e.what() << "\n";
    return 2;
  }
}
