// Yujin Kobuki (Quanser QBot 2e base) serial protocol: packet framing, BaseControl command,
// CoreSensors feedback, incremental parser and wheel odometry. Pure code, no I/O.
//
// Wire format (kobuki_documentation doc/protocol.rst, kobuki_core src/driver/kobuki.cpp):
//   0xAA 0x55 | length | payload (length bytes) | checksum
//   payload  = sub-payloads, each: id (1 byte), data length N (1 byte), N data bytes
//   checksum = XOR of the length byte and every payload byte
//   multi-byte fields are little-endian; serial line 115200 8N1; feedback streamed every 20 ms.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace ncs::kobuki {

using Bytes = std::vector<std::uint8_t>;

// ---------------------------------------------------------------------------------------------
// Constants (kobuki_core src/driver/diff_drive.cpp, kobuki_driver "Kobuki Parameters" appendix)
// ---------------------------------------------------------------------------------------------
inline constexpr std::uint8_t kHeader0 = 0xAA;
inline constexpr std::uint8_t kHeader1 = 0x55;
inline constexpr unsigned kBaudRate = 115200;
inline constexpr double kFeedbackRateHz = 50.0;                       // one feedback packet every 20 ms
inline constexpr double kWheelRadius = 0.035;                         // [m]
inline constexpr double kWheelbase = 0.230;                           // [m] "bias", wheel to wheel
inline constexpr double kTickToRad = 0.002436916871363930187454;      // [rad/tick]
inline constexpr double kTicksPerMetre = 11724.41658029856624751591;  // 1/(kTickToRad*kWheelRadius)
inline constexpr double kTicksPerRevolution = 2578.33;                // 2*pi/kTickToRad (approx.)
inline constexpr double kMaxSpeed = 0.7;                              // [m/s] maximum translational speed
inline constexpr std::size_t kMinPacketLength = 3;                    // smallest legal length byte (doc)

// Command sub-payload identifiers (host -> base).
namespace cmd {
inline constexpr std::uint8_t kBaseControl = 1;
inline constexpr std::uint8_t kSound = 3;
inline constexpr std::uint8_t kSoundSequence = 4;
inline constexpr std::uint8_t kRequestExtra = 9;
inline constexpr std::uint8_t kGeneralPurposeOutput = 12;
inline constexpr std::uint8_t kSetControllerGain = 13;
inline constexpr std::uint8_t kGetControllerGain = 14;
}  // namespace cmd

// Feedback sub-payload identifiers (base -> host), kobuki_core packet_handler/payload_headers.hpp.
namespace fb {
inline constexpr std::uint8_t kCoreSensors = 1;
inline constexpr std::uint8_t kDockInfraRed = 3;
inline constexpr std::uint8_t kInertia = 4;
inline constexpr std::uint8_t kCliff = 5;
inline constexpr std::uint8_t kCurrent = 6;
inline constexpr std::uint8_t kHardware = 10;
inline constexpr std::uint8_t kFirmware = 11;
inline constexpr std::uint8_t kThreeAxisGyro = 13;
inline constexpr std::uint8_t kEeprom = 15;
inline constexpr std::uint8_t kGpInput = 16;
inline constexpr std::uint8_t kUniqueDeviceId = 19;
inline constexpr std::uint8_t kControllerInfo = 21;

inline constexpr std::uint8_t kCoreSensorsLength = 15;
inline constexpr std::uint8_t kInertiaLength = 7;
inline constexpr std::uint8_t kCurrentLength = 2;
}  // namespace fb

// Which side of the link a parser sits on; selects the set of known sub-payload ids.
enum class Direction { Feedback, Command };
bool is_known_id(Direction dir, std::uint8_t id);

// ---------------------------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------------------------
struct SubPayload {
  std::uint8_t id = 0;
  Bytes data;  // at most 255 bytes
};

// XOR of all bytes in [data, data+n).
std::uint8_t xor_checksum(const std::uint8_t* data, std::size_t n);

// Frame a raw payload: AA 55 len payload cs. Throws std::invalid_argument if payload > 255 bytes
// or shorter than kMinPacketLength.
Bytes frame_payload(const Bytes& payload);
// Frame sub-payloads into one packet. Throws std::invalid_argument on oversize data/payload.
Bytes encode_packet(const std::vector<SubPayload>& subs);

// BaseControl command: speed [mm/s] and radius [mm] (0 = straight, 1 = spin in place).
struct BaseControl {
  std::int16_t speed_mm_s = 0;
  std::int16_t radius_mm = 0;
  bool operator==(const BaseControl& o) const { return speed_mm_s == o.speed_mm_s && radius_mm == o.radius_mm; }
};

// SI -> wire units. speed is clamped to +-max_speed, then rounded to mm/s. radius: 0 (or +-inf)
// means straight; a non-zero radius that would round to 0 mm becomes +-1 mm (spin in place);
// |radius| beyond 32.767 m saturates at +-32767 mm. Throws std::invalid_argument on NaN or on
// max_speed <= 0.
BaseControl base_control_from_si(double speed_mps, double radius_m, double max_speed = kMaxSpeed);

// (v [m/s], w [rad/s]) -> (speed, radius) exactly as kobuki_core DiffDrive::velocityCommands
// does on the host side (straight if |w| < 1e-4, spin if |v| < 1e-4 or |R| <= 1 mm, else the
// outer-wheel speed with radius R = v/w), saturated to int16.
BaseControl base_control_from_twist(double v_mps, double w_radps, double wheelbase = kWheelbase);

Bytes encode_base_control(const BaseControl& c);
Bytes encode_base_control(std::int16_t speed_mm_s, std::int16_t radius_mm);

// Inverse of the above as the base firmware applies it: wheel surface speeds [m/s].
// radius 0: both = speed; |radius| <= 1: spin (right = +speed, left = -speed);
// radius > 1: right (outer) = speed, left = speed*(R-b/2)/(R+b/2);
// radius < -1: left (outer) = speed, right = speed*(R+b/2)/(R-b/2).
struct WheelSpeeds {
  double left = 0.0;
  double right = 0.0;
};
WheelSpeeds wheel_speeds(const BaseControl& c, double wheelbase = kWheelbase);

// ---------------------------------------------------------------------------------------------
// Feedback decoding
// ---------------------------------------------------------------------------------------------
struct CoreSensors {
  std::uint16_t timestamp_ms = 0;  // firmware ms clock, wraps at 65536
  std::uint8_t bumper = 0;         // 0x01 right, 0x02 centre, 0x04 left
  std::uint8_t wheel_drop = 0;     // 0x01 right, 0x02 left
  std::uint8_t cliff = 0;          // 0x01 right, 0x02 centre, 0x04 left
  std::uint16_t left_encoder = 0;  // accumulated ticks, wraps at 65536, increases forward
  std::uint16_t right_encoder = 0;
  std::int8_t left_pwm = 0;  // signed, negative = backwards
  std::int8_t right_pwm = 0;
  std::uint8_t buttons = 0;       // 0x01 B0, 0x02 B1, 0x04 B2
  std::uint8_t charger = 0;       // 0 discharging, 2/6 docking charged/charging, 18/22 adapter
  std::uint8_t battery = 0;       // [0.1 V]
  std::uint8_t over_current = 0;  // 0x01 left, 0x02 right

  double battery_volts() const { return battery * 0.1; }
  bool hazard() const { return bumper != 0 || wheel_drop != 0 || cliff != 0; }
  bool operator==(const CoreSensors& o) const;
};

inline constexpr std::uint8_t kBumperRight = 0x01, kBumperCentre = 0x02, kBumperLeft = 0x04;
inline constexpr std::uint8_t kWheelDropRight = 0x01, kWheelDropLeft = 0x02;
inline constexpr std::uint8_t kCliffRight = 0x01, kCliffCentre = 0x02, kCliffLeft = 0x04;

// Decodes the 15 data bytes of a CoreSensors sub-payload (without id/length).
std::optional<CoreSensors> decode_core_sensors(const std::uint8_t* data, std::size_t n);
SubPayload encode_core_sensors(const CoreSensors& s);

struct Inertia {
  std::int16_t angle_centideg = 0;   // heading, hundredths of a degree
  std::int16_t rate_centideg_s = 0;  // yaw rate, hundredths of a degree per second
};
std::optional<Inertia> decode_inertia(const std::uint8_t* data, std::size_t n);
SubPayload encode_inertia(const Inertia& i);

// ---------------------------------------------------------------------------------------------
// Incremental parser
// ---------------------------------------------------------------------------------------------
struct Packet {
  Bytes payload;                 // the checksummed payload as received
  std::vector<SubPayload> subs;  // well-formed sub-payloads, in order
  bool malformed = false;        // a sub-payload ran past the end of the payload
};

struct ParserStats {
  std::uint64_t bytes_in = 0;             // every byte fed
  std::uint64_t packets = 0;              // frames with a valid checksum
  std::uint64_t garbage_bytes = 0;        // bytes discarded while (re)synchronising
  std::uint64_t checksum_errors = 0;      // complete frames whose checksum did not match
  std::uint64_t length_errors = 0;        // frames with an impossible length byte (< 3)
  std::uint64_t unknown_subpayloads = 0;  // well-formed sub-payloads with an unknown id (skipped)
  std::uint64_t malformed_payloads = 0;   // valid checksum but sub-payloads overrun the payload
};

// Feed arbitrary chunks; complete packets come out. Never throws on input content, never reads
// out of bounds. On a checksum or length error only the first header byte is dropped and the
// scan restarts right after it, so a valid packet hidden behind a corrupt one is not lost.
// Invariant: bytes_in == bytes of delivered packets + garbage_bytes + buffered().
class PacketParser {
 public:
  explicit PacketParser(Direction dir = Direction::Feedback) : dir_(dir) {}

  // Appends bytes and extracts every complete packet into `out` (appended). Returns how many.
  std::size_t feed(const std::uint8_t* data, std::size_t n, std::vector<Packet>& out);
  std::vector<Packet> feed(const std::uint8_t* data, std::size_t n);
  std::vector<Packet> feed(const Bytes& b) { return feed(b.data(), b.size()); }

  const ParserStats& stats() const { return stats_; }
  std::size_t buffered() const { return buf_.size() - pos_; }
  // Drops any partial frame (counted as garbage); keeps statistics.
  void reset();

 private:
  void split(Packet& p);
  Direction dir_;
  Bytes buf_;
  std::size_t pos_ = 0;  // start of unconsumed data in buf_
  ParserStats stats_;
};

// Everything of interest in one feedback packet.
struct Feedback {
  std::optional<CoreSensors> core;
  std::optional<Inertia> inertia;
  std::size_t skipped = 0;  // sub-payloads not decoded here (known-but-unused or unknown)
};
// Decodes the sub-payloads of a feedback packet. A CoreSensors/Inertia with the wrong data length
// is ignored (left empty), like kobuki_core's fixPayload().
Feedback decode_feedback(const Packet& p);

// ---------------------------------------------------------------------------------------------
// Odometry
// ---------------------------------------------------------------------------------------------
// Signed difference now - before of two wrapping 16-bit counters (what kobuki_core
// DiffDrive::update does with (short)((curr - last) & 0xffff)).
std::int16_t tick_diff(std::uint16_t now, std::uint16_t before);

// Differential-drive dead reckoning from the two wheel encoders. The first sample only sets the
// baseline. Pose in the start frame: x forward, y left, heading CCW in (-pi, pi].
class Odometry {
 public:
  explicit Odometry(double ticks_per_metre = kTicksPerMetre, double wheelbase = kWheelbase);

  // Returns false for the baseline sample (nothing integrated). timestamp_ms is the firmware
  // clock (wrapping u16) used for the velocity estimate.
  bool update(std::uint16_t left, std::uint16_t right, std::uint16_t timestamp_ms);
  bool update(const CoreSensors& s) { return update(s.left_encoder, s.right_encoder, s.timestamp_ms); }

  // Keep the pose but take the next sample as a new encoder baseline (e.g. after a reconnect).
  void rebase() { initialised_ = false; }
  // Pose and totals back to zero; next sample is a new baseline.
  void reset();

  double x() const { return x_; }
  double y() const { return y_; }
  double heading() const { return heading_; }
  double distance() const { return distance_; }            // signed path length [m]
  double linear_velocity() const { return v_; }            // [m/s], from the last update
  double angular_velocity() const { return w_; }           // [rad/s], from the last update
  std::int64_t left_ticks() const { return left_total_; }  // unwrapped since baseline
  std::int64_t right_ticks() const { return right_total_; }
  bool initialised() const { return initialised_; }

 private:
  double ticks_per_metre_, wheelbase_;
  bool initialised_ = false;
  std::uint16_t last_left_ = 0, last_right_ = 0, last_stamp_ = 0;
  std::int64_t left_total_ = 0, right_total_ = 0;
  double x_ = 0, y_ = 0, heading_ = 0, distance_ = 0, v_ = 0, w_ = 0;
};

std::string to_hex(const std::uint8_t* data, std::size_t n);
inline std::string to_hex(const Bytes& b) { return to_hex(b.data(), b.size()); }

}  // namespace ncs::kobuki
