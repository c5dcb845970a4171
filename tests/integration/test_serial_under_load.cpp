// The serial port's reads never wait for the kernel's tty worker (bridge/kobuki/serial_port.hpp).
// On Linux, poll() or read() on a tty whose line discipline holds no byte waits, uninterruptibly
// and without a timeout, for the worker that moves received bytes into it (tty_buffer_flush_work).
// That worker runs at normal scheduling; on a busy machine the bridge's SCHED_FIFO serial thread
// waited for it for 150 ms and more, and its guard took it for hung.
//
// Here the machine is made that busy on purpose: one SCHED_FIFO 50 busy thread per CPU (the worker,
// SCHED_OTHER, gets no CPU while they run), this thread at SCHED_FIFO 60 writes bytes to a
// pseudo-terminal's master (their worker is queued) and reads the slave through SerialPort with a
// 5 ms timeout: it must come back within its timeout, not when the hogs end. The negative control,
// in the same starvation: a plain poll() on the same line waits until the hogs end. Needs root
// (SCHED_FIFO), as CI has; a test that cannot set it up fails.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <stdlib.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "bridge/kobuki/serial_port.hpp"

using namespace ncs::kobuki;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

bool set_fifo(pthread_t t, int prio) {
  sched_param sp{};
  sp.sched_priority = prio;
  return pthread_setschedparam(t, SCHED_FIFO, &sp) == 0;
}

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// One SCHED_FIFO 50 busy loop per CPU until `until`.
class Hogs {
 public:
  explicit Hogs(Clock::time_point until) {
    const unsigned n = std::thread::hardware_concurrency();
    for (unsigned cpu = 0; cpu < n; ++cpu) {
      threads_.emplace_back([this, until] {
        started_++;
        while (Clock::now() < until) {
        }
      });
      cpu_set_t set;
      CPU_ZERO(&set);
      CPU_SET(cpu, &set);
      ok_ = ok_ && pthread_setaffinity_np(threads_.back().native_handle(), sizeof set, &set) == 0 &&
            set_fifo(threads_.back().native_handle(), 50);
    }
    // Asleep, not spinning: a SCHED_FIFO caller spinning on a hog's CPU would never let it start.
    while (started_.load() < static_cast<int>(threads_.size())) std::this_thread::sleep_for(1ms);
  }
  ~Hogs() {
    for (auto& t : threads_) t.join();
  }
  bool ok() const { return ok_; }

 private:
  std::vector<std::thread> threads_;
  std::atomic<int> started_{0};
  bool ok_ = true;
};

long rt_period_us() {
  std::FILE* f = std::fopen("/proc/sys/kernel/sched_rt_period_us", "r");
  long us = 1000000;
  if (f) {
    if (std::fscanf(f, "%ld", &us) != 1) us = 1000000;
    std::fclose(f);
  }
  return us;
}

}  // namespace

TEST(SerialUnderLoad, ReadsNeverWaitForTheTtyWorker) {
  ASSERT_EQ(geteuid(), 0u) << "this test runs SCHED_FIFO threads and needs root (CI runs as root)";
  ASSERT_GE(std::thread::hardware_concurrency(), 2u);
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  const std::string slave = ptsname(master);
  SerialPort port;
  port.open(slave, 115200, false);
  ASSERT_TRUE(set_fifo(pthread_self(), 60));

  const std::uint8_t bytes[20] = {0xAA, 0x55, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18};
  std::vector<std::uint8_t> got;
  // Up to three rounds: the control needs the starvation to hold, and the kernel's real-time
  // throttling (normal threads get 5 % of each sched_rt_period_us, 1 s) lets the worker run early
  // when real-time threads used that period already: a round after the first waits one period.
  bool control_waited = false;
  for (int round = 0; round < 3 && !control_waited; ++round) {
    if (round > 0) std::this_thread::sleep_for(std::chrono::microseconds(rt_period_us()));
    double read_ms = 0, write_ms = 0, poll_ms = 0;
    ReadResult first;
    {
      Hogs hogs(Clock::now() + 250ms);
      ASSERT_TRUE(hogs.ok()) << "cannot pin and raise the hogs";
      ASSERT_EQ(::write(master, bytes, sizeof bytes), static_cast<ssize_t>(sizeof bytes));  // queues the worker
      std::uint8_t buf[64];
      auto t0 = Clock::now();
      first = port.read(buf, sizeof buf, 5ms);
      read_ms = ms_since(t0);
      if (first) got.insert(got.end(), buf, buf + first.n);
      // A command to the base under the same starvation (the write path queues the worker too).
      t0 = Clock::now();
      port.write_all(bytes, sizeof bytes, 20ms);
      write_ms = ms_since(t0);
      // The negative control: poll(), as the port did before, under the same starvation.
      pollfd pfd{port.fd(), POLLIN, 0};
      t0 = Clock::now();
      (void)::poll(&pfd, 1, 5);
      poll_ms = ms_since(t0);
    }
    std::printf(
        "  round %d under the hogs: SerialPort::read(5 ms) took %.1f ms (%s), write_all %.1f ms; poll(5 ms) took "
        "%.1f ms\n",
        round + 1, read_ms, first ? "data" : "timeout", write_ms, poll_ms);
    EXPECT_LT(read_ms, 100.0) << "the read waited for the tty worker";
    EXPECT_LT(write_ms, 100.0) << "the write waited for the tty worker";
    control_waited = poll_ms > 100.0;
    // Every byte of the round, in order, once the worker ran.
    const auto end = Clock::now() + 5s;
    while (got.size() < sizeof bytes && Clock::now() < end) {
      std::uint8_t buf[64];
      const ReadResult r = port.read(buf, sizeof buf, 50ms);
      ASSERT_NE(r.status, ReadResult::Status::HangUp) << r.message;
      if (r) got.insert(got.end(), buf, buf + r.n);
    }
    EXPECT_EQ(got, std::vector<std::uint8_t>(bytes, bytes + sizeof bytes));
    got.clear();
  }
  sched_param normal{};
  pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
  EXPECT_TRUE(control_waited) << "negative control: in no round did poll() wait for the starved tty worker, so "
                                 "this test does not show that the port avoids that wait";
  ::close(master);
}
