// The field checks of each sample type (common/sample_check.hpp), once: the unit that takes a
// sample and the recorder that records it apply the same rules. Each function begins the sample
// (loop, k); the caller may add expect() before accept().
#pragma once

#include <cstddef>

#include "common/sample_check.hpp"
#include "ncs.h"  // generated from idl/ncs.idl

namespace ncs {

// n: the loop's plant order.
inline SampleCheck& check_sample(SampleCheck& c, const msg::PlantState& m, std::size_t n) {
  return c.begin(m.header().loop().c_str(), m.header().k())
      .finite(m.header().t(), "t")
      .finite_seq(m.x(), "x")
      .length(m.x().size(), n, "x")
      .finite_seq(m.pose(), "pose")
      .length_either(m.pose().size(), 0, 3, "pose")
      .finite(m.u_applied(), "u_applied");
}

inline SampleCheck& check_sample(SampleCheck& c, const msg::Measurement& m, std::size_t n) {
  return c.begin(m.header().loop().c_str(), m.header().k())
      .finite(m.header().t(), "t")
      .finite_seq(m.y(), "y")
      .length(m.y().size(), n, "y");
}

// len: n on the uplink (measurement_q), 1 on the downlink (command_q).
inline SampleCheck& check_sample(SampleCheck& c, const msg::QuantizedSignal& m, std::size_t len) {
  return c.begin(m.header().loop().c_str(), m.header().k())
      .finite(m.header().t(), "t")
      .finite_seq(m.value(), "value")
      .length(m.value().size(), len, "value")
      .length(m.sign().size(), m.value().size(), "sign")
      .length(m.level().size(), m.value().size(), "level");
}

inline SampleCheck& check_sample(SampleCheck& c, const msg::Command& m) {
  return c.begin(m.header().loop().c_str(), m.header().k()).finite(m.header().t(), "t").finite(m.v(), "v");
}

inline SampleCheck& check_sample(SampleCheck& c, const msg::AppliedInput& m) {
  return c.begin(m.header().loop().c_str(), m.header().k())
      .finite(m.header().t(), "t")
      .finite(m.u(), "u")
      .finite(m.u_requested(), "u_requested");
}

// n: plant order, r: parameter dimension.
inline SampleCheck& check_sample(SampleCheck& c, const msg::Telemetry& m, std::size_t n, std::size_t r) {
  return c.begin(m.header().loop().c_str(), m.header().k())
      .finite(m.header().t(), "t")
      .finite_seq(m.theta_hat(), "theta_hat")
      .length(m.theta_hat().size(), r, "theta_hat")
      .finite_seq(m.z(), "z")
      .length(m.z().size(), n, "z")
      .finite(m.alpha_n(), "alpha_n")
      .finite(m.v(), "v")
      .finite(m.Vq(), "Vq")
      .finite(m.step_ns(), "step_ns");
}

}  // namespace ncs
