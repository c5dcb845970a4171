#include "common/realtime_setup.hpp"

#include <malloc.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace ncs {
namespace {

// Touches `bytes` of stack below the caller's frame so that its pages are mapped (and locked).
[[gnu::noinline]] void prefault_stack(std::size_t bytes) {
  volatile char* p = static_cast<volatile char*>(alloca(bytes));
  for (std::size_t i = 0; i < bytes; i += 4096) p[i] = 0;
}

// Grows the heap by `bytes` and keeps it: later allocations on the control path find mapped,
// locked pages instead of faulting (the heap is never trimmed nor served by mmap).
void prefault_heap(std::size_t bytes) {
  mallopt(M_TRIM_THRESHOLD, -1);
  mallopt(M_MMAP_MAX, 0);
  auto* p = static_cast<char*>(std::malloc(bytes));
  if (!p) return;
  for (std::size_t i = 0; i < bytes; i += 4096) p[i] = 0;
  std::free(p);
}

}  // namespace

bool fifo_permitted(int priority) {
  if (geteuid() == 0) return true;
  rlimit r{};
  return getrlimit(RLIMIT_RTPRIO, &r) == 0 &&
         (r.rlim_cur == RLIM_INFINITY || r.rlim_cur >= static_cast<rlim_t>(priority));
}

bool memory_lock_permitted() {
  if (geteuid() == 0) return true;
  rlimit r{};
  return getrlimit(RLIMIT_MEMLOCK, &r) == 0 && r.rlim_cur == RLIM_INFINITY;
}

RealtimeSetup apply_realtime_setup(int priority, bool lock_memory, const std::vector<int>& cpus) {
  RealtimeSetup s;
  const auto note = [&s](const std::string& n) { s.notes += (s.notes.empty() ? "" : "; ") + n; };
  if (!cpus.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    for (const int c : cpus) CPU_SET(c, &set);
    if (sched_setaffinity(0, sizeof(set), &set) == 0)
      s.cpus = cpus;
    else
      note(std::string("clock.cpus refused (") + std::strerror(errno) + ")");
  }
  if (lock_memory) {
    // With a memlock limit, MCL_FUTURE would make later allocations fail once over it: only
    // where everything may be locked.
    if (!memory_lock_permitted()) {
      note("clock.lock_memory needs root or an unlimited memlock limit (ulimit -l unlimited)");
    } else if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      s.locked = true;
      prefault_stack(512 * 1024);
      prefault_heap(8u << 20);
    } else {
      note(std::string("mlockall refused (") + std::strerror(errno) + ")");
    }
  }
  if (priority > 0) {
    sched_param sp{};
    sp.sched_priority = priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0)
      s.priority = priority;
    else
      note("SCHED_FIFO " + std::to_string(priority) + " refused (" + std::strerror(errno) +
           "): run as root, or grant CAP_SYS_NICE or an rtprio limit");
  }
  return s;
}

std::string RealtimeSetup::describe() const {
  std::string d = priority > 0 ? "SCHED_FIFO " + std::to_string(priority) : std::string("normal scheduling");
  d += locked ? ", memory locked" : ", memory not locked";
  if (!cpus.empty()) {
    d += ", CPUs ";
    for (std::size_t i = 0; i < cpus.size(); ++i) d += (i ? "," : "") + std::to_string(cpus[i]);
  }
  return d;
}

bool set_thread_fifo(pthread_t thread, int priority) {
  sched_param sp{};
  sp.sched_priority = priority;
  const int rc = pthread_setschedparam(thread, SCHED_FIFO, &sp);
  if (rc != 0) errno = rc;
  return rc == 0;
}

void set_thread_normal(int nice) {
  sched_param sp{};
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
  setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), nice);
}

}  // namespace ncs
