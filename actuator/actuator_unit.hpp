// The actuator of Fig. 1 as a unit without DDS: applies what the downlink delivers (zero-order
// hold, saturation) and, in real time, a watchdog: when no command arrives within the timeout
// it applies the safe input, once per timeout interval while the silence lasts, from the first
// command to the command of the last sample (before the loop starts and after it ended, silence
// is no timeout). ncs-actuator (actuator_node.cpp) and ncs-sim compose it.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>

#include "actuator/actuator_model.hpp"
#include "common/sample_flags.hpp"

namespace ncs {

struct AppliedOutput {
  std::uint64_t k{0};
  double t{0.0};
  double u{0.0};            // applied
  double u_requested{0.0};  // delivered by the downlink (the safe input on a timeout)
  std::uint32_t flags{0};   // kFlagHeld (from the downlink), kFlagSaturated, kFlagTimeout
};

class ActuatorUnit {
 public:
  // last_sample: k of the run's last sample; watchdog: real time only.
  ActuatorUnit(const ActuatorConfig& cfg, double period, std::uint64_t last_sample, bool watchdog)
      : model_(cfg),
        timeout_ns_(static_cast<std::int64_t>(model_.timeout(period) * 1e9)),
        last_sample_(last_sample),
        watchdog_(watchdog) {}

  // A command of sample k (time t) arrived at now_ns; held: the downlink held its last value.
  AppliedOutput command(std::uint64_t k, double t, double requested, bool held, std::int64_t now_ns) {
    last_cmd_ns_ = now_ns;
    last_safe_ns_ = 0;
    have_cmd_ = true;
    last_k_ = k;
    last_t_ = t;
    const ActuatorOutput o = model_.apply(requested);
    return AppliedOutput{k, t, o.u, requested, (held ? kFlagHeld : 0u) | (o.saturated ? kFlagSaturated : 0u)};
  }

  // The watchdog at now_ns: the safe input when it expired (k and t of the last command).
  std::optional<AppliedOutput> tick(std::int64_t now_ns) {
    if (!armed()) return std::nullopt;
    if (now_ns - last_cmd_ns_ < timeout_ns_ || now_ns - last_safe_ns_ < timeout_ns_) return std::nullopt;
    const ActuatorOutput o = model_.safe();
    timeouts_++;
    last_safe_ns_ = now_ns;
    return AppliedOutput{last_k_, last_t_, o.u, o.u, kFlagTimeout};
  }

  // When tick() must run next (the watchdog's expiry); the far future when it is not armed.
  std::int64_t next_tick() const {
    if (!armed()) return std::numeric_limits<std::int64_t>::max();
    return std::max(last_cmd_ns_, last_safe_ns_) + timeout_ns_;
  }

  std::uint64_t last_k() const { return last_k_; }
  std::uint64_t timeouts() const { return timeouts_; }

 private:
  bool armed() const { return watchdog_ && have_cmd_ && last_k_ < last_sample_; }

  ActuatorModel model_;
  std::int64_t timeout_ns_;
  std::uint64_t last_sample_;
  bool watchdog_;
  bool have_cmd_{false};
  std::int64_t last_cmd_ns_{0};
  std::int64_t last_safe_ns_{0};
  std::uint64_t last_k_{0};
  double last_t_{0.0};
  std::uint64_t timeouts_{0};
};

}  // namespace ncs
