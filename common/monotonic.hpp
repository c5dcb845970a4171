// The one clock of the emulator's timestamps: CLOCK_MONOTONIC in nanoseconds (every stamp of a
// sample, the bridge's watchdog and the middleware layer's dds::monotonic_ns are this clock).
#pragma once

#include <time.h>

#include <cstdint>

namespace ncs {

inline std::int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

}  // namespace ncs
