// The units of Fig. 1 without DDS (controller_unit.hpp, actuator_unit.hpp): what their nodes
// and ncs-sim compose, the real-time behaviour (the actuator's watchdog, the controller's dt)
// included.
#include "actuator/actuator_unit.hpp"
#include "common/expr.hpp"
#include "controller/controller_unit.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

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
  EXPECT_EQ(a.next_tick(), 50 * kMs);  // 5 T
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
