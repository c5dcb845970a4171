// The shared medium (channel/medium.hpp) against hand-computed schedules: fifo order and delays,
// priority arbitration order without pre-emption, tdma slot times, csma collisions and backoff with
// a fixed seed, queue-full drops, utilization = sum of frame times, lazy evaluation = eager; the
// wireless MAC (Wireless.*): its radio equations and CSMA/CA schedules computed by hand.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "channel/medium.hpp"
#include "channel/wireless.hpp"

#include <random>

namespace ncs {
namespace {

using ::testing::HasSubstr;

// 1000 bit/s and 10 header bits: a frame of p payload bits takes (p + 10) ms.
MediumConfig cfg(MacKind mac) {
  MediumConfig c;
  c.mac = mac;
  c.bit_rate = 1000.0;
  c.overhead_bits = 10;
  c.queue = 16;
  return c;
}

MediumFrame frame(int channel, std::uint64_t k, double offer, unsigned bits, int priority = 0) {
  return MediumFrame{channel, k, offer, bits, priority, {}, {}};
}

const std::vector<std::string> kTwo = {"a.uplink", "a.downlink"};
const std::vector<std::string> kThree = {"a.uplink", "b.uplink", "c.uplink"};

void expect_frame(const FrameOutcome& o, int channel, std::uint64_t k, double start, double finish) {
  EXPECT_EQ(o.channel, channel);
  EXPECT_EQ(o.k, k);
  EXPECT_TRUE(o.delivered()) << to_string(o.fate);
  EXPECT_NEAR(o.start, start, 1e-12) << "channel " << channel << " k " << k;
  EXPECT_NEAR(o.finish, finish, 1e-12) << "channel " << channel << " k " << k;
}

TEST(Medium, FifoServesInOfferOrderWithQueueingDelays) {
  Medium m(cfg(MacKind::Fifo), kTwo);
  EXPECT_DOUBLE_EQ(m.frame_time(10), 0.020);
  m.offer(frame(0, 0, 0.000, 10));  // 20 ms
  m.offer(frame(1, 0, 0.000, 30));  // 40 ms
  m.offer(frame(0, 1, 0.010, 10));  // 20 ms, waits for both
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 3u);
  expect_frame(out[0], 0, 0, 0.000, 0.020);
  expect_frame(out[1], 1, 0, 0.020, 0.060);
  expect_frame(out[2], 0, 1, 0.060, 0.080);
  EXPECT_NEAR(out[1].queue_delay(), 0.020, 1e-12);
  EXPECT_NEAR(out[2].queue_delay(), 0.050, 1e-12);
  EXPECT_NEAR(out[2].medium_delay(), 0.070, 1e-12);
  EXPECT_EQ(m.stats().frames, 3u);
  EXPECT_EQ(m.stats().drops, 0u);
}

TEST(Medium, PriorityLowerValueWinsAndAStartedFrameIsNotPreempted) {
  Medium m(cfg(MacKind::Priority), kThree);
  m.offer(frame(0, 0, 0.0, 10, 2));
  m.offer(frame(1, 0, 0.0, 10, 1));
  m.offer(frame(2, 0, 0.0, 10, 3));
  // An urgent frame offered while c's frame is on the medium waits for it, then beats a.
  m.offer(frame(0, 1, 0.045, 10, 2));
  m.offer(frame(1, 1, 0.050, 10, 1));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 5u);
  expect_frame(out[0], 1, 0, 0.00, 0.02);  // arbitration at 0: b (1) < a (2) < c (3)
  expect_frame(out[1], 0, 0, 0.02, 0.04);
  expect_frame(out[2], 2, 0, 0.04, 0.06);  // a's k=1 at 0.045 and b's k=1 at 0.05 wait for c
  expect_frame(out[3], 1, 1, 0.06, 0.08);  // arbitration at 0.06: b first although a came first
  expect_frame(out[4], 0, 1, 0.08, 0.10);
}

TEST(Medium, TdmaStartsEachFrameAtTheBeginningOfItsOwnSlot) {
  MediumConfig c = cfg(MacKind::Tdma);
  c.slot = 0.030;
  c.schedule = {"a.downlink", "a.uplink"};  // slot 0 downlink, slot 1 uplink, cycle 60 ms
  Medium m(c, kTwo);
  m.offer(frame(0, 0, 0.000, 10));  // uplink: its slot starts at 30 ms
  m.offer(frame(0, 1, 0.010, 10));  // uplink again: the next uplink slot, 90 ms
  m.offer(frame(1, 0, 0.065, 5));   // downlink: slot 0 of the next cycle, 120 ms
  m.offer(frame(1, 1, 0.070, 25));  // 35 ms > 30 ms slot: dropped
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 4u);  // in the order decided: the 30 ms start before the offer at 70 ms
  expect_frame(out[0], 0, 0, 0.030, 0.050);
  EXPECT_EQ(out[1].fate, FrameFate::SlotTooShort);
  EXPECT_EQ(out[1].k, 1u);
  expect_frame(out[2], 0, 1, 0.090, 0.110);
  expect_frame(out[3], 1, 0, 0.120, 0.135);
  EXPECT_EQ(m.stats().drops, 1u);
}

TEST(Medium, TdmaDefaultScheduleGivesEachAttachedChannelOneSlot) {
  MediumConfig c = cfg(MacKind::Tdma);
  c.slot = 0.025;
  Medium m(c, kThree);  // slots a, b, c: 0, 25, 50 ms
  m.offer(frame(2, 0, 0.0, 5));
  m.offer(frame(1, 0, 0.0, 5));
  m.offer(frame(0, 0, 0.0, 5));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 3u);
  expect_frame(out[0], 0, 0, 0.000, 0.015);
  expect_frame(out[1], 1, 0, 0.025, 0.040);
  expect_frame(out[2], 2, 0, 0.050, 0.065);
}

TEST(Medium, TdmaScheduleNamingNoAttachedChannelIsRefused) {
  MediumConfig c = cfg(MacKind::Tdma);
  c.slot = 0.01;
  c.schedule = {"a.uplink", "z.uplink"};
  try {
    Medium m(c, kTwo);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("schedule: 'z.uplink'"));
  }
  c.schedule = {"a.uplink"};
  EXPECT_THROW(Medium(c, kTwo), std::invalid_argument);  // a.downlink owns no slot
}

// Seed 7: the first two draws of mt19937_64 are odd then even (r = 1, r = 0 in a window of 2).
TEST(Medium, CsmaTwoSimultaneousStartsCollideThenBackOff) {
  MediumConfig c = cfg(MacKind::Csma);
  c.propagation = 0.001;
  c.backoff_slot = 0.005;
  c.seed = 7;
  Medium m(c, kTwo);
  m.offer(frame(0, 0, 0.0, 10));
  m.offer(frame(1, 0, 0.0, 10));
  const auto out = m.advance(1.0);
  // Collision at 0, medium busy until 1 ms; a backs off 1 slot (6 ms), b 0 slots (1 ms): b goes at
  // 1 ms; a senses it at 6 ms and goes when it ends (21 ms).
  ASSERT_EQ(out.size(), 2u);
  expect_frame(out[0], 1, 0, 0.001, 0.021);
  expect_frame(out[1], 0, 0, 0.021, 0.041);
  EXPECT_EQ(out[0].collisions, 1);
  EXPECT_EQ(out[1].collisions, 1);
  EXPECT_EQ(m.stats().collisions, 1u);
  EXPECT_NEAR(m.stats().busy_time, 0.001 + 0.020 + 0.020, 1e-12);
}

// Seed 1: draws mod 2 = 0, 0; mod 4 = 2, 2; mod 8 = 0, 1.
TEST(Medium, CsmaDeferredStationsCollideAtTheEndOfATransmission) {
  MediumConfig c = cfg(MacKind::Csma);
  c.propagation = 0.001;
  c.backoff_slot = 0.005;
  c.seed = 1;
  Medium m(c, kThree);
  m.offer(frame(0, 0, 0.000, 10));  // alone: 0..20 ms
  m.offer(frame(1, 0, 0.005, 10));  // senses a: defers to 20 ms
  m.offer(frame(2, 0, 0.010, 10));  // likewise
  const auto out = m.advance(1.0);
  // 20 ms: b and c collide (busy to 21 ms), r = 0, 0 -> collide again at 21 ms (busy to 22 ms),
  // r = 2, 2 -> both at 32 ms, collide (busy to 33 ms), r = 0, 1 -> b at 33 ms, c at 38 ms defers to 53 ms.
  ASSERT_EQ(out.size(), 3u);
  expect_frame(out[0], 0, 0, 0.000, 0.020);
  expect_frame(out[1], 1, 0, 0.033, 0.053);
  expect_frame(out[2], 2, 0, 0.053, 0.073);
  EXPECT_EQ(out[1].collisions, 3);
  EXPECT_EQ(out[2].collisions, 3);
  EXPECT_EQ(m.stats().collisions, 3u);
}

TEST(Medium, CsmaDropsAFrameAfterMaxAttemptsCollisions) {
  MediumConfig c = cfg(MacKind::Csma);
  c.propagation = 0.001;
  c.backoff_slot = 0.005;
  c.seed = 1;
  c.max_attempts = 2;
  Medium m(c, kThree);
  m.offer(frame(0, 0, 0.000, 10));
  m.offer(frame(1, 0, 0.005, 10));
  m.offer(frame(2, 0, 0.010, 10));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 3u);
  expect_frame(out[0], 0, 0, 0.000, 0.020);
  EXPECT_EQ(out[1].fate, FrameFate::Collisions);
  EXPECT_EQ(out[2].fate, FrameFate::Collisions);
  EXPECT_EQ(m.stats().collisions, 2u);
  EXPECT_EQ(m.stats().drops, 2u);
}

TEST(Medium, CsmaStartsFartherApartThanThePropagationDoNotCollide) {
  MediumConfig c = cfg(MacKind::Csma);
  c.propagation = 0.001;
  Medium m(c, kTwo);
  m.offer(frame(0, 0, 0.0000, 10));
  m.offer(frame(1, 0, 0.0015, 10));  // 1.5 ms later: senses the first, defers
  auto out = m.advance(0.09);
  EXPECT_EQ(m.stats().collisions, 0u);
  ASSERT_EQ(out.size(), 2u);
  expect_frame(out[0], 0, 0, 0.000, 0.020);
  expect_frame(out[1], 1, 0, 0.020, 0.040);
  m.offer(frame(0, 1, 0.1000, 10));
  m.offer(frame(1, 1, 0.1005, 10));  // within 1 ms: collides
  out = m.advance(1.0);
  EXPECT_GE(m.stats().collisions, 1u);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_GE(out[0].collisions, 1);
  EXPECT_GE(out[1].collisions, 1);
}

TEST(Medium, AFullQueueDropsAndCounts) {
  MediumConfig c = cfg(MacKind::Fifo);
  c.queue = 2;
  Medium m(c, kTwo);
  m.offer(frame(0, 0, 0.0, 10));
  m.offer(frame(1, 0, 0.0, 10));
  m.offer(frame(0, 1, 0.0, 10));    // two are waiting: dropped
  m.offer(frame(1, 1, 0.025, 10));  // the first started at 0, one waits: accepted
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 4u);
  EXPECT_EQ(out[0].fate, FrameFate::QueueFull);
  EXPECT_EQ(out[0].channel, 0);
  EXPECT_EQ(out[0].k, 1u);
  expect_frame(out[3], 1, 1, 0.040, 0.060);
  EXPECT_EQ(m.stats().drops, 1u);
  EXPECT_EQ(m.stats().delivered, 3u);
}

TEST(Medium, UtilizationIsTheSumOfFrameTimesOverTheRun) {
  for (const MacKind mac : {MacKind::Fifo, MacKind::Priority}) {
    MediumConfig c = cfg(mac);
    c.queue = 1000;
    Medium m(c, kTwo);
    double sum = 0;
    const double T = 0.05;
    for (std::uint64_t k = 0; k < 100; ++k) {  // offered load 30 + 40 ms per 50 ms: 1.4
      m.offer(frame(0, k, static_cast<double>(k) * T, 20, 1));
      m.offer(frame(1, k, static_cast<double>(k) * T, 30, 2));
      sum += m.frame_time(20) + m.frame_time(30);
    }
    m.advance(1e9);
    EXPECT_NEAR(m.stats().offered_time, sum, 1e-9);
    EXPECT_NEAR(m.stats().offered_time / (100 * T), 1.4, 1e-9);
    EXPECT_NEAR(m.stats().busy_time, sum, 1e-9);  // nothing dropped: every offered frame went
    EXPECT_EQ(m.stats().drops, 0u);
  }
}

TEST(Medium, AdvancingInSmallStepsGivesTheSameScheduleAsAtOnce) {
  for (const MacKind mac : {MacKind::Fifo, MacKind::Priority, MacKind::Tdma, MacKind::Csma, MacKind::RoundRobin,
                            MacKind::Fdma, MacKind::Switched}) {
    MediumConfig c = cfg(mac);
    c.slot = 0.03;
    c.propagation = 0.0005;
    c.queue = 4;
    std::vector<FrameOutcome> lazy, eager;
    Medium a(c, kThree), b(c, kThree);
    for (std::uint64_t k = 0; k < 60; ++k) {
      const double t = static_cast<double>(k) * 0.02;
      for (int ch = 0; ch < 3; ++ch) {
        const MediumFrame f = frame(ch, k, t, 3 + static_cast<unsigned>((k * 7 + ch * 3) % 11), ch);
        a.offer(f);
        b.offer(f);
      }
      for (const auto& o : a.advance(t + 0.01)) lazy.push_back(o);
    }
    for (const auto& o : a.advance(1e9)) lazy.push_back(o);
    eager = b.advance(1e9);
    ASSERT_EQ(lazy.size(), eager.size()) << to_string(mac);
    for (std::size_t i = 0; i < lazy.size(); ++i) {
      EXPECT_EQ(lazy[i].channel, eager[i].channel);
      EXPECT_EQ(lazy[i].k, eager[i].k);
      EXPECT_EQ(lazy[i].fate, eager[i].fate);
      EXPECT_EQ(lazy[i].start, eager[i].start);
    }
  }
}

// 1000 bit/s, 10 header bits: the token takes 11 ms to pass; frames of 10 bits take 20 ms.
TEST(Medium, RoundRobinTheTokenHolderSendsOneFrameAndPassesTheToken) {
  Medium m(cfg(MacKind::RoundRobin), kThree);
  EXPECT_DOUBLE_EQ(m.token_time(), 0.011);
  m.offer(frame(1, 0, 0.000, 10));
  m.offer(frame(2, 0, 0.000, 10));
  m.offer(frame(0, 0, 0.005, 10));
  m.offer(frame(2, 1, 0.006, 10));
  const auto out = m.advance(0.5);
  ASSERT_EQ(out.size(), 4u);
  // t = 0: the token is at a (nothing offered yet); b at 11 ms; c after b's frame and a pass;
  // a after c's; c's second frame waits for the token's next visit, one frame per visit.
  expect_frame(out[0], 1, 0, 0.011, 0.031);
  expect_frame(out[1], 2, 0, 0.042, 0.062);
  expect_frame(out[2], 0, 0, 0.073, 0.093);
  expect_frame(out[3], 2, 1, 0.115, 0.135);  // a -> b (nothing, 104 ms) -> c at 115 ms
  // Idle: the token goes round every 33 ms; a frame offered at 1 s is sent at a's first visit
  // after it: from c's pass at 135 + 11 = 146 ms (a), visits of a at 146 + 33 j ms.
  m.offer(frame(0, 1, 1.0, 10));
  const auto later = m.advance(2.0);
  ASSERT_EQ(later.size(), 1u);
  expect_frame(later[0], 0, 1, 0.146 + 26 * 0.033, 0.146 + 26 * 0.033 + 0.020);  // 1.004 s
}

TEST(Medium, RoundRobinFollowsTheScheduleAndCountsOnlyFramesAsBusy) {
  MediumConfig c = cfg(MacKind::RoundRobin);
  c.schedule = {"a.uplink", "a.uplink", "a.downlink"};  // a twice per round
  Medium m(c, kTwo);
  for (std::uint64_t k = 0; k < 3; ++k) m.offer(frame(0, k, 0.0, 10));
  m.offer(frame(1, 0, 0.0, 10));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 4u);
  expect_frame(out[0], 0, 0, 0.000, 0.020);        // position 0 (a)
  expect_frame(out[1], 0, 1, 0.031, 0.051);        // position 1 (a)
  expect_frame(out[2], 1, 0, 0.062, 0.082);        // position 2 (downlink)
  expect_frame(out[3], 0, 2, 0.093, 0.113);        // position 0 again
  EXPECT_NEAR(m.stats().busy_time, 0.080, 1e-12);  // the token's passes are not frames
}

TEST(Medium, RoundRobinIdleTokenTimesDoNotDependOnTheHorizons) {
  MediumConfig c = cfg(MacKind::RoundRobin);
  c.bit_rate = 1e6;  // the token passes in 11 us: many passes between sparse frames
  std::vector<FrameOutcome> fine;
  Medium a(c, kThree), b(c, kThree);
  for (std::uint64_t k = 0; k < 40; ++k) {
    const double t = 0.0137 * static_cast<double>(k * k % 17) + 0.25 * static_cast<double>(k);
    const MediumFrame f = frame(static_cast<int>(k % 3), k, t, 8);
    a.offer(f);
    b.offer(f);
    for (int i = 1; i <= 7; ++i)
      for (const auto& o : a.advance(t + 0.00031 * i)) fine.push_back(o);
  }
  for (const auto& o : a.advance(1e9)) fine.push_back(o);
  const auto once = b.advance(1e9);
  ASSERT_EQ(fine.size(), 40u);
  ASSERT_EQ(once.size(), 40u);
  for (std::size_t i = 0; i < fine.size(); ++i) {
    EXPECT_EQ(fine[i].k, once[i].k);
    EXPECT_EQ(fine[i].start, once[i].start) << "frame " << i;  // exactly, not nearly
    EXPECT_GE(fine[i].start, fine[i].offer);
    EXPECT_LT(fine[i].start - fine[i].offer, 3 * b.token_time() + 1e-12);  // at most one round idle
  }
}

// fdma: two channels, a band each of 500 bit/s: a 10-bit frame takes 40 ms, a 30-bit one 80 ms.
TEST(Medium, FdmaChannelsSendAtTheirShareWithoutWaitingForEachOther) {
  Medium m(cfg(MacKind::Fdma), kTwo);
  EXPECT_NEAR(m.frame_time_on(0, 10), 0.040, 1e-12);
  m.offer(frame(0, 0, 0.000, 10));
  m.offer(frame(1, 0, 0.000, 30));
  m.offer(frame(0, 1, 0.010, 10));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 3u);
  expect_frame(out[0], 0, 0, 0.000, 0.040);
  expect_frame(out[1], 1, 0, 0.000, 0.080);        // at the same time, on its own band
  expect_frame(out[2], 0, 1, 0.040, 0.080);        // waits for its own band only
  EXPECT_NEAR(m.stats().busy_time, 0.080, 1e-12);  // 80 bits at 1000 bit/s
}

TEST(Medium, FdmaBandsFollowTheSchedule) {
  MediumConfig c = cfg(MacKind::Fdma);
  c.schedule = {"a.uplink", "a.uplink", "a.downlink"};  // 2/3 and 1/3 of the bit rate
  Medium m(c, kTwo);
  m.offer(frame(0, 0, 0.0, 10));
  m.offer(frame(1, 0, 0.0, 10));
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 2u);
  expect_frame(out[0], 0, 0, 0.0, 0.030);
  expect_frame(out[1], 1, 0, 0.0, 0.060);
  MediumConfig bad = cfg(MacKind::Fdma);
  bad.schedule = {"a.uplink"};
  try {
    Medium n(bad, kTwo);
    FAIL() << "a channel without a band was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("'a.downlink' is attached to this medium but owns no band"));
  }
}

// switched: 1000 bit/s links, 10-bit frames take 20 ms on each link, 1 ms through the switch.
MediumConfig switched(long queue, bool shared = false) {
  MediumConfig c = cfg(MacKind::Switched);
  c.switch_latency = 0.001;
  c.queue = queue;
  c.shared_buffer = shared;
  return c;
}

TEST(Medium, SwitchedStoresAndForwardsThroughTheOutputPortsQueue) {
  // a and b send from ports of their own to one controller port; c from its own port to another.
  Medium m(switched(16), kThree, {{"s1", "ctl"}, {"s2", "ctl"}, {"s3", "other"}});
  m.offer(frame(0, 0, 0.000, 10));
  m.offer(frame(1, 0, 0.000, 10));
  m.offer(frame(2, 0, 0.000, 10));
  m.offer(frame(0, 1, 0.005, 10));  // behind a's first frame on the s1 link
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 4u);
  // in at 0-20 ms, in the ctl queue at 21 ms: a first (lower index), b after it on the ctl link.
  expect_frame(out[0], 0, 0, 0.000, 0.041);
  expect_frame(out[1], 2, 0, 0.000, 0.041);  // its own ports: at the same time
  expect_frame(out[2], 1, 0, 0.000, 0.061);
  // a's second frame: on the s1 link at 20-40 ms, in the ctl queue at 41 ms as b starts out.
  expect_frame(out[3], 0, 1, 0.020, 0.081);
  EXPECT_EQ(m.stats().drops, 0u);
  EXPECT_NEAR(m.stats().busy_time, 0.080, 1e-12);  // each frame's time once
}

TEST(Medium, SwitchedDropsAtAFullOutputQueueEachPortOrShared) {
  for (const bool shared : {false, true}) {
    // a, b, c into the ctl port at once with room for one waiting frame: a goes out at 21 ms, b
    // waits, c is dropped; d (b's ports reversed) comes back to s1 and finds room only per port.
    const std::vector<std::string> four = {"a.uplink", "b.uplink", "c.uplink", "a.downlink"};
    Medium m(switched(1, shared), four, {{"s1", "ctl"}, {"s2", "ctl"}, {"s3", "ctl"}, {"s4", "s1"}});
    for (int ch = 0; ch < 3; ++ch) m.offer(frame(ch, 0, 0.000, 10));
    m.offer(frame(3, 0, 0.000, 10));
    const auto out = m.advance(1.0);
    ASSERT_EQ(out.size(), 4u) << "shared " << shared;
    std::vector<FrameFate> fates(4, FrameFate::Waiting);
    for (const auto& o : out) fates[static_cast<std::size_t>(o.channel)] = o.fate;
    EXPECT_EQ(fates[0], FrameFate::Delivered);
    EXPECT_EQ(fates[1], FrameFate::Delivered);
    EXPECT_EQ(fates[2], FrameFate::QueueFull);
    // d reaches s1's queue at 21 ms, after a left ctl's and b waits there: shared, the one place is taken.
    EXPECT_EQ(fates[3], shared ? FrameFate::QueueFull : FrameFate::Delivered) << "shared " << shared;
  }
}

TEST(Medium, SwitchedRefusesAChannelFromAndToOnePort) {
  try {
    Medium m(switched(4), kTwo, {{"p", "q"}, {"q", "q"}});
    FAIL() << "a channel from and to port q was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("channel 'a.downlink' sends from and to the same port 'q'"));
  }
}

TEST(Medium, OffersGoingBackInTimeAreRefused) {
  Medium m(cfg(MacKind::Fifo), kTwo);
  m.offer(frame(0, 0, 0.5, 10));
  EXPECT_THROW(m.offer(frame(1, 0, 0.4, 10)), std::invalid_argument);
  EXPECT_THROW(m.offer(frame(1, 0, 0.6, 0)), std::invalid_argument);
  m.advance(0.9);
  EXPECT_THROW(m.offer(frame(1, 0, 0.8, 10)), std::invalid_argument);
}

// ---- wireless: 802.15.4 defaults (250 kbit/s, 192 us preamble, 88 header bits, backoff unit 320 us,
// CCA 128 us, turnaround 192 us, ACK 192 us after the frame, lasting 192 + 40 / 250e3 s = 352 us,
// ACK wait 864 us). A frame of 32 payload bits lasts 192 us + 120 / 250e3 s = 672 us.
MediumConfig wireless_cfg() {
  MediumConfig c;
  c.mac = MacKind::Wireless;
  const WirelessDefaults d = wireless_defaults(WirelessProfile::Ieee802154);
  c.bit_rate = d.bit_rate;
  c.overhead_bits = d.overhead_bits;
  c.preamble = d.preamble;
  c.unit_backoff = d.unit_backoff;
  c.cca_time = d.cca_time;
  c.turnaround = d.turnaround;
  c.min_be = d.min_be;
  c.max_be = d.max_be;
  c.max_backoffs = d.max_backoffs;
  c.max_retries = d.max_retries;
  c.ack_bits = d.ack_bits;
  c.ack_delay = d.ack_delay;
  c.ack_wait = d.ack_wait;
  c.tx_power = d.tx_power;
  c.noise_floor = d.noise_floor;
  c.sensitivity = d.sensitivity;
  c.cca_threshold = d.sensitivity + 10.0;
  c.seed = 7;
  return c;
}

MediumFrame radio(int channel, std::uint64_t k, double offer, unsigned bits, Point from, Point to) {
  MediumFrame f{channel, k, offer, bits, 0, {}, {}};
  f.from = from;
  f.to = to;
  return f;
}

constexpr double kUs = 1e-6;

TEST(Wireless, RadioModelFollowsItsEquations) {
  const MediumConfig c = wireless_cfg();
  EXPECT_DOUBLE_EQ(received_dbm(c, 1.0), -40.0);
  EXPECT_DOUBLE_EQ(received_dbm(c, 0.2), -40.0);                            // closer than d0 counts as d0
  EXPECT_NEAR(received_dbm(c, 10.0), -70.0, 1e-12);                         // a = 3: 30 dB per decade
  EXPECT_NEAR(sensitivity_distance(c), std::pow(10.0, 45.0 / 30.0), 1e-9);  // -85 dBm at 31.6 m
  EXPECT_NEAR(received_dbm(c, sensitivity_distance(c)), c.sensitivity, 1e-9);
  // 802.15.4 Annex E at 0 dB and -3 dB (values of the formula, summed by hand in double precision).
  EXPECT_NEAR(bit_error_rate(BerModel::Oqpsk, 1.0), 1.6152668792294804e-04, 1e-15);
  EXPECT_NEAR(bit_error_rate(BerModel::Oqpsk, std::pow(10.0, -0.3)), 1.6418637781814748e-02, 1e-13);
  EXPECT_DOUBLE_EQ(bit_error_rate(BerModel::Oqpsk, 0.0), 0.5);
  EXPECT_NEAR(frame_error_rate(BerModel::Oqpsk, 1.0, 120), 1.919809172562148e-02, 1e-13);
  EXPECT_DOUBLE_EQ(bit_error_rate(BerModel::Dbpsk, 2.0), 0.5 * std::exp(-2.0));
  double last = 1.0;  // the error probability falls with SINR and grows with the frame's length
  for (double db = -10; db <= 10; db += 0.5) {
    const double per = frame_error_rate(BerModel::Oqpsk, std::pow(10.0, db / 10), 120);
    EXPECT_LE(per, last);
    EXPECT_GE(frame_error_rate(BerModel::Oqpsk, std::pow(10.0, db / 10), 240), per);
    last = per;
  }
}

TEST(Wireless, OneFrameAloneBacksOffSensesSendsAndIsAcknowledged) {
  Medium m(wireless_cfg(), kTwo);
  EXPECT_NEAR(m.frame_time(32), 672 * kUs, 1e-15);
  m.offer(radio(0, 0, 0.0, 32, {1, 0}, {0, 0}));        // 1 m: -40 dBm, SNR 60 dB, PER 0
  m.offer(radio(0, 1, 100 * kUs, 32, {1, 0}, {0, 0}));  // waits for the first's ACK
  const auto out = m.advance(1.0);
  std::mt19937_64 g(7);  // the draws in event order: backoff, data reception, ACK reception, backoff
  const double r0 = static_cast<double>(g() % 8);
  g();
  g();
  const double r1 = static_cast<double>(g() % 8);
  const double start0 = r0 * 320 * kUs + 128 * kUs + 192 * kUs;  // backoff, CCA, turnaround
  const double end0 = start0 + 672 * kUs;
  const double ack_end = end0 + 192 * kUs + 352 * kUs;
  const double start1 = ack_end + r1 * 320 * kUs + 128 * kUs + 192 * kUs;
  ASSERT_EQ(out.size(), 2u);
  expect_frame(out[0], 0, 0, start0, end0);
  expect_frame(out[1], 0, 1, start1, start1 + 672 * kUs);
  EXPECT_EQ(out[0].collisions, 0);
  EXPECT_EQ(m.stats().delivered, 2u);
  EXPECT_EQ(m.air()->stats().acks, 2u);
  EXPECT_NEAR(m.stats().busy_time, 2 * (672 + 352) * kUs, 1e-15);
  EXPECT_EQ(m.waiting(), 0u);
}

TEST(Wireless, TwoFramesOnTheAirTogetherInterfereAndTheWeakerRetries) {
  MediumConfig c = wireless_cfg();
  c.min_be = c.max_be = 0;  // no random backoff: both sense at 128 us and send at 320 us
  Medium m(c, kTwo);
  m.offer(radio(0, 0, 0.0, 32, {0, 0}, {3, 0}));  // a: 3 m to its receiver
  m.offer(radio(1, 0, 0.0, 32, {3, 1}, {3, 2}));  // b: 1 m from a's receiver, 1 m to its own
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 2u);
  // b at its receiver: SIR 30 * log10(sqrt(13)) = 16.7 dB: received. a at its receiver: SIR -14.3 dB,
  // PER 1 - 1e-27 = 1: lost, no ACK; its retry at 992 + 864 us senses at 1984 us (b's ACK ended at
  // 1536 us) and goes alone at 2176 us.
  expect_frame(out[0], 1, 0, 320 * kUs, 992 * kUs);
  expect_frame(out[1], 0, 0, 2176 * kUs, 2848 * kUs);
  EXPECT_EQ(out[0].collisions, 0);
  EXPECT_EQ(out[1].collisions, 1);
  EXPECT_EQ(m.stats().collisions, 1u);
  EXPECT_EQ(m.air()->stats().transmissions, 3u);
  EXPECT_EQ(m.air()->stats().data_lost, 1u);
  // The same two frames far from each other's receivers: both received at once.
  Medium apart(c, kTwo);
  apart.offer(radio(0, 0, 0.0, 32, {0, 0}, {1, 0}));
  apart.offer(radio(1, 0, 0.0, 32, {100, 0}, {101, 0}));
  const auto both = apart.advance(1.0);
  ASSERT_EQ(both.size(), 2u);
  expect_frame(both[0], 0, 0, 320 * kUs, 992 * kUs);
  expect_frame(both[1], 1, 0, 320 * kUs, 992 * kUs);
}

TEST(Wireless, BeyondTheSensitivityDistanceEveryRetryIsLostThenTheFrameIsDropped) {
  MediumConfig c = wireless_cfg();
  c.min_be = c.max_be = 0;
  Medium m(c, kTwo);
  m.offer(radio(0, 0, 0.0, 32, {0, 0}, {32, 0}));  // 32 m > 31.6 m: -85.2 dBm < sensitivity
  EXPECT_TRUE(m.advance(7424 * kUs - 1e-9).empty());
  // Each attempt: CCA 128 + turnaround 192 + frame 672 + ACK wait 864 = 1856 us; the fourth's
  // wait ends at 4 * 1856 = 7424 us: the third retry was the last.
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].fate, FrameFate::Retries);
  EXPECT_EQ(to_string(out[0].fate), "retries");
  EXPECT_EQ(out[0].collisions, 4);
  EXPECT_EQ(m.air()->stats().transmissions, 4u);
  EXPECT_EQ(m.stats().drops, 1u);
  EXPECT_EQ(m.stats().delivered, 0u);
  // Just inside the sensitivity distance the same frame goes through at once.
  Medium in(c, kTwo);
  in.offer(radio(0, 0, 0.0, 32, {0, 0}, {20, 0}));
  const auto ok = in.advance(1.0);
  ASSERT_EQ(ok.size(), 1u);
  expect_frame(ok[0], 0, 0, 320 * kUs, 992 * kUs);
}

TEST(Wireless, ABusyChannelAtEveryCcaDropsTheFrameForChannelAccess) {
  MediumConfig c = wireless_cfg();
  c.min_be = c.max_be = 0;
  Medium m(c, kTwo);
  m.offer(radio(1, 0, 0.0, 100000, {1, 0}, {2, 0}));     // b on the air from 320 us for 0.4 s
  m.offer(radio(0, 0, 1000 * kUs, 32, {0, 0}, {0, 1}));  // a senses -40 dBm >= -75 dBm five times
  const auto out = m.advance(0.1);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].channel, 0);
  EXPECT_EQ(out[0].fate, FrameFate::ChannelAccess);
  EXPECT_EQ(to_string(out[0].fate), "channel_access");
  EXPECT_EQ(m.air()->stats().busy_cca, 5u);  // NB 1..5 > macMaxCSMABackoffs 4
  EXPECT_EQ(m.waiting(), 1u);                // b still on the air
  const auto rest = m.still_waiting();
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0].channel, 1);
  // Far away (the power at a below the CCA threshold: a hidden sender) a sends at once.
  Medium hidden(c, kTwo);
  hidden.offer(radio(1, 0, 0.0, 100000, {1000, 0}, {1001, 0}));
  hidden.offer(radio(0, 0, 1000 * kUs, 32, {0, 0}, {0, 1}));
  const auto sent = hidden.advance(0.1);
  ASSERT_EQ(sent.size(), 1u);
  expect_frame(sent[0], 0, 0, 1320 * kUs, 1992 * kUs);
}

// The frames of two loops on one air, draws deciding (noise near the PER slope).
std::vector<MediumFrame> drawn_frames(std::size_t n, double spread) {
  std::vector<MediumFrame> frames;
  std::mt19937_64 g(3);
  for (std::uint64_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k) * 0.002;
    const double d = 0.5 + static_cast<double>(g() % 100) * spread;
    frames.push_back(radio(0, k, t, 10 + static_cast<unsigned>(g() % 50), {d, 0}, {0, 0}));
    frames.push_back(radio(2, k, t, 20, {0, 0.7}, {0, 0}));
    frames.push_back(radio(1, k, t + 0.001, 8, {0, 0}, {d, 0}));
    frames.push_back(radio(3, k, t + 0.001, 8, {0, 0}, {0, 0.7}));
  }
  return frames;
}

std::vector<FrameOutcome> schedule(const MediumConfig& c, const std::vector<MediumFrame>& frames) {
  Medium m(c, {"a.uplink", "a.downlink", "b.uplink", "b.downlink"});
  for (const auto& f : frames) m.offer(f);
  return m.advance(100.0);
}

// Two schedules frame for frame; returns how many frames were dropped.
std::size_t expect_same_schedule(const std::vector<FrameOutcome>& a, const std::vector<FrameOutcome>& b) {
  EXPECT_EQ(a.size(), b.size());
  std::size_t dropped = 0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    EXPECT_EQ(a[i].channel, b[i].channel);
    EXPECT_EQ(a[i].k, b[i].k);
    EXPECT_EQ(a[i].fate, b[i].fate);
    EXPECT_EQ(a[i].start, b[i].start);
    EXPECT_EQ(a[i].finish, b[i].finish);
    EXPECT_EQ(a[i].collisions, b[i].collisions);
    dropped += a[i].delivered() ? 0 : 1;
  }
  return dropped;
}

TEST(Wireless, AdvancingInSmallStepsGivesTheSameScheduleAsAtOnce) {
  MediumConfig c = wireless_cfg();
  c.noise_floor = -60;  // SNR near the PER slope: draws decide
  const auto frames = drawn_frames(400, 0.01);
  Medium eager(c, {"a.uplink", "a.downlink", "b.uplink", "b.downlink"});
  std::vector<FrameOutcome> a;
  for (std::size_t i = 0; i < frames.size(); ++i) {  // up to each next offer, and once in between
    eager.offer(frames[i]);
    const double next = i + 1 < frames.size() ? frames[i + 1].offer : 10.0;
    for (const double h : {0.5 * (frames[i].offer + next), next})
      for (const auto& o : eager.advance(h)) a.push_back(o);
  }
  for (const auto& o : eager.advance(10.0)) a.push_back(o);
  const auto b = schedule(c, frames);  // all offers, then at once
  ASSERT_EQ(a.size(), frames.size());
  const std::size_t dropped = expect_same_schedule(a, b);
  EXPECT_GT(a.size() - dropped, 100u);  // both fates occur: the comparison covers the draws
  EXPECT_GT(dropped, 10u);
}

TEST(Wireless, PathLossExpressionOfTheModelGivesTheModelsSchedule) {
  MediumConfig model = wireless_cfg();
  model.noise_floor = -60;
  MediumConfig expr = model;
  expr.path_loss_expr = "40 + 30 * log10(max(d, 1))";  // p0 = 40 dB, a = 3, d0 = 1 m: the model, written out
  expr.path_loss_p0 = 0;                               // unused with an expression
  expr.path_loss_exponent = 9;
  const auto frames = drawn_frames(300, 0.01);
  const auto a = schedule(model, frames), b = schedule(expr, frames);
  ASSERT_EQ(a.size(), frames.size());
  EXPECT_GT(expect_same_schedule(a, b), 10u);  // the draws decide: equal fates are a comparison of the powers
  // Another loss changes the schedule (else the comparison above could not fail).
  MediumConfig lossier = expr;
  lossier.path_loss_expr = "57 + 30 * log10(max(d, 1))";  // 17 dB more: the noise floor now matters
  const auto c = schedule(lossier, frames);
  ASSERT_EQ(c.size(), a.size());
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    differ += a[i].fate != c[i].fate || a[i].start != c[i].start || a[i].finish != c[i].finish ? 1 : 0;
  EXPECT_GT(differ, 10u);
}

TEST(Wireless, PathLossExpressionWithAWallLosesTheFramesBehindIt) {
  MediumConfig c = wireless_cfg();
  c.min_be = c.max_be = 0;
  c.path_loss_expr = "40 + 30 * log10(max(d, 1)) + (d > 4 ? 100 : 0)";  // a wall 4 m from the receiver
  Medium behind(c, kTwo);
  behind.offer(radio(0, 0, 0.0, 32, {5, 0}, {0, 0}));  // the model alone: -61 dBm, received
  const auto lost = behind.advance(1.0);
  ASSERT_EQ(lost.size(), 1u);
  EXPECT_EQ(lost[0].fate, FrameFate::Retries);
  EXPECT_EQ(behind.air()->stats().transmissions, 4u);  // the first attempt and 3 retries, each lost
  Medium before(c, kTwo);
  before.offer(radio(0, 0, 0.0, 32, {3, 0}, {0, 0}));
  const auto ok = before.advance(1.0);
  ASSERT_EQ(ok.size(), 1u);
  expect_frame(ok[0], 0, 0, 320 * kUs, 992 * kUs);
  // The check of the scenario field: empty or a valid expression of d, else what is wrong.
  EXPECT_EQ(path_loss_expr_error(""), "");
  EXPECT_EQ(path_loss_expr_error("40 + 20 * log10(d)"), "");
  EXPECT_THAT(path_loss_expr_error("40 + 20 * log10(r)"), ::testing::HasSubstr("unknown name 'r'; variables are d"));
  EXPECT_THROW(compile_path_loss("40 + t"), ExpressionError);  // no time: the loss depends on d only
}

TEST(Wireless, QueueBoundsEachRadiosFramesNotDone) {
  MediumConfig c = wireless_cfg();
  c.queue = 2;
  Medium m(c, kTwo);
  m.offer(radio(0, 0, 0.0, 32, {1, 0}, {0, 0}));
  m.offer(radio(0, 1, 0.0, 32, {1, 0}, {0, 0}));
  m.offer(radio(0, 2, 0.0, 32, {1, 0}, {0, 0}));  // the first is in CSMA/CA, the second waits: full
  m.offer(radio(1, 0, 0.0, 32, {0, 0}, {1, 0}));  // the other radio's buffer is its own
  const auto out = m.advance(1.0);
  ASSERT_EQ(out.size(), 4u);
  EXPECT_EQ(out[0].fate, FrameFate::QueueFull);
  EXPECT_EQ(out[0].k, 2u);
  EXPECT_EQ(out[0].channel, 0);
  std::size_t delivered = 0;
  for (const auto& o : out) delivered += o.delivered();
  EXPECT_EQ(delivered, 3u);
}

}  // namespace
}  // namespace ncs
