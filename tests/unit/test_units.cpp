// The units of Fig. 1 without DDS (controller_unit.hpp, actuator_unit.hpp, bridge/base_safety.hpp): what their nodes
// and ncs-sim compose, the real-time behaviour (the actuator's watchdog, the controller's dt)
// included.
#include "actuator/actuator_unit.hpp"
#include "bridge/base_safety.hpp"
#include "common/expr.hpp"
#include "controller/controller_unit.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <cstdio>
#include <string>

#include "common/records.hpp"

using namespace ncs;
using ::testing::HasSubstr;

namespace {

constexpr std::int64_t kMs = 1000000;

ActuatorConfig actuator_config(double u_min, double u_max, double timeout, double safe) {
  ActuatorConfig c;
  c.u_min = u_min;
  c.u_max = u_max;
  c.timeout = timeout;
  c.safe_input = safe;
  return c;
}

TEST(ActuatorUnit, AppliesSaturatesAndKeepsTheHeldFlag) {
  ActuatorUnit a(actuator_config(-1, 1, 0, 0), 0.01, 100, false);
  const AppliedOutput o = a.command(3, 0.03, 0.5, false, 0);
  EXPECT_EQ(o.k, 3u);
  EXPECT_EQ(o.u, 0.5);
  EXPECT_EQ(o.u_requested, 0.5);
  EXPECT_EQ(o.flags, 0u);
  const AppliedOutput s = a.command(4, 0.04, 2.5, true, 0);
  EXPECT_EQ(s.u, 1.0);
  EXPECT_EQ(s.u_requested, 2.5);
  EXPECT_EQ(s.flags, kFlagHeld | kFlagSaturated);
  EXPECT_EQ(a.last_k(), 4u);
}

TEST(ActuatorUnit, LockstepHasNoWatchdog) {
  ActuatorUnit a(actuator_config(-1, 1, 0.05, 0.25), 0.01, 100, false);
  a.command(0, 0.0, 0.5, false, 0);
  EXPECT_FALSE(a.tick(10000 * kMs));
  EXPECT_EQ(a.next_tick(), std::numeric_limits<std::int64_t>::max());
  EXPECT_EQ(a.timeouts(), 0u);
}

TEST(ActuatorUnit, WatchdogAppliesTheSafeInputOncePerTimeout) {
  ActuatorUnit a(actuator_config(-1, 1, 0.05, 0.25), 0.01, 100, true);
  // Before the first command silence is no timeout.
  EXPECT_FALSE(a.tick(1000 * kMs));
  EXPECT_EQ(a.next_tick(), std::numeric_limits<std::int64_t>::max());
  a.command(7, 0.07, 0.5, false, 100 * kMs);
  EXPECT_EQ(a.next_tick(), 150 * kMs);
  EXPECT_FALSE(a.tick(149 * kMs));
  const auto s = a.tick(150 * kMs);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->u, 0.25);
  EXPECT_EQ(s->flags, kFlagTimeout);
  EXPECT_EQ(s->k, 7u);  // the last command's sample
  EXPECT_EQ(s->t, 0.07);
  // Once per timeout interval while the silence lasts.
  EXPECT_FALSE(a.tick(170 * kMs));
  EXPECT_EQ(a.next_tick(), 200 * kMs);
  EXPECT_TRUE(a.tick(200 * kMs));
  EXPECT_EQ(a.timeouts(), 2u);
  // A command re-arms it from its arrival.
  a.command(8, 0.08, 0.1, false, 210 * kMs);
  EXPECT_FALSE(a.tick(259 * kMs));
  EXPECT_TRUE(a.tick(260 * kMs));
  EXPECT_EQ(a.timeouts(), 3u);
}

TEST(ActuatorUnit, WatchdogDefaultsToFivePeriodsAndStopsAfterTheLastSample) {
  ActuatorUnit a(actuator_config(-1, 1, 0, 0), 0.01, 10, true);
  a.command(9, 0.09, 0.5, false, 0);
  EXPECT_EQ(a.next_tick(), 50 * kMs);         // 5 T
  a.command(10, 0.10, 0.5, false, 10 * kMs);  // the command of the last sample
  EXPECT_FALSE(a.tick(1000 * kMs));
  EXPECT_EQ(a.timeouts(), 0u);
}

ControllerConfig section5_config() {
  ControllerConfig cfg;
  cfg.c = Eigen::Vector2d(1.5, 0.9);
  cfg.gamma = Eigen::MatrixXd::Constant(1, 1, 0.1);
  cfg.L_theta = 0.2;
  cfg.theta_hat0 = Eigen::VectorXd::Zero(1);
  cfg.setpoint = 1.0;
  return cfg;
}

TEST(ControllerUnit, EqualsTheLawStepByStepAndCarriesTheEstimate) {
  const ModelFunctions m = make_model("0", {"-x2^2"}, 2);
  const BacksteppingController law(section5_config(), m);
  ControllerUnit unit(section5_config(), m, 0.01, false);
  Eigen::VectorXd theta = section5_config().theta_hat0;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector2d xq(0.02 * k, 0.3 - 0.01 * k);
    const ControlStep ref = law.step(xq, theta, 0.01);
    const ControllerOutput o = unit.step(static_cast<std::uint64_t>(k), 0.01 * k, xq);
    ASSERT_TRUE(o.failure.empty()) << o.failure;
    EXPECT_EQ(o.v, ref.v) << k;
    EXPECT_EQ(o.theta_hat, theta) << k;  // the estimate the step used
    EXPECT_EQ(o.z, ref.z) << k;
    EXPECT_EQ(o.V, ref.V) << k;
    theta = ref.theta_hat_next;
    EXPECT_EQ(unit.theta_hat(), theta) << k;
  }
}

TEST(ControllerUnit, RealTimeStepsByTheSamplingInterval) {
  const ModelFunctions m = make_model("0", {"-x2^2"}, 2);
  const BacksteppingController law(section5_config(), m);
  ControllerUnit unit(section5_config(), m, 0.01, true);
  const Eigen::Vector2d xq(0.1, 0.2);
  unit.step(0, 1.000, xq);  // the first sample: dt = T
  const Eigen::VectorXd before = unit.theta_hat();
  unit.step(1, 1.025, xq);  // 25 ms later
  EXPECT_EQ(unit.theta_hat(), law.step(xq, before, 1.025 - 1.000).theta_hat_next);
  const Eigen::VectorXd before2 = unit.theta_hat();
  unit.step(2, 3.0, xq);  // a long gap is bounded to 10 T
  EXPECT_EQ(unit.theta_hat(), law.step(xq, before2, 10.0 * 0.01).theta_hat_next);
}

TEST(ControllerUnit, NonFiniteResultFailsAndKeepsTheEstimate) {
  const ModelFunctions m = make_model("0", {"-x2^2"}, 2);
  ControllerUnit unit(section5_config(), m, 0.01, false);
  const Eigen::Vector2d bad(std::numeric_limits<double>::quiet_NaN(), 0.0);
  const ControllerOutput o = unit.step(12, 0.12, bad);
  EXPECT_THAT(o.failure, HasSubstr("non-finite"));
  EXPECT_THAT(o.failure, HasSubstr("k = 12"));
  EXPECT_THAT(o.failure, HasSubstr("-x2^2"));
  EXPECT_EQ(unit.theta_hat(), section5_config().theta_hat0);
}

}  // namespace

// The real-time channel (realtime_link.hpp): what the node publishes and when.
#include "channel/realtime_link.hpp"

namespace {

using Link = ncs::RealtimeLink<int>;  // the tag: any value carried with the packet

Eigen::VectorXd one(double v) { return Eigen::VectorXd::Constant(1, v); }

TEST(RealtimeLink, WithoutDelayDeliversAtOnce) {
  Link l(QuantizerConfig{}, NetworkConfig{}, 1);
  const auto d = l.send(0, one(0.5), 42, 1000);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].tag, 42);
  EXPECT_EQ(d[0].packet.k, 0u);
  EXPECT_EQ(d[0].packet.value(0), 0.5);
  EXPECT_EQ(l.next_due(), std::numeric_limits<std::int64_t>::max());
  EXPECT_EQ(l.counters().holds, 0u);
}

TEST(RealtimeLink, DelayedPacketsWaitAndArriveInOrder) {
  NetworkConfig net;
  net.delay = 0.005;
  Link l(QuantizerConfig{}, net, 1);
  bool first = false;
  EXPECT_TRUE(l.send(0, one(1), 0, 0, &first).empty());
  EXPECT_TRUE(first);
  EXPECT_EQ(l.next_due(), 5 * kMs);
  first = false;
  EXPECT_TRUE(l.send(1, one(2), 1, 1 * kMs, &first).empty());
  EXPECT_FALSE(first);  // behind the earlier one
  EXPECT_TRUE(l.poll(4 * kMs).empty());
  auto d = l.poll(5 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].packet.k, 0u);
  EXPECT_EQ(l.next_due(), 6 * kMs);
  d = l.poll(10 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].tag, 1);
  EXPECT_EQ(l.delivered(), 2u);
}

TEST(RealtimeLink, JitterReordersAndTheOlderPacketIsDiscarded) {
  NetworkConfig net;
  net.delay = 0.0;
  net.jitter = 0.02;  // uniform in [0, 20 ms]
  Link l(QuantizerConfig{}, net, 1);
  // Many samples 1 ms apart with up to 20 ms of jitter: arrivals overtake each other, and
  // the receiver never goes back to an older k.
  std::vector<std::uint64_t> got;
  for (std::uint64_t k = 0; k < 200; ++k)
    for (const auto& d : l.send(k, one(static_cast<double>(k)), 0, static_cast<std::int64_t>(k) * kMs))
      got.push_back(d.packet.k);
  for (std::int64_t t = 0; t <= 300; ++t)
    for (const auto& d : l.poll(t * kMs)) got.push_back(d.packet.k);
  ASSERT_FALSE(got.empty());
  for (std::size_t i = 1; i < got.size(); ++i) EXPECT_LT(got[i - 1], got[i]) << i;
  EXPECT_GT(l.late_discards(), 0u);  // some packet was overtaken
  EXPECT_EQ(l.delivered() + l.late_discards(), 200u);
  EXPECT_EQ(l.counters().holds, 200u - l.delivered());
  EXPECT_EQ(l.queued(), 0u);
}

TEST(RealtimeLink, DroppedPacketsAreNeverDelivered) {
  NetworkConfig net;
  net.loss = LossModel::Bernoulli;
  net.loss_probability = 1.0;
  Link l(QuantizerConfig{}, net, 1);
  for (std::uint64_t k = 0; k < 10; ++k) EXPECT_TRUE(l.send(k, one(1.0), 0, 0).empty());
  EXPECT_TRUE(l.poll(1000 * kMs).empty());
  EXPECT_EQ(l.counters().drops, 10u);
  EXPECT_EQ(l.counters().holds, 10u);
}

// On a shared medium the packet waits for the medium's report, then takes the channel's own delay.
TEST(RealtimeLink, OnAMediumThePacketWaitsForTheReportThenItsOwnDelay) {
  NetworkConfig net;
  net.delay = 0.002;
  Link l(QuantizerConfig{}, net, 1);
  const Packet* p = l.offer(0, one(0.5), 7);
  ASSERT_NE(p, nullptr);
  EXPECT_GT(p->bits, 0u);
  EXPECT_EQ(l.on_medium(), 1u);
  EXPECT_TRUE(l.poll(100 * kMs).empty());            // nothing goes before the medium reports
  EXPECT_TRUE(l.outcome(3, true, 1 * kMs).empty());  // no frame of sample 3 waits: ignored
  bool first = false;
  EXPECT_TRUE(l.outcome(0, true, 4 * kMs, &first).empty());
  EXPECT_TRUE(first);
  EXPECT_EQ(l.next_due(), 6 * kMs);  // reported at 4 ms + 2 ms of the channel's delay
  const auto d = l.poll(6 * kMs);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0].tag, 7);
  EXPECT_EQ(l.on_medium(), 0u);
  // A frame the medium dropped is never delivered.
  ASSERT_NE(l.offer(1, one(0.25), 8), nullptr);
  EXPECT_TRUE(l.outcome(1, false, 7 * kMs).empty());
  EXPECT_TRUE(l.poll(1000 * kMs).empty());
  EXPECT_EQ(l.counters().holds, 1u);
}

TEST(RealtimeLink, OnAMediumSendOnChangeOffersNothingForAnUnchangedSample) {
  NetworkConfig net;
  net.send_on_change = true;
  net.send_on_change_refresh = 0.0;
  Link l(QuantizerConfig{}, net, 1);
  EXPECT_NE(l.offer(0, one(0.5), 0), nullptr);
  EXPECT_EQ(l.offer(1, one(0.5), 0), nullptr);
  EXPECT_EQ(l.on_medium(), 1u);
}

}  // namespace

// The sensor's sampling timer (sensor_unit.hpp).
#include "sensor/sensor_unit.hpp"

namespace {

TEST(SensorUnit, SamplesOnItsTimerFromTheFirstStateToTheLastSample) {
  SensorUnit s(SensorConfig{}, 0.01, 3);  // samples 0..3
  EXPECT_FALSE(s.due(0));                 // no state yet: nothing to sample
  EXPECT_EQ(s.next_tick(0), 1 * kMs);     // poll again soon
  s.state_known();
  EXPECT_EQ(s.next_tick(5 * kMs), 5 * kMs);  // t0 is the next tick
  auto d = s.due(5 * kMs);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->k, 0u);
  EXPECT_EQ(d->t, 0.0);
  s.taken(d->k);
  EXPECT_EQ(s.next_tick(6 * kMs), 15 * kMs);  // t0 + T
  EXPECT_FALSE(s.due(14 * kMs));
  d = s.due(15 * kMs);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->k, 1u);
  EXPECT_NEAR(d->t, 0.01, 1e-12);
  s.taken(1);
  EXPECT_EQ(s.misses(), 0u);
  // Sample 2 taken more than a period late: a missed sampling deadline, on the same grid.
  d = s.due(37 * kMs);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->k, 2u);
  EXPECT_EQ(s.misses(), 1u);
  s.taken(2);
  EXPECT_EQ(s.next_tick(38 * kMs), 35 * kMs);  // sample 3 is already due
  s.taken(s.due(38 * kMs)->k);
  // After the last sample: nothing more, and no timer (no busy wake-ups until the end).
  EXPECT_FALSE(s.due(1000 * kMs));
  EXPECT_EQ(s.next_tick(1000 * kMs), std::numeric_limits<std::int64_t>::max());
}

// Anchored to the plant: the instants are the plant's grid, learned from its states' intended
// times, and sample k is state k measured on its arrival, whenever in the period it arrives.
// The own timer (the negative control, anchoring off) samples the latest state on a grid of its
// own: a state that comes after the timer's instant is measured a period later.
TEST(SensorUnit, AnchoredSamplesAreThePlantsStatesOnThePlantsGrid) {
  const std::int64_t t0 = 1000 * kMs;  // the plant's t0
  SensorUnit s(SensorConfig{}, 0.01, 5);
  s.anchor_to_plant(1.0, 0.05);
  // State 0 intended at t0, arriving 0.4 ms later: sample 0 at the instant t0.
  auto k = s.state_arrived(0, t0);
  ASSERT_EQ(k, std::optional<std::uint64_t>(0));
  EXPECT_EQ(s.at(0).intended_ns, t0);
  EXPECT_EQ(s.at(0).t, 0.0);
  s.taken(0);
  EXPECT_EQ(s.next_tick(t0), t0 + 20 * kMs);  // the fallback: instant 1 + a period
  // State 1 arrives 3 ms after its instant (a slow hop): still sample 1, at instant 1.
  EXPECT_FALSE(s.due(t0 + 13 * kMs));
  k = s.state_arrived(1, t0 + 10 * kMs);
  ASSERT_EQ(k, std::optional<std::uint64_t>(1));
  EXPECT_EQ(s.at(1).intended_ns, t0 + 10 * kMs);
  EXPECT_NEAR(s.at(1).t, 0.01, 1e-15);
  s.taken(1);
  EXPECT_EQ(s.misses(), 0u);
  // State 2 never comes: a period after instant 2 the timer takes the latest state (a miss);
  // state 2 arriving after that completes nothing, state 3 is sample 3.
  EXPECT_FALSE(s.due(t0 + 30 * kMs - 1));
  const auto d = s.due(t0 + 30 * kMs);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->k, 2u);
  EXPECT_EQ(d->intended_ns, t0 + 20 * kMs);
  s.taken(2);
  EXPECT_EQ(s.misses(), 1u);
  EXPECT_FALSE(s.state_arrived(2, t0 + 20 * kMs));
  ASSERT_EQ(s.state_arrived(3, t0 + 30 * kMs), std::optional<std::uint64_t>(3));
  s.taken(3);
  // State 4 lost and state 5 first (the timer late too): 5 is returned with instant 4 still
  // waiting (the caller takes it from the latest state first: no gap).
  ASSERT_EQ(s.state_arrived(5, t0 + 50 * kMs), std::optional<std::uint64_t>(5));
  EXPECT_EQ(s.next(), 4u);
  s.taken(4);
  s.taken(5);
  // The end: sample 5 is the last (duration / period); state 6 completes nothing.
  EXPECT_FALSE(s.state_arrived(6, t0 + 50 * kMs));
  EXPECT_FALSE(s.due(t0 + 1000 * kMs));

  // Negative control: the own timer starts at its first tick (0.4 ms after state 0 came) and
  // samples whatever state is latest then; state 1 arriving 3 ms late is not there at its tick.
  SensorUnit own(SensorConfig{}, 0.01, 5);
  own.state_known();
  EXPECT_FALSE(own.state_arrived(0, t0));  // not anchored: arrivals complete nothing
  const auto o = own.due(t0 + kMs / 2);
  ASSERT_TRUE(o);
  EXPECT_EQ(o->intended_ns, t0 + kMs / 2);  // its own instant, not the plant's
}

// clock.state_rate_factor 2: states every T / 2; sample k is state 2 k (time k T), the odd
// states complete no sample. The first state seen (odd) sets the grid; the run's samples start
// at the first instant a state completes.
TEST(SensorUnit, AnchoredToAFasterStateStream) {
  const std::int64_t t0 = 7 * kMs;
  SensorUnit s(SensorConfig{}, 0.01, 10);
  s.anchor_to_plant(2.0, 0.1);
  EXPECT_FALSE(s.state_arrived(1, t0 + 5 * kMs));
  ASSERT_EQ(s.state_arrived(2, t0 + 10 * kMs), std::optional<std::uint64_t>(1));
  EXPECT_EQ(s.at(1).intended_ns, t0 + 10 * kMs);
  EXPECT_EQ(s.next(), 1u);         // the run starts at the first instant a state completes
  EXPECT_FALSE(s.before_next(3));  // time 1.5 T: not for instant 1
  EXPECT_TRUE(s.before_next(2));
  s.taken(1);
  EXPECT_TRUE(s.before_next(3));  // for instant 2, if state 4 does not come
  EXPECT_FALSE(s.state_arrived(3, t0 + 15 * kMs));
  ASSERT_EQ(s.state_arrived(4, t0 + 20 * kMs), std::optional<std::uint64_t>(2));
}

// The first state covering an instant after 0 (state 0 lost): the run starts at that instant.
TEST(SensorUnit, AnchoredRunStartsAtTheFirstStateSeen) {
  SensorUnit s(SensorConfig{}, 0.01, 10);
  s.anchor_to_plant(1.0, 0.1);
  ASSERT_EQ(s.state_arrived(3, 40 * kMs), std::optional<std::uint64_t>(3));
  EXPECT_EQ(s.next(), 3u);
  EXPECT_EQ(s.at(0).intended_ns, 10 * kMs);  // the grid: t0 = 40 ms - 3 T
}

TEST(SensorUnit, NoiseIsSeededAndPerComponent) {
  SensorConfig c;
  c.noise_std = 0.1;
  c.seed = 7;
  SensorUnit a(c, 0.01, 10), b(c, 0.01, 10);
  const Eigen::Vector2d x(1.0, -1.0);
  const Eigen::VectorXd ya = a.measure(x), yb = b.measure(x);
  EXPECT_EQ(ya, yb);  // same seed, same draws
  EXPECT_NE(ya(0), x(0));
  EXPECT_NE(ya(0) - x(0), ya(1) - x(1));
  EXPECT_EQ(SensorUnit(SensorConfig{}, 0.01, 10).measure(x), Eigen::VectorXd(x));  // no noise: exact
}

}  // namespace

// The plant's stepping rules (plant_unit.hpp).
#include "plant/plant_unit.hpp"

namespace {

PlantConfig qbot_plant() {
  PlantConfig p;
  p.model = "qbot";
  p.order = 2;
  p.theta = Eigen::VectorXd::Constant(1, 0.1);
  p.x0 = Eigen::Vector2d(0.0, 0.0);
  return p;
}
ClockConfig clock_of(ClockMode mode) {
  ClockConfig c;
  c.mode = mode;
  c.period = 0.01;
  c.duration = 1.0;
  c.realtime_step = 0.001;
  c.state_rate_factor = 2;
  return c;
}

TEST(PlantUnit, LockstepStepIsOnePeriodOfTheIntegratorWithTheInputHeld) {
  PlantUnit unit(qbot_plant(), clock_of(ClockMode::Lockstep));
  Plant ref(qbot_plant());
  for (int k = 0; k < 20; ++k) {
    const double u = 0.5 - 0.05 * k;
    unit.step(u);
    ref.advance(u, 0.01);
    EXPECT_EQ(unit.plant().x(), ref.x()) << k;
    EXPECT_EQ(unit.u(), u);
  }
  EXPECT_EQ(unit.state_time(7), 7 * 0.01);  // lockstep stamps k T
}

TEST(PlantUnit, RealTimeCatchesUpInFixedStepsAndSwitchesInputsAtArrival) {
  PlantUnit unit(qbot_plant(), clock_of(ClockMode::Realtime));
  Plant ref(qbot_plant());
  unit.hold(1.0);         // an input before the start acts from the start
  unit.catch_up(0.0105);  // 10 steps of 1 ms (the 11th would pass the wall clock)
  for (int i = 0; i < 10; ++i) ref.advance(1.0, 0.001);
  EXPECT_EQ(unit.plant().x(), ref.x());
  EXPECT_NEAR(unit.plant().t(), 0.010, 1e-12);
  unit.input(-1.0, 0.0125);  // the old input acted until the arrival (2 more steps), then -1
  for (int i = 0; i < 2; ++i) ref.advance(1.0, 0.001);
  EXPECT_EQ(unit.plant().x(), ref.x());
  unit.catch_up(0.0135);
  ref.advance(-1.0, 0.001);
  EXPECT_EQ(unit.plant().x(), ref.x());
  EXPECT_EQ(unit.state_time(3), unit.plant().t());  // real time stamps the integrator's time
}

TEST(PlantUnit, RealTimeStatesAreDueEveryPeriodOverTheRateFactor) {
  PlantUnit unit(qbot_plant(), clock_of(ClockMode::Realtime));
  EXPECT_EQ(unit.publish_time(1), 0.005);   // T / 2
  EXPECT_EQ(unit.publish_time(1000), 1.0);  // never past the run
  EXPECT_FALSE(unit.state_due(1));
  unit.catch_up(0.0049);
  EXPECT_FALSE(unit.state_due(1));
  unit.catch_up(0.0050);
  EXPECT_TRUE(unit.state_due(1));
  EXPECT_FALSE(unit.state_due(2));
}

// A long run: woken at each state's instant (the wall clock in whole ns, as the node does), the
// integration reaches it every time. With the old 1e-12 s margin the sum of 1 ms steps fell
// short of about a third of the instants of a 20 s run (each state then published a step late,
// a third of all states in CI's fidelity figures): the negative control.
TEST(PlantUnit, RealTimeReachesEveryInstantOfALongRun) {
  ClockConfig c = clock_of(ClockMode::Realtime);
  c.duration = 60.0;
  c.state_rate_factor = 1;
  PlantUnit unit(qbot_plant(), c);
  std::uint64_t missed = 0, missed_tight = 0;
  double t_tight = 0.0;  // the old rule, on the same sum of steps
  for (std::uint64_t k = 1; k <= 6000; ++k) {
    const double elapsed = static_cast<double>(static_cast<std::int64_t>(std::ceil(unit.publish_time(k) * 1e9))) * 1e-9;
    unit.catch_up(elapsed);
    if (!unit.state_due(k)) missed++;
    while (t_tight + 0.001 <= elapsed + 1e-12) t_tight += 0.001;
    if (!(t_tight + 1e-12 >= static_cast<double>(k) * 0.01)) missed_tight++;
  }
  EXPECT_EQ(missed, 0u);
  EXPECT_GT(missed_tight, 100u);  // the old margin does miss (else this test shows nothing)
}

}  // namespace

// The bridge's serial-thread policy (bridge/base_safety.hpp): limits, watchdog, feedback silence.
TEST(BridgeSpeedLimiter, ClampsToMaxSpeedAndRampsAtMaxAccel) {
  SpeedLimiter l(0.5, 1.0);                          // 0.5 m/s, 1 m/s^2
  EXPECT_DOUBLE_EQ(l.limit(2.0, 1000 * kMs), 0.02);  // first command: dt = 20 ms -> 0.02 m/s
  EXPECT_EQ(l.speed_limited(), 1u);
  EXPECT_EQ(l.accel_limited(), 1u);
  EXPECT_DOUBLE_EQ(l.limit(2.0, 1010 * kMs), 0.03);  // +10 ms -> +0.01 m/s
  EXPECT_DOUBLE_EQ(l.limit(2.0, 2000 * kMs), 0.08);  // a long gap counts as 50 ms at most
  for (int i = 0; i < 100; ++i) l.limit(2.0, (2050 + 50 * i) * kMs);
  EXPECT_DOUBLE_EQ(l.last(), 0.5);                    // never above max_speed
  EXPECT_DOUBLE_EQ(l.limit(-0.5, 8000 * kMs), 0.45);  // reversing is ramped too
  EXPECT_DOUBLE_EQ(l.zero(8001 * kMs), 0.0);          // a stop is not ramped
  EXPECT_DOUBLE_EQ(l.limit(0.01, 8011 * kMs), 0.01);  // within one step: not limited
}

TEST(BridgeInputWatchdog, TripsOnceAfterTheTimeoutAndRecoversOnFreshInput) {
  InputWatchdog w(200 * kMs);
  EXPECT_EQ(w.update(true, 100 * kMs, 0), InputWatchdog::Change::None);
  EXPECT_EQ(w.update(true, 200 * kMs, 0), InputWatchdog::Change::None);  // exactly the timeout: not yet
  EXPECT_EQ(w.update(true, 201 * kMs, 0), InputWatchdog::Change::Tripped);
  EXPECT_TRUE(w.tripped());
  EXPECT_EQ(w.update(true, 500 * kMs, 0), InputWatchdog::Change::None);  // tripped once
  EXPECT_EQ(w.trips(), 1u);
  EXPECT_EQ(w.update(true, 510 * kMs, 505 * kMs), InputWatchdog::Change::Recovered);
  EXPECT_FALSE(w.tripped());
  EXPECT_EQ(w.update(false, 5000 * kMs, 505 * kMs), InputWatchdog::Change::None);  // not running: never trips
  EXPECT_EQ(w.update(true, 5000 * kMs, 505 * kMs), InputWatchdog::Change::Tripped);
  EXPECT_EQ(w.trips(), 2u);
}

TEST(BridgeFeedbackWatch, CommandsZeroEvery100msWhileSilentAndGivesUpAfterTheLostTime) {
  FeedbackWatch f(200 * kMs, 1000 * kMs);
  EXPECT_FALSE(f.no_packet(1000 * kMs, 150 * kMs).command_zero);  // recent feedback: nothing to do
  FeedbackWatch::Verdict v = f.no_packet(1100 * kMs, 250 * kMs);
  EXPECT_TRUE(v.went_silent);
  EXPECT_TRUE(v.command_zero);
  EXPECT_FALSE(v.lost);
  v = f.no_packet(1150 * kMs, 300 * kMs);
  EXPECT_FALSE(v.went_silent);
  EXPECT_FALSE(v.command_zero);  // 50 ms after the last zero
  EXPECT_TRUE(f.no_packet(1201 * kMs, 351 * kMs).command_zero);
  EXPECT_TRUE(f.no_packet(2000 * kMs, 1001 * kMs).lost);
  EXPECT_TRUE(f.packet());  // ends the silence
  EXPECT_FALSE(f.packet());
  EXPECT_TRUE(f.no_packet(3000 * kMs, 300 * kMs).went_silent);
}

// The rows' numbers are printf's %.17g and the integers exact, character for character (the files
// of ncs-sim and of the DDS units are compared as text), extreme and special values included.
TEST(Records, RowsFormatNumbersAsPrintf17g) {
  const double values[] = {0.0,
                           -0.0,
                           0.1,
                           1.0 / 3.0,
                           -2.5e-310,
                           1e300,
                           6.02214076e23,
                           123456789012345678.0,
                           1e-5,
                           0.00012,
                           1e16,
                           -1.5,
                           std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::quiet_NaN(),
                           std::numeric_limits<double>::max(),
                           std::numeric_limits<double>::denorm_min()};
  for (const double v : values) {
    ncs::CommandRecord r;
    r.s.k = 18446744073709551615ULL;
    r.s.t = v;
    r.s.sensor_ns = -9223372036854775807LL - 1;
    r.s.send_ns = 0;
    r.s.recv_ns = 42;
    r.s.intended_ns = 9223372036854775807LL;
    r.v = -v;
    std::string row;
    ncs::append_row(row, r);
    char t[40], mv[40];
    std::snprintf(t, sizeof t, "%.17g", v);
    std::snprintf(mv, sizeof mv, "%.17g", -v);
    EXPECT_EQ(row,
              std::string("18446744073709551615,") + t + ",-9223372036854775808,0,42,9223372036854775807," + mv + "\n");
  }
}
