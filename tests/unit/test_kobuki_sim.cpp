// The Kobuki base simulator on a real pseudo-terminal, driven through SerialPort / KobukiBase.
// Speeds and rates are checked against the simulator's own firmware timestamps (sim time), so
// the assertions do not depend on how fast this machine schedules threads; wall-clock values
// are only generous deadlines.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "bridge/kobuki_sim/base_simulator.hpp"
#include "bridge/kobuki/kobuki_base.hpp"
#include "bridge/kobuki/kobuki_protocol.hpp"
#include "tests/kobuki_test_util.hpp"
#include "bridge/kobuki/serial_port.hpp"

using namespace ncs::kobuki;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

using ncs::kobuki::testing::collect;
using ncs::kobuki::testing::wait_until;

// Polls (re-commanding `speed`) until the firmware clock has advanced by `ms` from `from`.
CoreSensors run_for_sim_ms(KobukiBase& b, std::uint16_t from, int ms, double speed) {
  const auto end = Clock::now() + 10s;
  CoreSensors last{};
  while (Clock::now() < end) {
    PollResult r = b.poll(50ms);
    b.command(speed);
    if (r.latest) {
      last = *r.latest;
      if (tick_diff(last.timestamp_ms, from) >= ms) return last;
    }
  }
  ADD_FAILURE() << "simulator clock did not advance " << ms << " ms";
  return last;
}

SimConfig quiet_config() {
  SimConfig c;
  c.unknown_every = 0;  // no header-like bytes in the stream: exact error counts
  return c;
}

}  // namespace

// A simulated base on its pseudo-terminal, started, and a KobukiBase that opened it.
struct SimAndBase {
  explicit SimAndBase(const SimConfig& c) : sim(c) {
    sim.start();
    base.open(sim.slave_path(), 3000ms);
  }
  BaseSimulator sim;
  KobukiBase base;
};

TEST(KobukiSim, StreamsFeedbackEvery20msWithUnknownSubPayloads) {
  SimAndBase sb(SimConfig{});
  auto& [sim, base] = sb;
  const auto s = collect(base, 60);
  ASSERT_GE(s.size(), 60u);
  // The stamps are the simulator's own clock, one 20 ms period per packet, whatever the load
  // (a late packet is sent late, stamped on its schedule). Only a simulator thread starved for
  // more than 5 periods integrates the gap in one step (BaseSimulator::run): a jump > 100 ms.
  // No wall-clock share is asserted: this unit test runs beside others on a shared machine.
  std::size_t exact = 0;
  for (std::size_t i = 1; i < s.size(); ++i) {
    const int d = tick_diff(s[i].timestamp_ms, s[i - 1].timestamp_ms);
    EXPECT_TRUE(d == 20 || d > 100) << "stamps " << s[i - 1].timestamp_ms << " -> " << s[i].timestamp_ms;
    exact += d == 20;
  }
  EXPECT_GT(exact, 0u);
  const auto c = base.counters();
  EXPECT_GE(c.unknown_subpayloads, 7u);  // one every 7 packets, skipped by length
  EXPECT_EQ(c.garbage_bytes, 0u);
  EXPECT_EQ(c.checksum_errors, 0u);
  EXPECT_EQ(c.malformed_payloads, 0u);
  EXPECT_TRUE(base.inertia().has_value());
  EXPECT_NEAR(base.latest()->battery_volts(), 16.5, 1e-9);
  EXPECT_LT(base.last_feedback_age(), 1s);
}

TEST(KobukiSim, EncodersAdvanceAtCommandedSpeedAfterTheLag) {
  SimAndBase sb(SimConfig{});
  auto& [sim, base] = sb;
  const std::uint16_t t0 = base.latest()->timestamp_ms;
  base.command(0.2);
  // Acceleration limit (0.5 m/s^2 -> 0.4 s) plus motor lag: give it 1 s of sim time.
  const CoreSensors a = run_for_sim_ms(base, t0, 1000, 0.2);
  const CoreSensors b = run_for_sim_ms(base, a.timestamp_ms, 600, 0.2);
  const double dt = tick_diff(b.timestamp_ms, a.timestamp_ms) / 1000.0;
  const double vl = tick_diff(b.left_encoder, a.left_encoder) / kTicksPerMetre / dt;
  const double vr = tick_diff(b.right_encoder, a.right_encoder) / kTicksPerMetre / dt;
  EXPECT_NEAR(vl, 0.2, 0.2 * 0.03);
  EXPECT_NEAR(vr, 0.2, 0.2 * 0.03);
  EXPECT_NEAR(base.odometry().linear_velocity(), 0.2, 0.2 * 0.1);
  EXPECT_GT(base.odometry().x(), 0.2 * 0.6);
  EXPECT_NEAR(base.odometry().heading(), 0.0, 1e-9);
  EXPECT_EQ(sim.stats().last_command, (BaseControl{200, 0}));
  EXPECT_GT(b.left_pwm, 0);

  // Stop: the wheels decelerate to standstill.
  ASSERT_TRUE(base.stop());
  const CoreSensors c = run_for_sim_ms(base, b.timestamp_ms, 1000, 0.0);
  const CoreSensors d = run_for_sim_ms(base, c.timestamp_ms, 100, 0.0);
  EXPECT_EQ(c.left_encoder, d.left_encoder);
  EXPECT_EQ(sim.stats().last_command, (BaseControl{0, 0}));
  EXPECT_GE(sim.stats().commands, 10u);
  EXPECT_EQ(sim.stats().bad_commands, 0u);
}

TEST(KobukiSim, SpinCommandTurnsInPlace) {
  SimAndBase sb(SimConfig{});
  auto& [sim, base] = sb;
  const std::uint16_t t0 = base.latest()->timestamp_ms;
  const auto end = Clock::now() + 10s;
  while (Clock::now() < end) {
    PollResult r = base.poll(50ms);
    base.command_raw(base_control_from_twist(0.0, 1.0));
    if (r.latest && tick_diff(r.latest->timestamp_ms, t0) >= 1500) break;
  }
  EXPECT_GT(base.odometry().heading(), 0.8);  // ~1 rad/s minus the ramp
  EXPECT_NEAR(base.odometry().x(), 0.0, 0.002);
  EXPECT_NEAR(base.odometry().y(), 0.0, 0.002);
}

TEST(KobukiSim, GarbageAndCorruptChecksumsAreCountedByTheParser) {
  SimAndBase sb(quiet_config());
  auto& [sim, base] = sb;
  collect(base, 5);
  const auto c0 = base.counters();
  ASSERT_EQ(sim.control("garbage 100"), "ok");
  const auto g = collect(base, 10);
  ASSERT_GE(g.size(), 10u);
  auto c1 = base.counters();
  EXPECT_EQ(c1.garbage_bytes - c0.garbage_bytes, 100u);
  EXPECT_EQ(c1.checksum_errors, c0.checksum_errors);
  EXPECT_EQ(sim.stats().garbage_sent, 100u);

  ASSERT_EQ(sim.control("corrupt 3"), "ok");
  const auto k = collect(base, 10);
  ASSERT_GE(k.size(), 10u);  // stream continues after the bad packets
  const auto c2 = base.counters();
  EXPECT_EQ(c2.checksum_errors - c1.checksum_errors, 3u);
  EXPECT_EQ(sim.stats().feedback_corrupted, 3u);
  // The corrupt frames' bytes (34 each) were discarded as garbage, nothing else.
  EXPECT_EQ(c2.garbage_bytes - c1.garbage_bytes, 3u * 34u);
  // Every byte is in a good packet (34 bytes each), garbage, or a frame still being received.
  EXPECT_LT(c2.bytes_received - c2.garbage_bytes - c2.packets * 34u, 34u);
}

TEST(KobukiSim, DroppedPacketsShowAsTimestampGap) {
  SimAndBase sb(quiet_config());
  auto& [sim, base] = sb;
  ASSERT_EQ(sim.control("drop 5"), "ok");
  std::vector<CoreSensors> s{*base.latest()};  // the packet open() saw, before the drops
  const auto more = collect(base, 20);
  s.insert(s.end(), more.begin(), more.end());
  ASSERT_GE(s.size(), 21u);
  int max_gap = 0;
  for (std::size_t i = 1; i < s.size(); ++i)
    max_gap = std::max(max_gap, static_cast<int>(tick_diff(s[i].timestamp_ms, s[i - 1].timestamp_ms)));
  EXPECT_GE(max_gap, 6 * 20);
  EXPECT_EQ(sim.stats().feedback_dropped, 5u);
  EXPECT_EQ(base.counters().checksum_errors, 0u);
}

TEST(KobukiSim, BumperWheelDropAndCliffAreReportedThenClear) {
  SimAndBase sb(SimConfig{});
  auto& [sim, base] = sb;
  EXPECT_FALSE(base.latest()->hazard());
  struct Case {
    const char* line;
    std::uint8_t PollResult::*field;
  };
  for (const Case& cs : {Case{"bump 0.3", &PollResult::bumper}, Case{"wheeldrop 0.2", &PollResult::wheel_drop},
                         Case{"cliff 0.2", &PollResult::cliff}}) {
    ASSERT_EQ(sim.control(cs.line), "ok");
    bool seen = false, cleared = false;
    const auto end = Clock::now() + 5s;
    while (Clock::now() < end && !cleared) {
      PollResult r = base.poll(50ms);
      if (r.*cs.field) seen = true;
      if (seen && r.latest && !r.latest->hazard()) cleared = true;
      if (r.hazard()) base.stop();  // what the bridge does
    }
    EXPECT_TRUE(seen) << cs.line;
    EXPECT_TRUE(cleared) << cs.line;
  }
}

TEST(KobukiSim, SilentStopsFeedbackAndOpenRefusesWithoutFeedback) {
  BaseSimulator sim(SimConfig{});
  sim.start();
  ASSERT_EQ(sim.control("silent"), "ok");
  std::this_thread::sleep_for(50ms);
  {
    KobukiBase base;
    try {
      base.open(sim.slave_path(), 300ms);
      FAIL() << "open() should refuse a base that sends no feedback";
    } catch (const KobukiError& e) {
      EXPECT_NE(std::string(e.what()).find("no valid feedback"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(sim.slave_path()), std::string::npos) << e.what();
    }
    EXPECT_FALSE(base.is_open());
  }
  ASSERT_EQ(sim.control("resume"), "ok");
  KobukiBase base;
  base.open(sim.slave_path(), 3000ms);
  ASSERT_EQ(sim.control("silent 0.4"), "ok");
  // Drain what was already in flight, then nothing arrives for a while.
  while (base.poll(100ms).packets > 0) {
  }
  EXPECT_GE(base.last_feedback_age(), 100ms);
  // Timed silence ends by itself.
  EXPECT_GE(collect(base, 3).size(), 3u);
}

TEST(KobukiSim, DisconnectIsSeenAsHangUpAndReconnectWorks) {
  SimAndBase sb(SimConfig{});
  auto& [sim, base] = sb;
  collect(base, 3, 3000ms, 0.1);
  const double x_before = base.odometry().x();
  const std::string first_path = sim.slave_path();
  ASSERT_EQ(sim.control("disconnect"), "ok");
  bool hung = false;
  const auto end = Clock::now() + 3s;
  while (Clock::now() < end && !hung) hung = base.poll(50ms).hangup;
  EXPECT_TRUE(hung);
  EXPECT_TRUE(base.hung_up());
  EXPECT_FALSE(base.is_open());
  try {
    base.command(0.1);
    FAIL() << "command on a hung-up line must throw";
  } catch (const SerialError& e) {
    EXPECT_TRUE(e.hangup()) << e.what();
  }
  EXPECT_FALSE(base.stop());
  EXPECT_GE(base.counters().hangups, 1u);

  ASSERT_EQ(sim.control("reconnect"), "ok");
  ASSERT_TRUE(wait_until([&] { return sim.stats().pty_open; }));
  base.open(sim.slave_path(), 3000ms);
  collect(base, 3);
  EXPECT_GE(base.odometry().x(), x_before);  // pose survives the reconnect
  EXPECT_EQ(sim.stats().disconnects, 1u);
  (void)first_path;
}

TEST(KobukiSim, RawSerialPortSeesHangUp) {
  BaseSimulator sim(SimConfig{});
  sim.start();
  SerialPort port;
  port.open(sim.slave_path());
  std::uint8_t buf[256];
  bool data = false;
  for (int i = 0; i < 100 && !data; ++i) data = port.read(buf, sizeof buf, 50ms).status == ReadResult::Status::Data;
  EXPECT_TRUE(data);
  ASSERT_EQ(sim.control("disconnect"), "ok");
  ReadResult r;
  const auto end = Clock::now() + 3s;
  while (Clock::now() < end) {
    r = port.read(buf, sizeof buf, 50ms);
    if (r.status == ReadResult::Status::HangUp) break;
  }
  EXPECT_EQ(r.status, ReadResult::Status::HangUp);
  EXPECT_NE(r.message.find(port.path()), std::string::npos) << r.message;
  EXPECT_TRUE(port.hung_up());
  EXPECT_FALSE(port.is_open());
}

TEST(KobukiSim, SimulatorCountsBadCommandsAndAnswersVersionRequest) {
  BaseSimulator sim(quiet_config());
  sim.start();
  SerialPort port;
  port.open(sim.slave_path());
  Bytes stream = encode_base_control(150, 0);
  Bytes bad = encode_base_control(77, 0);
  bad.back() ^= 0xFF;
  stream.insert(stream.end(), bad.begin(), bad.end());
  for (std::uint8_t i = 1; i <= 10; ++i) stream.push_back(i);                        // 10 garbage bytes
  const Bytes short_bc = encode_packet({SubPayload{cmd::kBaseControl, {1, 2, 3}}});  // wrong length
  stream.insert(stream.end(), short_bc.begin(), short_bc.end());
  const Bytes extra = encode_packet({SubPayload{cmd::kRequestExtra, {0x0B, 0x00}}});
  stream.insert(stream.end(), extra.begin(), extra.end());
  port.write_all(stream.data(), stream.size());

  ASSERT_TRUE(wait_until([&] {
    const auto s = sim.stats();
    return s.commands >= 1 && s.bad_commands >= 2 && s.other_commands >= 1;
  }));
  const auto s = sim.stats();
  EXPECT_EQ(s.commands, 1u);
  EXPECT_EQ(s.last_command, (BaseControl{150, 0}));
  EXPECT_EQ(s.rx_checksum_errors, 1u);
  EXPECT_EQ(s.bad_commands, 2u);  // checksum + BaseControl with 3 data bytes
  EXPECT_EQ(s.rx_garbage_bytes, 10u + bad.size());
  EXPECT_EQ(s.other_commands, 1u);

  // The version request is answered with Hardware / Firmware / UDID sub-payloads.
  PacketParser parser;
  std::vector<Packet> pkts;
  bool firmware = false;
  std::uint8_t buf[512];
  const auto end = Clock::now() + 3s;
  while (!firmware && Clock::now() < end) {
    const ReadResult r = port.read(buf, sizeof buf, 50ms);
    if (!r) continue;
    pkts.clear();
    parser.feed(buf, r.n, pkts);
    for (const auto& p : pkts)
      for (const auto& sp : p.subs)
        if (sp.id == fb::kFirmware && sp.data.size() == 4) firmware = sp.data[2] == 1 && sp.data[1] == 2;
  }
  EXPECT_TRUE(firmware);
}

TEST(KobukiSim, InitialEncoderNearWrapAroundOdometryStaysContinuous) {
  SimConfig cfg;
  cfg.drive.initial_left = 65400;
  cfg.drive.initial_right = 65400;
  SimAndBase sb(cfg);
  auto& [sim, base] = sb;
  EXPECT_EQ(base.latest()->left_encoder, 65400);
  const std::uint16_t t0 = base.latest()->timestamp_ms;
  double last_x = 0.0;
  bool monotonic = true;
  const auto end = Clock::now() + 10s;
  CoreSensors last{};
  while (Clock::now() < end) {
    PollResult r = base.poll(50ms);
    base.command(0.3);
    monotonic = monotonic && base.odometry().x() >= last_x - 1e-12;
    last_x = base.odometry().x();
    if (r.latest) last = *r.latest;
    if (r.latest && tick_diff(r.latest->timestamp_ms, t0) >= 1200) break;
  }
  EXPECT_LT(last.left_encoder, 30000);  // wrapped past 65535
  EXPECT_TRUE(monotonic);
  EXPECT_GT(base.odometry().x(), 0.15);
  EXPECT_LT(base.odometry().x(), 0.40);
  EXPECT_EQ(sim.control("encoder 10,65530"), "ok");  // jump: the next difference is just large
  EXPECT_EQ(sim.control("encoder 70000,1").rfind("error", 0), 0u);
  EXPECT_EQ(sim.control("fly away").rfind("error", 0), 0u);
  EXPECT_EQ(sim.control("garbage -3").rfind("error", 0), 0u);
  EXPECT_EQ(sim.control("bump soon").rfind("error", 0), 0u);
}

TEST(KobukiSim, SlowReaderNeverSeesTruncatedFrames) {
  // Fill the pty buffer by not reading: the simulator must keep whole frames on the wire
  // (finishing a partly written frame before the next), so the reader finds no damage.
  SimConfig cfg = quiet_config();
  cfg.feedback_hz = 1000.0;
  BaseSimulator sim(cfg);
  sim.start();
  SerialPort port;
  port.open(sim.slave_path());
  ASSERT_TRUE(wait_until([&] { return sim.stats().feedback_unsent > 0; }, 10000ms)) << "pty buffer never filled";
  PacketParser parser;
  std::vector<Packet> pkts;
  std::uint8_t buf[4096];
  std::size_t n_core = 0;
  const auto end = Clock::now() + 5s;
  while (n_core < 3000 && Clock::now() < end) {
    const ReadResult r = port.read(buf, sizeof buf, 50ms);
    if (!r) continue;
    pkts.clear();
    parser.feed(buf, r.n, pkts);
    for (const auto& p : pkts) n_core += decode_feedback(p).core.has_value();
  }
  EXPECT_GE(n_core, 3000u);
  EXPECT_EQ(parser.stats().checksum_errors, 0u);
  EXPECT_EQ(parser.stats().garbage_bytes, 0u);
}

TEST(KobukiSim, CommandTimeoutStopsTheWheels) {
  SimConfig cfg;
  cfg.cmd_timeout = 0.2;
  SimAndBase sb(cfg);
  auto& [sim, base] = sb;
  base.command(0.3);  // once, then silence from the host
  const std::uint16_t t0 = base.latest()->timestamp_ms;
  CoreSensors a{}, b{};
  const auto end = Clock::now() + 10s;
  while (Clock::now() < end) {
    PollResult r = base.poll(50ms);
    if (!r.latest) continue;
    const int dt = tick_diff(r.latest->timestamp_ms, t0);
    if (dt < 1500) a = *r.latest;
    if (dt >= 1600) {
      b = *r.latest;
      break;
    }
  }
  EXPECT_GT(base.odometry().x(), 0.0);  // it did move
  EXPECT_LT(base.odometry().x(), 0.1);  // but stopped well before 1.5 s at 0.3 m/s (0.45 m)
  EXPECT_EQ(a.left_encoder, b.left_encoder);
}

TEST(KobukiSim, OpenReportsMissingDevice) {
  KobukiBase base;
  try {
    base.open("/nonexistent/kobuki0", 100ms);
    FAIL() << "expected SerialError";
  } catch (const SerialError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("/nonexistent/kobuki0"), std::string::npos) << w;
    EXPECT_NE(w.find("No such file"), std::string::npos) << w;
  }
  SerialPort port;
  EXPECT_THROW(port.open("/dev/null"), SerialError);  // not a terminal
}
