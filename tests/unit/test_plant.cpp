// Plant models (7) and (64)-(65): integration accuracy, exactness, determinism and configuration errors.
#include "tests/eigen_test_util.hpp"
#include "plant/plant_model.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>

namespace {

using ncs::Plant;
using ncs::PlantConfig;
using ::testing::HasSubstr;
using ::testing::StartsWith;

using ncs::testing::vec;

PlantConfig nth(int n, const std::string& psi, std::vector<std::string> phi, Eigen::VectorXd theta,
                Eigen::VectorXd x0) {
  PlantConfig cfg;
  cfg.model = "nth-order";
  cfg.order = n;
  cfg.psi = psi;
  cfg.phi = std::move(phi);
  cfg.theta = std::move(theta);
  cfg.x0 = std::move(x0);
  return cfg;
}

PlantConfig qbot(double theta, double x0, double v0, const std::string& damping = "v2") {
  PlantConfig cfg;
  cfg.model = "qbot";
  cfg.order = 2;
  cfg.theta = vec({theta});
  cfg.x0 = vec({x0, v0});
  cfg.damping = damping;
  return cfg;
}

std::string error_of(const PlantConfig& cfg) {
  try {
    ncs::validate(cfg);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// A nonlinear, forced plant: x1' = x2, x2' = u - sin(x1) + theta1 (-x2) + theta2 x1 x2 / (1 + x1^2) + d(t).
PlantConfig forced_pendulum(const std::string& integrator) {
  PlantConfig cfg = nth(2, "-sin(x1)", {"-x2", "x1*x2/(1+x1^2)"}, vec({0.4, 0.3}), vec({0.8, -0.2}));
  cfg.disturbance = "0.2*sin(3*t)";
  cfg.integrator = integrator;
  cfg.substeps = 10;
  cfg.abs_tol = 1e-11;
  cfg.rel_tol = 1e-11;
  return cfg;
}

TEST(Plant, Rk4AndDopri5Agree) {
  Plant a(forced_pendulum("rk4"));
  Plant b(forced_pendulum("dopri5"));
  const double T = 0.01;
  double max_diff = 0.0;
  for (int k = 0; k < 500; ++k) {
    const double u = std::sin(0.05 * k) + (k % 37 == 0 ? 1.0 : 0.0);  // ZOH input with steps
    a.advance(u, T);
    b.advance(u, T);
    max_diff = std::max(max_diff, (a.x() - b.x()).lpNorm<Eigen::Infinity>());
  }
  EXPECT_NEAR(a.t(), 5.0, 1e-12);
  EXPECT_NEAR(b.t(), 5.0, 1e-12);
  // RK4 with h = 1 ms has a global error ~ h^4 ~ 1e-12 on this smooth plant; both must agree to well below 1e-8.
  EXPECT_LT(max_diff, 1e-8);
  EXPECT_GT(a.x().norm(), 0.1);  // the run did something
}

TEST(Plant, ZeroInputChainOfIntegratorsIsExactPolynomial) {
  // psi = 0, no phi, u = 0: x3 = 3, x2 = 2 + 3t, x1 = 1 + 2t + 1.5t^2. RK4 integrates polynomials of degree <= 4
  // exactly, so the only error is rounding.
  Plant p(nth(3, "0", {}, Eigen::VectorXd(), vec({1.0, 2.0, 3.0})));
  for (int k = 0; k < 200; ++k) p.advance(0.0, 0.01);
  const double t = p.t();
  EXPECT_NEAR(t, 2.0, 1e-12);
  EXPECT_NEAR(p.x()[2], 3.0, 1e-12);
  EXPECT_NEAR(p.x()[1], 2.0 + 3.0 * t, 1e-11);
  EXPECT_NEAR(p.x()[0], 1.0 + 2.0 * t + 1.5 * t * t, 1e-11);
}

TEST(Plant, ConstantInputChainIsExactCubic) {
  const double u = -0.7;
  Plant p(nth(3, "0", {}, Eigen::VectorXd(), vec({1.0, 2.0, 3.0})));
  p.advance(u, 1.5);  // one period, 10 RK4 substeps
  const double t = 1.5;
  EXPECT_NEAR(p.x()[2], 3.0 + u * t, 1e-12);
  EXPECT_NEAR(p.x()[1], 2.0 + 3.0 * t + u * t * t / 2.0, 1e-12);
  EXPECT_NEAR(p.x()[0], 1.0 + 2.0 * t + 1.5 * t * t + u * t * t * t / 6.0, 1e-12);
}

TEST(Plant, InputIsHeldOverThePeriod) {
  // n = 1, x' = u: after periods with inputs u_k, x = sum u_k T exactly (ZOH, no interpolation of u).
  Plant p(nth(1, "0", {}, Eigen::VectorXd(), vec({0.0})));
  const double us[] = {1.0, -2.0, 0.5, 3.0};
  double expect = 0.0;
  for (double u : us) {
    p.advance(u, 0.25);
    expect += u * 0.25;
  }
  EXPECT_NEAR(p.x()[0], expect, 1e-14);
}

TEST(Plant, TimeVaryingDisturbanceSeesSimulatedTime) {
  // x' = cos(t) from x(0) = 0 is sin(t); checks that d(t, x) gets the stage times, not the period start.
  PlantConfig cfg = nth(1, "0", {}, Eigen::VectorXd(), vec({0.0}));
  cfg.disturbance = "cos(t)";
  Plant p(cfg);
  for (int k = 0; k < 300; ++k) p.advance(0.0, 0.01);
  EXPECT_NEAR(p.x()[0], std::sin(3.0), 1e-10);
}

TEST(Plant, QbotV2DampingMatchesClosedForm) {
  // v' = -theta v^2: v(t) = v0 / (1 + theta v0 t), x(t) = x0 + ln(1 + theta v0 t) / theta.
  const double theta = 0.1, v0 = 2.0, x0 = 0.3;
  Plant p(qbot(theta, x0, v0));
  for (int k = 1; k <= 1000; ++k) {
    p.advance(0.0, 0.01);
    if (k % 100 == 0) {
      const double t = p.t();
      ASSERT_NEAR(p.x()[1], v0 / (1.0 + theta * v0 * t), 1e-10) << "t = " << t;
      ASSERT_NEAR(p.x()[0], x0 + std::log(1.0 + theta * v0 * t) / theta, 1e-10) << "t = " << t;
    }
  }
  // Pose per (63) with omega = 0: moves along x only.
  const Eigen::Vector3d pose = p.pose();
  EXPECT_DOUBLE_EQ(pose[0], p.x()[0]);
  EXPECT_EQ(pose[1], 0.0);
  EXPECT_EQ(pose[2], 0.0);
}

TEST(Plant, QbotDampingVariantsDifferForNegativeVelocity) {
  // Printed (65): v' = -theta v^2 accelerates a backwards motion, v = v0/(1 + theta v0 t) (blows up at
  // t = -1/(theta v0) = 5 s); the odd variant v' = -theta v|v| damps it, v = v0/(1 - theta v0 t).
  const double theta = 0.1, v0 = -2.0;
  Plant printed(qbot(theta, 0.0, v0, "v2"));
  Plant odd(qbot(theta, 0.0, v0, "v-abs-v"));
  for (int k = 0; k < 200; ++k) {
    printed.advance(0.0, 0.01);
    odd.advance(0.0, 0.01);
  }
  EXPECT_NEAR(printed.x()[1], v0 / (1.0 + theta * v0 * 2.0), 1e-9);  // -3.333...
  EXPECT_NEAR(odd.x()[1], v0 / (1.0 - theta * v0 * 2.0), 1e-9);      // -1.428...
  // And with the input: v' = -theta v^2 + u at v = 1, u = 0.5 gives 0.4.
  EXPECT_NEAR(printed.derivative(vec({0.0, 1.0}), 0.5, 0.0)[1], 0.4, 1e-15);
  EXPECT_NEAR(odd.derivative(vec({0.0, -1.0}), 0.5, 0.0)[1], 0.6, 1e-15);
}

TEST(Plant, ModelIsWhatTheControllerKnows) {
  Plant q(qbot(0.1, 0.0, 0.0));
  const ncs::ModelFunctions& m = q.model();
  EXPECT_EQ(m.n, 2);
  EXPECT_EQ(m.r, 1);
  EXPECT_DOUBLE_EQ(m.psi(vec({0.3, -0.7})), 0.0);
  EXPECT_NEAR(m.phi(vec({0.3, -0.7}))[0], -0.49, 1e-15);
  Plant qa(qbot(0.1, 0.0, 0.0, "v-abs-v"));
  EXPECT_NEAR(qa.model().phi(vec({0.3, -0.7}))[0], 0.49, 1e-15);

  Plant p(forced_pendulum("rk4"));
  const Eigen::VectorXd x = vec({0.5, -1.5});
  const Eigen::VectorXd phi = p.model().phi(x);
  ASSERT_EQ(phi.size(), 2);
  // The plant's right-hand side is psi + theta^T phi + u + d (here d(0) = 0).
  const double expect = p.model().psi(x) + p.theta().dot(phi) + 0.25;
  EXPECT_NEAR(p.derivative(x, 0.25, 0.0)[1], expect, 1e-14);
  EXPECT_DOUBLE_EQ(p.derivative(x, 0.25, 0.0)[0], -1.5);
}

std::vector<double> input_sequence(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<double> u(static_cast<std::size_t>(n));
  for (auto& e : u) e = static_cast<double>(rng() >> 11) * 0x1.0p-53 * 4.0 - 2.0;
  return u;
}

bool bit_identical(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

TEST(Plant, RunsAreBitIdentical) {
  for (const std::string integrator : {"rk4", "dopri5"}) {
    SCOPED_TRACE(integrator);
    const auto u = input_sequence(2000, 7);
    Plant a(forced_pendulum(integrator));
    Plant b(forced_pendulum(integrator));
    for (double uk : u) {
      a.advance(uk, 1e-3);
      b.advance(uk, 1e-3);
      ASSERT_TRUE(bit_identical(a.x(), b.x()));
    }
    // reset() reproduces the run from the start.
    const Eigen::VectorXd end = a.x();
    a.reset();
    EXPECT_EQ(a.t(), 0.0);
    for (double uk : u) a.advance(uk, 1e-3);
    EXPECT_TRUE(bit_identical(a.x(), end));
    // A copy continues exactly like the original.
    Plant c(a);
    a.advance(0.3, 1e-3);
    c.advance(0.3, 1e-3);
    EXPECT_TRUE(bit_identical(a.x(), c.x()));
    EXPECT_EQ(a.t(), c.t());
  }
}

TEST(Plant, RejectsBadInputAndPeriod) {
  Plant p(qbot(0.1, 0.0, 0.0));
  EXPECT_THROW(p.advance(0.0, -1e-3), std::invalid_argument);
  EXPECT_THROW(p.advance(std::nan(""), 1e-3), std::invalid_argument);
  const Eigen::VectorXd before = p.x();
  p.advance(1.0, 0.0);  // no-op
  EXPECT_TRUE(bit_identical(p.x(), before));
  EXPECT_THROW(p.set_state(vec({1.0, 2.0, 3.0}), 0.0), std::invalid_argument);
}

TEST(Plant, ValidationNamesTheField) {
  EXPECT_EQ(error_of(qbot(0.1, 0.0, 0.0)), "");
  EXPECT_EQ(error_of(forced_pendulum("rk4")), "");

  PlantConfig c = qbot(0.1, 0.0, 0.0);
  c.x0 = vec({0.0, 0.0, 0.0});
  EXPECT_EQ(error_of(c), "x0: expected 2 values (order), got 3");

  c = qbot(0.1, 0.0, 0.0);
  c.order = 3;
  c.x0 = vec({0.0, 0.0, 0.0});
  EXPECT_THAT(error_of(c), StartsWith("order: model \"qbot\" is second order"));

  c = qbot(0.1, 0.0, 0.0);
  c.theta = vec({0.1, 0.2});
  EXPECT_THAT(error_of(c), StartsWith("theta: expected 1 values"));

  c = qbot(0.1, 0.0, 0.0);
  c.damping = "quadratic";
  EXPECT_THAT(error_of(c), StartsWith("damping: expected \"v2\" or \"v-abs-v\""));

  c = qbot(0.1, 0.0, 0.0);
  c.phi = {"-x2^2"};
  EXPECT_THAT(error_of(c), StartsWith("phi: not used by model \"qbot\""));

  c = qbot(0.1, 0.0, 0.0);
  c.model = "robot";
  EXPECT_THAT(error_of(c), StartsWith("model: expected \"nth-order\" or \"qbot\", got \"robot\""));

  c = qbot(0.1, 0.0, 0.0);
  c.integrator = "euler";
  EXPECT_THAT(error_of(c), StartsWith("integrator: expected \"rk4\" or \"dopri5\""));

  c = qbot(0.1, 0.0, 0.0);
  c.substeps = 0;
  EXPECT_THAT(error_of(c), StartsWith("substeps: expected an integer >= 1, got 0"));

  c = qbot(0.1, 0.0, 0.0);
  c.abs_tol = 0.0;
  EXPECT_THAT(error_of(c), StartsWith("abs_tol:"));

  PlantConfig e = forced_pendulum("rk4");
  e.theta = vec({0.4});
  EXPECT_THAT(error_of(e), StartsWith("theta: expected 2 values (one per phi expression), got 1"));

  e = forced_pendulum("rk4");
  e.phi[1] = "x3";  // only x1, x2 exist for n = 2
  EXPECT_THAT(error_of(e), StartsWith("phi[1]"));

  e = forced_pendulum("rk4");
  e.psi = "sin(t)";
  EXPECT_THAT(error_of(e), StartsWith("psi: must not depend on t"));

  e = forced_pendulum("rk4");
  e.disturbance = "x1 +* 2";
  EXPECT_THAT(error_of(e), StartsWith("disturbance"));

  e = forced_pendulum("rk4");
  e.order = 0;
  EXPECT_THAT(error_of(e), StartsWith("order: expected an integer >= 1, got 0"));

  e = forced_pendulum("rk4");
  e.x0[0] = std::nan("");
  EXPECT_THAT(error_of(e), StartsWith("x0: expected finite values"));

  // The constructor validates too.
  c = qbot(0.1, 0.0, 0.0);
  c.order = 5;
  EXPECT_THROW({ Plant p(c); }, std::invalid_argument);
}

}  // namespace
