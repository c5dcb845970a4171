// The base side of ncs-bridge without DDS (bridge/README.md, "The bridge process"): the serial
// line to the QBot 2e's Kobuki base and the one thread that uses it once the run is set up. It
// reads feedback, updates the odometry, runs the watchdog and the limits (base_safety.hpp), sends
// one BaseControl per feedback packet, beats to ncs-bridge-guard and stops the base on any hazard,
// serial error, feedback silence, a halt or the process's stop. The node (bridge_node.cpp) gives
// it the virtual velocity to command, the fresh inputs and the run's start and end, through
// atomics: the serial thread never takes a lock of the node and never waits for the middleware.
// What the base did (the rows of base.csv) goes through a lock-free ring: the node's writer thread
// takes them (take_base_rows), never the serial thread.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>

#include "bridge/base_safety.hpp"
#include "bridge/bridge_config.hpp"
#include "bridge/kobuki/kobuki_base.hpp"

namespace ncs {

class BridgeUnit {
 public:
  using Halt = std::function<void(const std::string&)>;  // the run must fail: why (from any thread)
  // Opens bridge.device (or device_fd, the guard's open descriptor of it) and stops the base.
  // x_offset: x1 at the start (plant.x0). guard_fd: the guard's socket (-1: no guard). Throws
  // std::runtime_error naming bridge.device and bridge.connect_timeout when the base cannot be
  // opened, does not answer or cannot be stopped.
  BridgeUnit(const BridgeConfig& cfg, std::string loop, double x_offset, int device_fd, int guard_fd, Halt halt);
  ~BridgeUnit();  // stops its threads, then the base
  BridgeUnit(const BridgeUnit&) = delete;
  BridgeUnit& operator=(const BridgeUnit&) = delete;

  // One row per feedback packet once started (call before run()): "t,mono_ns,speed_cmd,speed_meas,battery".
  void record_base_rows() { record_ = true; }
  // The rows recorded since the last call, formatted (one consumer thread at a time); dropped: the
  // rows lost because the ring was full since the last call (the consumer 10 s late).
  std::string take_base_rows(std::uint64_t* dropped);
  // Starts the serial thread: SCHED_FIFO `fifo` when > 0 and the process runs SCHED_FIFO. stop:
  // the process's stop flag (the base is stopped at once when it is set).
  void run(int fifo, const std::atomic<bool>& stop);

  // The run starts at t0_ns: the pose now is the frame of the positions from here on.
  void start(std::int64_t t0_ns);
  void target(double v) { target_v_ = v; }                      // the virtual velocity to command
  void fresh(std::int64_t now_ns) { last_fresh_ns_ = now_ns; }  // a fresh input arrived (the watchdog)
  void end() { done_ = true; }                                  // the run is over: zero from now on
  void halt() { halted_ = true; }                               // stop the base at once
  bool halted() const { return halted_; }

  // The pose in the frame at the start: x = x0 + the displacement along the heading at the start,
  // y across it, heading relative to it; x0 before the start.
  Eigen::Vector3d relative_pose() const;
  double position() const { return relative_pose()(0); }

  // Stops the serial thread and the base. True when the final stop command was sent.
  bool finish();
  std::string counters_text() const;
  std::uint64_t watchdog_trips() const { return watchdog_.trips(); }
  std::uint64_t speed_limited() const { return limiter_.speed_limited(); }
  std::uint64_t accel_limited() const { return limiter_.accel_limited(); }

 private:
  void store_pose();
  Eigen::Vector3d load_pose() const;
  void record_base(std::int64_t now, double cmd);
  bool beat_guard(std::int64_t now);
  bool stale(std::int64_t now);
  double command_for_packet(std::int64_t now);
  bool serial_step();
  void report_line_errors(std::int64_t now);
  bool fail(const std::string& why);
  void serial_loop(int fifo, const std::atomic<bool>& stop);
  void stop_serial();

  const BridgeConfig cfg_;
  const std::string loop_;
  const double x_offset_;
  const int guard_fd_;
  Halt halt_;
  kobuki::KobukiBase base_;  // the serial thread's once it runs (before: the constructor; after: finish)

  // Handed between the threads without a lock.
  std::atomic<std::int64_t> last_fresh_ns_{0};
  std::atomic<double> target_v_{0.0};
  std::atomic<bool> started_{false};
  std::atomic<bool> done_{false};
  std::atomic<bool> halted_{false};
  std::atomic<bool> quit_{false};
  std::int64_t t0_ns_{0};
  Eigen::Vector3d pose0_{Eigen::Vector3d::Zero()};  // raw pose at start(), written before started_
  std::atomic<std::uint32_t> pose_seq_{0};
  std::atomic<double> pose_x_{0.0}, pose_y_{0.0}, pose_h_{0.0};  // odometry, frame of open()

  // Serial thread only (their counters are atomics, read by other threads).
  SpeedLimiter limiter_;
  InputWatchdog watchdog_;
  FeedbackWatch feedback_;
  std::int64_t last_guard_beat_ns_{0};
  std::int64_t last_report_ns_{0};
  kobuki::KobukiCounters reported_{};
  std::thread serial_;

  // The base's rows: the serial thread fills slot head of a single-producer ring, the consumer reads up to head.
  bool record_{false};
  struct BaseRow {
    std::int64_t t_ns, mono_ns;
    double cmd, speed, battery;
  };
  std::array<BaseRow, 512> base_ring_{};
  std::atomic<std::uint64_t> base_head_{0}, base_tail_{0}, base_dropped_{0};
  bool have_last_fb_{false};  // serial thread: the previous packet, for the measured speed
  std::uint16_t last_fb_ms_{0};
  double last_fb_x_{0.0}, last_fb_y_{0.0};
};

}  // namespace ncs
