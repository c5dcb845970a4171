// The sensor of Fig. 1 without DDS: measures (SensorModel: x plus seeded noise) and, in real
// time, its sampling timer: samples k = 0..N (N = duration / period, as in lockstep) at
// t0 + k T, t0 being the first tick once a state is known; a sample taken more than a whole
// period after its due time counts as a missed sampling deadline. ncs-sensor (sensor_node.cpp)
// and ncs-sim compose it.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>

#include "sensor/sensor_model.hpp"

namespace ncs {

struct SampleDue {
  std::uint64_t k{0};
  double t{0.0};                // [s] since t0
  std::int64_t intended_ns{0};  // the sampling instant t0 + k T
};

class SensorUnit {
 public:
  SensorUnit(const SensorConfig& cfg, double period, std::uint64_t last_sample)
      : model_(cfg), period_ns_(static_cast<std::int64_t>(period * 1e9)), last_sample_(last_sample) {}

  Eigen::VectorXd measure(const Eigen::VectorXd& x) { return model_.measure(x); }

  // Real time: a state is known (the timer starts at the next tick).
  void state_known() { have_state_ = true; }

  // Real time, at now_ns: the sample due, if any (the caller measures the latest state and
  // then calls taken(k)).
  std::optional<SampleDue> due(std::int64_t now_ns) {
    if (!have_state_ || k_ > last_sample_) return std::nullopt;
    if (t0_ns_ == 0) t0_ns_ = now_ns;
    const std::int64_t at = t0_ns_ + static_cast<std::int64_t>(k_) * period_ns_;
    if (now_ns < at) return std::nullopt;
    if (now_ns - at > period_ns_) misses_++;  // a whole period late: the sampling deadline was missed
    return SampleDue{k_, static_cast<double>(now_ns - t0_ns_) * 1e-9, at};
  }
  // Sample k went out: the next one is k + 1 (lockstep too: the node's progress).
  void taken(std::uint64_t k) { k_ = k + 1; }

  // When due() must run next: soon while no state is known, the next sample's time, and the
  // far future once the run's last sample is taken.
  std::int64_t next_tick(std::int64_t now_ns) const {
    if (!have_state_) return now_ns + 1000000LL;  // waiting for the plant's first state
    if (k_ > last_sample_) return std::numeric_limits<std::int64_t>::max();
    if (t0_ns_ == 0) return now_ns;
    return t0_ns_ + static_cast<std::int64_t>(k_) * period_ns_;
  }

  std::uint64_t misses() const { return misses_; }

 private:
  SensorModel model_;
  std::int64_t period_ns_;
  std::uint64_t last_sample_;
  bool have_state_{false};
  std::int64_t t0_ns_{0};
  std::uint64_t k_{0};
  std::uint64_t misses_{0};
};

}  // namespace ncs
