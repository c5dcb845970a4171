// The sensor of Fig. 1 without DDS: measures (SensorModel: x plus seeded noise) and, in real
// time, its sampling instants: samples k = 0..N (N = duration / period, as in lockstep).
// Anchored to the plant (clock.anchoring, and states stamped with their intended time): the
// instants are the plant's own grid t0 + k T (t0 learned from the states' intended times), and
// sample k is the state whose integration time is the latest at or before k T, measured when it
// arrives: y_k = x(k T) as in lockstep (for an integer clock.state_rate_factor), the hop from
// the plant is then lateness the uplink's anchoring absorbs, not a hidden delay. A state that has
// not come a whole period after its instant is replaced by the latest one (the timer; a missed
// sampling deadline). Not anchored (or a plant that stamps no intended time): the sensor's own
// timer, t0 the first tick once a state is known, measuring the latest state, whose age is then
// anything up to a period plus the hop. ncs-sensor (sensor_node.cpp) and ncs-sim compose it.
#pragma once

#include <cmath>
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
      : model_(cfg), period_(period), period_ns_(static_cast<std::int64_t>(period * 1e9)), last_sample_(last_sample) {}

  Eigen::VectorXd measure(const Eigen::VectorXd& x) { return model_.measure(x); }

  // Real time: sample on the plant's grid (see above); the plant publishes state j at
  // t0 + ceil(min(j T / rate, duration)) (plant_unit.hpp's publish_time).
  void anchor_to_plant(double state_rate_factor, double duration) {
    anchored_ = true;
    rate_ = state_rate_factor;
    duration_ = duration;
  }

  // Real time: a state is known (the own timer starts at the next tick).
  void state_known() { have_state_ = true; }

  // Real time, anchored: state j, intended (published) at state_intended_ns, arrived. Returns
  // the instant k it completes, if any, not taken yet and within the run; the caller first takes
  // every instant before k still waiting (next() < k: their states did not come, measured from
  // the latest state before this one, each a missed sampling deadline: at()), then k from this
  // state, each followed by taken(k). Nothing when the plant stamps no intended time (the own
  // timer then).
  std::optional<std::uint64_t> state_arrived(std::uint64_t j, std::int64_t state_intended_ns) {
    if (!anchored_ || state_intended_ns <= 0) return std::nullopt;
    if (plant_t0_ns_ == 0)
      plant_t0_ns_ = state_intended_ns - ceil_ns(std::min(static_cast<double>(j) * period_ / rate_, duration_));
    have_state_ = true;
    // The instant k with j / rate <= k < (j + 1) / rate, if any (at most one: rate >= 1).
    const double sj = static_cast<double>(j) / rate_;
    const double kf = std::ceil(sj - 1e-9);
    if (kf >= static_cast<double>(j + 1) / rate_ - 1e-9) return std::nullopt;
    const auto k = static_cast<std::uint64_t>(kf);
    if (k < k_ || k > last_sample_) return std::nullopt;  // taken already (the timer), or past the end
    if (!sampled_) k_ = k;  // the run's samples start at the first instant a state completes
    return k;
  }
  // Anchored: whether state j may stand for the next instant (its time is not after it): the
  // latest such state is what a late or lost state's instant is measured from.
  bool before_next(std::uint64_t j) const { return static_cast<double>(j) / rate_ <= static_cast<double>(k_) + 1e-9; }
  // The next instant to take, and sample k on the plant's grid (anchored).
  std::uint64_t next() const { return k_; }
  SampleDue at(std::uint64_t k) const { return SampleDue{k, static_cast<double>(k) * period_s(), instant(k)}; }
  // Anchored: an instant taken from a state that was not its own (late or lost): a missed deadline.
  void stale() { misses_++; }

  // Real time, at now_ns: the sample due on the timer, if any (the caller measures the latest
  // state and then calls taken(k)). Anchored: a sample whose state is a whole period late.
  std::optional<SampleDue> due(std::int64_t now_ns) {
    if (!have_state_ || k_ > last_sample_) return std::nullopt;
    if (plant_t0_ns_ != 0) {
      if (!sampled_ || now_ns < instant(k_) + period_ns_) return std::nullopt;
      misses_++;
      return at(k_);
    }
    if (t0_ns_ == 0) t0_ns_ = now_ns;
    const std::int64_t at = t0_ns_ + static_cast<std::int64_t>(k_) * period_ns_;
    if (now_ns < at) return std::nullopt;
    if (now_ns - at > period_ns_) misses_++;  // a whole period late: the sampling deadline was missed
    return SampleDue{k_, static_cast<double>(now_ns - t0_ns_) * 1e-9, at};
  }
  bool on_plant_grid() const { return plant_t0_ns_ != 0; }
  // Sample k went out: the next one is k + 1 (lockstep too: the node's progress).
  void taken(std::uint64_t k) {
    k_ = k + 1;
    sampled_ = true;
  }

  // When due() must run next: soon while no state is known, the next sample's time, and the
  // far future once the run's last sample is taken.
  std::int64_t next_tick(std::int64_t now_ns) const {
    if (!have_state_) return now_ns + 1000000LL;  // waiting for the plant's first state
    if (k_ > last_sample_) return std::numeric_limits<std::int64_t>::max();
    if (plant_t0_ns_ != 0)  // the fallback (states come on their own)
      return sampled_ ? instant(k_) + period_ns_ : now_ns + period_ns_;
    if (t0_ns_ == 0) return now_ns;
    return t0_ns_ + static_cast<std::int64_t>(k_) * period_ns_;
  }

  std::uint64_t misses() const { return misses_; }

 private:
  double period_s() const { return period_; }
  static std::int64_t ceil_ns(double seconds) { return static_cast<std::int64_t>(std::ceil(seconds * 1e9)); }
  // Sampling instant k on the plant's grid (the plant's own rounding: state k's time for rate 1).
  std::int64_t instant(std::uint64_t k) const {
    return plant_t0_ns_ + ceil_ns(std::min(static_cast<double>(k) * period_s(), duration_));
  }

  SensorModel model_;
  double period_;
  std::int64_t period_ns_;
  std::uint64_t last_sample_;
  bool have_state_{false};
  std::int64_t t0_ns_{0};  // own timer's t0
  bool anchored_{false};
  double rate_{1.0};             // clock.state_rate_factor
  double duration_{0.0};         // clock.duration
  std::int64_t plant_t0_ns_{0};  // anchored: the plant's t0, once a stamped state came
  bool sampled_{false};          // a sample was taken
  std::uint64_t k_{0};
  std::uint64_t misses_{0};
};

}  // namespace ncs
