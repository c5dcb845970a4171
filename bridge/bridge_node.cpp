#include "bridge/bridge_node.hpp"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "bridge/bridge_unit.hpp"
#include "common/dds_loop.hpp"
#include "common/lateness.hpp"
#include "common/realtime_setup.hpp"
#include "common/records.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"
#include "plant/plant_unit.hpp"

namespace ncs {
namespace {

// Reads an inherited descriptor number from the environment (set by ncs-bridge-guard), -1 if none.
int env_fd(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return -1;
  char* end = nullptr;
  const long fd = std::strtol(v, &end, 10);
  return (end && *end == '\0' && fd >= 0 && fd < 65536) ? static_cast<int>(fd) : -1;
}

// The QBot 2e in the loop (see bridge_node.hpp). Threads:
//  - DDS listener threads: on_input stores the input under mutex_ (never touches the base);
//  - the main thread (tick): integrates the virtual velocity dynamics (a PlantUnit, ncs-plant's
//    real-time rule) and publishes the state under mutex_;
//  - the base's serial thread (BridgeUnit, bridge_unit.hpp): the only user of the serial line;
//    the target velocity, the fresh inputs and the run's start and end reach it through atomics,
//    so no publish on the DDS side can delay a command or a stop;
//  - the base.csv writer at normal scheduling (below the loop), from the unit's lock-free ring.
class BridgeNode : public Node {
 public:
  BridgeNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        cfg_(loop.bridge),
        unit_(loop.plant, ctx.scenario.clock),
        input_check_(sample_rules(ctx.scenario.clock, loop.name, topic::kInput)),
        late_(ctx.scenario.clock) {
    const ClockConfig& c = ctx.scenario.clock;
    publish_period_ = c.period / c.state_rate_factor;
    // Connect first: refuse to run (before any peer waits for us) if the base does not answer.
    if (cfg_.device.empty() || cfg_.device == "sim")
      throw std::invalid_argument("bridge.device: expected a serial device path, got '" + cfg_.device +
                                  "' ('sim' is replaced by the launcher with the simulator's pty link)");
    base_ = std::make_unique<BridgeUnit>(cfg_, loop.name, loop.plant.x0.size() > 0 ? loop.plant.x0(0) : 0.0,
                                         env_fd("NCS_BRIDGE_FD"), env_fd("NCS_GUARD_FD"),
                                         [this](const std::string& why) { fail(why); });
    if (!ctx.out_dir.empty()) {  // <out>/<loop>/base.csv: what the base did (docs/LIVE.md)
      const auto dir = std::filesystem::path(ctx.out_dir) / loop.name;
      std::filesystem::create_directories(dir);
      base_csv_ = std::make_unique<CsvStream>((dir / "base.csv").string(), "t,mono_ns,speed_cmd,speed_meas,battery\n");
      base_->record_base_rows();
    }

    auto& p = *ctx.participant;
    out_ = own(p.writer<msg::PlantState>(dds::topic_name(loop.name, topic::kState), dds::TopicClass::Sample));
    beat_ = own(p.writer<msg::Heartbeat>(dds::topic_name(loop.name, topic::kHeartbeat), dds::TopicClass::Status));
    in_ = own(p.reader<msg::AppliedInput>(dds::topic_name(loop.name, topic::kInput), dds::TopicClass::Sample,
                                          [this](const msg::AppliedInput& u) { on_input(u); }));
    base_->run(c.realtime_priority, ctx.stop);
    if (base_csv_) base_writer_ = std::thread([this] { base_writer_loop(); });
  }

  ~BridgeNode() override {
    stop_base_writer();
    base_.reset();  // its serial thread, then a last stop
  }
  // The runtime closes the endpoints after the process's final heartbeat: one more, with the counters.
  void before_close() override { publish_final_heartbeat(); }

  bool ready() const override {
    return dds::reader_ready(in_, ctx_, loop_, topic::kInput) &&
           dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1), loop_, topic::kState);
  }

  void start() override {
    std::lock_guard<std::mutex> lock(mutex_);
    t0_ns_ = dds::monotonic_ns();
    base_->start(t0_ns_);  // the watchdog runs from the start
    started_ = true;
    publish_state(0);
  }

  void tick(std::int64_t now) override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!started_ || done_) return;
    const ClockConfig& c = ctx_.scenario.clock;
    const double elapsed = static_cast<double>(now - t0_ns_) * 1e-9;
    try {
      // The virtual velocity dynamics (65) on the wall clock, latest input held (zero-order hold):
      // the real-time rule of ncs-plant's unit.
      unit_.catch_up(elapsed);
      base_->target(unit_.plant().x()(1));  // handed to the serial thread without a lock
    } catch (const std::exception& e) {
      fail_and_halt(std::string("bridge: virtual plant: ") + e.what());
      return;
    }
    if (unit_.state_due(k_ + 1)) {
      try {
        publish_state(k_ + 1);
      } catch (const std::exception& e) {
        fail_and_halt(std::string("bridge: ") + e.what());
        return;
      }
    }
    if (elapsed >= c.duration) {
      done_ = true;
      base_->end();  // the serial thread commands zero from now on
    }
  }

  // The virtual plant (65) is integrated from here at clock.realtime_step.
  std::int64_t next_tick(std::int64_t now) const override {
    return now + static_cast<std::int64_t>(ctx_.scenario.clock.realtime_step * 1e9);
  }

  bool done() const override { return done_; }

  void finish() override {
    finished_ = true;
    input_check_.report_pending();
    const bool stopped = base_->finish();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      spdlog::info(
          "loop {}: finished: x odometry {:.4f} m, x virtual {:.4f} m, v virtual {:.4f} m/s; {} fresh inputs, "
          "{} watchdog trips, {} speed-limited and {} accel-limited commands; final stop {}",
          loop_.name, base_->position(), unit_.plant().x()(0), unit_.plant().x()(1), fresh_inputs_,
          base_->watchdog_trips(), base_->speed_limited(), base_->accel_limited(),
          stopped ? "sent" : "NOT sent (line lost)");
    }
    spdlog::info("loop {}: serial counters: {}", loop_.name, base_->counters_text());
    stop_base_writer();
    if (base_csv_) write_base_rows();  // after the serial thread and the writer: the ring's last rows
    if (out_) out_->flush(1.0);
  }

  std::uint64_t last_k() const override { return k_; }
  std::string detail() const override { return rejection_detail({&input_check_, &heartbeats().check()}); }
  // Inputs that arrived later than intended + clock.timing_tolerance (the bridge runs in real time).
  std::uint64_t deadline_misses() const override { return late_.late(); }
  std::uint64_t timeouts() const override { return base_->watchdog_trips(); }

 private:
  // Records the failure and makes the serial thread stop the base at once.
  void fail_and_halt(const std::string& why) {
    base_->halt();
    fail(why);
  }

  // A peer said FAILED (the runtime's heartbeat link): the base stops at once, the run ends.
  void peer_failed(const std::string& why) override { fail_and_halt(why); }

  void on_input(const msg::AppliedInput& u) {
    std::lock_guard<std::mutex> lock(mutex_);
    // Checked before use (loop, k in range and not older than the last accepted, finite values):
    // a rejected sample is counted and logged, never applied, and never feeds the watchdog.
    if (!check_sample(input_check_, u).accept()) return;
    late_.add(u.header().intended_ns(), dds::monotonic_ns());
    unit_.hold(u.u());  // integrated from the next tick on
    // The actuator's own timeout samples (safe input) are applied but are not fresh: they do not feed the watchdog.
    if ((u.flags() & msg::FLAG_TIMEOUT) == 0) {
      base_->fresh(dds::monotonic_ns());
      fresh_inputs_++;
    }
  }

  // The base's rows reach base.csv every 100 ms from a thread of their own at normal scheduling
  // (below the loop): no file write on the main thread, which integrates and publishes the state.
  void base_writer_loop() {
    set_thread_normal(5);
    std::unique_lock<std::mutex> lock(base_writer_mutex_);
    while (!base_writer_quit_) {
      base_writer_cv_.wait_for(lock, std::chrono::milliseconds(100), [this] { return base_writer_quit_; });
      if (base_writer_quit_) break;
      lock.unlock();
      try {
        write_base_rows();
      } catch (const std::exception& e) {
        spdlog::error("loop {}: base.csv: {}", loop_.name, e.what());
      }
      lock.lock();
    }
  }
  void stop_base_writer() {
    {
      std::lock_guard<std::mutex> lock(base_writer_mutex_);
      base_writer_quit_ = true;
    }
    base_writer_cv_.notify_all();
    if (base_writer_.joinable()) base_writer_.join();
  }
  // The unit's rows to base.csv (the writer thread; at the end, the main thread once it is joined).
  void write_base_rows() {
    std::uint64_t dropped = 0;
    base_csv_->append_rows(base_->take_base_rows(&dropped));
    base_csv_->flush();
    if (dropped) spdlog::warn("loop {}: base.csv: {} rows dropped", loop_.name, dropped);
  }

  // Caller holds mutex_.
  void publish_state(std::uint64_t k) {
    k_ = k;
    dds::fill_header(state_.header(), loop_.name, k, unit_.plant().t(), 0);
    state_.header().intended_ns(t0_ns_ +
                                static_cast<std::int64_t>(std::ceil(static_cast<double>(k) * publish_period_ * 1e9)));
    const Eigen::Vector3d pose = base_->relative_pose();
    const double xs[2] = {pose(0), unit_.plant().x()(1)};
    state_.x().assign(xs, xs + 2);
    state_.pose().assign(pose.data(), pose.data() + 3);
    state_.u_applied(unit_.u());
    out_->publish(state_);
  }

  // The process's last heartbeat carries no detail; this one, published after it (before_close: the
  // endpoints close after the process's final beat), repeats its state with the serial counters.
  void publish_final_heartbeat() noexcept {
    try {
      if (!beat_ || !finished_) return;  // only after the process's own final heartbeat
      const std::string why = failure();
      std::string counters =
          "serial " + base_->counters_text() + " watchdog_trips=" + std::to_string(base_->watchdog_trips());
      const std::string rejected = rejection_detail({&input_check_, &heartbeats().check()});
      if (!rejected.empty()) counters += " " + rejected;
      msg::Heartbeat h;
      h.loop(loop_.name);
      h.role(ctx_.role);
      h.pid(static_cast<int32_t>(getpid()));
      h.state(why.empty() ? msg::STATE_DONE : msg::STATE_FAILED);
      h.k(k_);
      h.deadline_misses(deadline_misses());
      h.timeouts(base_->watchdog_trips());
      std::string detail = why.empty() ? counters : why.substr(0, 150) + " | " + counters;
      h.detail(detail.substr(0, 255));
      beat_->publish(h);
      beat_->flush(0.5);
    } catch (...) {
    }
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  const BridgeConfig cfg_;
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::PlantState>* out_{nullptr};
  dds::Writer<msg::Heartbeat>* beat_{nullptr};
  dds::Reader<msg::AppliedInput>* in_{nullptr};
  double publish_period_{0.01};

  mutable std::mutex mutex_;  // main and DDS threads only (never the serial thread)
  PlantUnit unit_;            // virtual velocity dynamics (x_1 of it is the virtual position, for diagnostics)
  msg::PlantState state_;
  std::uint64_t fresh_inputs_{0};
  std::int64_t t0_ns_{0};
  SampleCheck input_check_;  // before the reader whose callback uses it
  LatenessCount late_;       // inputs later than intended + tolerance
  std::atomic<bool> started_{false};
  std::atomic<bool> done_{false};
  std::atomic<std::uint64_t> k_{0};
  std::atomic<bool> finished_{false};

  std::unique_ptr<BridgeUnit> base_;     // the base and its serial thread
  std::unique_ptr<CsvStream> base_csv_;  // the base writer thread (constructor, base_writer_loop, finish)
  std::thread base_writer_;
  std::mutex base_writer_mutex_;
  std::condition_variable base_writer_cv_;
  bool base_writer_quit_{false};
};

}  // namespace

std::unique_ptr<Node> make_bridge_node(ProcessContext& ctx, const LoopConfig& loop) {
  if (loop.plant_process != "bridge") return nullptr;  // served by ncs-plant
  if (ctx.scenario.clock.mode != ClockMode::Realtime)
    throw std::invalid_argument("clock.mode: ncs-bridge (loop " + loop.name +
                                ") needs 'realtime' (a real base cannot be stepped), got '" +
                                to_string(ctx.scenario.clock.mode) + "'");
  if (loop.bridge.position_source == "topic")
    throw std::invalid_argument("loops." + loop.name +
                                ".bridge.position_source: 'topic' (external positioning system) is not implemented; "
                                "use 'odometry'");
  if (!(loop.bridge.connect_timeout > 0))
    throw std::invalid_argument("loops." + loop.name + ".bridge.connect_timeout: expected > 0 s, got " +
                                std::to_string(loop.bridge.connect_timeout));
  if (loop.plant.model != "qbot" || loop.plant.order != 2)
    throw std::invalid_argument("loops." + loop.name + ".plant.model: the bridge needs 'qbot' (n = 2), got '" +
                                loop.plant.model + "'");
  return std::make_unique<BridgeNode>(ctx, loop);
}

}  // namespace ncs
