// The configuration of the sensor of Fig. 1 (sensor/sensor_model.hpp) and its field list
// (common/config_archive.hpp).
#pragma once

#include <cstdint>

#include "common/config_archive.hpp"

namespace ncs {

struct SensorConfig {
  double noise_std{0.0};  // additive Gaussian measurement noise (per component)
  std::uint64_t seed{1};
  bool external{false};  // served by the user's own program (docs/EXTERNAL.md)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(
        NCS_NVP(noise_std)
            .doc("standard deviation of the additive Gaussian noise (per component)")
            .check([](const double& v) { return expect(v >= 0, "expected noise_std >= 0, got " + config_number(v)); }));
    a->Visit(NCS_NVP(seed).doc("seed of the noise stream"));
    a->Visit(NCS_NVP(external).doc(
        "true: your own program serves this unit over the topics (docs/EXTERNAL.md); the launcher does not start it"));
  }
};

}  // namespace ncs
