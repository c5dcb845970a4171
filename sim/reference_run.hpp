// The in-process reference run (the oracle of lockstep emulation).
#pragma once

#include "common/records.hpp"
#include "common/scenario.hpp"

namespace ncs {
// Runs every loop for clock.duration with the lockstep sequence of the emulator:
// state k -> sensor -> uplink (Q1, network) -> controller -> downlink (Q2, network) -> actuator -> plant.
RunRecord reference_run(const Scenario& s);
LoopRecord reference_loop(const Scenario& s, const LoopConfig& loop);
}  // namespace ncs
