// Kobuki serial protocol: encoding, feedback decoding, incremental parser, odometry, drive model.
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <random>
#include <stdexcept>

#include "bridge/kobuki_sim/base_simulator.hpp"
#include "bridge/kobuki/kobuki_protocol.hpp"

using namespace ncs::kobuki;

namespace {

Bytes hex(const std::string& s) {
  Bytes b;
  std::string digits;
  for (char c : s)
    if (std::isxdigit(static_cast<unsigned char>(c))) digits.push_back(c);
  for (std::size_t i = 0; i + 1 < digits.size(); i += 2)
    b.push_back(static_cast<std::uint8_t>(std::stoi(digits.substr(i, 2), nullptr, 16)));
  return b;
}

// A feedback packet built by hand (not with the encoder under test):
//   CoreSensors: ts 0x1234, bumper centre, wheel drop right, cliff left, left enc 0xFFF0,
//                right enc 0x0102, pwm -5/7, button 0, charger 6, battery 16.4 V, overcurrent right
//   unknown id 0x42 (3 bytes, contains "aa 55"), Inertia angle 100.00 deg rate -0.10 deg/s,
//   Current 0x0a 0x0b.
const char* kFeedbackHex =
    "aa 55 23"
    " 01 0f 34 12 02 01 04 f0 ff 02 01 fb 07 01 06 a4 02"
    " 42 03 aa 55 00"
    " 04 07 10 27 f6 ff 00 00 00"
    " 06 02 0a 0b"
    " db";

Bytes feedback_packet(std::uint16_t stamp, std::uint16_t left, std::uint16_t right) {
  CoreSensors s;
  s.timestamp_ms = stamp;
  s.left_encoder = left;
  s.right_encoder = right;
  s.battery = 160;
  return encode_packet({encode_core_sensors(s), SubPayload{fb::kCurrent, {1, 2}}});
}

}  // namespace

// ------------------------------------------------------------------------------------------
// Encoding
// ------------------------------------------------------------------------------------------

TEST(KobukiEncode, BaseControlMatchesDocumentedBytes) {
  // Length byte = payload size (sub-payload id + length + 4 data bytes = 6), checksum = XOR of
  // length and payload: 06^01^04^64 = 0x67, 06^01^04 = 0x03.
  EXPECT_EQ(encode_base_control(100, 0), hex("aa 55 06 01 04 64 00 00 00 67"));
  EXPECT_EQ(encode_base_control(0, 0), hex("aa 55 06 01 04 00 00 00 00 03"));
  EXPECT_EQ(encode_base_control(base_control_from_si(0.1, 0.0)), hex("aa 55 06 01 04 64 00 00 00 67"));
  EXPECT_EQ(encode_base_control(base_control_from_si(0.0, 0.0)), hex("aa 55 06 01 04 00 00 00 00 03"));
}

TEST(KobukiEncode, LittleEndianSignedFields) {
  // -100 mm/s = 0xff9c, radius -400 mm = 0xfe70.
  const Bytes b = encode_base_control(-100, -400);
  ASSERT_EQ(b.size(), 10u);
  EXPECT_EQ(b[5], 0x9c);
  EXPECT_EQ(b[6], 0xff);
  EXPECT_EQ(b[7], 0x70);
  EXPECT_EQ(b[8], 0xfe);
  EXPECT_EQ(xor_checksum(b.data() + 2, b.size() - 2), 0);  // checksum closes the XOR
}

TEST(KobukiEncode, SiConversionClampsAndKeepsSpinDistinctFromStraight) {
  EXPECT_EQ(base_control_from_si(0.25, 0.0), (BaseControl{250, 0}));
  EXPECT_EQ(base_control_from_si(2.0, 0.0), (BaseControl{700, 0}));  // max speed 0.7 m/s
  EXPECT_EQ(base_control_from_si(-3.0, 0.0), (BaseControl{-700, 0}));
  EXPECT_EQ(base_control_from_si(1.0, 0.0, 0.3), (BaseControl{300, 0}));
  EXPECT_EQ(base_control_from_si(0.1, 0.5), (BaseControl{100, 500}));
  EXPECT_EQ(base_control_from_si(0.1, -0.5), (BaseControl{100, -500}));
  EXPECT_EQ(base_control_from_si(0.1, 0.0004), (BaseControl{100, 1}));  // never rounds to straight
  EXPECT_EQ(base_control_from_si(0.1, -0.0004), (BaseControl{100, -1}));
  EXPECT_EQ(base_control_from_si(0.1, 100.0), (BaseControl{100, 32767}));
  EXPECT_EQ(base_control_from_si(0.1, -100.0), (BaseControl{100, -32768}));
  EXPECT_EQ(base_control_from_si(0.1, INFINITY), (BaseControl{100, 0}));
  EXPECT_THROW(base_control_from_si(NAN, 0.0), std::invalid_argument);
  EXPECT_THROW(base_control_from_si(0.1, NAN), std::invalid_argument);
  EXPECT_THROW(base_control_from_si(INFINITY, 0.0), std::invalid_argument);
  EXPECT_THROW(base_control_from_si(0.1, 0.0, 0.0), std::invalid_argument);
}

TEST(KobukiEncode, TwistConversionFollowsDiffDrive) {
  // kobuki_core DiffDrive::velocityCommands(vx, wz).
  EXPECT_EQ(base_control_from_twist(0.1, 0.0), (BaseControl{100, 0}));
  EXPECT_EQ(base_control_from_twist(0.0, 1.0), (BaseControl{115, 1}));  // 1000*b*w/2, radius 1
  EXPECT_EQ(base_control_from_twist(0.0, -1.0), (BaseControl{-115, 1}));
  EXPECT_EQ(base_control_from_twist(0.2, 0.5), (BaseControl{257, 400}));    // (R + b/2) w, truncated
  EXPECT_EQ(base_control_from_twist(0.2, -0.5), (BaseControl{257, -400}));  // (R - b/2) w
  EXPECT_EQ(base_control_from_twist(-0.2, 0.5), (BaseControl{-257, -400}));
}

TEST(KobukiEncode, WheelSpeedsInvertTheTwistConversion) {
  const double b = kWheelbase;
  for (double v : {0.2, -0.2, 0.05}) {
    for (double w : {0.5, -0.5, 1.2}) {
      const BaseControl c = base_control_from_twist(v, w);
      const WheelSpeeds ws = wheel_speeds(c);
      EXPECT_NEAR(0.5 * (ws.left + ws.right), v, 0.003) << v << " " << w;
      EXPECT_NEAR((ws.right - ws.left) / b, w, 0.02) << v << " " << w;
    }
  }
  const WheelSpeeds spin = wheel_speeds(BaseControl{115, 1});
  EXPECT_NEAR(spin.right, 0.115, 1e-12);
  EXPECT_NEAR(spin.left, -0.115, 1e-12);
  const WheelSpeeds straight = wheel_speeds(BaseControl{-300, 0});
  EXPECT_DOUBLE_EQ(straight.left, -0.3);
  EXPECT_DOUBLE_EQ(straight.right, -0.3);
}

TEST(KobukiEncode, PacketSizeLimits) {
  EXPECT_THROW(encode_packet({SubPayload{1, Bytes(256, 0)}}), std::invalid_argument);
  EXPECT_THROW(encode_packet({SubPayload{1, Bytes(200, 0)}, SubPayload{2, Bytes(60, 0)}}), std::invalid_argument);
  EXPECT_THROW(frame_payload(Bytes{1, 0}), std::invalid_argument);
  EXPECT_EQ(encode_packet({SubPayload{1, Bytes(253, 7)}}).size(), 259u);
}

// ------------------------------------------------------------------------------------------
// Feedback decoding
// ------------------------------------------------------------------------------------------

TEST(KobukiDecode, HandMadeFeedbackWithUnknownSubPayload) {
  PacketParser parser;
  const auto pkts = parser.feed(hex(kFeedbackHex));
  ASSERT_EQ(pkts.size(), 1u);
  EXPECT_FALSE(pkts[0].malformed);
  ASSERT_EQ(pkts[0].subs.size(), 4u);
  EXPECT_EQ(parser.stats().unknown_subpayloads, 1u);
  EXPECT_EQ(parser.stats().garbage_bytes, 0u);

  const Feedback f = decode_feedback(pkts[0]);
  ASSERT_TRUE(f.core.has_value());
  const CoreSensors& s = *f.core;
  EXPECT_EQ(s.timestamp_ms, 0x1234);
  EXPECT_EQ(s.bumper, kBumperCentre);
  EXPECT_EQ(s.wheel_drop, kWheelDropRight);
  EXPECT_EQ(s.cliff, kCliffLeft);
  EXPECT_EQ(s.left_encoder, 0xFFF0);
  EXPECT_EQ(s.right_encoder, 0x0102);
  EXPECT_EQ(s.left_pwm, -5);
  EXPECT_EQ(s.right_pwm, 7);
  EXPECT_EQ(s.buttons, 0x01);
  EXPECT_EQ(s.charger, 6);
  EXPECT_NEAR(s.battery_volts(), 16.4, 1e-9);
  EXPECT_EQ(s.over_current, 0x02);
  EXPECT_TRUE(s.hazard());
  ASSERT_TRUE(f.inertia.has_value());
  EXPECT_EQ(f.inertia->angle_centideg, 10000);
  EXPECT_EQ(f.inertia->rate_centideg_s, -10);
  EXPECT_EQ(f.skipped, 2u);  // unknown 0x42 and Current
}

TEST(KobukiDecode, EncoderRoundTripsCoreSensors) {
  CoreSensors s;
  s.timestamp_ms = 65535;
  s.bumper = 7;
  s.left_encoder = 1;
  s.right_encoder = 65535;
  s.left_pwm = -128;
  s.right_pwm = 127;
  s.battery = 255;
  const SubPayload p = encode_core_sensors(s);
  ASSERT_EQ(p.data.size(), 15u);
  const auto d = decode_core_sensors(p.data.data(), p.data.size());
  ASSERT_TRUE(d);
  EXPECT_EQ(*d, s);
  EXPECT_FALSE(decode_core_sensors(p.data.data(), 14));
  EXPECT_FALSE(decode_core_sensors(nullptr, 15));
}

TEST(KobukiDecode, WrongLengthCoreSensorsIsIgnored) {
  // CoreSensors with 14 data bytes: well framed, but not decodable.
  const Bytes b = encode_packet({SubPayload{fb::kCoreSensors, Bytes(14, 0)}});
  PacketParser parser;
  const auto pkts = parser.feed(b);
  ASSERT_EQ(pkts.size(), 1u);
  EXPECT_FALSE(decode_feedback(pkts[0]).core.has_value());
}

// ------------------------------------------------------------------------------------------
// Parser
// ------------------------------------------------------------------------------------------

TEST(KobukiParser, SkipsLeadingAndTrailingGarbage) {
  Bytes stream = hex("00 11 22 55 aa 00 aa aa 13");  // includes lone header bytes
  const Bytes pkt = feedback_packet(20, 1, 2);
  stream.insert(stream.end(), pkt.begin(), pkt.end());
  stream.insert(stream.end(), {0x01, 0x02, 0x03});
  PacketParser parser;
  const auto pkts = parser.feed(stream);
  ASSERT_EQ(pkts.size(), 1u);
  EXPECT_EQ(decode_feedback(pkts[0]).core->left_encoder, 1);
  EXPECT_EQ(parser.stats().garbage_bytes, 12u);
  EXPECT_EQ(parser.stats().checksum_errors, 0u);
}

TEST(KobukiParser, ByteByByteSplitPackets) {
  Bytes stream;
  for (std::uint16_t i = 0; i < 5; ++i) {
    const Bytes p = feedback_packet(static_cast<std::uint16_t>(i * 20), i, static_cast<std::uint16_t>(100 + i));
    stream.insert(stream.end(), p.begin(), p.end());
  }
  PacketParser parser;
  std::vector<Packet> out;
  for (std::uint8_t byte : stream) parser.feed(&byte, 1, out);
  ASSERT_EQ(out.size(), 5u);
  for (std::uint16_t i = 0; i < 5; ++i) {
    const auto f = decode_feedback(out[i]);
    ASSERT_TRUE(f.core);
    EXPECT_EQ(f.core->timestamp_ms, i * 20);
    EXPECT_EQ(f.core->right_encoder, 100 + i);
  }
  EXPECT_EQ(parser.stats().garbage_bytes, 0u);
  EXPECT_EQ(parser.buffered(), 0u);
}

TEST(KobukiParser, ConcatenatedPacketsInOneChunkAndOddSplits) {
  Bytes stream;
  for (std::uint16_t i = 0; i < 40; ++i) {
    const Bytes p = feedback_packet(i, i, i);
    stream.insert(stream.end(), p.begin(), p.end());
  }
  {
    PacketParser parser;
    EXPECT_EQ(parser.feed(stream).size(), 40u);
  }
  for (std::size_t chunk : {2u, 3u, 7u, 29u, 64u}) {
    PacketParser parser;
    std::vector<Packet> out;
    for (std::size_t i = 0; i < stream.size(); i += chunk)
      parser.feed(stream.data() + i, std::min(chunk, stream.size() - i), out);
    EXPECT_EQ(out.size(), 40u) << "chunk " << chunk;
  }
}

TEST(KobukiParser, BadChecksumIsCountedAndSkipped) {
  Bytes bad = feedback_packet(1, 1, 1);
  bad.back() ^= 0x01;
  const Bytes good = feedback_packet(2, 2, 2);
  Bytes stream = bad;
  stream.insert(stream.end(), good.begin(), good.end());
  PacketParser parser;
  const auto pkts = parser.feed(stream);
  ASSERT_EQ(pkts.size(), 1u);
  EXPECT_EQ(decode_feedback(pkts[0]).core->timestamp_ms, 2);
  EXPECT_EQ(parser.stats().checksum_errors, 1u);
  EXPECT_EQ(parser.stats().garbage_bytes, bad.size());
  EXPECT_EQ(parser.stats().packets, 1u);
}

TEST(KobukiParser, TruncatedFrameDoesNotSwallowFollowingPackets) {
  // A frame cut off after its length byte (e.g. the line dropped bytes): the length claims 0x30
  // bytes, so the parser first treats the following packets as its payload, then the checksum
  // fails and it rescans from the byte after the header -- no good packet is lost.
  Bytes stream = hex("aa 55 30 01 0f 00");
  for (std::uint16_t i = 0; i < 10; ++i) {
    const Bytes p = feedback_packet(i, i, i);
    stream.insert(stream.end(), p.begin(), p.end());
  }
  PacketParser parser;
  const auto pkts = parser.feed(stream);
  EXPECT_EQ(pkts.size(), 10u);
  EXPECT_EQ(parser.stats().checksum_errors, 1u);
  EXPECT_EQ(parser.stats().garbage_bytes, 6u);
}

TEST(KobukiParser, ImpossibleLengthIsCounted) {
  Bytes stream = hex("aa 55 00 aa 55 02 01 00 03");
  const Bytes good = feedback_packet(5, 5, 5);
  stream.insert(stream.end(), good.begin(), good.end());
  PacketParser parser;
  EXPECT_EQ(parser.feed(stream).size(), 1u);
  EXPECT_EQ(parser.stats().length_errors, 2u);
  EXPECT_EQ(parser.stats().garbage_bytes, 9u);
}

TEST(KobukiParser, MalformedSubPayloadsAreFlagged) {
  // Valid frame whose sub-payload claims 15 data bytes but only 3 follow.
  const Bytes b = frame_payload(hex("01 0f 00 00 00"));
  PacketParser parser;
  const auto pkts = parser.feed(b);
  ASSERT_EQ(pkts.size(), 1u);
  EXPECT_TRUE(pkts[0].malformed);
  EXPECT_TRUE(pkts[0].subs.empty());
  EXPECT_EQ(parser.stats().malformed_payloads, 1u);
  EXPECT_FALSE(decode_feedback(pkts[0]).core.has_value());
}

TEST(KobukiParser, CommandDirectionKnowsCommandIds) {
  PacketParser parser(Direction::Command);
  Bytes stream = encode_base_control(100, 0);
  const Bytes other = encode_packet({SubPayload{0x30, {1, 2}}});
  stream.insert(stream.end(), other.begin(), other.end());
  const auto pkts = parser.feed(stream);
  ASSERT_EQ(pkts.size(), 2u);
  EXPECT_EQ(parser.stats().unknown_subpayloads, 1u);
  ASSERT_EQ(pkts[0].subs.size(), 1u);
  EXPECT_EQ(pkts[0].subs[0].id, cmd::kBaseControl);
}

TEST(KobukiParser, RandomFuzzNeverCrashesAndResynchronises) {
  for (std::uint32_t seed = 1; seed <= 20; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> byte(0, 255), chunk(1, 300), pick(0, 9);
    PacketParser parser;
    std::vector<Packet> out;
    std::uint64_t delivered = 0;
    Bytes buf;
    for (int round = 0; round < 300; ++round) {
      buf.clear();
      const int n = chunk(rng);
      for (int i = 0; i < n; ++i) {
        // Bias towards header bytes so many candidate frames are exercised.
        const int k = pick(rng);
        buf.push_back(static_cast<std::uint8_t>(k == 0 ? 0xAA : k == 1 ? 0x55 : byte(rng)));
      }
      out.clear();
      parser.feed(buf.data(), buf.size(), out);
      for (const auto& p : out) {
        delivered += p.payload.size() + 4;
        (void)decode_feedback(p);
      }
    }
    const auto& s = parser.stats();
    EXPECT_EQ(s.bytes_in, delivered + s.garbage_bytes + parser.buffered()) << "seed " << seed;

    // Valid traffic afterwards is recovered (a leftover candidate may hold some bytes until its
    // checksum fails, but the packets themselves come through).
    Bytes good;
    for (std::uint16_t i = 0; i < 20; ++i) {
      const Bytes p = feedback_packet(static_cast<std::uint16_t>(1000 + i), i, i);
      good.insert(good.end(), p.begin(), p.end());
    }
    out.clear();
    parser.feed(good.data(), good.size(), out);
    std::size_t recovered = 0;
    bool last_seen = false;
    for (const auto& p : out) {
      const auto f = decode_feedback(p);
      if (f.core && f.core->timestamp_ms >= 1000) {
        ++recovered;
        last_seen = last_seen || f.core->timestamp_ms == 1019;
      }
    }
    EXPECT_GE(recovered, 18u) << "seed " << seed;
    EXPECT_TRUE(last_seen) << "seed " << seed;
  }
}

// ------------------------------------------------------------------------------------------
// Odometry
// ------------------------------------------------------------------------------------------

TEST(KobukiOdometry, TickDiffIsSigned16Bit) {
  EXPECT_EQ(tick_diff(10, 65530), 16);
  EXPECT_EQ(tick_diff(65530, 10), -16);
  EXPECT_EQ(tick_diff(500, 400), 100);
  EXPECT_EQ(tick_diff(400, 500), -100);
}

TEST(KobukiOdometry, StraightOneMetreIs11724Ticks) {
  EXPECT_EQ(static_cast<int>(std::lround(1.0 * kTicksPerMetre)), 11724);
  EXPECT_NEAR(kTicksPerMetre, 1.0 / (kTickToRad * kWheelRadius), 1e-6);
  EXPECT_NEAR(2.0 * M_PI / kTickToRad, kTicksPerRevolution, 0.01);

  Odometry odo;
  EXPECT_FALSE(odo.update(0, 0, 0));  // baseline
  // 1 m in 50 steps of 20 ms (0.0 -> 11724 ticks), sent in chunks that fit 16-bit differences.
  for (int i = 1; i <= 50; ++i) {
    const auto t = static_cast<std::uint16_t>(std::lround(i * 11724.0 / 50.0));
    EXPECT_TRUE(odo.update(t, t, static_cast<std::uint16_t>(i * 20)));
  }
  EXPECT_EQ(odo.left_ticks(), 11724);
  EXPECT_NEAR(odo.x(), 1.0, 1e-4);
  EXPECT_NEAR(odo.y(), 0.0, 1e-12);
  EXPECT_NEAR(odo.heading(), 0.0, 1e-12);
  EXPECT_NEAR(odo.linear_velocity(), 1.0, 0.01);  // 1 m in 1 s
}

TEST(KobukiOdometry, ForwardAcrossEncoderWrap) {
  Odometry odo;
  odo.update(65500, 65000, 0);
  odo.update(64, 65100, 20);  // left +100 across the wrap, right +100 without
  EXPECT_EQ(odo.left_ticks(), 100);
  EXPECT_EQ(odo.right_ticks(), 100);
  EXPECT_NEAR(odo.x(), 100.0 / kTicksPerMetre, 1e-12);
  EXPECT_NEAR(odo.heading(), 0.0, 1e-12);
  EXPECT_GT(odo.linear_velocity(), 0.0);
}

TEST(KobukiOdometry, BackwardAcrossEncoderWrap) {
  Odometry odo;
  odo.update(30, 30, 100);
  odo.update(65466, 65466, 120);  // -100 ticks on both wheels
  EXPECT_EQ(odo.left_ticks(), -100);
  EXPECT_NEAR(odo.x(), -100.0 / kTicksPerMetre, 1e-12);
  EXPECT_NEAR(odo.linear_velocity(), -100.0 / kTicksPerMetre / 0.02, 1e-9);
  // Keep going backwards for many wraps: position is unbounded, encoders are not.
  std::uint16_t e = 65466;
  std::uint16_t t = 120;
  for (int i = 0; i < 2000; ++i) {
    e = static_cast<std::uint16_t>(e - 150);
    t = static_cast<std::uint16_t>(t + 20);  // firmware stamp wraps too
    odo.update(e, e, t);
  }
  EXPECT_EQ(odo.left_ticks(), -100 - 2000 * 150);
  EXPECT_NEAR(odo.x(), -(100.0 + 2000.0 * 150.0) / kTicksPerMetre, 1e-6);
  EXPECT_NEAR(odo.linear_velocity(), -150.0 / kTicksPerMetre / 0.02, 1e-9);
}

TEST(KobukiOdometry, SpinInPlaceQuarterTurn) {
  Odometry odo;
  odo.update(1000, 1000, 0);
  // Each wheel travels b/2 * pi/2 in opposite directions.
  const double arc = kWheelbase / 2.0 * M_PI / 2.0;
  const int ticks = static_cast<int>(std::lround(arc * kTicksPerMetre));
  odo.update(static_cast<std::uint16_t>(1000 - ticks), static_cast<std::uint16_t>(1000 + ticks), 20);
  EXPECT_NEAR(odo.heading(), M_PI / 2.0, 1e-3);
  EXPECT_NEAR(odo.x(), 0.0, 1e-12);
  EXPECT_NEAR(odo.y(), 0.0, 1e-12);
  EXPECT_NEAR(odo.distance(), 0.0, 1e-12);
}

TEST(KobukiOdometry, RebaseKeepsPose) {
  Odometry odo;
  odo.update(0, 0, 0);
  odo.update(1172, 1172, 20);
  const double x = odo.x();
  odo.rebase();
  EXPECT_FALSE(odo.update(40000, 40000, 5000));  // new baseline after reconnect: no jump
  EXPECT_DOUBLE_EQ(odo.x(), x);
  odo.update(41172, 41172, 5020);
  EXPECT_NEAR(odo.x(), 2.0 * x, 1e-12);
  odo.reset();
  EXPECT_DOUBLE_EQ(odo.x(), 0.0);
  EXPECT_THROW(Odometry(0.0, 0.23), std::invalid_argument);
  EXPECT_THROW(Odometry(100.0, -1.0), std::invalid_argument);
}

// ------------------------------------------------------------------------------------------
// Simulated drive (no I/O)
// ------------------------------------------------------------------------------------------

TEST(KobukiDriveModel, NoLagOneMetreGives11724Ticks) {
  DriveConfig cfg;
  cfg.accel = 0.0;
  cfg.tau = 0.0;
  DriveModel m(cfg);
  m.set_command(BaseControl{100, 0});
  for (int i = 0; i < 500; ++i) m.step(0.02);  // 10 s at 0.1 m/s
  EXPECT_NEAR(m.left_distance(), 1.0, 1e-9);
  // floor(11724.4166) = 11724 (guard against the accumulated sum landing just below 1 m)
  EXPECT_NEAR(m.left_encoder(), 11724, 1);
  EXPECT_EQ(m.left_encoder(), m.right_encoder());
}

TEST(KobukiDriveModel, AccelerationLimitAndLagDelayButReachCommandedSpeed) {
  DriveConfig cfg;  // accel 0.5 m/s^2, tau 0.05 s
  DriveModel m(cfg);
  m.set_command(base_control_from_si(0.2, 0.0));
  m.step(0.02);
  EXPECT_LT(m.left_speed(), 0.2 * 0.1);        // barely moving after one period
  for (int i = 0; i < 299; ++i) m.step(0.02);  // 6 s total
  EXPECT_NEAR(m.left_speed(), 0.2, 1e-6);
  // Distance lags the ideal by v*(v/(2a) + tau) once the transient is over.
  const double expected = 0.2 * (6.0 - 0.2 / (2 * 0.5) - 0.05);
  EXPECT_NEAR(m.left_distance(), expected, 0.002);
  // Stop decelerates, it does not jump.
  m.set_command(BaseControl{0, 0});
  m.step(0.1);
  EXPECT_GT(m.left_speed(), 0.1);
  for (int i = 0; i < 100; ++i) m.step(0.02);
  EXPECT_NEAR(m.left_speed(), 0.0, 1e-6);
}

TEST(KobukiDriveModel, ArcAndSpinCommands) {
  DriveConfig cfg;
  cfg.accel = 0.0;
  cfg.tau = 0.0;
  DriveModel m(cfg);
  m.set_command(base_control_from_twist(0.2, 0.5));
  m.step(1.0);
  EXPECT_NEAR(0.5 * (m.left_speed() + m.right_speed()), 0.2, 0.003);
  EXPECT_NEAR(m.yaw_rate(), 0.5, 0.02);
  m.set_command(BaseControl{115, 1});  // spin at 1 rad/s
  EXPECT_NEAR(m.target_left(), -0.115, 1e-12);
  EXPECT_NEAR(m.target_right(), 0.115, 1e-12);
  // Targets beyond the wheel limit are scaled together (arc preserved).
  m.set_command(BaseControl{2000, 400});
  EXPECT_NEAR(m.target_right(), kMaxSpeed, 1e-12);
  EXPECT_NEAR(m.target_left() / m.target_right(), (0.4 - 0.115) / (0.4 + 0.115), 1e-9);
}

TEST(KobukiDriveModel, EncodersWrapAndOdometryFollows) {
  DriveConfig cfg;
  cfg.initial_left = 65500;
  cfg.initial_right = 65500;
  DriveModel m(cfg);
  Odometry odo;
  odo.update(m.left_encoder(), m.right_encoder(), 0);
  m.set_command(base_control_from_si(0.3, 0.0));
  std::uint16_t stamp = 0;
  bool wrapped = false;
  for (int i = 0; i < 200; ++i) {
    m.step(0.02);
    stamp = static_cast<std::uint16_t>(stamp + 20);
    odo.update(m.left_encoder(), m.right_encoder(), stamp);
    wrapped = wrapped || m.left_encoder() < 1000;
  }
  EXPECT_TRUE(wrapped);
  EXPECT_NEAR(odo.x(), m.left_distance(), 2.0 / kTicksPerMetre);
  EXPECT_NEAR(odo.linear_velocity(), 0.3, 0.3 * 0.05);
  // Backwards across the wrap again.
  m.set_command(base_control_from_si(-0.5, 0.0));
  for (int i = 0; i < 400; ++i) {
    m.step(0.02);
    stamp = static_cast<std::uint16_t>(stamp + 20);
    odo.update(m.left_encoder(), m.right_encoder(), stamp);
  }
  EXPECT_LT(odo.x(), 0.0);
  EXPECT_NEAR(odo.x(), m.left_distance(), 2.0 / kTicksPerMetre);
}

TEST(KobukiDriveModel, ConfigValidationNamesTheField) {
  DriveConfig cfg;
  cfg.tau = -1.0;
  try {
    DriveModel m(cfg);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("drive.tau"), std::string::npos) << e.what();
  }
  SimConfig sc;
  sc.feedback_hz = 0.0;
  EXPECT_THROW(BaseSimulator{sc}, std::invalid_argument);
}
