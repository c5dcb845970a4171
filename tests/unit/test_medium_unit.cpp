// The one lockstep and real-time schedule of a shared medium (channel/medium_unit.hpp), driven as
// ncs-sim and ncs-medium drive it: a phase runs only once its last channel offered, offers go in at
// kT (uplinks) and kT + T/2 (downlinks), each channel of a phase gets one report with what was
// decided about its frames since its last one, out-of-order offers are refused; in real time a
// report is due when its frame leaves the medium, a dropped frame's at once.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

#include "channel/medium_unit.hpp"

namespace ncs {
namespace {

using ::testing::HasSubstr;

constexpr double kT = 0.1;

// 1000 bit/s and 10 header bits: a frame of p payload bits takes (p + 10) ms.
MediumConfig fifo(unsigned queue = 16) {
  MediumConfig c;
  c.mac = MacKind::Fifo, c.bit_rate = 1000.0, c.overhead_bits = 10, c.queue = queue;
  return c;
}

// Loops a and b, each with its uplink and downlink on the medium, in medium_channels' order.
std::vector<MediumChannel> two_loops() {
  std::vector<MediumChannel> out;
  for (std::size_t loop = 0; loop < 2; ++loop)
    for (const bool up : {true, false}) {
      MediumChannel c;
      c.name = std::string(loop == 0 ? "a" : "b") + (up ? ".uplink" : ".downlink");
      c.loop = loop;
      c.uplink = up;
      c.order = 1;
      out.push_back(c);
    }
  return out;
}

const Eigen::VectorXd kY = Eigen::VectorXd::Zero(1);

TEST(MediumUnit, APhaseRunsOnlyWhenItsLastChannelOffered) {
  MediumUnit m(fifo(), two_loops(), kT, 3);
  EXPECT_TRUE(m.offer_lockstep(0, 0, true, 10, kY).empty()) << "b.uplink has not offered k = 0";
  const auto up = m.offer_lockstep(2, 0, true, 30, kY);
  ASSERT_EQ(up.size(), 2u);  // one report per uplink, in channel order
  EXPECT_EQ(up[0].channel, 0u);
  EXPECT_EQ(up[1].channel, 2u);
  // Both offered at t = 0: a's 20 ms frame first, then b's 40 ms frame; both start before T/2.
  ASSERT_EQ(up[0].frames.size(), 1u);
  ASSERT_EQ(up[1].frames.size(), 1u);
  EXPECT_NEAR(up[0].frames[0].offer, 0.0, 1e-12);
  EXPECT_NEAR(up[0].frames[0].finish, 0.020, 1e-12);
  EXPECT_NEAR(up[1].frames[0].start, 0.020, 1e-12);
  EXPECT_NEAR(up[1].frames[0].finish, 0.060, 1e-12);
  // The downlinks offer at T/2.
  EXPECT_TRUE(m.offer_lockstep(1, 0, true, 10, kY).empty());
  const auto down = m.offer_lockstep(3, 0, false, 10, kY);  // b's downlink sends nothing this step
  ASSERT_EQ(down.size(), 2u);
  EXPECT_EQ(down[0].channel, 1u);
  EXPECT_EQ(down[1].channel, 3u);
  ASSERT_EQ(down[0].frames.size(), 1u);
  EXPECT_NEAR(down[0].frames[0].offer, 0.5 * kT, 1e-12);
  EXPECT_TRUE(down[1].frames.empty());
  EXPECT_EQ(m.step(), 1u);
  EXPECT_FALSE(m.done());
}

TEST(MediumUnit, AFrameDecidedInALaterPhaseIsReportedThere) {
  MediumUnit m(fifo(), two_loops(), kT, 3);
  m.offer_lockstep(0, 0, true, 60, kY);  // 70 ms from t = 0
  m.offer_lockstep(2, 0, true, 10, kY);  // waits for it: starts at 70 ms, after T/2
  m.offer_lockstep(1, 0, false, 10, kY);
  const auto down = m.offer_lockstep(3, 0, false, 10, kY);
  ASSERT_EQ(down.size(), 2u);
  EXPECT_TRUE(down[0].frames.empty() && down[1].frames.empty()) << "downlinks sent nothing";
  // b.uplink's frame started in the downlink phase's half period: its report is the uplink
  // phase's of step 1.
  m.offer_lockstep(0, 1, false, 10, kY);
  const auto up1 = m.offer_lockstep(2, 1, false, 10, kY);
  ASSERT_EQ(up1.size(), 2u);
  ASSERT_EQ(up1[1].frames.size(), 1u);
  EXPECT_EQ(up1[1].frames[0].k, 0u);
  EXPECT_NEAR(up1[1].frames[0].start, 0.070, 1e-12);
  EXPECT_NEAR(up1[1].frames[0].finish, 0.090, 1e-12);
}

TEST(MediumUnit, DecidedFramesReachTheSinkInDecisionOrder) {
  MediumUnit m(fifo(), two_loops(), kT, 0);
  std::vector<int> order;
  m.on_decided([&](const FrameOutcome& o) { order.push_back(o.channel); });
  m.offer_lockstep(2, 0, true, 10, kY);
  m.offer_lockstep(0, 0, true, 10, kY);  // the phase offers in channel order: a (0) first
  m.offer_lockstep(3, 0, true, 10, kY);
  m.offer_lockstep(1, 0, true, 10, kY);
  EXPECT_EQ(order, (std::vector<int>{0, 2, 1, 3}));
  EXPECT_TRUE(m.done());
}

TEST(MediumUnit, OutOfOrderOffersAreRefused) {
  MediumUnit m(fifo(), two_loops(), kT, 1);
  m.offer_lockstep(0, 0, true, 10, kY);
  EXPECT_THAT([&] { m.offer_lockstep(0, 0, true, 10, kY); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("a second offer of sample 0")));
  m.offer_lockstep(2, 0, true, 10, kY);  // the uplink phase of step 0 has run
  EXPECT_THAT([&] { m.offer_lockstep(2, 0, true, 10, kY); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("a phase the medium has already run")));
  for (std::uint64_t k = 0; k <= 1; ++k)
    for (std::size_t c : {1u, 3u, 0u, 2u})
      if (!(k == 0 && (c == 0 || c == 2))) m.offer_lockstep(c, k, false, 10, kY);
  EXPECT_TRUE(m.done());
  EXPECT_THAT([&] { m.offer_lockstep(0, 2, true, 10, kY); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("after the last step 1")));
}

TEST(MediumUnit, RealTimeReportsAreDueWhenTheirFramesLeave) {
  MediumUnit m(fifo(2), two_loops(), kT, 100);
  const std::int64_t t0 = 1000000000LL;  // monotonic time of sample t = 0
  const std::int64_t ms = 1000000LL;
  EXPECT_TRUE(m.due(t0).empty()) << "nothing offered yet";
  m.offer_realtime(0, 0, 0.0, 10, kY, t0);  // 20 ms on the medium
  m.offer_realtime(2, 0, 0.0, 10, kY, t0);  // waits for it
  m.offer_realtime(1, 0, 0.0, 10, kY, t0);  // the queue of 2 is full: dropped, due at once
  const auto now = m.due(t0 + ms / 1000);
  ASSERT_EQ(now.size(), 1u);
  EXPECT_EQ(now[0].channel, 1u);
  ASSERT_EQ(now[0].frames.size(), 1u);
  EXPECT_EQ(now[0].frames[0].fate, FrameFate::QueueFull);
  EXPECT_EQ(m.next_due(t0 + ms, t0 + 1000 * ms), t0 + ms + 200000LL) << "a frame waits: decide every 200 us";
  EXPECT_TRUE(m.due(t0 + 19 * ms).empty()) << "a's frame is on the medium until 20 ms";
  EXPECT_EQ(m.next_due(t0 + 21 * ms, t0 + 1000 * ms), t0 + 20 * ms) << "a's report is due at 20 ms";
  const auto a = m.due(t0 + 20 * ms);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a[0].channel, 0u);
  EXPECT_TRUE(a[0].frames[0].delivered());
  const auto b = m.due(t0 + 40 * ms);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].channel, 2u);
  EXPECT_NEAR(b[0].frames[0].start, 0.020, 1e-9);
  EXPECT_EQ(m.next_due(t0 + 40 * ms, 7), 7) << "nothing waits: the idle tick";
}

}  // namespace
}  // namespace ncs
