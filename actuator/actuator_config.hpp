// The configuration of the actuator of Fig. 1 (actuator/actuator_model.hpp) and its field list
// (common/config_archive.hpp).
#pragma once

#include <limits>

#include "common/config_archive.hpp"

namespace ncs {

struct ActuatorConfig {
  double u_min{-std::numeric_limits<double>::infinity()};
  double u_max{std::numeric_limits<double>::infinity()};
  double timeout{0.0};     // realtime: command timeout [s] (0: 5 periods)
  double safe_input{0.0};  // applied after a timeout
  bool external{false};    // served by the user's own program (docs/EXTERNAL.md)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(u_min).doc("lower input limit (-.inf: none)").unbounded().check([](const double& v) {
      return expect(v != std::numeric_limits<double>::infinity(),
                    "expected a finite number or -.inf (no lower limit), got +inf");
    }));
    // An absent u_max (+inf) never fails u_min < u_max: u_min = +inf is refused above.
    a->Visit(NCS_NVP(u_max).doc("upper input limit (.inf: none)").unbounded().check([this](const double& v) {
      if (v == -std::numeric_limits<double>::infinity())
        return std::string("expected a finite number or .inf (no upper limit), got -inf");
      return expect(u_min < v,
                    "expected u_min < u_max, got u_min = " + config_number(u_min) + ", u_max = " + config_number(v));
    }));
    a->Visit(NCS_NVP(timeout).doc("realtime: command timeout [s] (0: 5 periods)").check([](const double& v) {
      return expect(v >= 0 && v <= kConfigMaxTimeout,
                    "expected 0 <= timeout <= 3600 s (0: 5 periods), got " + config_number(v));
    }));
    a->Visit(NCS_NVP(safe_input).doc("input applied after a timeout"));
    a->Visit(NCS_NVP(external).doc(
        "true: your own program serves this unit over the topics (docs/EXTERNAL.md); the launcher does not start it"));
  }
};

}  // namespace ncs
