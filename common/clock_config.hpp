// The run's clock (scenario field `clock`): lockstep or real time, the period, the length, and the
// real-time setup of the loop's processes. A config of its own, like the units' *_config.hpp: it
// knows nothing of the scenario that holds it, so a unit can take it without the scenario.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "common/config_archive.hpp"

namespace ncs {

enum class ClockMode { Lockstep, Realtime };

std::string to_string(ClockMode m);
// "lockstep", "realtime"; throws std::invalid_argument naming the field.
ClockMode parse_clock_mode(const std::string& s);

struct ClockConfig {
  // The last sample of the run, N = duration / period rounded (samples k = 0..N; per_period: a
  // rate of that many samples per period, the real-time plant's clock.state_rate_factor).
  std::uint64_t last_sample(double per_period = 1.0) const {
    return static_cast<std::uint64_t>(std::llround(duration / period * per_period));
  }
  ClockMode mode{ClockMode::Lockstep};
  double period{0.01};            // sample period T [s]
  double duration{10.0};          // simulated (lockstep) or wall (realtime) length [s]
  double step_timeout{5.0};       // lockstep: bounded wait for a peer [s]
  double startup_timeout{20.0};   // every process: wait for its peers to match [s]
  double realtime_step{1e-3};     // realtime plant: internal integration step [s]
  double state_rate_factor{1.0};  // realtime plant: publish state this many times per period
  int realtime_priority{0};       // SCHED_FIFO priority (1..99) of the loop's processes; 0: normal scheduling
                                  // (default: 50 in real time, 0 in lockstep)
  bool lock_memory{false};        // mlockall + pre-faulted stack and heap (default: true in real time)
  std::string cpus;               // CPU list the loop's processes are pinned to ("1", "0-1", "0,2"); "": no pinning
  bool anchoring{true};           // real time: deliveries at the sample's intended time (false: arrival + delay)
  double timing_tolerance{0.0};   // real time: lateness a sample may have [s] (default: period / 10)
  double delivery_lead{0.0};      // real time: a channel publishes this early, its consumer holds [s] (0: off;
                                  // default: 1 ms, at most half the period)

  // The CPUs of `cpus` (empty: no pinning); throws std::invalid_argument on a malformed list.
  static std::vector<int> parse_cpus(const std::string& list);

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(mode).doc("lockstep or realtime").text_as(parse_clock_mode, [](const ClockMode& m) {
      return to_string(m);
    }));
    a->Visit(NCS_NVP(period).doc("sample period T [s]").check([](const double& v) {
      return expect(v >= 1e-6 && v <= 10, "expected 1e-6 <= period <= 10 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(duration).doc("simulated (lockstep) or wall (realtime) length [s]").check([this](const double& v) {
      if (!(v > 0)) return "expected duration > 0 s, got " + config_number(v);
      return expect(v / period <= 1e8,
                    "expected at most 1e8 samples (duration / period), got " + config_number(v / period));
    }));
    a->Visit(NCS_NVP(step_timeout).doc("lockstep: bounded wait for a peer [s]").check([](const double& v) {
      return expect(v > 0 && v <= kConfigMaxTimeout, "expected 0 < step_timeout <= 3600 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(startup_timeout).doc("every process: wait for its peers to match [s]").check([](const double& v) {
      return expect(v > 0 && v <= kConfigMaxTimeout, "expected 0 < startup_timeout <= 3600 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(realtime_step)
                 .doc("realtime plant: internal integration step [s] (default: min(1 ms, period))")
                 .fallback([this] { return std::min(realtime_step, period); })
                 .check([this](const double& v) {
                   return expect(v >= 1e-6 && v <= period, "expected 1e-6 <= realtime_step <= period (" +
                                                               config_number(period) + " s), got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(state_rate_factor)
                 .doc("realtime plant: publish state this many times per period")
                 .check([](const double& v) {
                   return expect(v >= 1 && v <= 1000,
                                 "expected 1 <= state_rate_factor <= 1000, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(realtime_priority)
                 .doc("SCHED_FIFO priority 1..99 of the loop's processes (0: normal scheduling; default 50 in real "
                      "time, 0 in lockstep; refused without privileges: the run says so and goes on)")
                 .fallback([this] { return mode == ClockMode::Realtime ? 50 : 0; })
                 .check([](const int& v) {
                   return expect(v >= 0 && v <= 99, "expected 0 (off) or a SCHED_FIFO priority 1..99");
                 }));
    a->Visit(NCS_NVP(lock_memory)
                 .doc("lock the loop's processes in memory, stack and heap pre-faulted (mlockall; default true in real "
                      "time; needs root or an unlimited memlock limit, else the run says so and goes on)")
                 .fallback([this] { return mode == ClockMode::Realtime; }));
    a->Visit(NCS_NVP(cpus)
                 .doc("CPUs the loop's processes are pinned to, as taskset lists them (\"1\", \"0-1\", \"0,2\"); "
                      "\"\": no pinning")
                 .check([](const std::string& v) {
                   try {
                     parse_cpus(v);
                     return std::string();
                   } catch (const std::exception& e) {
                     return std::string("expected a CPU list such as \"1\", \"0-1\" or \"0,2\" (") + e.what() +
                            "), got '" + v + "'";
                   }
                 }));
    a->Visit(
        NCS_NVP(anchoring).doc("real time: each channel delivers a sample at its intended time (sensor stamp + "
                               "the delays on its path + the controller's computation), absorbing the emulator's "
                               "own hops; false: at arrival + delay (the hops add to the delay)"));
    a->Visit(
        NCS_NVP(timing_tolerance)
            .doc("real time: lateness a sample may have [s] before the run's timing is degraded (default: period / 10)")
            .fallback([this] { return 0.1 * period; })
            .check([this](const double& v) {
              return expect(v > 0 && v <= period, "expected 0 < timing_tolerance <= period (" + config_number(period) +
                                                      " s), got " + config_number(v));
            }));
    a->Visit(NCS_NVP(delivery_lead)
                 .doc("real time: each channel publishes a sample this much before its intended delivery (at most its "
                      "network.delay) and the consumer (controller, actuator) holds it until then, so the hop to the "
                      "consumer is absorbed too [s] (0: off; anchored runs, the emulator's own units only; default: "
                      "1 ms, at most half the period, so that the channels' publications fall between the grid's "
                      "instants, where the plant, the controller and the actuator wake)")
                 .fallback([this] { return std::min(0.001, 0.5 * period); })
                 .check([](const double& v) {
                   return expect(v >= 0 && v <= 1, "expected 0 <= delivery_lead <= 1 s, got " + config_number(v));
                 }));
  }
};

}  // namespace ncs
