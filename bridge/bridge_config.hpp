// The configuration of the QBot 2e bridge (bridge/bridge_node.hpp: the plant of a hardware-in-the-loop
// loop) and its field list (common/config_archive.hpp).
#pragma once

#include <string>

#include "common/config_archive.hpp"

namespace ncs {

struct BridgeConfig {
  std::string device{"sim"};                // "sim": start ncs-kobuki-sim on a pty; else a tty path (/dev/kobuki)
  double watchdog{0.2};                     // [s] zero speed when no fresh input within this time
  double max_speed{0.5};                    // [m/s] |speed| limit (Kobuki max 0.7)
  double max_accel{1.0};                    // [m/s^2] speed change limit
  double connect_timeout{2.0};              // [s] refuse to run if the base does not answer
  std::string position_source{"odometry"};  // "odometry" or "topic" (external positioning system)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(device).doc("sim (ncs-kobuki-sim on a pty) or a tty path"));
    a->Visit(NCS_NVP(watchdog).doc("[s] zero speed when no fresh input within this time").check([](const double& v) {
      return expect(v > 0 && v < 0.6, "expected 0 < watchdog < 0.6 s");
    }));
    a->Visit(NCS_NVP(max_speed).doc("[m/s] |speed| limit (Kobuki max 0.7)").check([](const double& v) {
      return expect(v > 0 && v <= 0.7, "expected 0 < max_speed <= 0.7 m/s (Kobuki limit)");
    }));
    a->Visit(NCS_NVP(max_accel).doc("[m/s^2] speed change limit").check([](const double& v) {
      return expect(v > 0 && v <= 100, "expected 0 < max_accel <= 100 m/s^2, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(connect_timeout).doc("[s] refuse to run if the base does not answer").check([](const double& v) {
      return expect(v > 0 && v <= kConfigMaxTimeout, "expected 0 < connect_timeout <= 3600 s, got " + config_number(v));
    }));
    a->Visit(
        NCS_NVP(position_source).doc("odometry or topic (external positioning system)").check([](const std::string& v) {
          return expect(v == "odometry" || v == "topic", "expected 'odometry' or 'topic'");
        }));
  }
};

}  // namespace ncs
