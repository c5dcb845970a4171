#include "bridge/bridge_node.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <set>
#include <stdexcept>
#include <thread>

#include <spdlog/spdlog.h>

#include "bridge/base_safety.hpp"
#include "bridge/kobuki/kobuki_base.hpp"
#include "common/dds_loop.hpp"
#include "common/lateness.hpp"
#include "common/realtime_setup.hpp"
#include "common/records.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"
#include "plant/plant_unit.hpp"

namespace ncs {
namespace {

namespace kb = ncs::kobuki;
constexpr double kPi = 3.14159265358979323846;

std::string fmt_double(double v, int digits = 3) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string hazard_text(std::uint8_t bumper, std::uint8_t wheel_drop, std::uint8_t cliff) {
  std::string s;
  auto add = [&s](const std::string& what) { s += (s.empty() ? "" : ", ") + what; };
  auto sides = [](std::uint8_t bits, std::uint8_t right, std::uint8_t centre, std::uint8_t left) {
    std::string w;
    auto put = [&w](const char* n) { w += (w.empty() ? "" : "+") + std::string(n); };
    if (bits & right) put("right");
    if (centre && (bits & centre)) put("centre");
    if (bits & left) put("left");
    return w;
  };
  if (bumper) add("bumper pressed (" + sides(bumper, kb::kBumperRight, kb::kBumperCentre, kb::kBumperLeft) + ")");
  if (wheel_drop) add("wheel drop (" + sides(wheel_drop, kb::kWheelDropRight, 0, kb::kWheelDropLeft) + ")");
  if (cliff) add("cliff detected (" + sides(cliff, kb::kCliffRight, kb::kCliffCentre, kb::kCliffLeft) + ")");
  return s;
}

// Reads an inherited descriptor number from the environment (set by ncs-bridge-guard), -1 if none.
int env_fd(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return -1;
  char* end = nullptr;
  const long fd = std::strtol(v, &end, 10);
  return (end && *end == '\0' && fd >= 0 && fd < 65536) ? static_cast<int>(fd) : -1;
}

// The QBot 2e in the loop (see bridge_node.hpp). Threads:
//  - DDS listener threads: on_input / on_heartbeat store values under mutex_ (never touch the port);
//  - the main thread (tick): integrates the virtual velocity dynamics and publishes the state
//    under mutex_;
//  - the serial thread (serial_loop): the only user of base_ once the node is built: reads feedback,
//    updates odometry, runs the watchdog and the limits, sends one BaseControl per feedback packet,
//    and beats to ncs-bridge-guard. It never takes mutex_: the newest target velocity, the time of
//    the last fresh input and the run state reach it through atomics, the odometry goes back
//    through a sequence lock, so no publish on the DDS side can delay a command or a stop.
class BridgeNode : public Node {
 public:
  BridgeNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        cfg_(loop.bridge),
        unit_(loop.plant, ctx.scenario.clock),
        input_check_(sample_rules(ctx.scenario.clock, loop.name, topic::kInput)),
        late_(ctx.scenario.clock),
        limiter_(loop.bridge.max_speed, loop.bridge.max_accel),
        watchdog_(static_cast<std::int64_t>(loop.bridge.watchdog * 1e9)),
        feedback_(static_cast<std::int64_t>(loop.bridge.watchdog * 1e9),
                  static_cast<std::int64_t>(std::max(loop.bridge.connect_timeout, 0.1) * 1e9)),
        base_(base_options(loop.bridge)) {
    const ClockConfig& c = ctx.scenario.clock;
    x_offset_ = loop.plant.x0.size() > 0 ? loop.plant.x0(0) : 0.0;
    publish_period_ = c.period / c.state_rate_factor;

    // Connect first: refuse to run (before any peer waits for us) if the base does not answer.
    if (cfg_.device.empty() || cfg_.device == "sim")
      throw std::invalid_argument("bridge.device: expected a serial device path, got '" + cfg_.device +
                                  "' ('sim' is replaced by the launcher with the simulator's pty link)");
    const auto timeout = std::chrono::milliseconds(static_cast<long long>(std::llround(cfg_.connect_timeout * 1e3)));
    guard_fd_ = env_fd("NCS_GUARD_FD");
    const int device_fd = env_fd("NCS_BRIDGE_FD");
    try {
      base_.open(cfg_.device, timeout, device_fd);
    } catch (const kb::KobukiError& e) {
      throw std::runtime_error("bridge.device '" + cfg_.device +
                               "': the base did not answer within bridge.connect_timeout = " +
                               fmt_double(cfg_.connect_timeout, 2) + " s (" + e.what() + ")");
    } catch (const kb::SerialError& e) {
      if (e.kind() == kb::SerialError::Kind::Busy)
        throw std::runtime_error("bridge.device '" + cfg_.device + "': refused: " + e.what());
      throw std::runtime_error("bridge.device '" + cfg_.device + "': cannot open the serial line (" + e.what() + ")");
    }
    if (!base_.stop())  // a known state: stopped
      throw std::runtime_error("bridge.device '" + cfg_.device + "': cannot send the initial stop command");
    store_pose();
    spdlog::info(
        "loop {}: base on {} answered (battery {} V); watchdog {} s, max speed {} m/s, max accel {} m/s^2, "
        "position from {}",
        loop_.name, cfg_.device, base_.latest() ? fmt_double(base_.latest()->battery_volts(), 1) : "?", cfg_.watchdog,
        cfg_.max_speed, cfg_.max_accel, cfg_.position_source);

    if (!ctx.out_dir.empty()) {  // <out>/<loop>/base.csv: what the base did (docs/LIVE.md)
      const auto dir = std::filesystem::path(ctx.out_dir) / loop.name;
      std::filesystem::create_directories(dir);
      base_csv_ = std::make_unique<CsvStream>((dir / "base.csv").string(), "t,mono_ns,speed_cmd,speed_meas,battery\n");
    }

    auto& p = *ctx.participant;
    out_ = own(p.writer<msg::PlantState>(dds::topic_name(loop.name, topic::kState), dds::TopicClass::Sample));
    beat_ = own(p.writer<msg::Heartbeat>(dds::topic_name(loop.name, topic::kHeartbeat), dds::TopicClass::Status));
    in_ = own(p.reader<msg::AppliedInput>(dds::topic_name(loop.name, topic::kInput), dds::TopicClass::Sample,
                                          [this](const msg::AppliedInput& u) { on_input(u); }));
    serial_ = std::thread([this] { serial_loop(); });
    if (base_csv_) base_writer_ = std::thread([this] { base_writer_loop(); });
  }

  ~BridgeNode() override {
    stop_base_writer();
    stop_serial();
    base_.stop();  // again (the KobukiBase destructor does it too)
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
    last_fresh_ns_ = t0_ns_;  // the watchdog runs from the start
    pose0_ = load_pose();
    started_ = true;  // release: pose0_ is visible to the serial thread from here
    publish_state(0);
    spdlog::info("loop {}: started (x from odometry, relative to the pose at start ({:.4f} m, {:.4f} m, {:.4f} rad))",
                 loop_.name, pose0_(0), pose0_(1), pose0_(2));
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
      target_v_ = unit_.plant().x()(1);  // handed to the serial thread without a lock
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
    if (elapsed >= c.duration) done_ = true;  // the serial thread commands zero from now on
  }

  // The virtual plant (65) is integrated from here at clock.realtime_step.
  std::int64_t next_tick(std::int64_t now) const override {
    return now + static_cast<std::int64_t>(ctx_.scenario.clock.realtime_step * 1e9);
  }

  bool done() const override { return done_; }

  void finish() override {
    finished_ = true;
    input_check_.report_pending();
    stop_serial();
    const bool stopped = base_.stop();
    const kb::KobukiCounters k = base_.counters();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const double virt = unit_.plant().x()(0);
      const double odo = started_ ? position(load_pose()) : x_offset_;
      spdlog::info(
          "loop {}: finished: x odometry {:.4f} m, x virtual {:.4f} m, v virtual {:.4f} m/s; {} fresh inputs, "
          "{} watchdog trips, {} speed-limited and {} accel-limited commands; final stop {}",
          loop_.name, odo, virt, unit_.plant().x()(1), fresh_inputs_, watchdog_.trips(), limiter_.speed_limited(),
          limiter_.accel_limited(), stopped ? "sent" : "NOT sent (line lost)");
    }
    spdlog::info("loop {}: serial counters: {}", loop_.name, counters_text(k));
    stop_base_writer();
    if (base_csv_) write_base_rows();  // after stop_serial() and the writer: the ring's last rows
    if (out_) out_->flush(1.0);
  }

  std::uint64_t last_k() const override { return k_; }
  std::string detail() const override { return rejection_detail({&input_check_, &heartbeats().check()}); }
  // Inputs that arrived later than intended + clock.timing_tolerance (the bridge runs in real time).
  std::uint64_t deadline_misses() const override { return late_.late(); }
  std::uint64_t timeouts() const override { return watchdog_.trips(); }

 private:
  static kb::KobukiBase::Options base_options(const BridgeConfig& b) {
    kb::KobukiBase::Options o;
    o.max_speed = b.max_speed;
    return o;
  }

  static std::string counters_text(const kb::KobukiCounters& k) {
    return "packets=" + std::to_string(k.packets) + " core_sensors=" + std::to_string(k.core_sensors) +
           " garbage_bytes=" + std::to_string(k.garbage_bytes) +
           " checksum_errors=" + std::to_string(k.checksum_errors) +
           " length_errors=" + std::to_string(k.length_errors) +
           " unknown_subpayloads=" + std::to_string(k.unknown_subpayloads) +
           " malformed=" + std::to_string(k.malformed_payloads) + " commands=" + std::to_string(k.commands_sent) +
           " write_errors=" + std::to_string(k.write_errors) + " bytes=" + std::to_string(k.bytes_received);
  }

  // Records the failure and makes the serial thread stop the base at once.
  void fail_and_halt(const std::string& why) {
    fail(why);
    halted_ = true;
  }

  void stop_serial() {
    quit_ = true;
    if (serial_.joinable()) serial_.join();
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
      last_fresh_ns_ = dds::monotonic_ns();
      fresh_inputs_++;
    }
  }

  // Odometry pose (frame of open()) from the serial thread to the others: a sequence lock (the
  // writer never waits; a reader retries while a write is in progress).
  void store_pose() {
    const auto& o = base_.odometry();
    pose_seq_.fetch_add(1, std::memory_order_acq_rel);  // odd: writing
    pose_x_.store(o.x(), std::memory_order_relaxed);
    pose_y_.store(o.y(), std::memory_order_relaxed);
    pose_h_.store(o.heading(), std::memory_order_relaxed);
    pose_seq_.fetch_add(1, std::memory_order_release);  // even: consistent
  }
  Eigen::Vector3d load_pose() const {
    for (;;) {
      const std::uint32_t a = pose_seq_.load(std::memory_order_acquire);
      const Eigen::Vector3d p(pose_x_.load(std::memory_order_relaxed), pose_y_.load(std::memory_order_relaxed),
                              pose_h_.load(std::memory_order_relaxed));
      std::atomic_thread_fence(std::memory_order_acquire);
      if ((a & 1U) == 0 && pose_seq_.load(std::memory_order_relaxed) == a) return p;
      std::this_thread::yield();
    }
  }

  // x_1 = x0 + displacement since start projected on the heading at start (pose0_ is set before started_).
  double position(const Eigen::Vector3d& raw) const {
    const double dx = raw(0) - pose0_(0), dy = raw(1) - pose0_(1);
    return x_offset_ + dx * std::cos(pose0_(2)) + dy * std::sin(pose0_(2));
  }
  Eigen::Vector3d relative_pose(const Eigen::Vector3d& raw) const {
    const double dx = raw(0) - pose0_(0), dy = raw(1) - pose0_(1);
    const double c = std::cos(pose0_(2)), s = std::sin(pose0_(2));
    return Eigen::Vector3d(x_offset_ + c * dx + s * dy, -s * dx + c * dy,
                           std::remainder(raw(2) - pose0_(2), 2.0 * kPi));
  }

  // One row of base.csv per feedback packet once the run started: commanded speed, measured
  // speed (odometry displacement along the heading over the firmware's clock since the previous
  // packet), battery. The serial thread only fills a slot of a single-producer ring (no lock, no
  // allocation, no I/O: it never waits for the main thread); the main thread formats and writes.
  void record_base(std::int64_t now, double cmd) {
    const auto& fb = base_.latest();
    if (!base_csv_ || !fb || !started_) return;
    const auto& o = base_.odometry();
    double speed = std::nan("");
    const auto dt_ms = static_cast<std::uint16_t>(fb->timestamp_ms - last_fb_ms_);
    if (have_last_fb_ && dt_ms > 0)
      speed = ((o.x() - last_fb_x_) * std::cos(o.heading()) + (o.y() - last_fb_y_) * std::sin(o.heading())) /
              (dt_ms * 1e-3);
    have_last_fb_ = true;
    last_fb_ms_ = fb->timestamp_ms;
    last_fb_x_ = o.x();
    last_fb_y_ = o.y();
    const std::uint64_t head = base_head_.load(std::memory_order_relaxed);
    if (head - base_tail_.load(std::memory_order_acquire) >= base_ring_.size()) {
      base_dropped_.fetch_add(1, std::memory_order_relaxed);  // the main thread is 10 s late: drop, never wait
      return;
    }
    base_ring_[head % base_ring_.size()] = BaseRow{now - t0_ns_, now, cmd, speed, fb->battery_volts()};
    base_head_.store(head + 1, std::memory_order_release);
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
  // The ring's rows to base.csv (the writer thread; at the end, the main thread once it is joined).
  void write_base_rows() {
    const std::uint64_t head = base_head_.load(std::memory_order_acquire);
    std::uint64_t tail = base_tail_.load(std::memory_order_relaxed);
    std::string rows;
    char row[160];
    for (; tail != head; ++tail) {
      const BaseRow& r = base_ring_[tail % base_ring_.size()];
      std::snprintf(row, sizeof row, "%.17g,%lld,%.17g,%.17g,%.1f\n", static_cast<double>(r.t_ns) * 1e-9,
                    static_cast<long long>(r.mono_ns), r.cmd, r.speed, r.battery);
      rows += row;
    }
    base_tail_.store(tail, std::memory_order_release);
    base_csv_->append_rows(rows);
    base_csv_->flush();
    if (const std::uint64_t d = base_dropped_.exchange(0))
      spdlog::warn("loop {}: base.csv: {} rows dropped", loop_.name, d);
  }

  // One byte to ncs-bridge-guard every 20 ms from the serial thread: the guard takes a silence
  // as a hung bridge (kills it and stops the base itself). False when the guard is gone.
  bool beat_guard(std::int64_t now) {
    if (guard_fd_ < 0 || now - last_guard_beat_ns_ < 20000000LL) return true;
    last_guard_beat_ns_ = now;
    const char b = 'a';
    const ssize_t n = ::send(guard_fd_, &b, 1, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n == 1 || errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) return true;
    return false;
  }

  // Caller holds mutex_.
  void publish_state(std::uint64_t k) {
    k_ = k;
    dds::fill_header(state_.header(), loop_.name, k, unit_.plant().t(), 0);
    state_.header().intended_ns(t0_ns_ +
                                static_cast<std::int64_t>(std::ceil(static_cast<double>(k) * publish_period_ * 1e9)));
    const Eigen::Vector3d pose = relative_pose(load_pose());
    const double xs[2] = {pose(0), unit_.plant().x()(1)};
    state_.x().assign(xs, xs + 2);
    state_.pose().assign(pose.data(), pose.data() + 3);
    state_.u_applied(unit_.u());
    out_->publish(state_);
  }

  // The watchdog, evaluated by the serial thread alone every few milliseconds (not only on
  // feedback). Returns true while the loop runs and no fresh input arrived within bridge.watchdog.
  bool stale(std::int64_t now) {
    const std::int64_t fresh = last_fresh_ns_.load();
    switch (watchdog_.update(started_ && !done_, now, fresh)) {
      case InputWatchdog::Change::Tripped:
        spdlog::warn(
            "loop {}: watchdog: no fresh input for {:.1f} ms (bridge.watchdog = {} s, last fresh input at "
            "mono_ns={}): commanding zero speed",
            loop_.name, static_cast<double>(now - fresh) * 1e-6, cfg_.watchdog, fresh);
        break;
      case InputWatchdog::Change::Recovered:
        spdlog::info(
            "loop {}: watchdog: fresh input again at mono_ns={}; commanding the virtual velocity again "
            "(ramped at bridge.max_accel)",
            loop_.name, fresh);
        break;
      case InputWatchdog::Change::None: break;
    }
    return started_ && !done_ && watchdog_.tripped();
  }

  // What to command after a feedback packet: zero at once (not started, done, watchdog), else the
  // virtual velocity through the limits.
  double command_for_packet(std::int64_t now) {
    store_pose();
    if (!started_ || done_ || stale(now)) return limiter_.zero(now);
    return limiter_.limit(target_v_, now);
  }

  // One poll of the serial line and what follows from it. False when the serial thread must end
  // (the run failed; the base was stopped, or the line is gone).
  bool serial_step() {
    const kb::PollResult r = base_.poll(std::chrono::milliseconds(5));
    const std::int64_t now = dds::monotonic_ns();
    if (!beat_guard(now)) {
      base_.stop();
      return halt(
          "ncs-bridge-guard (the process that stops the base if this one dies) is gone: "
          "commanding zero speed and stopping the run");
    }
    if (r.hangup)
      return halt("serial line " + cfg_.device + " lost: " + r.error + " (" + counters_text(base_.counters()) + ")");
    if (!r.error.empty()) {
      base_.stop();
      return halt("serial line " + cfg_.device + ": read error: " + r.error);
    }
    if (r.hazard()) {
      const bool sent = base_.stop();
      store_pose();
      const double x = started_ ? position(load_pose()) : x_offset_;
      return halt("safety stop: " + hazard_text(r.bumper, r.wheel_drop, r.cliff) + " at x = " + fmt_double(x) + " m; " +
                  (sent ? "the base was commanded zero speed" : "the stop command could NOT be sent"));
    }
    if (r.packets > 0) {
      if (feedback_.packet()) spdlog::info("loop {}: feedback from the base again", loop_.name);
      const double cmd = command_for_packet(now);
      base_.command(cmd, 0.0);  // one command per feedback packet, as kobuki_core does
      record_base(now, cmd);
      return true;
    }
    const bool was_tripped = watchdog_.tripped();
    if (stale(now) && !was_tripped) {  // tripped just now: zero at once, not at the next packet
      base_.command(limiter_.zero(now), 0.0);
      return true;
    }
    const std::int64_t age = std::chrono::duration_cast<std::chrono::nanoseconds>(base_.last_feedback_age()).count();
    const FeedbackWatch::Verdict v = feedback_.no_packet(now, age);
    if (v.went_silent)
      spdlog::warn("loop {}: no feedback from the base for {:.0f} ms: commanding zero speed", loop_.name, age * 1e-6);
    if (v.command_zero) base_.command(limiter_.zero(now), 0.0);
    if (v.lost) {
      base_.stop();
      return halt("base on " + cfg_.device + " stopped answering: no feedback for " + fmt_double(age * 1e-9, 2) +
                  " s (more than bridge.connect_timeout = " + fmt_double(cfg_.connect_timeout, 2) + " s)");
    }
    return true;
  }

  // Once a second: the serial line's error counters, if they grew.
  void report_line_errors(std::int64_t now) {
    if (now - last_report_ns_ <= 1000000000LL) return;
    last_report_ns_ = now;
    const kb::KobukiCounters k = base_.counters();
    const kb::KobukiCounters& r = reported_;
    if (k.garbage_bytes == r.garbage_bytes && k.checksum_errors == r.checksum_errors &&
        k.length_errors == r.length_errors && k.malformed_payloads == r.malformed_payloads)
      return;
    spdlog::warn("loop {}: serial line errors: +{} garbage bytes, +{} checksum errors, +{} length errors; counters: {}",
                 loop_.name, k.garbage_bytes - r.garbage_bytes, k.checksum_errors - r.checksum_errors,
                 k.length_errors - r.length_errors, counters_text(k));
    reported_ = k;
  }

  bool halt(const std::string& why) {
    fail_and_halt(why);
    return false;
  }

  void serial_loop() {
    // Above the loop's other threads: the base's commands and the guard's beats must not wait for
    // a busy machine (the process's SCHED_FIFO priority + 10, when it runs SCHED_FIFO).
    if (const int prio = ctx_.scenario.clock.realtime_priority; prio > 0) {
      sched_param sp{};
      int policy = 0;
      if (pthread_getschedparam(pthread_self(), &policy, &sp) == 0 && policy == SCHED_FIFO &&
          !set_thread_fifo(pthread_self(), std::min(97, prio + 10)))
        spdlog::warn("loop {}: serial thread: SCHED_FIFO {} refused: {}", loop_.name, std::min(97, prio + 10),
                     std::strerror(errno));
    }
    last_report_ns_ = dds::monotonic_ns();
    reported_ = base_.counters();
    try {
      while (!quit_) {
        if (halted_ || ctx_.stop) {
          base_.stop();  // safety first: zero at once, then let the main thread wind down
          break;
        }
        if (!serial_step()) break;
        report_line_errors(dds::monotonic_ns());
      }
    } catch (const kb::SerialError& e) {
      if (e.hangup())
        fail_and_halt("serial line " + cfg_.device + " lost: " + e.what() + " (" + counters_text(base_.counters()) +
                      ")");
      else {
        base_.stop();
        fail_and_halt("serial line " + cfg_.device + ": " + e.what());
      }
    } catch (const std::exception& e) {
      base_.stop();
      fail_and_halt(std::string("bridge: serial thread: ") + e.what());
    }
    // The serial thread ends only after a stop; the guard need not take its silence for a hang.
    base_.stop();
    if (guard_fd_ >= 0) {
      const char e = 'e';
      (void)!::send(guard_fd_, &e, 1, MSG_NOSIGNAL | MSG_DONTWAIT);
    }
  }

  // The process's last heartbeat carries no detail; this one, published after it (before_close: the
  // endpoints close after the process's final beat), repeats its state with the serial counters.
  void publish_final_heartbeat() noexcept {
    try {
      if (!beat_ || !finished_) return;  // only after the process's own final heartbeat
      const std::string why = failure();
      std::string counters =
          "serial " + counters_text(base_.counters()) + " watchdog_trips=" + std::to_string(watchdog_.trips());
      const std::string rejected = rejection_detail({&input_check_, &heartbeats().check()});
      if (!rejected.empty()) counters += " " + rejected;
      msg::Heartbeat h;
      h.loop(loop_.name);
      h.role(ctx_.role);
      h.pid(static_cast<int32_t>(getpid()));
      h.state(why.empty() ? msg::STATE_DONE : msg::STATE_FAILED);
      h.k(k_);
      h.deadline_misses(deadline_misses());
      h.timeouts(watchdog_.trips());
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
  double x_offset_{0.0};
  double publish_period_{0.01};

  mutable std::mutex mutex_;  // main and DDS threads only (never the serial thread): up to t0_ns_
  PlantUnit unit_;            // virtual velocity dynamics (x_1 of it is the virtual position, for diagnostics)
  msg::PlantState state_;
  std::uint64_t fresh_inputs_{0};
  std::int64_t t0_ns_{0};
  SampleCheck input_check_;                         // before the reader whose callback uses it
  LatenessCount late_;                              // inputs later than intended + tolerance
  Eigen::Vector3d pose0_{Eigen::Vector3d::Zero()};  // raw pose at start(), written before started_

  // Handed between the threads without a lock.
  std::atomic<std::int64_t> last_fresh_ns_{0};
  std::atomic<double> target_v_{0.0};
  std::atomic<bool> started_{false};
  std::atomic<bool> done_{false};
  std::atomic<std::uint32_t> pose_seq_{0};
  std::atomic<double> pose_x_{0.0}, pose_y_{0.0}, pose_h_{0.0};  // odometry, frame of open()

  // Serial thread only (their counters are atomics, read by the main thread).
  SpeedLimiter limiter_;
  InputWatchdog watchdog_;
  FeedbackWatch feedback_;
  int guard_fd_{-1};
  std::int64_t last_guard_beat_ns_{0};
  std::int64_t last_report_ns_{0};
  kb::KobukiCounters reported_{};

  std::atomic<std::uint64_t> k_{0};
  std::atomic<bool> halted_{false};
  std::atomic<bool> quit_{false};
  std::atomic<bool> finished_{false};

  kb::KobukiBase base_;                  // serial thread only (constructor, finish() and destructor after the join)
  std::unique_ptr<CsvStream> base_csv_;  // the base writer thread (constructor, base_writer_loop, finish)
  std::thread base_writer_;
  std::mutex base_writer_mutex_;
  std::condition_variable base_writer_cv_;
  bool base_writer_quit_{false};
  struct BaseRow {
    std::int64_t t_ns, mono_ns;
    double cmd, speed, battery;
  };
  std::array<BaseRow, 512> base_ring_{};  // serial thread writes slot head, main thread reads up to head
  std::atomic<std::uint64_t> base_head_{0}, base_tail_{0}, base_dropped_{0};
  bool have_last_fb_{false};  // serial thread: the previous packet, for the measured speed
  std::uint16_t last_fb_ms_{0};
  double last_fb_x_{0.0}, last_fb_y_{0.0};
  std::thread serial_;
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
