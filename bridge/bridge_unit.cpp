#include "bridge/bridge_unit.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/socket.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include <spdlog/spdlog.h>

#include "common/monotonic.hpp"
#include "common/realtime_setup.hpp"

namespace ncs {
namespace {

namespace kb = ncs::kobuki;
constexpr double kPi = 3.14159265358979323846;

std::string fixed(double v, int digits) {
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

std::string counters_of(const kb::KobukiCounters& k) {
  return "packets=" + std::to_string(k.packets) + " core_sensors=" + std::to_string(k.core_sensors) +
         " garbage_bytes=" + std::to_string(k.garbage_bytes) + " checksum_errors=" + std::to_string(k.checksum_errors) +
         " length_errors=" + std::to_string(k.length_errors) +
         " unknown_subpayloads=" + std::to_string(k.unknown_subpayloads) +
         " malformed=" + std::to_string(k.malformed_payloads) + " commands=" + std::to_string(k.commands_sent) +
         " write_errors=" + std::to_string(k.write_errors) + " bytes=" + std::to_string(k.bytes_received);
}

kb::KobukiBase::Options base_options(const BridgeConfig& b) {
  kb::KobukiBase::Options o;
  o.max_speed = b.max_speed;
  return o;
}
}  // namespace

BridgeUnit::BridgeUnit(const BridgeConfig& cfg, std::string loop, double x_offset, int device_fd, int guard_fd,
                       Halt halt)
    : cfg_(cfg),
      loop_(std::move(loop)),
      x_offset_(x_offset),
      guard_fd_(guard_fd),
      halt_(std::move(halt)),
      base_(base_options(cfg)),
      limiter_(cfg.max_speed, cfg.max_accel),
      watchdog_(static_cast<std::int64_t>(cfg.watchdog * 1e9)),
      feedback_(static_cast<std::int64_t>(cfg.watchdog * 1e9),
                static_cast<std::int64_t>(std::max(cfg.connect_timeout, 0.1) * 1e9)) {
  // Connect first: refuse to run (before any peer waits for us) if the base does not answer.
  const auto timeout = std::chrono::milliseconds(static_cast<long long>(std::llround(cfg_.connect_timeout * 1e3)));
  try {
    base_.open(cfg_.device, timeout, device_fd);
  } catch (const kb::KobukiError& e) {
    throw std::runtime_error("bridge.device '" + cfg_.device +
                             "': the base did not answer within bridge.connect_timeout = " +
                             fixed(cfg_.connect_timeout, 2) + " s (" + e.what() + ")");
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
      loop_, cfg_.device, base_.latest() ? fixed(base_.latest()->battery_volts(), 1) : "?", cfg_.watchdog,
      cfg_.max_speed, cfg_.max_accel, cfg_.position_source);
}

BridgeUnit::~BridgeUnit() {
  stop_serial();
  base_.stop();  // again (the KobukiBase destructor does it too)
}

void BridgeUnit::run(int fifo, const std::atomic<bool>& stop) {
  serial_ = std::thread([this, fifo, &stop] { serial_loop(fifo, stop); });
}

void BridgeUnit::start(std::int64_t t0_ns) {
  t0_ns_ = t0_ns;
  last_fresh_ns_ = t0_ns;  // the watchdog runs from the start
  pose0_ = load_pose();
  started_ = true;  // release: pose0_ and t0_ns_ are visible to the serial thread from here
  spdlog::info("loop {}: started (x from odometry, relative to the pose at start ({:.4f} m, {:.4f} m, {:.4f} rad))",
               loop_, pose0_(0), pose0_(1), pose0_(2));
}

bool BridgeUnit::finish() {
  stop_serial();
  return base_.stop();
}

std::string BridgeUnit::counters_text() const { return counters_of(base_.counters()); }

void BridgeUnit::stop_serial() {
  quit_ = true;
  if (serial_.joinable()) serial_.join();
}

// Odometry pose (frame of open()) from the serial thread to the others: a sequence lock (the
// writer never waits; a reader retries while a write is in progress).
void BridgeUnit::store_pose() {
  const auto& o = base_.odometry();
  pose_seq_.fetch_add(1, std::memory_order_acq_rel);  // odd: writing
  pose_x_.store(o.x(), std::memory_order_relaxed);
  pose_y_.store(o.y(), std::memory_order_relaxed);
  pose_h_.store(o.heading(), std::memory_order_relaxed);
  pose_seq_.fetch_add(1, std::memory_order_release);  // even: consistent
}

Eigen::Vector3d BridgeUnit::load_pose() const {
  for (;;) {
    const std::uint32_t a = pose_seq_.load(std::memory_order_acquire);
    const Eigen::Vector3d p(pose_x_.load(std::memory_order_relaxed), pose_y_.load(std::memory_order_relaxed),
                            pose_h_.load(std::memory_order_relaxed));
    std::atomic_thread_fence(std::memory_order_acquire);
    if ((a & 1U) == 0 && pose_seq_.load(std::memory_order_relaxed) == a) return p;
    std::this_thread::yield();
  }
}

Eigen::Vector3d BridgeUnit::relative_pose() const {
  if (!started_) return Eigen::Vector3d(x_offset_, 0.0, 0.0);
  const Eigen::Vector3d raw = load_pose();
  const double dx = raw(0) - pose0_(0), dy = raw(1) - pose0_(1);
  const double c = std::cos(pose0_(2)), s = std::sin(pose0_(2));
  return Eigen::Vector3d(x_offset_ + c * dx + s * dy, -s * dx + c * dy, std::remainder(raw(2) - pose0_(2), 2.0 * kPi));
}

// One row per feedback packet once the run started: commanded speed, measured speed (odometry
// displacement along the heading over the firmware's clock since the previous packet), battery.
// The serial thread only fills a slot of the ring (no lock, no allocation, no I/O).
void BridgeUnit::record_base(std::int64_t now, double cmd) {
  const auto& fb = base_.latest();
  if (!record_ || !fb || !started_) return;
  const auto& o = base_.odometry();
  double speed = std::nan("");
  const auto dt_ms = static_cast<std::uint16_t>(fb->timestamp_ms - last_fb_ms_);
  if (have_last_fb_ && dt_ms > 0)
    speed =
        ((o.x() - last_fb_x_) * std::cos(o.heading()) + (o.y() - last_fb_y_) * std::sin(o.heading())) / (dt_ms * 1e-3);
  have_last_fb_ = true;
  last_fb_ms_ = fb->timestamp_ms;
  last_fb_x_ = o.x();
  last_fb_y_ = o.y();
  const std::uint64_t head = base_head_.load(std::memory_order_relaxed);
  if (head - base_tail_.load(std::memory_order_acquire) >= base_ring_.size()) {
    base_dropped_.fetch_add(1, std::memory_order_relaxed);  // the consumer is 10 s late: drop, never wait
    return;
  }
  base_ring_[head % base_ring_.size()] = BaseRow{now - t0_ns_, now, cmd, speed, fb->battery_volts()};
  base_head_.store(head + 1, std::memory_order_release);
}

std::string BridgeUnit::take_base_rows(std::uint64_t* dropped) {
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
  if (dropped) *dropped = base_dropped_.exchange(0);
  return rows;
}

// One byte to ncs-bridge-guard every 20 ms from the serial thread: the guard takes a silence as a
// hung bridge (kills it and stops the base itself). False when the guard is gone.
bool BridgeUnit::beat_guard(std::int64_t now) {
  if (guard_fd_ < 0 || now - last_guard_beat_ns_ < 20000000LL) return true;
  last_guard_beat_ns_ = now;
  const char b = 'a';
  const ssize_t n = ::send(guard_fd_, &b, 1, MSG_NOSIGNAL | MSG_DONTWAIT);
  return n == 1 || errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR;
}

// The watchdog, evaluated by the serial thread alone every few milliseconds (not only on
// feedback). True while the loop runs and no fresh input arrived within bridge.watchdog.
bool BridgeUnit::stale(std::int64_t now) {
  const std::int64_t fresh = last_fresh_ns_.load();
  switch (watchdog_.update(started_ && !done_, now, fresh)) {
    case InputWatchdog::Change::Tripped:
      spdlog::warn(
          "loop {}: watchdog: no fresh input for {:.1f} ms (bridge.watchdog = {} s, last fresh input at "
          "mono_ns={}): commanding zero speed",
          loop_, static_cast<double>(now - fresh) * 1e-6, cfg_.watchdog, fresh);
      break;
    case InputWatchdog::Change::Recovered:
      spdlog::info(
          "loop {}: watchdog: fresh input again at mono_ns={}; commanding the virtual velocity again "
          "(ramped at bridge.max_accel)",
          loop_, fresh);
      break;
    case InputWatchdog::Change::None: break;
  }
  return started_ && !done_ && watchdog_.tripped();
}

// What to command after a feedback packet: zero at once (not started, done, watchdog), else the
// virtual velocity through the limits.
double BridgeUnit::command_for_packet(std::int64_t now) {
  store_pose();
  if (!started_ || done_ || stale(now)) return limiter_.zero(now);
  return limiter_.limit(target_v_, now);
}

bool BridgeUnit::fail(const std::string& why) {
  halted_ = true;
  if (halt_) halt_(why);
  return false;
}

// One poll of the serial line and what follows from it. False when the serial thread must end
// (the run failed; the base was stopped, or the line is gone).
bool BridgeUnit::serial_step() {
  const kb::PollResult r = base_.poll(std::chrono::milliseconds(5));
  const std::int64_t now = monotonic_ns();
  if (!beat_guard(now)) {
    base_.stop();
    return fail(
        "ncs-bridge-guard (the process that stops the base if this one dies) is gone: "
        "commanding zero speed and stopping the run");
  }
  if (r.hangup) return fail("serial line " + cfg_.device + " lost: " + r.error + " (" + counters_text() + ")");
  if (!r.error.empty()) {
    base_.stop();
    return fail("serial line " + cfg_.device + ": read error: " + r.error);
  }
  if (r.hazard()) {
    const bool sent = base_.stop();
    store_pose();
    return fail("safety stop: " + hazard_text(r.bumper, r.wheel_drop, r.cliff) + " at x = " + fixed(position(), 3) +
                " m; " + (sent ? "the base was commanded zero speed" : "the stop command could NOT be sent"));
  }
  if (r.packets > 0) {
    if (feedback_.packet()) spdlog::info("loop {}: feedback from the base again", loop_);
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
    spdlog::warn("loop {}: no feedback from the base for {:.0f} ms: commanding zero speed", loop_, age * 1e-6);
  if (v.command_zero) base_.command(limiter_.zero(now), 0.0);
  if (v.lost) {
    base_.stop();
    return fail("base on " + cfg_.device + " stopped answering: no feedback for " + fixed(age * 1e-9, 2) +
                " s (more than bridge.connect_timeout = " + fixed(cfg_.connect_timeout, 2) + " s)");
  }
  return true;
}

// Once a second: the serial line's error counters, if they grew.
void BridgeUnit::report_line_errors(std::int64_t now) {
  if (now - last_report_ns_ <= 1000000000LL) return;
  last_report_ns_ = now;
  const kb::KobukiCounters k = base_.counters();
  const kb::KobukiCounters& r = reported_;
  if (k.garbage_bytes == r.garbage_bytes && k.checksum_errors == r.checksum_errors &&
      k.length_errors == r.length_errors && k.malformed_payloads == r.malformed_payloads)
    return;
  spdlog::warn("loop {}: serial line errors: +{} garbage bytes, +{} checksum errors, +{} length errors; counters: {}",
               loop_, k.garbage_bytes - r.garbage_bytes, k.checksum_errors - r.checksum_errors,
               k.length_errors - r.length_errors, counters_of(k));
  reported_ = k;
}

void BridgeUnit::serial_loop(int fifo, const std::atomic<bool>& stop) {
  pthread_setname_np(pthread_self(), "ncs-serial");  // ncs-bridge-guard finds it by this name
  // Above the loop's other threads: the base's commands and the guard's beats must not wait for
  // a busy machine (the process's SCHED_FIFO priority + 10, when it runs SCHED_FIFO).
  if (fifo > 0) {
    sched_param sp{};
    int policy = 0;
    if (pthread_getschedparam(pthread_self(), &policy, &sp) == 0 && policy == SCHED_FIFO &&
        !set_thread_fifo(pthread_self(), std::min(97, fifo + 10)))
      spdlog::warn("loop {}: serial thread: SCHED_FIFO {} refused: {}", loop_, std::min(97, fifo + 10),
                   std::strerror(errno));
  }
  last_report_ns_ = monotonic_ns();
  reported_ = base_.counters();
  try {
    while (!quit_) {
      if (halted_ || stop) {
        base_.stop();  // safety first: zero at once, then let the main thread wind down
        break;
      }
      if (!serial_step()) break;
      report_line_errors(monotonic_ns());
    }
  } catch (const kb::SerialError& e) {
    if (e.hangup()) {
      fail("serial line " + cfg_.device + " lost: " + e.what() + " (" + counters_text() + ")");
    } else {
      base_.stop();
      fail("serial line " + cfg_.device + ": " + e.what());
    }
  } catch (const std::exception& e) {
    base_.stop();
    fail(std::string("bridge: serial thread: ") + e.what());
  }
  // The serial thread ends only after a stop; the guard need not take its silence for a hang.
  base_.stop();
  if (guard_fd_ >= 0) {
    const char e = 'e';
    (void)!::send(guard_fd_, &e, 1, MSG_NOSIGNAL | MSG_DONTWAIT);
  }
}

}  // namespace ncs
