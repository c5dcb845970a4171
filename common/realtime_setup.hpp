// The real-time setup of a process (what ros2-realtime and realtime_tools recommend): SCHED_FIFO
// for every thread on the control path (set before the middleware creates its threads, which
// inherit it), memory locked and pre-faulted (mlockall, stack and heap touched, the heap never
// trimmed), optional CPU pinning. What is not permitted is skipped and said (`notes`), never fatal.
#pragma once

#include <pthread.h>

#include <string>
#include <vector>

namespace ncs {

struct RealtimeSetup {
  int priority{0};        // SCHED_FIFO priority in effect (0: normal scheduling)
  bool locked{false};     // mlockall in effect
  std::vector<int> cpus;  // affinity in effect (empty: all CPUs)
  std::string notes;      // what was asked for and refused, and why ("" when everything took)
  std::string describe() const;
};

// Applies what is asked for (priority 0: none; lock_memory; cpus empty: no pinning) to the calling
// process's current thread, so that threads created afterwards inherit it.
RealtimeSetup apply_realtime_setup(int priority, bool lock_memory, const std::vector<int>& cpus);

// One thread (e.g. the bridge's serial thread) at SCHED_FIFO `priority`; false (errno kept) when refused.
bool set_thread_fifo(pthread_t thread, int priority);
// One thread back to normal scheduling with a nice value (e.g. a file writer below the loop).
void set_thread_normal(int nice);

// Whether SCHED_FIFO `priority` would be granted to this process (root, or an rtprio limit).
bool fifo_permitted(int priority);
// Whether mlockall of everything is permitted (root / CAP_IPC_LOCK, or an unlimited memlock limit).
bool memory_lock_permitted();

}  // namespace ncs
