// The actuator of Fig. 1: applies u = Q2(v) to the plant with zero-order hold,
// optional saturation, and a safe input after a command timeout.
#pragma once

#include <algorithm>
#include <cstdint>

#include "actuator/actuator_config.hpp"

namespace ncs {

struct ActuatorOutput {
  double u{0.0};  // applied
  bool saturated{false};
  bool timeout{false};
};

class ActuatorModel {
 public:
  explicit ActuatorModel(const ActuatorConfig& cfg) : cfg_(cfg) {}
  ActuatorOutput apply(double u_requested) const {
    ActuatorOutput o;
    o.u = std::clamp(u_requested, cfg_.u_min, cfg_.u_max);
    o.saturated = o.u != u_requested;
    return o;
  }
  ActuatorOutput safe() const {
    ActuatorOutput o = apply(cfg_.safe_input);
    o.timeout = true;
    return o;
  }
  // Command timeout [s]: configured, or 5 sample periods.
  double timeout(double period) const { return cfg_.timeout > 0 ? cfg_.timeout : 5.0 * period; }

 private:
  ActuatorConfig cfg_;
};

}  // namespace ncs
