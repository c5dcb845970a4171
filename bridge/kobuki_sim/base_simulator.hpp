// Kobuki base simulator: the *base* side of the serial protocol on a pseudo-terminal.
//
// DriveModel is the pure wheel model (testable without I/O): BaseControl -> wheel speeds as the
// firmware does (inverse of kobuki_core DiffDrive::velocityCommands), per-wheel acceleration
// limit, first-order motor lag, encoder ticks with 16-bit wrap.
//
// BaseSimulator owns a pty pair; clients open the slave (path via slave_path(), or a symlink made
// with SimConfig::link_path) exactly like a real /dev/kobuki. It parses commands (counting bad
// ones), streams CoreSensors + Inertia + Current every 1/feedback_hz s (plus an unknown
// sub-payload every `unknown_every` packets), logs every BaseControl to a CSV, and accepts fault
// injections as text lines (control(), or a FIFO at SimConfig::control_path). See
// bridge/README.md for the line syntax.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <fstream>
#include <functional>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>

#include "bridge/kobuki/kobuki_protocol.hpp"

namespace ncs::kobuki {

struct DriveConfig {
  double wheelbase = kWheelbase;  // [m]
  double ticks_per_metre = kTicksPerMetre;
  double max_speed = kMaxSpeed;  // [m/s] per wheel; both wheels scaled together
  double accel = 0.5;            // [m/s^2] wheel reference rate limit, 0 = none
                                 // (kobuki_core AccelerationLimiter default 0.5)
  double tau = 0.05;             // [s] first-order motor lag, 0 = none
  std::uint16_t initial_left = 0;
  std::uint16_t initial_right = 0;
  void validate() const;  // throws std::invalid_argument naming the field
};

class DriveModel {
 public:
  explicit DriveModel(const DriveConfig& cfg = DriveConfig{});
  void set_command(const BaseControl& c);
  void set_target(double left, double right);  // wheel speeds [m/s], clamped as a pair
  void step(double dt);                        // advances by dt seconds (sub-stepped at 1 ms)
  void set_encoders(std::uint16_t left, std::uint16_t right);

  std::uint16_t left_encoder() const;
  std::uint16_t right_encoder() const;
  double left_speed() const { return vl_; }
  double right_speed() const { return vr_; }
  double target_left() const { return tl_; }
  double target_right() const { return tr_; }
  double heading() const { return heading_; }  // [rad], unwrapped
  double yaw_rate() const { return (vr_ - vl_) / cfg_.wheelbase; }
  double left_distance() const { return sl_; }  // [m] travelled since start
  double right_distance() const { return sr_; }
  const DriveConfig& config() const { return cfg_; }

 private:
  DriveConfig cfg_;
  double tl_ = 0, tr_ = 0;  // targets
  double rl_ = 0, rr_ = 0;  // rate-limited references
  double vl_ = 0, vr_ = 0;  // actual wheel speeds
  double sl_ = 0, sr_ = 0;  // distances
  double heading_ = 0;
  std::int64_t off_l_ = 0, off_r_ = 0;  // encoder offsets (initial value / set_encoders)
};

struct SimConfig {
  DriveConfig drive;
  double feedback_hz = kFeedbackRateHz;
  unsigned unknown_every = 7;  // add an unknown sub-payload every N packets, 0 = never
  std::string link_path;       // symlink -> slave, replaced if it is a symlink, removed at exit
  std::string control_path;    // FIFO for control lines, created if missing, removed at exit
  std::string log_path;        // CSV of received BaseControl: mono_ns,speed_mm_s,radius_mm
  double cmd_timeout = 0.0;    // [s] stop wheels if no BaseControl for this long, 0 = never
  std::uint32_t seed = 12345;
  std::uint8_t battery = 165;                          // [0.1 V]
  std::function<void(const std::string&)> on_new_pty;  // called with the slave path (loop thread)
  void validate() const;
};

struct SimStats {
  std::uint64_t commands = 0;        // valid BaseControl received
  std::uint64_t other_commands = 0;  // valid packets with other known command ids
  std::uint64_t bad_commands = 0;    // checksum + length errors + malformed + bad BaseControl length
  std::uint64_t rx_checksum_errors = 0;
  std::uint64_t rx_garbage_bytes = 0;
  std::uint64_t rx_unknown_subpayloads = 0;
  std::uint64_t feedback_sent = 0;
  std::uint64_t feedback_dropped = 0;    // by "drop N"
  std::uint64_t feedback_corrupted = 0;  // by "corrupt N"
  std::uint64_t feedback_unsent = 0;     // no client / output buffer full
  std::uint64_t garbage_sent = 0;        // bytes, by "garbage N"
  std::uint64_t connects = 0;            // client opened the slave
  std::uint64_t disconnects = 0;         // "disconnect" executed
  bool client_connected = false;
  bool pty_open = false;
  std::optional<BaseControl> last_command;
  std::uint16_t timestamp_ms = 0;
  std::uint16_t left_encoder = 0, right_encoder = 0;
  double left_speed = 0, right_speed = 0;
};

class BaseSimulator {
 public:
  explicit BaseSimulator(SimConfig cfg);
  ~BaseSimulator();  // stops the thread, closes the pty, removes link and FIFO
  BaseSimulator(const BaseSimulator&) = delete;
  BaseSimulator& operator=(const BaseSimulator&) = delete;

  // Creates the pty (slave set to raw 115200 8N1), the symlink, the FIFO and the CSV log.
  // Throws std::runtime_error with path and errno text on failure.
  void open();
  void run();           // blocking main loop until request_stop()/"quit"
  void start();         // open() if not yet, then run() on a background thread
  void request_stop();  // thread-safe and async-signal-safe
  void join();
  bool stopped() const { return stop_.load(); }

  std::string slave_path() const;
  // Executes one control line (see README). Thread-safe. Returns "ok" or "error: <why>".
  std::string control(const std::string& line);
  SimStats stats() const;

 private:
  struct Faults {
    std::uint64_t garbage = 0, corrupt = 0, drop = 0;
    std::chrono::steady_clock::time_point bump_until{}, wheeldrop_until{}, cliff_until{};
    bool silent = false;
    std::chrono::steady_clock::time_point silent_until{};  // epoch() = until "resume"
    bool disconnect = false, reconnect = false;
    std::optional<std::pair<std::uint16_t, std::uint16_t>> set_encoders;
  };
  void open_pty();
  void close_pty();
  void tick(std::chrono::steady_clock::time_point now, double dt);
  // One feedback packet's sub-payloads at `now` (under mu_): core sensors, inertia, currents, the
  // version answer once asked, an unknown id now and then (cfg_.unknown_every).
  std::vector<SubPayload> feedback(std::chrono::steady_clock::time_point now, std::uint16_t stamp);
  void send_garbage();  // the garbage fault's bytes (under mu_)
  void handle_rx();
  void watch_master();
  void handle_control_fifo();
  void check_connection();
  bool write_master(const Bytes& b);
  bool flush_pending();
  void cleanup();

  SimConfig cfg_;
  mutable std::mutex mu_;  // guards model_, faults_, stats_, slave_
  DriveModel model_;
  Faults faults_;
  SimStats stats_;
  std::string slave_;
  PacketParser rx_{Direction::Command};
  std::mt19937 rng_;
  std::ofstream log_;
  int master_ = -1;
  // The run thread's epoll: the wake pipe and the control FIFO (level-triggered), the master
  // (edge-triggered). poll() on a pty master whose line discipline holds no byte waits for the
  // kernel's tty worker (bridge/kobuki/serial_port.hpp): the base's feedback must not wait for it.
  int ep_ = -1, ep_master_ = -1;
  bool hup_hint_ = false;  // epoll saw a hang-up on the master: check_connection() polls it
  int fifo_rd_ = -1, fifo_wr_ = -1;
  bool fifo_created_ = false, link_created_ = false;
  int wake_[2] = {-1, -1};
  bool opened_ = false;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::string fifo_buf_;
  std::uint64_t tick_count_ = 0;
  double sim_ms_ = 0.0;
  bool version_requested_ = false;
  std::uint64_t bad_base_len_ = 0;
  Bytes pending_out_;  // unwritten tail of the last packet (slow reader)
  std::chrono::steady_clock::time_point last_cmd_time_{};
};

}  // namespace ncs::kobuki
