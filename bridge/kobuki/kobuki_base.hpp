// KobukiBase: the host side of one Kobuki serial link in one small object.
// SerialPort + PacketParser + Odometry. Single-threaded: call everything from one thread.
//
//   ncs::kobuki::KobukiBase base;
//   base.open("/dev/kobuki", std::chrono::seconds(2));   // throws if no feedback in time
//   for (;;) {
//     auto r = base.poll(std::chrono::milliseconds(20));  // read + parse + odometry
//     if (r.hangup) ...;                                  // serial line gone
//     if (r.hazard()) base.stop(); else base.command(v, 0.0);
//     double x = base.odometry().x();
//   }                                                     // destructor sends stop
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "bridge/kobuki/kobuki_protocol.hpp"
#include "bridge/kobuki/serial_port.hpp"

namespace ncs::kobuki {

class KobukiError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct KobukiCounters {
  std::uint64_t bytes_received = 0;
  std::uint64_t packets = 0;       // valid frames
  std::uint64_t core_sensors = 0;  // CoreSensors sub-payloads decoded
  std::uint64_t garbage_bytes = 0;
  std::uint64_t checksum_errors = 0;
  std::uint64_t length_errors = 0;
  std::uint64_t unknown_subpayloads = 0;
  std::uint64_t malformed_payloads = 0;
  std::uint64_t commands_sent = 0;
  std::uint64_t write_errors = 0;
  std::uint64_t hangups = 0;
};

struct PollResult {
  std::size_t packets = 0;            // CoreSensors packets processed by this call
  std::optional<CoreSensors> latest;  // newest CoreSensors of this call
  std::vector<CoreSensors> samples;   // every CoreSensors of this call, oldest first
  // OR of the flags over every CoreSensors of this call (a 20 ms bump is not missed).
  std::uint8_t bumper = 0, wheel_drop = 0, cliff = 0;
  bool hangup = false;  // serial line hung up during this call (port closed)
  std::string error;    // read error or hang-up text, empty if none
  bool hazard() const { return bumper != 0 || wheel_drop != 0 || cliff != 0; }
};

class KobukiBase {
 public:
  struct Options {
    double max_speed = kMaxSpeed;  // [m/s] command clamp
    double ticks_per_metre = kTicksPerMetre;
    double wheelbase = kWheelbase;
    unsigned baud = kBaudRate;
    std::chrono::milliseconds write_timeout{50};
  };

  KobukiBase();
  explicit KobukiBase(const Options& opt);
  ~KobukiBase();  // best-effort stop(), then close
  KobukiBase(const KobukiBase&) = delete;
  KobukiBase& operator=(const KobukiBase&) = delete;

  // Opens the serial line and waits up to `timeout` for the first valid CoreSensors packet.
  // Throws SerialError if the device cannot be opened, KobukiError (with byte/garbage/checksum
  // counts) if no valid feedback arrives in time; the port is closed again in that case.
  // Odometry keeps its pose across re-opens; the encoder baseline is re-taken.
  // The device is taken exclusively (flock + TIOCEXCL), or `inherited_fd` (an open descriptor of
  // `path` whose holder, ncs-bridge-guard, has the lock) is used instead of opening it.
  void open(const std::string& path, std::chrono::milliseconds timeout, int inherited_fd = -1);
  void close() noexcept;  // sends stop if possible, then closes
  bool is_open() const { return port_.is_open(); }
  bool hung_up() const { return port_.hung_up(); }

  // Waits up to `timeout` for bytes, then drains everything available, parses, updates odometry.
  // Returns as soon as at least one CoreSensors was processed (or timeout / hang-up).
  // Never throws; on a closed port returns immediately with hangup/error set.
  PollResult poll(std::chrono::milliseconds timeout);

  // Sends BaseControl (speed [m/s] clamped to max_speed, radius [m], 0 = straight).
  // Throws std::invalid_argument on NaN, SerialError on write failure / hang-up.
  void command(double speed_mps, double radius_m = 0.0);
  void command_raw(const BaseControl& c);  // same, wire units
  // Sends BaseControl(0, 0). Never throws; false if it could not be written.
  bool stop() noexcept;

  const Odometry& odometry() const { return odom_; }
  Odometry& odometry() { return odom_; }
  const std::optional<CoreSensors>& latest() const { return latest_; }
  const std::optional<Inertia>& inertia() const { return inertia_; }
  std::optional<BaseControl> last_command() const { return last_cmd_; }
  KobukiCounters counters() const;
  // Time since the last valid CoreSensors; duration::max() if none since open().
  std::chrono::steady_clock::duration last_feedback_age() const;
  const std::string& path() const { return port_.path(); }

 private:
  void process(const std::uint8_t* data, std::size_t n, PollResult& r);
  Options opt_;
  SerialPort port_;
  PacketParser parser_{Direction::Feedback};
  Odometry odom_;
  std::optional<CoreSensors> latest_;
  std::optional<Inertia> inertia_;
  std::optional<BaseControl> last_cmd_;
  std::optional<std::chrono::steady_clock::time_point> last_feedback_;
  std::uint64_t core_sensors_ = 0, commands_sent_ = 0, write_errors_ = 0, hangups_ = 0;
  std::vector<Packet> scratch_;
};

}  // namespace ncs::kobuki
