// The roles of Fig. 1's chain, in the order a sample passes them: the one list of them (the
// scenario's external units, the plant's peers, the identities of a secured run, ncs-check's
// process plan and, through its JSON, the launcher all take it from here).
#pragma once

#include <array>

namespace ncs {

// The units between the plant (or the bridge) and itself: one process each per loop (layout
// per-loop) or for every loop (per-role).
inline constexpr std::array<const char*, 5> kMiddleRoles = {"sensor", "uplink", "controller", "downlink", "actuator"};

}  // namespace ncs
