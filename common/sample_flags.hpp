// The flags of a sample (a channel's delivery, the actuator's applied input): copies of the FLAG_*
// constants of idl/ncs.idl, for the code that includes no generated header (the units, ncs-sim);
// common/dds_record_tap.cpp static_asserts that they are equal.
#pragma once

#include <cstdint>

namespace ncs {

constexpr std::uint32_t kFlagTransmitted = 1, kFlagDropped = 2, kFlagHeld = 4, kFlagSaturated = 8, kFlagTimeout = 16;

}  // namespace ncs
