// Helpers shared by the Kobuki tests (tests/unit/test_kobuki_sim.cpp, in process, and
// tests/integration/test_kobuki_sim_process.cpp, against the executable).
#pragma once

#include <chrono>
#include <optional>
#include <vector>

#include "bridge/kobuki/kobuki_base.hpp"
#include "bridge/kobuki/kobuki_protocol.hpp"

namespace ncs::kobuki::testing {

// Polls until `n` CoreSensors were collected or the deadline passes; optionally re-sends a
// command every poll, like the bridge's control loop.
inline std::vector<CoreSensors> collect(KobukiBase& b, std::size_t n,
                                        std::chrono::milliseconds deadline = std::chrono::milliseconds(5000),
                                        std::optional<double> speed = std::nullopt) {
  std::vector<CoreSensors> out;
  const auto end = std::chrono::steady_clock::now() + deadline;
  while (out.size() < n && std::chrono::steady_clock::now() < end) {
    PollResult r = b.poll(std::chrono::milliseconds(50));
    out.insert(out.end(), r.samples.begin(), r.samples.end());
    if (r.hangup) break;
    if (speed) b.command(*speed);
  }
  return out;
}

}  // namespace ncs::kobuki::testing
