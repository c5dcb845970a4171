// Real-time timing fidelity without DDS (docs/TOPICS.md, "Timing"): anchored delivery in the
// channel link, the lateness count behind deadline misses, the sensor's sampling instants, the
// lock-free queue the units record through, and the clock's real-time fields.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <atomic>
#include <set>
#include <thread>
#include <vector>

#include "channel/realtime_link.hpp"
#include "common/hold_queue.hpp"
#include "common/lateness.hpp"
#include "common/mpmc_queue.hpp"
#include "common/scenario.hpp"
#include "sensor/sensor_unit.hpp"

using namespace ncs;

namespace {

constexpr std::int64_t kMs = 1000000;
using Link = RealtimeLink<int>;
Eigen::VectorXd one(double v) { return Eigen::VectorXd::Constant(1, v); }
NetworkConfig delayed(double d) {
  NetworkConfig n;
  n.delay = d;
  return n;
}

// The sample was meant to arrive at 10 ms (base) and arrives 1 ms later (the emulator's hops):
// anchored, the 2 ms channel delivers it at 12 ms, not 13 ms.
TEST(Anchoring, HopsShorterThanTheDelayAreAbsorbed) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  bool first = false;
  EXPECT_TRUE(l.send(0, one(1), 7, 11 * kMs, 10 * kMs, true, &first).empty());
  EXPECT_TRUE(first);
  EXPECT_EQ(l.next_due(), 12 * kMs);
  EXPECT_TRUE(l.poll(12 * kMs - 1).empty());
  const auto d = l.poll(12 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].intended_ns, 12 * kMs);
  EXPECT_EQ(d[0].tag, 7);
  EXPECT_EQ(l.late(), 0u);
  EXPECT_EQ(l.counters().late, 0u);
}

// Hops of 3 ms before a 2 ms channel: late, delivered at once, counted; still intended at 12 ms.
TEST(Anchoring, HopsLongerThanTheDelayAreLateAndCounted) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  const auto d = l.send(0, one(1), 0, 13 * kMs, 10 * kMs, true);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].intended_ns, 12 * kMs);
  EXPECT_EQ(l.late(), 1u);
  EXPECT_EQ(l.counters().late, 1u);
}

// Anchoring off: the delay counts from the arrival (the hops add), the intended time does not move.
TEST(Anchoring, OffTheDelayCountsFromTheArrival) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  EXPECT_TRUE(l.send(0, one(1), 0, 11 * kMs, 10 * kMs, false).empty());
  EXPECT_EQ(l.next_due(), 13 * kMs);
  const auto d = l.poll(13 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].intended_ns, 12 * kMs);  // 1 ms late: what the timing figures show
  EXPECT_EQ(l.late(), 0u);
}

// With a lead (the downlink's clock.delivery_lead): intended for publication 0.5 ms before the
// 12 ms delivery, and due then; a packet whose hops leave less than the lead is published at once
// and counted late, still intended at 11.5 ms. Without anchoring the lead is not applied.
TEST(Anchoring, ALeadPublishesBeforeTheDelivery) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  l.set_lead(kMs / 2);
  EXPECT_TRUE(l.send(0, one(1), 0, 11 * kMs, 10 * kMs, true).empty());
  EXPECT_EQ(l.next_due(), 11 * kMs + kMs / 2);
  const auto d = l.poll(11 * kMs + kMs / 2);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].intended_ns, 11 * kMs + kMs / 2);
  EXPECT_EQ(l.late(), 0u);
  const auto late = l.send(1, one(2), 0, 21 * kMs + 600000, 19 * kMs, true);  // 1.6 ms of hops: 0.1 ms too many
  ASSERT_EQ(late.size(), 1u);
  EXPECT_EQ(late[0].intended_ns, 20 * kMs + kMs / 2);
  EXPECT_EQ(l.late(), 1u);
  Link free(QuantizerConfig{}, delayed(0.002), 1);
  free.set_lead(kMs / 2);
  EXPECT_TRUE(free.send(0, one(1), 0, 11 * kMs, 10 * kMs, false).empty());
  EXPECT_EQ(free.next_due(), 13 * kMs);
}

// The lead in effect: clock.delivery_lead, at most the channel's delay, in anchored real time with
// the emulator's own channel and consumer (controller for the uplink, actuator for the downlink);
// 0 in lockstep, without anchoring, or with either of them external.
TEST(Anchoring, TheLeadIsOnlyWhereTheConsumerHolds) {
  Scenario s;
  s.clock.mode = ClockMode::Realtime;
  s.clock.delivery_lead = 0.0007;
  LoopConfig loop;
  loop.uplink.network.delay = 0.002;
  loop.downlink.network.delay = 0.0005;
  EXPECT_EQ(delivery_lead_ns(s, loop, true), 700000);
  EXPECT_EQ(delivery_lead_ns(s, loop, false), 500000);  // no more than the delay
  loop.actuator.external = true;
  EXPECT_EQ(delivery_lead_ns(s, loop, false), 0);
  EXPECT_EQ(delivery_lead_ns(s, loop, true), 700000);
  loop.controller.external = true;
  EXPECT_EQ(delivery_lead_ns(s, loop, true), 0);
  loop.controller.external = loop.actuator.external = false;
  loop.downlink.external = true;
  EXPECT_EQ(delivery_lead_ns(s, loop, false), 0);
  loop.downlink.external = false;
  s.clock.anchoring = false;
  EXPECT_EQ(delivery_lead_ns(s, loop, true), 0);
  s.clock.anchoring = true;
  s.clock.mode = ClockMode::Lockstep;
  EXPECT_EQ(delivery_lead_ns(s, loop, true), 0);
}

// Held samples come out at their delivery instants, earliest first; equal instants in arrival order.
TEST(HoldQueue, ReleasesInDueOrder) {
  HoldQueue<int> h;
  EXPECT_EQ(h.next_due(), std::numeric_limits<std::int64_t>::max());
  EXPECT_TRUE(h.push(20, 1));
  EXPECT_FALSE(h.push(30, 2));
  EXPECT_TRUE(h.push(10, 3));  // the earliest now: the timer must wake sooner
  EXPECT_FALSE(h.push(20, 4));
  EXPECT_EQ(h.next_due(), 10);
  EXPECT_TRUE(h.pop_due(9).empty());
  const auto a = h.pop_due(20);
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(a[0], std::make_pair(std::int64_t{10}, 3));
  EXPECT_EQ(a[1], std::make_pair(std::int64_t{20}, 1));
  EXPECT_EQ(a[2], std::make_pair(std::int64_t{20}, 4));
  EXPECT_EQ(h.size(), 1u);
  EXPECT_EQ(h.next_due(), 30);
}

// receive(): a sample published 1 ms early (lead) is held until intended + lead, the timer woken
// only when it is the earliest; one that comes after its delivery instant, or without an intended
// time, is acted on at once; release() acts on the due ones in order.
TEST(HoldQueue, ReceiveHoldsEarlySamplesAndActsOnLateOnes) {
  HoldQueue<int> h(kMs);
  std::vector<std::pair<int, std::int64_t>> acted;
  int wakes = 0;
  const auto act = [&](const int& v, std::int64_t due) { acted.emplace_back(v, due); };
  const auto wake = [&] { ++wakes; };
  h.receive(1, 10 * kMs, 10 * kMs + 200000, act, wake);  // delivery at 11 ms, now 10.2 ms: held
  h.receive(2, 20 * kMs, 10 * kMs + 300000, act, wake);  // held behind it: no new wake
  h.receive(3, 5 * kMs, 10 * kMs + 300000, act, wake);   // delivery at 6 ms: late, at once
  h.receive(4, 0, 10 * kMs + 300000, act, wake);         // no intended time: at once, delivery 0
  EXPECT_EQ(wakes, 1);
  ASSERT_EQ(acted.size(), 2u);
  EXPECT_EQ(acted[0], std::make_pair(3, 6 * kMs));
  EXPECT_EQ(acted[1], std::make_pair(4, std::int64_t{0}));
  EXPECT_EQ(h.next_due(), 11 * kMs);
  h.release(11 * kMs, act);
  ASSERT_EQ(acted.size(), 3u);
  EXPECT_EQ(acted[2], std::make_pair(1, 11 * kMs));
  EXPECT_EQ(h.next_due(), 21 * kMs);
}

// The old form: the arrival is the base.
TEST(Anchoring, WithoutABaseTheArrivalIsTheBase) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  EXPECT_TRUE(l.send(0, one(1), 0, 11 * kMs).empty());
  EXPECT_EQ(l.next_due(), 13 * kMs);
}

// On a shared medium: base (at the offer) + the medium's delay (finish - offer) + the own delay.
TEST(Anchoring, OnAMediumTheMediumDelayIsPartOfThePath) {
  Link l(QuantizerConfig{}, delayed(0.002), 1);
  ASSERT_NE(l.offer(0, one(1), 0, 10 * kMs), nullptr);
  // The report arrives at 14 ms for a frame that spent 3 ms on the medium: due at 10 + 3 + 2 = 15 ms.
  EXPECT_TRUE(l.outcome(0, true, 14 * kMs, 0.003, true).empty());
  EXPECT_EQ(l.next_due(), 15 * kMs);
  const auto d = l.poll(15 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].intended_ns, 15 * kMs);
  // Not anchored: from the report's arrival.
  ASSERT_NE(l.offer(1, one(2), 0, 20 * kMs), nullptr);
  EXPECT_TRUE(l.outcome(1, true, 24 * kMs, 0.003, false).empty());
  EXPECT_EQ(l.next_due(), 26 * kMs);
}

// Jitter still reorders and the receiver never goes back, anchored or not.
TEST(Anchoring, JitterKeepsTheNewestValue) {
  NetworkConfig net;
  net.jitter = 0.02;
  Link l(QuantizerConfig{}, net, 1);
  std::uint64_t last = 0;
  bool any = false;
  for (std::uint64_t k = 0; k < 200; ++k)
    for (const auto& d :
         l.send(k, one(1), 0, static_cast<std::int64_t>(k) * kMs + 500000, static_cast<std::int64_t>(k) * kMs, true)) {
      EXPECT_TRUE(!any || d.packet.k > last);
      last = d.packet.k, any = true;
    }
  for (std::int64_t t = 0; t <= 300; ++t)
    for (const auto& d : l.poll(t * kMs)) {
      EXPECT_TRUE(!any || d.packet.k > last);
      EXPECT_GE(t * kMs, d.intended_ns);  // never before its intended time
      last = d.packet.k, any = true;
    }
  EXPECT_GT(l.late_discards(), 0u);
}

TEST(Lateness, CountsSamplesBeyondTheTolerance) {
  ClockConfig c;
  c.mode = ClockMode::Realtime;
  c.timing_tolerance = 0.001;
  LatenessCount n(c);
  n.add(10 * kMs, 11 * kMs);      // exactly the tolerance: on time
  n.add(10 * kMs, 11 * kMs + 1);  // one nanosecond more: late
  n.add(0, 99 * kMs);             // no intended time: not counted
  EXPECT_EQ(n.late(), 1u);
  c.mode = ClockMode::Lockstep;  // lockstep has no wall-clock timing
  LatenessCount l(c);
  l.add(10 * kMs, 50 * kMs);
  EXPECT_EQ(l.late(), 0u);
}

TEST(SensorUnit, SampleInstantsAreAbsolute) {
  SensorUnit u(SensorConfig{}, 0.01, 10);
  u.state_known();
  const auto d0 = u.due(5 * kMs);  // t0 = 5 ms
  ASSERT_TRUE(d0);
  EXPECT_EQ(d0->intended_ns, 5 * kMs);
  u.taken(0);
  EXPECT_FALSE(u.due(14 * kMs));
  const auto d1 = u.due(15 * kMs + 300000);  // woken 0.3 ms late: the instant is still t0 + T
  ASSERT_TRUE(d1);
  EXPECT_EQ(d1->intended_ns, 15 * kMs);
  EXPECT_EQ(u.next_tick(0), 15 * kMs);
}

TEST(MpmcQueue, FifoAndBounded) {
  MpmcQueue<int> q(4);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(q.push(int(i)));
  EXPECT_FALSE(q.push(99));  // full: refused, nothing overwritten
  int v = -1;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(q.pop(v));
    EXPECT_EQ(v, i);
  }
  EXPECT_FALSE(q.pop(v));
  EXPECT_THROW(MpmcQueue<int>(3), std::invalid_argument);
}

// Four producers and two consumers: every element arrives exactly once, and each producer's
// elements in the order it pushed them.
TEST(MpmcQueue, ConcurrentProducersAndConsumersLoseNothing) {
  MpmcQueue<std::vector<int>> q(64);
  constexpr int kProducers = 4, kEach = 20000;
  std::atomic<int> done{0};
  std::vector<std::vector<int>> got(2);
  std::vector<std::thread> ts;
  for (int p = 0; p < kProducers; ++p)
    ts.emplace_back([&q, &done, p] {
      for (int i = 0; i < kEach; ++i) {
        std::vector<int> v{p, i};
        while (!q.push(std::move(v))) std::this_thread::yield();
      }
      done++;
    });
  for (int c = 0; c < 2; ++c)
    ts.emplace_back([&q, &done, &got, c] {
      std::vector<int> v;
      for (;;) {
        if (q.pop(v)) {
          got[static_cast<std::size_t>(c)].push_back(v[0] * kEach + v[1]);
        } else if (done == kProducers) {
          if (!q.pop(v)) break;
          got[static_cast<std::size_t>(c)].push_back(v[0] * kEach + v[1]);
        } else {
          std::this_thread::yield();
        }
      }
    });
  for (auto& t : ts) t.join();
  std::vector<int> all;
  for (const auto& g : got) {
    std::vector<int> last(kProducers, -1);
    for (const int x : g) {  // per consumer, each producer's elements come in its order
      EXPECT_GT(x % kEach, last[static_cast<std::size_t>(x / kEach)]);
      last[static_cast<std::size_t>(x / kEach)] = x % kEach;
    }
    all.insert(all.end(), g.begin(), g.end());
  }
  std::sort(all.begin(), all.end());
  ASSERT_EQ(all.size(), static_cast<std::size_t>(kProducers * kEach));
  for (int i = 0; i < kProducers * kEach; ++i) ASSERT_EQ(all[static_cast<std::size_t>(i)], i);
}

TEST(ClockConfig, CpuLists) {
  EXPECT_TRUE(ClockConfig::parse_cpus("").empty());
  EXPECT_EQ(ClockConfig::parse_cpus("1"), std::vector<int>({1}));
  EXPECT_EQ(ClockConfig::parse_cpus("0-2,5"), std::vector<int>({0, 1, 2, 5}));
  for (const char* bad : {"a", "1,", "2-1", "1-", ",1", "1;2", "5000"})
    EXPECT_THROW(ClockConfig::parse_cpus(bad), std::invalid_argument) << bad;
}

}  // namespace
