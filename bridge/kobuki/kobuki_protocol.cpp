#include "bridge/kobuki/kobuki_protocol.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace ncs::kobuki {

namespace {

void put_u16(Bytes& b, std::uint16_t v) {
  b.push_back(static_cast<std::uint8_t>(v & 0xFF));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_i16(Bytes& b, std::int16_t v) { put_u16(b, static_cast<std::uint16_t>(v)); }
std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (static_cast<unsigned>(p[1]) << 8));
}
std::int16_t get_i16(const std::uint8_t* p) { return static_cast<std::int16_t>(get_u16(p)); }

// kobuki_core DiffDrive::bound(): saturate to short, then truncate toward zero.
std::int16_t bound_short(double value) {
  if (value > static_cast<double>(SHRT_MAX)) return SHRT_MAX;
  if (value < static_cast<double>(SHRT_MIN)) return SHRT_MIN;
  return static_cast<std::int16_t>(value);
}

std::int16_t saturate_round(double value) {
  const double r = std::round(value);
  if (r > static_cast<double>(SHRT_MAX)) return SHRT_MAX;
  if (r < static_cast<double>(SHRT_MIN)) return SHRT_MIN;
  return static_cast<std::int16_t>(r);
}

constexpr double kPi = 3.14159265358979323846;

}  // namespace

bool is_known_id(Direction dir, std::uint8_t id) {
  if (dir == Direction::Feedback) {
    switch (id) {
      case fb::kCoreSensors:
      case fb::kDockInfraRed:
      case fb::kInertia:
      case fb::kCliff:
      case fb::kCurrent:
      case fb::kHardware:
      case fb::kFirmware:
      case fb::kThreeAxisGyro:
      case fb::kEeprom:
      case fb::kGpInput:
      case fb::kUniqueDeviceId:
      case fb::kControllerInfo: return true;
      default: return false;
    }
  }
  switch (id) {
    case cmd::kBaseControl:
    case cmd::kSound:
    case cmd::kSoundSequence:
    case cmd::kRequestExtra:
    case cmd::kGeneralPurposeOutput:
    case cmd::kSetControllerGain:
    case cmd::kGetControllerGain: return true;
    default: return false;
  }
}

std::uint8_t xor_checksum(const std::uint8_t* data, std::size_t n) {
  std::uint8_t cs = 0;
  for (std::size_t i = 0; i < n; ++i) cs = static_cast<std::uint8_t>(cs ^ data[i]);
  return cs;
}

Bytes frame_payload(const Bytes& payload) {
  if (payload.size() > 255)
    throw std::invalid_argument("kobuki packet: payload of " + std::to_string(payload.size()) +
                                " bytes exceeds the 255-byte length field");
  if (payload.size() < kMinPacketLength)
    throw std::invalid_argument("kobuki packet: payload of " + std::to_string(payload.size()) +
                                " bytes is shorter than the protocol minimum of 3");
  Bytes out;
  out.reserve(payload.size() + 4);
  out.push_back(kHeader0);
  out.push_back(kHeader1);
  out.push_back(static_cast<std::uint8_t>(payload.size()));
  out.insert(out.end(), payload.begin(), payload.end());
  out.push_back(xor_checksum(out.data() + 2, out.size() - 2));
  return out;
}

Bytes encode_packet(const std::vector<SubPayload>& subs) {
  Bytes payload;
  for (const auto& s : subs) {
    if (s.data.size() > 255)
      throw std::invalid_argument("kobuki sub-payload " + std::to_string(s.id) + ": data of " +
                                  std::to_string(s.data.size()) + " bytes exceeds 255");
    payload.push_back(s.id);
    payload.push_back(static_cast<std::uint8_t>(s.data.size()));
    payload.insert(payload.end(), s.data.begin(), s.data.end());
  }
  return frame_payload(payload);
}

BaseControl base_control_from_si(double speed_mps, double radius_m, double max_speed) {
  if (std::isnan(speed_mps) || std::isinf(speed_mps))
    throw std::invalid_argument("kobuki BaseControl speed: expected a finite value in m/s, got " +
                                std::to_string(speed_mps));
  if (std::isnan(radius_m)) throw std::invalid_argument("kobuki BaseControl radius: expected a number in m, got NaN");
  if (!(max_speed > 0.0) || std::isinf(max_speed))
    throw std::invalid_argument("kobuki BaseControl max_speed: expected 0 < max_speed, got " +
                                std::to_string(max_speed));
  BaseControl c;
  const double v = std::clamp(speed_mps, -max_speed, max_speed);
  c.speed_mm_s = saturate_round(v * 1000.0);
  if (radius_m == 0.0 || std::isinf(radius_m)) {
    c.radius_mm = 0;
  } else {
    std::int16_t r = saturate_round(radius_m * 1000.0);
    if (r == 0) r = radius_m > 0 ? 1 : -1;  // tiny radius: spin, never "straight"
    c.radius_mm = r;
  }
  return c;
}

BaseControl base_control_from_twist(double vx, double wz, double wheelbase) {
  const double epsilon = 0.0001;
  double speed = 0.0, radius = 0.0;
  if (std::abs(wz) < epsilon) {  // straight run
    radius = 0.0;
    speed = 1000.0 * vx;
  } else {
    radius = vx * 1000.0 / wz;
    if (std::abs(vx) < epsilon || std::abs(radius) <= 1.0) {  // pure rotation
      speed = 1000.0 * wheelbase * wz / 2.0;
      radius = 1.0;
    } else if (radius > 0.0) {
      speed = (radius + 1000.0 * wheelbase / 2.0) * wz;
    } else {
      speed = (radius - 1000.0 * wheelbase / 2.0) * wz;
    }
  }
  return BaseControl{bound_short(speed), bound_short(radius)};
}

Bytes encode_base_control(std::int16_t speed_mm_s, std::int16_t radius_mm) {
  Bytes data;
  put_i16(data, speed_mm_s);
  put_i16(data, radius_mm);
  return encode_packet({SubPayload{cmd::kBaseControl, data}});
}

Bytes encode_base_control(const BaseControl& c) { return encode_base_control(c.speed_mm_s, c.radius_mm); }

WheelSpeeds wheel_speeds(const BaseControl& c, double wheelbase) {
  const double speed = c.speed_mm_s / 1000.0;
  const double radius = c.radius_mm / 1000.0;
  const double half = wheelbase / 2.0;
  WheelSpeeds w;
  if (c.radius_mm == 0) {
    w.left = w.right = speed;
  } else if (c.radius_mm == 1 || c.radius_mm == -1) {
    w.right = speed;
    w.left = -speed;
  } else if (c.radius_mm > 1) {
    w.right = speed;
    w.left = speed * (radius - half) / (radius + half);
  } else {
    w.left = speed;
    w.right = speed * (radius + half) / (radius - half);
  }
  return w;
}

bool CoreSensors::operator==(const CoreSensors& o) const {
  return timestamp_ms == o.timestamp_ms && bumper == o.bumper && wheel_drop == o.wheel_drop && cliff == o.cliff &&
         left_encoder == o.left_encoder && right_encoder == o.right_encoder && left_pwm == o.left_pwm &&
         right_pwm == o.right_pwm && buttons == o.buttons && charger == o.charger && battery == o.battery &&
         over_current == o.over_current;
}

std::optional<CoreSensors> decode_core_sensors(const std::uint8_t* d, std::size_t n) {
  if (d == nullptr || n != fb::kCoreSensorsLength) return std::nullopt;
  CoreSensors s;
  s.timestamp_ms = get_u16(d + 0);
  s.bumper = d[2];
  s.wheel_drop = d[3];
  s.cliff = d[4];
  s.left_encoder = get_u16(d + 5);
  s.right_encoder = get_u16(d + 7);
  s.left_pwm = static_cast<std::int8_t>(d[9]);
  s.right_pwm = static_cast<std::int8_t>(d[10]);
  s.buttons = d[11];
  s.charger = d[12];
  s.battery = d[13];
  s.over_current = d[14];
  return s;
}

SubPayload encode_core_sensors(const CoreSensors& s) {
  SubPayload p;
  p.id = fb::kCoreSensors;
  auto& d = p.data;
  d.reserve(fb::kCoreSensorsLength);
  put_u16(d, s.timestamp_ms);
  d.push_back(s.bumper);
  d.push_back(s.wheel_drop);
  d.push_back(s.cliff);
  put_u16(d, s.left_encoder);
  put_u16(d, s.right_encoder);
  d.push_back(static_cast<std::uint8_t>(s.left_pwm));
  d.push_back(static_cast<std::uint8_t>(s.right_pwm));
  d.push_back(s.buttons);
  d.push_back(s.charger);
  d.push_back(s.battery);
  d.push_back(s.over_current);
  return p;
}

std::optional<Inertia> decode_inertia(const std::uint8_t* d, std::size_t n) {
  if (d == nullptr || n != fb::kInertiaLength) return std::nullopt;
  return Inertia{get_i16(d), get_i16(d + 2)};
}

SubPayload encode_inertia(const Inertia& i) {
  SubPayload p;
  p.id = fb::kInertia;
  put_i16(p.data, i.angle_centideg);
  put_i16(p.data, i.rate_centideg_s);
  p.data.insert(p.data.end(), {0, 0, 0});
  return p;
}

// ------------------------------------------------------------------------------------------
// PacketParser
// ------------------------------------------------------------------------------------------

void PacketParser::reset() {
  stats_.garbage_bytes += buffered();
  buf_.clear();
  pos_ = 0;
}

void PacketParser::split(Packet& p) {
  const std::size_t n = p.payload.size();
  std::size_t i = 0;
  while (i < n) {
    if (n - i < 2) {
      p.malformed = true;
      break;
    }
    const std::uint8_t id = p.payload[i];
    const std::size_t len = p.payload[i + 1];
    if (i + 2 + len > n) {
      p.malformed = true;
      break;
    }
    SubPayload s;
    s.id = id;
    s.data.assign(p.payload.begin() + static_cast<std::ptrdiff_t>(i + 2),
                  p.payload.begin() + static_cast<std::ptrdiff_t>(i + 2 + len));
    if (!is_known_id(dir_, id)) ++stats_.unknown_subpayloads;
    p.subs.push_back(std::move(s));
    i += 2 + len;
  }
  if (p.malformed) ++stats_.malformed_payloads;
}

std::size_t PacketParser::feed(const std::uint8_t* data, std::size_t n, std::vector<Packet>& out) {
  std::size_t found = 0;
  if (data != nullptr && n > 0) {
    stats_.bytes_in += n;
    if (pos_ > 0) {  // compact before growing
      buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(pos_));
      pos_ = 0;
    }
    buf_.insert(buf_.end(), data, data + n);
  }
  for (;;) {
    const std::size_t avail = buf_.size() - pos_;
    if (avail == 0) break;
    const std::uint8_t* p = buf_.data() + pos_;
    if (p[0] != kHeader0) {
      const std::uint8_t* hit = std::find(p, p + avail, kHeader0);
      const auto skip = static_cast<std::size_t>(hit - p);
      stats_.garbage_bytes += skip;
      pos_ += skip;
      continue;
    }
    if (avail < 2) break;
    if (p[1] != kHeader1) {
      ++stats_.garbage_bytes;
      ++pos_;
      continue;
    }
    if (avail < 3) break;
    const std::size_t len = p[2];
    if (len < kMinPacketLength) {
      ++stats_.length_errors;
      ++stats_.garbage_bytes;
      ++pos_;
      continue;
    }
    const std::size_t total = len + 4;
    if (avail < total) break;
    // XOR over length, payload and the checksum itself is zero for a valid frame.
    if (xor_checksum(p + 2, len + 2) != 0) {
      ++stats_.checksum_errors;
      ++stats_.garbage_bytes;
      ++pos_;
      continue;
    }
    Packet pk;
    pk.payload.assign(p + 3, p + 3 + len);
    split(pk);
    out.push_back(std::move(pk));
    ++stats_.packets;
    ++found;
    pos_ += total;
  }
  if (pos_ == buf_.size()) {
    buf_.clear();
    pos_ = 0;
  }
  return found;
}

std::vector<Packet> PacketParser::feed(const std::uint8_t* data, std::size_t n) {
  std::vector<Packet> out;
  feed(data, n, out);
  return out;
}

Feedback decode_feedback(const Packet& p) {
  Feedback f;
  for (const auto& s : p.subs) {
    if (s.id == fb::kCoreSensors) {
      auto c = decode_core_sensors(s.data.data(), s.data.size());
      if (c) {
        f.core = c;
        continue;
      }
    } else if (s.id == fb::kInertia) {
      auto i = decode_inertia(s.data.data(), s.data.size());
      if (i) {
        f.inertia = i;
        continue;
      }
    }
    ++f.skipped;
  }
  return f;
}

// ------------------------------------------------------------------------------------------
// Odometry
// ------------------------------------------------------------------------------------------

std::int16_t tick_diff(std::uint16_t now, std::uint16_t before) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>(now - before));
}

Odometry::Odometry(double ticks_per_metre, double wheelbase)
    : ticks_per_metre_(ticks_per_metre), wheelbase_(wheelbase) {
  if (!(ticks_per_metre > 0.0) || std::isinf(ticks_per_metre))
    throw std::invalid_argument("odometry.ticks_per_metre: expected > 0, got " + std::to_string(ticks_per_metre));
  if (!(wheelbase > 0.0) || std::isinf(wheelbase))
    throw std::invalid_argument("odometry.wheelbase: expected > 0 m, got " + std::to_string(wheelbase));
}

void Odometry::reset() {
  initialised_ = false;
  left_total_ = right_total_ = 0;
  x_ = y_ = heading_ = distance_ = v_ = w_ = 0.0;
}

bool Odometry::update(std::uint16_t left, std::uint16_t right, std::uint16_t stamp) {
  if (!initialised_) {
    last_left_ = left;
    last_right_ = right;
    last_stamp_ = stamp;
    v_ = w_ = 0.0;
    initialised_ = true;
    return false;
  }
  const int dl = tick_diff(left, last_left_);
  const int dr = tick_diff(right, last_right_);
  last_left_ = left;
  last_right_ = right;
  left_total_ += dl;
  right_total_ += dr;
  const double sl = dl / ticks_per_metre_;
  const double sr = dr / ticks_per_metre_;
  const double ds = 0.5 * (sl + sr);
  const double dth = (sr - sl) / wheelbase_;
  const double mid = heading_ + 0.5 * dth;
  x_ += ds * std::cos(mid);
  y_ += ds * std::sin(mid);
  heading_ = std::remainder(heading_ + dth, 2.0 * kPi);
  if (heading_ <= -kPi) heading_ += 2.0 * kPi;
  distance_ += ds;
  const int dt_ms = tick_diff(stamp, last_stamp_);
  if (dt_ms > 0) {
    v_ = ds / (dt_ms / 1000.0);
    w_ = dth / (dt_ms / 1000.0);
  }
  if (dt_ms != 0) last_stamp_ = stamp;  // equal stamps: keep the last estimate (as kobuki_core)
  return true;
}

std::string to_hex(const std::uint8_t* data, std::size_t n) {
  std::string s;
  s.reserve(n * 3);
  char tmp[4];
  for (std::size_t i = 0; i < n; ++i) {
    std::snprintf(tmp, sizeof tmp, "%02x", data[i]);
    if (i) s.push_back(' ');
    s += tmp;
  }
  return s;
}

}  // namespace ncs::kobuki
