// What the bridge's serial thread commands the base, without DDS and without a serial line:
// the speed and acceleration limits, the input watchdog and the feedback-silence watch.
// ncs-bridge (bridge_node.cpp) feeds them the clock, the poll results and the newest target;
// tests/unit/test_units.cpp drives them with made-up times.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>

namespace ncs {

// bridge.max_speed and bridge.max_accel on the commanded forward speed. The serial thread calls
// it once per command; the counters may be read from another thread.
class SpeedLimiter {
 public:
  SpeedLimiter(double max_speed, double max_accel) : max_speed_(max_speed), max_accel_(max_accel) {}

  // The command for the target speed v at now_ns: clamped to +-max_speed, then moved from the last
  // command by at most max_accel * dt (dt since the last command, at most 50 ms; 20 ms for the first).
  double limit(double v, std::int64_t now_ns) {
    double cmd = v;
    if (std::abs(cmd) > max_speed_) {
      cmd = std::clamp(cmd, -max_speed_, max_speed_);
      speed_limited_++;
    }
    const double dt = last_ns_ > 0 ? std::min(static_cast<double>(now_ns - last_ns_) * 1e-9, 0.05) : 0.02;
    const double step = max_accel_ * dt;
    if (std::abs(cmd - last_) > step) {
      cmd = std::clamp(cmd, last_ - step, last_ + step);
      accel_limited_++;
    }
    return sent(cmd, now_ns);
  }
  // A stop commanded at now_ns (not ramped): the next ramp starts from zero.
  double zero(std::int64_t now_ns) { return sent(0.0, now_ns); }

  double last() const { return last_; }
  std::uint64_t speed_limited() const { return speed_limited_; }
  std::uint64_t accel_limited() const { return accel_limited_; }

 private:
  double sent(double cmd, std::int64_t now_ns) {
    last_ = cmd;
    last_ns_ = now_ns;
    return cmd;
  }
  double max_speed_, max_accel_;
  double last_{0.0};
  std::int64_t last_ns_{0};
  std::atomic<std::uint64_t> speed_limited_{0}, accel_limited_{0};
};

// bridge.watchdog: while the loop runs, a base without a fresh input for longer than the timeout
// is commanded zero. update() says when it trips and when it recovers (once each), for the log.
class InputWatchdog {
 public:
  enum class Change { None, Tripped, Recovered };
  explicit InputWatchdog(std::int64_t timeout_ns) : timeout_ns_(timeout_ns) {}

  // active: the loop runs (started, not done); last_fresh_ns: arrival of the newest fresh input.
  Change update(bool active, std::int64_t now_ns, std::int64_t last_fresh_ns) {
    if (!active) return Change::None;
    if (now_ns - last_fresh_ns > timeout_ns_) {
      if (tripped_) return Change::None;
      tripped_ = true;
      trips_++;
      return Change::Tripped;
    }
    if (!tripped_) return Change::None;
    tripped_ = false;
    return Change::Recovered;
  }
  bool tripped() const { return tripped_; }
  std::uint64_t trips() const { return trips_; }
  std::int64_t timeout_ns() const { return timeout_ns_; }

 private:
  std::int64_t timeout_ns_;
  bool tripped_{false};
  std::atomic<std::uint64_t> trips_{0};
};

// No feedback from the base: its position is unknown and it keeps its last speed. After
// silence_ns without a packet it is commanded zero (again every 100 ms); after lost_ns the line
// counts as lost.
class FeedbackWatch {
 public:
  struct Verdict {
    bool went_silent{false};   // the silence has just begun (log it once)
    bool command_zero{false};  // send a zero command now
    bool lost{false};          // give up: stop the base and fail the run
  };
  static constexpr std::int64_t kRepeatNs = 100000000LL;
  FeedbackWatch(std::int64_t silence_ns, std::int64_t lost_ns) : silence_ns_(silence_ns), lost_ns_(lost_ns) {}

  // A poll without packets, the newest packet age_ns old.
  Verdict no_packet(std::int64_t now_ns, std::int64_t age_ns) {
    Verdict v;
    if (age_ns <= silence_ns_) return v;
    v.went_silent = !silent_;
    silent_ = true;
    if (now_ns - last_stop_ns_ > kRepeatNs) {
      v.command_zero = true;
      last_stop_ns_ = now_ns;
    }
    v.lost = age_ns > lost_ns_;
    return v;
  }
  // A packet arrived: true when it ends a silence (log it once).
  bool packet() {
    const bool was = silent_;
    silent_ = false;
    return was;
  }

 private:
  std::int64_t silence_ns_, lost_ns_;
  bool silent_{false};
  std::int64_t last_stop_ns_{0};
};

}  // namespace ncs
