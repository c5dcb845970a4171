// The plant of Fig. 1 as a unit without DDS: the integrator (Plant, plant_model.hpp) with the
// applied input held (zero-order hold) and the clock rules of both modes. Lockstep: one period
// T per input (the plant is the clock). Real time: fixed steps of clock.realtime_step up to the
// wall-clock time elapsed since the start, the latest input held; a state is due every
// T / state_rate_factor. ncs-plant (plant_node.cpp) and ncs-sim compose it.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "common/clock_config.hpp"
#include "plant/plant_model.hpp"

namespace ncs {

class PlantUnit {
 public:
  PlantUnit(const PlantConfig& plant, const ClockConfig& clock) : plant_(plant), clock_(clock) {}

  const Plant& plant() const { return plant_; }
  double u() const { return u_; }

  // Lockstep: input u (of the state just published) acts for one period.
  void step(double u) {
    u_ = u;
    plant_.advance(u_, clock_.period);
  }

  // Real time: integrate up to `elapsed` [s since the start] in fixed steps, the input held.
  // Times compare within 1 ns (the wall clock's resolution): the integrator's time is a sum of
  // steps whose rounding grows with the run (about 1e-11 s after 20 s of 1 ms steps), and a
  // tighter margin left a step undone at a state's instant, the state then a step late.
  void catch_up(double elapsed) {
    const double h = clock_.realtime_step;
    while (plant_.t() + h <= elapsed + kTimeEps) plant_.advance(u_, h);
  }
  // Real time: an input arriving at `elapsed`: the previous one acted until then.
  void input(double u, double elapsed) {
    catch_up(elapsed);
    u_ = u;
  }
  // Real time: the input held from now on, without integrating (before the start, after the end).
  void hold(double u) { u_ = u; }
  // Real time: the time [s] at which state k is due, within the run.
  double publish_time(std::uint64_t k) const {
    return std::min(static_cast<double>(k) * clock_.period / clock_.state_rate_factor, clock_.duration);
  }
  // Real time: state k is due (the integration reached its time).
  bool state_due(std::uint64_t k) const {
    return plant_.t() + kTimeEps >= static_cast<double>(k) * clock_.period / clock_.state_rate_factor;
  }

  // The time stamped on state k: k T in lockstep, the integrator's time in real time.
  double state_time(std::uint64_t k) const {
    return clock_.mode == ClockMode::Lockstep ? static_cast<double>(k) * clock_.period : plant_.t();
  }

 private:
  static constexpr double kTimeEps = 1e-9;  // [s]
  Plant plant_;
  ClockConfig clock_;
  double u_{0.0};
};

}  // namespace ncs
