// Helpers shared by the Kobuki tests (tests/unit/test_kobuki_sim.cpp and test_bridge_unit.cpp, in process, and
// tests/integration/test_kobuki_sim_process.cpp, against the executable).
#pragma once

#include <chrono>
#include <optional>
#include <thread>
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

// Polls pred every 5 ms until it holds or the deadline passes; its last answer.
template <class Pred>
bool wait_until(Pred pred, std::chrono::milliseconds deadline = std::chrono::milliseconds(3000)) {
  const auto end = std::chrono::steady_clock::now() + deadline;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return pred();
}

}  // namespace ncs::kobuki::testing
