#include "controller/gains.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

using ::testing::HasSubstr;

namespace {

// ---- Oracle, independent of the production code --------------------------------------------------------------
// alpha_i(x) evaluated BY DEFINITION from (8)-(11), with z_1 = x_1 - x_s. The partial derivatives
// d alpha_{i-1} / d x_k inside (11) are taken by central finite differences of the oracle's own alpha_{i-1},
// recursively. (The step is large because the recursion nests n levels deep; nothing below assumes linearity,
// it only makes the differences exact for the linear functions that (10)-(11) turn out to produce, so the
// comparison tolerance can stay tight.)
struct Oracle {
  Eigen::VectorXd c;
  double xs{0.0};
  double h{0.5};

  // alpha_i and z_i, i = 1..n (1-based as in the paper).
  double alpha(int i, const Eigen::VectorXd& x) const {
    if (i == 1) return -c[0] * z(1, x);  // (10)
    double sum = 0.0;                    // (11) sum_{k=1}^{i-1} d alpha_{i-1}/d x_k * x_{k+1}
    for (int k = 1; k <= i - 1; ++k) sum += dalpha(i - 1, k, x) * x[k];
    return -c[i - 1] * z(i, x) - z(i - 1, x) + sum;  // (11)
  }
  double z(int i, const Eigen::VectorXd& x) const {
    if (i == 1) return x[0] - xs;       // (8), set point per docs/paper/errata.md
    return x[i - 1] - alpha(i - 1, x);  // (9)
  }
  // d alpha_i / d x_k, central difference
  double dalpha(int i, int k, const Eigen::VectorXd& x) const {
    Eigen::VectorXd xp = x, xm = x;
    xp[k - 1] += h;
    xm[k - 1] -= h;
    return (alpha(i, xp) - alpha(i, xm)) / (2.0 * h);
  }
};

Eigen::VectorXd random_c(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(0.2, 3.0);
  Eigen::VectorXd c(n);
  for (int i = 0; i < n; ++i) c[i] = u(rng);
  return c;
}

Eigen::VectorXd random_x(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  Eigen::VectorXd x(n);
  for (int i = 0; i < n; ++i) x[i] = u(rng);
  return x;
}

}  // namespace

TEST(BacksteppingGains, OrderOneAndTwoClosedForm) {
  Eigen::VectorXd c1(1);
  c1 << 1.7;
  Eigen::MatrixXd A1 = ncs::backstepping_gains(c1);
  ASSERT_EQ(A1.rows(), 1);
  EXPECT_DOUBLE_EQ(A1(0, 0), -1.7);  // Remark 1: d alpha_1/d x_1 = -c_1

  Eigen::VectorXd c(2);
  c << 1.5, 0.9;
  const Eigen::MatrixXd A = ncs::backstepping_gains(c);
  EXPECT_DOUBLE_EQ(A(0, 0), -1.5);
  EXPECT_DOUBLE_EQ(A(0, 1), 0.0);
  EXPECT_DOUBLE_EQ(A(1, 0), -1.0 - 1.5 * 0.9);  // Remark 1: -1 - c1 c2
  EXPECT_DOUBLE_EQ(A(1, 1), -1.5 - 0.9);        // Remark 1: -c1 - c2
}

TEST(BacksteppingGains, OrderThreeClosedFormDiffersFromPrintedRemark1) {
  const double c1 = 1.3, c2 = 0.7, c3 = 2.1;
  Eigen::VectorXd c(3);
  c << c1, c2, c3;
  const Eigen::MatrixXd A = ncs::backstepping_gains(c);
  // Hand derivation from (10)-(11).
  EXPECT_NEAR(A(2, 0), -c1 - c3 - c1 * c2 * c3, 1e-14);
  EXPECT_NEAR(A(2, 1), -2.0 - c1 * c2 - c1 * c3 - c2 * c3, 1e-14);
  EXPECT_NEAR(A(2, 2), -c1 - c2 - c3, 1e-14);
  // The printed Remark 1 recursion, d alpha_3/d x_1 = c_3 d alpha_2/d x_1 - d alpha_1/d x_1, gives another value
  // (docs/paper/errata.md): make sure we did not implement it.
  const double printed = c3 * (-1.0 - c1 * c2) - (-c1);
  EXPECT_GT(std::abs(A(2, 0) - printed), 0.1);
}

TEST(BacksteppingGains, MatchFiniteDifferencesOfDefinition) {
  std::mt19937 rng(12345);
  for (int n = 1; n <= 6; ++n) {
    for (int trial = 0; trial < 3; ++trial) {
      Oracle o;
      o.c = random_c(rng, n);
      o.xs = trial == 0 ? 0.0 : 1.0 + trial;
      const Eigen::MatrixXd A = ncs::backstepping_gains(o.c);
      ASSERT_EQ(A.rows(), n);
      ASSERT_EQ(A.cols(), n);
      const Eigen::VectorXd x = random_x(rng, n);
      for (int i = 1; i <= n; ++i) {
        for (int k = 1; k <= n; ++k) {
          const double fd = o.dalpha(i, k, x);
          const double scale = 1.0 + std::abs(fd);
          if (k <= i) {
            EXPECT_NEAR(A(i - 1, k - 1), fd, 1e-9 * scale) << "n=" << n << " i=" << i << " k=" << k;
          } else {
            EXPECT_EQ(A(i - 1, k - 1), 0.0) << "upper triangle n=" << n << " i=" << i << " k=" << k;
            EXPECT_NEAR(fd, 0.0, 1e-9) << "oracle: alpha_" << i << " depends on x_" << k;
          }
        }
        // alpha_i itself is the linear map of (x_1 - x_s, x_2, ..., x_n) given by row i-1.
        Eigen::VectorXd xshift = x;
        xshift[0] -= o.xs;
        EXPECT_NEAR(A.row(i - 1).dot(xshift), o.alpha(i, x), 1e-9 * (1.0 + std::abs(o.alpha(i, x))))
            << "n=" << n << " i=" << i;
      }
    }
  }
}

TEST(BacksteppingGains, FiniteDifferencesAreNotTriviallyPassing) {
  // The oracle must be able to tell a wrong gain matrix: perturb one entry and see it fail.
  Eigen::VectorXd c(4);
  c << 1.0, 2.0, 0.5, 1.5;
  Oracle o{c, 0.0, 0.5};
  Eigen::MatrixXd A = ncs::backstepping_gains(c);
  const Eigen::VectorXd x = Eigen::VectorXd::LinSpaced(4, -1.0, 1.0);
  EXPECT_NEAR(A(3, 1), o.dalpha(4, 2, x), 1e-9);
  EXPECT_GT(std::abs(A(3, 1) + 0.01 - o.dalpha(4, 2, x)), 1e-3);
}

TEST(BacksteppingGains, ErrorMatrixGivesZ) {
  std::mt19937 rng(7);
  for (int n = 1; n <= 6; ++n) {
    Oracle o;
    o.c = random_c(rng, n);
    o.xs = -0.75;
    const Eigen::MatrixXd T = ncs::backstepping_error_matrix(o.c);
    const Eigen::VectorXd x = random_x(rng, n);
    Eigen::VectorXd xshift = x;
    xshift[0] -= o.xs;
    const Eigen::VectorXd z = T * xshift;
    for (int i = 1; i <= n; ++i) EXPECT_NEAR(z[i - 1], o.z(i, x), 1e-9) << "n=" << n << " i=" << i;
    EXPECT_TRUE(T.diagonal().isOnes());
    EXPECT_TRUE(T.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero());
  }
}

TEST(BacksteppingGains, ClosedLoopErrorDynamicsHaveBacksteppingStructure) {
  // For the integrator chain x' = J x + e_n u with u = alpha_n (psi = 0, theta = 0), the design (10)-(12) makes
  // z' = (-C + S) z with S skew (+1 above, -1 below the diagonal), which is what gives (15).
  std::mt19937 rng(99);
  for (int n = 1; n <= 6; ++n) {
    const Eigen::VectorXd c = random_c(rng, n);
    const Eigen::MatrixXd A = ncs::backstepping_gains(c);
    const Eigen::MatrixXd T = ncs::backstepping_error_matrix(c);
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i + 1 < n; ++i) J(i, i + 1) = 1.0;
    J.row(n - 1) += A.row(n - 1);
    const Eigen::MatrixXd Z = T * J * T.inverse();
    Eigen::MatrixXd expected = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i < n; ++i) {
      expected(i, i) = -c[i];
      if (i + 1 < n) {
        expected(i, i + 1) = 1.0;
        expected(i + 1, i) = -1.0;
      }
    }
    EXPECT_TRUE(Z.isApprox(expected, 1e-10) || (Z - expected).norm() < 1e-10) << "n=" << n << "\n" << Z;
  }
}

TEST(BacksteppingGains, RejectsBadGains) {
  EXPECT_THROW(ncs::backstepping_gains(Eigen::VectorXd()), std::invalid_argument);
  Eigen::VectorXd c(3);
  c << 1.0, 0.0, 2.0;
  try {
    ncs::backstepping_gains(c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("controller.c"));
    EXPECT_THAT(e.what(), HasSubstr("c_2"));
  }
  c << 1.0, 1.0, -3.0;
  EXPECT_THROW(ncs::backstepping_gains(c), std::invalid_argument);
  c << 1.0, std::numeric_limits<double>::quiet_NaN(), 1.0;
  EXPECT_THROW(ncs::backstepping_gains(c), std::invalid_argument);
  EXPECT_THROW(ncs::backstepping_error_matrix(Eigen::VectorXd()), std::invalid_argument);
}
