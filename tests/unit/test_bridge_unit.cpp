// The base side of ncs-bridge (bridge/bridge_unit.hpp) without DDS, on the simulated Kobuki base
// over a real pseudo-terminal: the target velocity reaches the wheels through the acceleration
// limit once the run started (and not before), the watchdog commands zero when fresh inputs stop,
// a bumper halts the run with its reason, the process's stop flag stops the base, and base.csv's
// rows come out of the ring. Waits are on conditions, with generous deadlines.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "bridge/bridge_unit.hpp"
#include "bridge/kobuki_sim/base_simulator.hpp"
#include "tests/kobuki_test_util.hpp"

namespace ncs {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}

bool wait_until(const std::function<bool()>& pred, std::chrono::milliseconds deadline = 5000ms) {
  return kobuki::testing::wait_until(pred, deadline);
}

// A simulated base, and a bridge unit on its pseudo-terminal whose halts are kept.
struct Rig {
  explicit Rig(double watchdog = 0.2) : sim(sim_config()) {
    sim.start();
    cfg.device = sim.slave_path();
    cfg.watchdog = watchdog;
    unit = std::make_unique<BridgeUnit>(cfg, "qbot", 0.0, -1, -1, [this](const std::string& why) {
      std::lock_guard<std::mutex> lock(mutex);
      if (halted.empty()) halted = why;
    });
  }
  ~Rig() {
    unit.reset();
    sim.request_stop();
    sim.join();
  }
  static kobuki::SimConfig sim_config() {
    kobuki::SimConfig c;
    c.unknown_every = 0;
    return c;
  }
  int commanded_mm_s() const {
    const auto c = sim.stats().last_command;
    return c ? c->speed_mm_s : -1;
  }
  std::string halt_reason() {
    std::lock_guard<std::mutex> lock(mutex);
    return halted;
  }
  // The run started, driving at v (fresh inputs meanwhile): true once the base is commanded v.
  bool driving(double v) {
    unit->run(0, stop);
    unit->target(v);
    unit->start(now_ns());
    return feed_until([&] { return commanded_mm_s() == static_cast<int>(v * 1000); });
  }
  // Fresh inputs every 20 ms until `until` holds or the deadline passes.
  template <class Pred>
  bool feed_until(Pred until, std::chrono::milliseconds deadline = 5000ms) {
    return wait_until(
        [&] {
          unit->fresh(now_ns());
          return until();
        },
        deadline);
  }

  kobuki::BaseSimulator sim;
  BridgeConfig cfg;
  std::unique_ptr<BridgeUnit> unit;
  std::atomic<bool> stop{false};
  std::mutex mutex;
  std::string halted;
};

TEST(BridgeUnit, TheTargetReachesTheWheelsOnlyOnceStartedAndRampedByTheLimit) {
  Rig r;
  r.unit->record_base_rows();
  r.unit->run(0, r.stop);
  r.unit->target(0.3);
  ASSERT_TRUE(wait_until([&] { return r.sim.stats().commands >= 5; })) << "no commands reach the base";
  EXPECT_EQ(r.commanded_mm_s(), 0) << "commanded before the run started";
  r.unit->start(now_ns());
  // 1 m/s^2 from 0 to 0.3 m/s: a ramp of about 0.3 s, one command per feedback packet (20 ms).
  ASSERT_TRUE(r.feed_until([&] { return r.commanded_mm_s() > 0; }));
  const int first = r.commanded_mm_s();
  EXPECT_LE(first, 60) << "not ramped: the first command after the start";
  ASSERT_TRUE(r.feed_until([&] { return r.commanded_mm_s() == 300; })) << r.commanded_mm_s();
  EXPECT_GT(r.unit->accel_limited(), 0u);
  EXPECT_TRUE(r.halt_reason().empty()) << r.halt_reason();
  std::uint64_t dropped = 1;
  const std::string rows = r.unit->take_base_rows(&dropped);
  EXPECT_EQ(dropped, 0u);
  // base.csv's rows: t, mono_ns, the commanded speed (ramped up to about 0.3 m/s), measured, battery.
  double top = 0.0;
  std::size_t n = 0;
  for (std::size_t at = 0; at < rows.size(); at = rows.find('\n', at) + 1, ++n) {
    const std::size_t c1 = rows.find(',', at), c2 = rows.find(',', c1 + 1);
    top = std::max(top, std::stod(rows.substr(c2 + 1)));
  }
  EXPECT_GE(n, 6u) << rows;  // 0.3 m/s at 1 m/s^2 in steps of at most 50 ms: 6 commands at the least
  EXPECT_NEAR(top, 0.3, 0.021) << rows;
  EXPECT_TRUE(r.unit->finish()) << "the final stop was not sent";
  EXPECT_TRUE(wait_until([&] { return r.commanded_mm_s() == 0; })) << "still driving after finish()";
}

TEST(BridgeUnit, TheWatchdogCommandsZeroWhenFreshInputsStop) {
  Rig r(0.1);
  ASSERT_TRUE(r.driving(0.2)) << r.commanded_mm_s();
  // No fresh input from here: zero within the watchdog (0.1 s) and a feedback period or two.
  const auto t0 = Clock::now();
  ASSERT_TRUE(wait_until([&] { return r.commanded_mm_s() == 0; }, 2000ms));
  EXPECT_LT(Clock::now() - t0, 1000ms);
  EXPECT_EQ(r.unit->watchdog_trips(), 1u);
  EXPECT_TRUE(r.halt_reason().empty()) << "a watchdog trip is no failure: " << r.halt_reason();
  // Negative control: with fresh inputs again the base drives again.
  ASSERT_TRUE(r.feed_until([&] { return r.commanded_mm_s() == 200; })) << r.commanded_mm_s();
}

TEST(BridgeUnit, ABumperHaltsTheRunWithItsReasonAndStopsTheBase) {
  Rig r;
  ASSERT_TRUE(r.driving(0.2)) << r.commanded_mm_s();
  EXPECT_TRUE(r.halt_reason().empty()) << "halted before the bumper: " << r.halt_reason();
  ASSERT_EQ(r.sim.control("bump 1"), "ok");
  ASSERT_TRUE(r.feed_until([&] { return !r.halt_reason().empty(); }));
  EXPECT_THAT(r.halt_reason(), HasSubstr("safety stop: bumper pressed"));
  EXPECT_TRUE(r.unit->halted());
  EXPECT_TRUE(wait_until([&] { return r.commanded_mm_s() == 0; }));
}

TEST(BridgeUnit, TheProcessStopFlagStopsTheBase) {
  Rig r;
  ASSERT_TRUE(r.driving(0.2)) << r.commanded_mm_s();
  r.stop = true;
  EXPECT_TRUE(r.feed_until([&] { return r.commanded_mm_s() == 0; })) << "still driving after the stop";
  EXPECT_TRUE(r.halt_reason().empty()) << r.halt_reason();
}

}  // namespace
}  // namespace ncs
