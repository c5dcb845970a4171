// Timing fidelity of one unit in real time (docs/TOPICS.md, "Timing"): a sample is late when it is
// published (or acted on) more than clock.timing_tolerance after its intended time; the count is
// the unit's deadline misses, the same figure in heartbeats, the live view and summary.json.
#pragma once

#include <atomic>
#include <cmath>
#include <cstdint>

#include "common/clock_config.hpp"

namespace ncs {

class LatenessCount {
 public:
  explicit LatenessCount(const ClockConfig& c)
      : on_(c.mode == ClockMode::Realtime),
        tolerance_ns_(static_cast<std::int64_t>(std::llround(c.timing_tolerance * 1e9))) {}
  // A sample intended at intended_ns (0: no intended time, lockstep or an external unit's) acted on at now_ns.
  void add(std::int64_t intended_ns, std::int64_t now_ns) {
    if (on_ && intended_ns > 0 && now_ns - intended_ns > tolerance_ns_) late_.fetch_add(1, std::memory_order_relaxed);
  }
  std::uint64_t late() const { return late_.load(std::memory_order_relaxed); }
  std::int64_t tolerance_ns() const { return tolerance_ns_; }

 private:
  bool on_;
  std::int64_t tolerance_ns_;
  std::atomic<std::uint64_t> late_{0};
};

}  // namespace ncs
