#include "tests/eigen_test_util.hpp"
#include "controller/backstepping.hpp"
#include "controller/gains.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>
#include <string>

using ncs::BacksteppingController;
using ncs::ControllerConfig;
using ncs::ModelFunctions;
using ::testing::HasSubstr;

namespace {

using ncs::testing::vec;

// Section V: robot (64)-(65), x1' = x2, x2' = -theta x2^2 + u, theta = 0.1.
constexpr double kTheta = 0.1;
constexpr double kC1 = 1.5, kC2 = 0.9, kGamma = 0.1, kL = 0.2, kXs = 1.0;

ControllerConfig section5_config() {
  ControllerConfig cfg;
  cfg.c = vec({kC1, kC2});
  cfg.gamma = Eigen::MatrixXd::Constant(1, 1, kGamma);
  cfg.L_theta = kL;
  cfg.theta_hat0 = vec({0.0});
  cfg.setpoint = kXs;
  return cfg;
}

// Independent of the controller: z and V of (8)-(9), (58) for n = 2, written out by hand.
struct Section5Hand {
  static double z1(const Eigen::VectorXd& x) { return x[0] - kXs; }
  static double z2(const Eigen::VectorXd& x) { return x[1] + kC1 * z1(x); }  // z2 = x2 - alpha1, alpha1 = -c1 z1
  static double V(const Eigen::VectorXd& x, double theta_hat, double gamma = kGamma) {
    const double tt = kTheta - theta_hat;
    return 0.5 * (z1(x) * z1(x) + z2(x) * z2(x)) + 0.5 * tt * tt / gamma;
  }
};

// Generic RK4 step of y' = f(y).
using Rhs = std::function<Eigen::VectorXd(const Eigen::VectorXd&)>;
Eigen::VectorXd rk4(const Rhs& f, const Eigen::VectorXd& y, double h) {
  const Eigen::VectorXd k1 = f(y);
  const Eigen::VectorXd k2 = f(y + 0.5 * h * k1);
  const Eigen::VectorXd k3 = f(y + 0.5 * h * k2);
  const Eigen::VectorXd k4 = f(y + h * k3);
  return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
}

// Plant (7) with the true parameter, evaluated by the test from the model functions.
Eigen::VectorXd plant_rhs(const ModelFunctions& m, const Eigen::VectorXd& theta, const Eigen::VectorXd& x, double u) {
  const int n = static_cast<int>(x.size());
  Eigen::VectorXd dx(n);
  for (int i = 0; i + 1 < n; ++i) dx[i] = x[i + 1];                  // (7) x_i' = x_{i+1}
  dx[n - 1] = u + m.psi(x) + (m.r > 0 ? theta.dot(m.phi(x)) : 0.0);  // (7) x_n' = u + psi + theta^T phi
  return dx;
}

// Continuous-time Case I (no quantization): state y = (x1, x2, theta_hat, W) with W' = sum c_i z_i^2.
// Control and update law are evaluated continuously inside the integrator.
Eigen::VectorXd section5_closed_loop(const BacksteppingController& ctrl, const ModelFunctions& m,
                                     const Eigen::VectorXd& y) {
  const Eigen::VectorXd x = y.head(2);
  const Eigen::VectorXd th = y.segment(2, 1);
  const ncs::ControlStep s = ctrl.step(x, th, 0.0);  // identity quantizers: x^q = x, u = v
  Eigen::VectorXd dy(4);
  dy.head(2) = plant_rhs(m, vec({kTheta}), x, s.v);
  const Eigen::VectorXd proj =
      ctrl.config().projection ? ncs::project_ball(th, s.tau, ctrl.config().gamma, ctrl.config().L_theta) : s.tau;
  dy[2] = proj[0];  // (13)/(25)
  dy[3] = kC1 * Section5Hand::z1(x) * Section5Hand::z1(x) + kC2 * Section5Hand::z2(x) * Section5Hand::z2(x);
  return dy;
}

}  // namespace

// ---- Section V, Case I: the Lyapunov identity (15) ------------------------------------------------------------

TEST(BacksteppingSection5, LyapunovDerivativeMatchesEq15Pointwise) {
  // dV/dt along the closed loop, from the chain rule, must equal -sum c_i z_i^2 exactly (algebraic identity).
  auto m = ncs::make_model_preset("qbot", 2);
  ControllerConfig cfg = section5_config();
  cfg.projection = false;  // (13): no projection, (15) holds with equality
  BacksteppingController ctrl(cfg, m);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::VectorXd x = vec({u(rng), u(rng)});
    const double th = 0.1 * u(rng);
    const ncs::ControlStep s = ctrl.step(x, vec({th}), 0.0);
    const Eigen::VectorXd dx = plant_rhs(m, vec({kTheta}), x, s.v);
    const double dth = s.tau[0];
    const double z1 = Section5Hand::z1(x), z2 = Section5Hand::z2(x);
    const double dz1 = dx[0], dz2 = dx[1] + kC1 * dx[0];
    const double dV = z1 * dz1 + z2 * dz2 - (kTheta - th) * dth / kGamma;  // d/dt of (14)
    EXPECT_NEAR(dV, -(kC1 * z1 * z1 + kC2 * z2 * z2), 1e-11 * (1.0 + std::abs(dV))) << "trial " << trial;
  }
}

TEST(BacksteppingSection5, ContinuousClosedLoopVDecreasesAndRegulates) {
  auto m = ncs::make_model_preset("qbot", 2);
  struct Case {
    bool projection;
    double gamma;
    double x10;
    bool expect_boundary;  // does theta_hat reach ||theta_hat|| = L_theta?
  };
  // The paper's numbers (theta_hat stays near 0.015, the projection never acts), then a faster adaptation from
  // x1(0) = -2 that drives theta_hat onto the boundary, where (15) becomes "<=" through (26).
  for (const Case& cs :
       {Case{false, kGamma, 0.0, false}, Case{true, kGamma, 0.0, false}, Case{true, 1.0, -2.0, true}}) {
    SCOPED_TRACE("projection " + std::to_string(cs.projection) + " gamma " + std::to_string(cs.gamma));
    ControllerConfig cfg = section5_config();
    cfg.projection = cs.projection;
    cfg.gamma(0, 0) = cs.gamma;
    BacksteppingController ctrl(cfg, m);
    Eigen::VectorXd y = Eigen::VectorXd::Zero(4);  // x(0) = v(0) = theta_hat(0) = 0
    y[0] = cs.x10;
    const double h = 1e-3;
    const double V0 = Section5Hand::V(y.head(2), y[2], cs.gamma);
    EXPECT_NEAR(ctrl.lyapunov(y.head(2), y.segment(2, 1), vec({kTheta})), V0, 1e-14);
    double V_prev = V0;
    double max_th = 0.0;
    const auto f = [&](const Eigen::VectorXd& yy) { return section5_closed_loop(ctrl, m, yy); };
    for (int k = 1; k <= 40000; ++k) {  // 40 s
      y = rk4(f, y, h);
      const double V = Section5Hand::V(y.head(2), y[2], cs.gamma);
      // (15): V(t) + int_0^t sum c_i z_i^2 = V(0); with projection "<=" by (26).
      if (cs.expect_boundary) {
        ASSERT_LE(V + y[3], V0 + 1e-9) << "t = " << k * h;
        ASSERT_LE(V, V_prev + 1e-9) << "V increased at t = " << k * h;
      } else {
        ASSERT_NEAR(V + y[3], V0, 1e-9) << "t = " << k * h;
        ASSERT_LE(V, V_prev + 1e-12) << "V increased at t = " << k * h;
      }
      V_prev = V;
      max_th = std::max(max_th, std::abs(y[2]));
      if (k % 1000 == 0) {
        EXPECT_NEAR(ctrl.lyapunov(y.head(2), y.segment(2, 1), vec({kTheta})), V, 1e-12);
      }
    }
    EXPECT_NEAR(y[0], kXs, 1e-3);  // x1 -> x_s = 1
    EXPECT_NEAR(y[1], 0.0, 1e-3);
    EXPECT_LT(V_prev, V0);
    if (cs.expect_boundary) {
      // Reached the ball's surface and stayed on it, up to the O(h |tau|) overshoot of a fixed-step integrator
      // crossing the (discontinuous) switching surface of Proj within one step.
      EXPECT_GE(max_th, kL - 2e-4);
      EXPECT_LE(max_th, kL + 2e-4);
    } else {
      EXPECT_LT(max_th, 0.02);  // paper's numbers: the estimate stays small
    }
  }
}

TEST(BacksteppingSection5, DiscreteClosedLoopRegulates) {
  // Sample-and-hold at 1 kHz with the controller's own Euler update of (25).
  auto m = ncs::make_model_preset("qbot", 2);
  BacksteppingController ctrl(section5_config(), m);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2);
  Eigen::VectorXd th = ctrl.config().theta_hat0;
  const double dt = 1e-3;
  for (int k = 0; k < 30000; ++k) {
    const ncs::ControlStep s = ctrl.step(x, th, dt);
    const double u = s.v;
    x = rk4([&](const Eigen::VectorXd& xx) { return plant_rhs(m, vec({kTheta}), xx, u); }, x, dt);
    th = s.theta_hat_next;
    ASSERT_LE(th.norm(), kL);
  }
  EXPECT_NEAR(x[0], 1.0, 1e-3);
  EXPECT_NEAR(x[1], 0.0, 1e-3);
}

TEST(BacksteppingSection5, StepMatchesHandFormula) {
  // (19)-(24) for n = 2 written out: z1 = x1q - xs, z2 = x2q + c1 z1, alpha2 = -c2 z2 - z1 - c1 x2q,
  // v = alpha2 - theta_hat * (-x2q^2); theta' = Gamma * (-x2q^2) * z2.
  auto m = ncs::make_model_preset("qbot", 2);
  BacksteppingController ctrl(section5_config(), m);
  const Eigen::VectorXd xq = vec({0.4, 0.3});
  const double th = 0.05, dt = 0.01;
  const ncs::ControlStep s = ctrl.step(xq, vec({th}), dt);
  const double z1 = 0.4 - 1.0, z2 = 0.3 + 1.5 * z1;
  const double a2 = -0.9 * z2 - z1 - 1.5 * 0.3;
  EXPECT_NEAR(s.z[0], z1, 1e-15);
  EXPECT_NEAR(s.z[1], z2, 1e-15);
  EXPECT_NEAR(s.alpha_n, a2, 1e-15);
  EXPECT_NEAR(s.v, a2 - th * (-0.09), 1e-15);
  EXPECT_NEAR(s.V, 0.5 * (z1 * z1 + z2 * z2), 1e-15);
  EXPECT_NEAR(s.tau[0], 0.1 * (-0.09) * z2, 1e-15);
  EXPECT_NEAR(s.theta_hat_next[0], th + dt * 0.1 * (-0.09) * z2, 1e-15);
  EXPECT_FALSE(s.projected);
  // identity quantizer: the quantized law is the unquantized design (10)-(12)
  EXPECT_NEAR(ctrl.control(xq, vec({th})), s.v, 1e-15);
  EXPECT_TRUE(ctrl.errors(xq).isApprox(s.z));
  EXPECT_NEAR(ctrl.virtual_controls(xq)[1], s.alpha_n, 1e-15);
  // pure: same inputs, same outputs
  const ncs::ControlStep s2 = ctrl.step(xq, vec({th}), dt);
  EXPECT_EQ(s2.v, s.v);
  EXPECT_EQ(s2.theta_hat_next[0], s.theta_hat_next[0]);
}

// ---- Projection (25), (26) --------------------------------------------------------------------------------------

TEST(Projection, KeepsEstimateInBallUnderHugeTau) {
  // phi of enormous magnitude: every Euler step would leave the ball by far.
  auto m = ncs::make_model("0", {"1e6*x2", "-1e6*x1", "1e6"}, 2);
  ControllerConfig cfg;
  cfg.c = vec({1.0, 1.0});
  cfg.gamma = Eigen::MatrixXd::Identity(3, 3) * 10.0;
  cfg.L_theta = 0.2;
  cfg.theta_hat0 = Eigen::VectorXd::Zero(3);
  BacksteppingController ctrl(cfg, m);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  Eigen::VectorXd th = cfg.theta_hat0;
  int projected = 0;
  for (int k = 0; k < 5000; ++k) {
    const ncs::ControlStep s = ctrl.step(vec({u(rng), u(rng)}), th, 1e-3);
    th = s.theta_hat_next;
    ASSERT_LE(th.norm(), cfg.L_theta) << "step " << k;
    projected += s.projected ? 1 : 0;
  }
  EXPECT_GT(projected, 100);
  EXPECT_GT(th.norm(), 0.9 * cfg.L_theta);  // it did get pushed to the boundary
}

TEST(Projection, ScalarFreezesAtBoundaryWhenPushedOutward) {
  const Eigen::MatrixXd G = Eigen::MatrixXd::Constant(1, 1, 0.1);
  // Proj at +L with outward tau is 0; inward tau passes.
  EXPECT_EQ(ncs::project_ball(vec({0.2}), vec({5.0}), G, 0.2)[0], 0.0);
  EXPECT_EQ(ncs::project_ball(vec({-0.2}), vec({-5.0}), G, 0.2)[0], 0.0);
  EXPECT_EQ(ncs::project_ball(vec({0.2}), vec({-5.0}), G, 0.2)[0], -5.0);
  EXPECT_EQ(ncs::project_ball(vec({0.1}), vec({5.0}), G, 0.2)[0], 5.0);

  // Through the controller: Section V model, a state that makes tau = Gamma phi z2 > 0 for a long time.
  auto m = ncs::make_model_preset("qbot", 2);
  ControllerConfig cfg = section5_config();
  BacksteppingController ctrl(cfg, m);
  const Eigen::VectorXd xq = vec({0.0, 1.0});  // z1 = -1, z2 = 1 - 1.5 = -0.5, phi = -1: tau = +0.05 > 0
  Eigen::VectorXd th = vec({0.0});
  for (int k = 0; k < 100000; ++k) th = ctrl.step(xq, th, 1e-3).theta_hat_next;
  EXPECT_NEAR(th[0], kL, 1e-15);  // frozen at +L
  const ncs::ControlStep s = ctrl.step(xq, th, 1e-3);
  EXPECT_NEAR(s.theta_hat_next[0], kL, 1e-15);
  EXPECT_TRUE(s.projected);
  // mirror: -L
  const Eigen::VectorXd xq2 = vec({2.0, -1.0});  // z1 = 1, z2 = 0.5, phi = -1: tau = -0.05 < 0
  for (int k = 0; k < 100000; ++k) th = ctrl.step(xq2, th, 1e-3).theta_hat_next;
  EXPECT_NEAR(th[0], -kL, 1e-15);
}

TEST(Projection, Property26AndTangency) {
  std::mt19937 rng(2024);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  int active = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const int r = 1 + trial % 4;
    const double L = 0.1 + 2.0 * u01(rng);
    Eigen::MatrixXd B(r, r);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < r; ++j) B(i, j) = g(rng);
    const Eigen::MatrixXd G = B * B.transpose() + 0.1 * Eigen::MatrixXd::Identity(r, r);
    auto in_ball = [&](bool on_boundary) {
      Eigen::VectorXd v(r);
      for (int i = 0; i < r; ++i) v[i] = g(rng);
      const double radius = on_boundary ? L : L * std::pow(u01(rng), 1.0 / r);
      return Eigen::VectorXd(v.normalized() * radius);
    };
    const Eigen::VectorXd theta = in_ball(false);
    const Eigen::VectorXd theta_hat = in_ball(trial % 2 == 0);  // half of them on the boundary
    Eigen::VectorXd tau(r);
    for (int i = 0; i < r; ++i) tau[i] = 10.0 * g(rng);
    const Eigen::VectorXd p = ncs::project_ball(theta_hat, tau, G, L);
    const Eigen::VectorXd tt = theta - theta_hat;
    const Eigen::MatrixXd Gi = G.inverse();
    const double lhs = -tt.dot(Gi * p), rhs = -tt.dot(Gi * tau);
    EXPECT_LE(lhs, rhs + 1e-9 * (1.0 + std::abs(rhs))) << "trial " << trial;  // (26)
    if ((p - tau).norm() > 0.0) {
      ++active;
      EXPECT_NEAR(theta_hat.dot(p), 0.0, 1e-9 * (1.0 + tau.norm()));  // tangent to the sphere
      EXPECT_GT(theta_hat.dot(tau), 0.0);                             // only outward tau is modified
    }
  }
  EXPECT_GT(active, 500);  // the projection branch was really exercised
}

TEST(Projection, ClampToBall) {
  Eigen::VectorXd t = vec({3.0, 4.0});
  EXPECT_TRUE(ncs::clamp_to_ball(t, 1.0));
  EXPECT_LE(t.norm(), 1.0);
  EXPECT_NEAR(t[0], 0.6, 1e-15);
  Eigen::VectorXd in = vec({0.1, 0.2});
  EXPECT_FALSE(ncs::clamp_to_ball(in, 1.0));
  EXPECT_EQ(in, vec({0.1, 0.2}));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  for (int k = 0; k < 1000; ++k) {
    Eigen::VectorXd v = vec({u(rng), u(rng), u(rng)});
    const double L = std::abs(u(rng)) / 7.0 + 1e-3;
    ncs::clamp_to_ball(v, L);
    ASSERT_LE(v.norm(), L);
  }
}

// ---- Third-order plant, r = 2 ---------------------------------------------------------------------------------

TEST(BacksteppingThirdOrder, DiscreteClosedLoopConverges) {
  // Lipschitz psi and phi: x3' = u - x1 + 0.5 sin(x2) + theta1 sin(x1) + theta2 cos(x1) sat(x3).
  auto m = ncs::make_model("-x1 + 0.5*sin(x2)", {"sin(x1)", "cos(x1)*sat(x3)"}, 3);
  const Eigen::VectorXd theta = vec({0.8, -0.6});
  ControllerConfig cfg;
  cfg.c = vec({1.0, 2.0, 1.5});
  cfg.gamma = (Eigen::MatrixXd(2, 2) << 2.0, 0.5, 0.5, 1.0).finished();
  cfg.L_theta = 1.5;
  cfg.theta_hat0 = vec({0.0, 0.0});
  cfg.setpoint = 0.5;
  BacksteppingController ctrl(cfg, m);
  ASSERT_EQ(ctrl.n(), 3);
  ASSERT_EQ(ctrl.r(), 2);
  Eigen::VectorXd x = vec({-0.5, 0.3, 0.0});
  Eigen::VectorXd th = cfg.theta_hat0;
  const double dt = 1e-3;
  const double V0 = ctrl.lyapunov(x, th, theta);
  ncs::ControlStep s;
  for (int k = 0; k < 30000; ++k) {  // 30 s
    ctrl.step(x, th, dt, s);
    const double u = s.v;
    x = rk4([&](const Eigen::VectorXd& xx) { return plant_rhs(m, theta, xx, u); }, x, dt);
    th = s.theta_hat_next;
    ASSERT_LE(th.norm(), cfg.L_theta);
    ASSERT_TRUE(x.allFinite());
  }
  EXPECT_NEAR(x[0], 0.5, 1e-3);
  EXPECT_NEAR(x[1], 0.0, 1e-3);
  EXPECT_NEAR(x[2], 0.0, 1e-3);
  EXPECT_LT(ctrl.errors(x).norm(), 1e-3);
  EXPECT_LT(ctrl.lyapunov(x, th, theta), V0);
}

TEST(BacksteppingThirdOrder, ErrorsAgreeWithGainMatrices) {
  auto m = ncs::make_model_preset("linear", 3);
  ControllerConfig cfg;
  cfg.c = vec({0.7, 1.1, 2.3});
  cfg.gamma = Eigen::MatrixXd::Identity(3, 3);
  cfg.theta_hat0 = Eigen::VectorXd::Zero(3);
  cfg.setpoint = -0.4;
  BacksteppingController ctrl(cfg, m);
  const Eigen::VectorXd x = vec({0.3, -1.2, 0.8});
  Eigen::VectorXd xs = x;
  xs[0] -= cfg.setpoint;
  EXPECT_TRUE(ctrl.errors(x).isApprox(ncs::backstepping_error_matrix(cfg.c) * xs, 1e-14));
  EXPECT_TRUE(ctrl.virtual_controls(x).isApprox(ncs::backstepping_gains(cfg.c) * xs, 1e-14));
  EXPECT_TRUE(ctrl.gains().isApprox(ncs::backstepping_gains(cfg.c)));
  EXPECT_NEAR(ctrl.step(x, Eigen::VectorXd::Zero(3), 0.0).alpha_n, ctrl.virtual_controls(x)[2], 1e-14);
}

TEST(BacksteppingController, NoUnknownParameters) {
  auto m = ncs::make_model_preset("integrator", 2);
  ControllerConfig cfg;
  cfg.c = vec({1.0, 1.0});
  cfg.gamma = Eigen::MatrixXd(0, 0);
  cfg.theta_hat0 = Eigen::VectorXd(0);
  BacksteppingController ctrl(cfg, m);
  const ncs::ControlStep s = ctrl.step(vec({1.0, 0.0}), Eigen::VectorXd(0), 1e-3);
  EXPECT_EQ(s.theta_hat_next.size(), 0);
  EXPECT_NEAR(s.v, -(1.0 + 1.0 * 1.0) * 1.0, 1e-15);  // alpha_2 = (-1 - c1 c2) x1 + (-c1 - c2) x2
}

// ---- Configuration errors ---------------------------------------------------------------------------------------

namespace {
std::string error_of(const ControllerConfig& cfg, const ModelFunctions& m) {
  try {
    BacksteppingController ctrl(cfg, m);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(BacksteppingConfig, DimensionMismatchesRejectedWithClearMessages) {
  auto m = ncs::make_model_preset("qbot", 2);
  ControllerConfig cfg = section5_config();
  EXPECT_EQ(error_of(cfg, m), "");

  ControllerConfig bad = cfg;
  bad.c = vec({1.0, 2.0, 3.0});
  std::string msg = error_of(bad, m);
  EXPECT_THAT(msg, HasSubstr("controller.c"));
  EXPECT_THAT(msg, HasSubstr("n = 2"));
  EXPECT_THAT(msg, HasSubstr("got 3"));

  bad = cfg;
  bad.gamma = Eigen::MatrixXd::Identity(2, 2);
  msg = error_of(bad, m);
  EXPECT_THAT(msg, HasSubstr("controller.gamma"));
  EXPECT_THAT(msg, HasSubstr("1 x 1"));
  EXPECT_THAT(msg, HasSubstr("got 2 x 2"));

  bad = cfg;
  bad.gamma = Eigen::MatrixXd::Ones(1, 2);
  EXPECT_THAT(error_of(bad, m), HasSubstr("got 1 x 2"));

  bad = cfg;
  bad.theta_hat0 = vec({0.0, 0.0});
  msg = error_of(bad, m);
  EXPECT_THAT(msg, HasSubstr("controller.theta_hat0"));
  EXPECT_THAT(msg, HasSubstr("r = 1"));
  EXPECT_THAT(msg, HasSubstr("got 2"));
}

TEST(BacksteppingConfig, ValuesRejected) {
  auto m = ncs::make_model_preset("pendulum", 2);
  ControllerConfig cfg;
  cfg.c = vec({1.0, 1.0});
  cfg.gamma = Eigen::MatrixXd::Identity(2, 2);
  cfg.theta_hat0 = vec({0.0, 0.0});
  EXPECT_EQ(error_of(cfg, m), "");

  ControllerConfig bad = cfg;
  bad.c = vec({1.0, -0.5});
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.c: expected c_2 > 0"));

  bad = cfg;
  bad.gamma << 1.0, 2.0, 2.0, 1.0;  // symmetric, eigenvalues 3 and -1
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.gamma: expected positive definite"));

  bad = cfg;
  bad.gamma << 1.0, 0.5, 0.0, 1.0;
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.gamma: expected a symmetric"));

  bad = cfg;
  bad.L_theta = 0.0;
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.L_theta: expected L_theta > 0"));
  bad.L_theta = -1.0;
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.L_theta"));

  bad = cfg;
  bad.theta_hat0 = vec({1.0, 1.0});  // norm 1.414 > L_theta = 1
  EXPECT_THAT(error_of(bad, m), HasSubstr("||theta_hat0|| <= L_theta"));
  bad.projection = false;  // without projection the ball is not enforced
  EXPECT_EQ(error_of(bad, m), "");

  bad = cfg;
  bad.setpoint = std::nan("");
  EXPECT_THAT(error_of(bad, m), HasSubstr("controller.setpoint"));
}

TEST(BacksteppingConfig, StepRejectsWrongSizes) {
  BacksteppingController ctrl(section5_config(), ncs::make_model_preset("qbot", 2));
  try {
    ctrl.step(vec({1.0, 2.0, 3.0}), vec({0.0}), 1e-3);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("xq: expected a state of size n = 2, got 3"));
  }
  try {
    ctrl.step(vec({1.0, 2.0}), vec({0.0, 0.0}), 1e-3);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("theta_hat: expected a parameter vector of size r = 1, got 2"));
  }
  EXPECT_THROW(ctrl.step(vec({1.0, 2.0}), vec({0.0}), -1.0), std::invalid_argument);
  EXPECT_THROW(ctrl.lyapunov(vec({1.0}), vec({0.0}), vec({0.1})), std::invalid_argument);
  EXPECT_THROW(ncs::project_ball(vec({0.0}), vec({1.0, 2.0}), Eigen::MatrixXd::Identity(1, 1), 1.0),
               std::invalid_argument);
}
