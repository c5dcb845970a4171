// Theorem 1 calculator: hand-checked constants, the Section V check, the optimal choice of eps and r_i, the
// Lipschitz estimator, and closed-loop runs (Plant + Quantizer + BacksteppingController, 1 ms ZOH) against the
// reported ultimate bound.
#include "tests/eigen_test_util.hpp"
#include "controller/theorem1.hpp"

#include "channel/quantizer.hpp"
#include "controller/backstepping.hpp"
#include "controller/gains.hpp"
#include "plant/plant_model.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <tuple>

#include <cmath>
#include <iostream>
#include <random>

namespace {

constexpr double kTol = 1e-12;  // hand-computed constants

using ncs::Theorem1Input;
using ncs::Theorem1Result;
using ::testing::HasSubstr;
using ::testing::StartsWith;

using ncs::testing::vec;

// ---------------------------------------------------------------------------------------------------------------
// Hand-checked constants.

// Each named constant against its hand-computed value, to kTol.
struct Expected {
  const char* name;
  double got, want;
};
void expect_near(std::initializer_list<Expected> all) {
  for (const Expected& e : all) EXPECT_NEAR(e.got, e.want, kTol) << e.name;
}

// The inputs of Theorem 1: gains c, state quantizer (delta1, Delta1), input quantizer (delta2,
// Delta2) and the Lipschitz constants.
struct Sector {
  double delta, Delta;
};
Theorem1Input input(const Eigen::VectorXd& c, Sector state_q, Sector input_q, double L_psi, double L_phi,
                    double L_theta) {
  Theorem1Input in;
  in.c = c;
  std::tie(in.delta1, in.Delta1, in.delta2, in.Delta2) =
      std::make_tuple(state_q.delta, state_q.Delta, input_q.delta, input_q.Delta);
  std::tie(in.L_psi, in.L_phi, in.L_theta) = std::make_tuple(L_psi, L_phi, L_theta);
  return in;
}

// n = 1, c1 = 2, delta1 = 0.1, Delta1 = 0.02, delta2 = 0.05, Delta2 = 0.04, L_psi = 0.5, L_phi = 1, L_theta = 0.3.
//   Lemma 1: L_x1 = 1, L_alpha1 = c1 = 2, L_x = 1, L_v = L_alpha1 + L_psi L_x + L_theta L_phi L_x = 2.8.
//   Lemma 2: Delta^1_z1 = Delta^2_z1 = 1, Delta^1_alpha1 = Delta^2_alpha1 = 2, Delta^{1,2}_z = 1,
//            Delta^1_psi = 0.5, Delta^2_psi = 0.5, Delta^1_phi = 1, Delta^2_phi = 1.
//   B0 = L_theta L_phi Delta^1_z1 = 0.3
//   B1 = L_theta L_phi + L_theta L_phi (delta1 Delta^2_z1 + (1 + delta1) L_x Delta^1_z1) = 0.3 + 0.3 (0.1 + 1.1) = 0.66
//   B2 = L_theta L_phi L_x + L_theta L_phi (1 + delta1) L_x Delta^2_z1 = 0.3 + 0.33 = 0.63
//   beta1 = L_v (1 + delta1 Delta^2_z) = 3.08, beta2 = Delta^2_alpha1 + Delta^2_psi + B2 = 2 + 0.5 + 0.63 = 3.13
//   margin = 2 - 0.05 * 3.08 - 0.1 * 3.13 = 1.533
//   a = (Delta2, delta2 L_v Delta1 Delta^1_z, Delta1 Delta^1_alpha1, Delta1 Delta^1_psi, Delta1 B1)
//     = (0.04, 0.0028, 0.04, 0.01, 0.0132), M0 = Delta1^2 B0 = 0.00012.
Theorem1Input first_order() {
  Theorem1Input in = input(vec({2.0}), {0.1, 0.02}, {0.05, 0.04}, 0.5, 1.0, 0.3);
  in.lipschitz_source = "scenario";
  return in;
}

TEST(Theorem1, FirstOrderByHand) {
  const Theorem1Result res = ncs::theorem1(first_order());
  const auto& k = res.constants;
  EXPECT_EQ(k.n, 1);
  expect_near({{"L_x_i[0]", k.L_x_i[0], 1.0},
               {"L_alpha_i[0]", k.L_alpha_i[0], 2.0},
               {"L_x", k.L_x, 1.0},
               {"L_v", k.L_v, 2.8},
               {"Delta1_z", k.Delta1_z, 1.0},
               {"Delta2_z", k.Delta2_z, 1.0},
               {"Delta1_alpha_i[0]", k.Delta1_alpha_i[0], 2.0},
               {"Delta2_alpha_i[0]", k.Delta2_alpha_i[0], 2.0},
               {"Delta1_psi", k.Delta1_psi, 0.5},
               {"Delta2_psi", k.Delta2_psi, 0.5},
               {"Delta1_phi", k.Delta1_phi, 1.0},
               {"Delta2_phi", k.Delta2_phi, 1.0},
               {"B0", k.B0, 0.3},
               {"B1", k.B1, 0.66},
               {"B2", k.B2, 0.63},
               {"beta1", k.beta1, 3.08},
               {"beta2", k.beta2, 3.13},
               {"c_min", k.c_min, 2.0},
               {"margin", res.margin, 1.533}});
  const std::array<double, 5> a{0.04, 0.0028, 0.04, 0.01, 0.0132};
  for (int j = 0; j < 5; ++j) EXPECT_NEAR(res.a[j], a[j], kTol) << "a_" << j + 1;
  EXPECT_NEAR(res.M0, 0.00012, kTol);
  ASSERT_TRUE(res.condition_holds);
  // Closed form of the choice: S = p m / (p + sqrt(p^2 + M0 p m)), p = (sum a)^2 / 4, r_j = S a_j / sum a.
  const double A = 0.106, p = A * A / 4.0, m = 1.533, M0 = 0.00012;
  const double S = p * m / (p + std::sqrt(p * p + M0 * p * m));
  for (int j = 0; j < 5; ++j) EXPECT_NEAR(res.r[j], S * a[j] / A, 1e-12) << "r_" << j + 1;
  EXPECT_NEAR(res.epsilon, m - S, 1e-12);
  // With r_j proportional to a_j, sum a_j^2/(4 r_j) = A^2/(4S).
  EXPECT_NEAR(res.M, A * A / (4.0 * S) + M0, 1e-12);
  EXPECT_NEAR(res.bound, std::sqrt((A * A / (4.0 * S) + M0) / (m - S)), 1e-12);
}

// n = 2, c = (2, 3), L_psi = 0.5, L_phi = 1, L_theta = 0.3, delta1 = 0.01, Delta1 = 0.01, delta2 = 0.02, Delta2 = 0.01.
//   Gains: d alpha1/dx1 = -2; d alpha2/dx1 = -1 - c1 c2 = -7, d alpha2/dx2 = -c1 - c2 = -5.
//   Lemma 1: L_x1 = 1, L_alpha1 = 2, L_x2 = 1 + L_alpha1 = 3, L_alpha2 = c2 + 1 + |-2| L_x2 = 10,
//            L_x = sqrt(1 + 9) = sqrt(10), L_v = 10 + (0.5 + 0.3) sqrt(10).
//   Lemma 2: Delta^1_z = (1, 1 + 2) -> sqrt(10); Delta^2_z = (1, L_x2 + 2 = 5) -> sqrt(26);
//            Delta^1_alpha2 = c2 Delta^1_z2 + Delta^1_z1 + |-2| = 9 + 1 + 2 = 12;
//            Delta^2_alpha2 = c2 Delta^2_z2 + Delta^2_z1 + |-2| L_x2 = 15 + 1 + 6 = 22 (as printed in (47), with
//            L_x1 instead of L_x2: 18; (83) itself has L_x2).
//   Theorem 1: B0 = 0.3 * 1 * 3 = 0.9; B1 = 0.3 + 0.3 (0.01 * 5 + 1.01 sqrt(10) * 3);
//              B2 = 0.3 sqrt(10) + 0.3 * 1.01 sqrt(10) * 5; beta1 = L_v (1 + 0.01 sqrt(26));
//              beta2 = 22 + 0.5 sqrt(10) + B2; c = 2.
TEST(Theorem1, SecondOrderByHand) {
  Theorem1Input in = input(vec({2.0, 3.0}), {0.01, 0.01}, {0.02, 0.01}, 0.5, 1.0, 0.3);
  const Theorem1Result res = ncs::theorem1(in);
  const auto& k = res.constants;
  const double s10 = std::sqrt(10.0), s26 = std::sqrt(26.0);
  expect_near({{"dalpha(0, 0)", k.dalpha(0, 0), -2.0},
               {"dalpha(1, 0)", k.dalpha(1, 0), -7.0},
               {"dalpha(1, 1)", k.dalpha(1, 1), -5.0},
               {"L_x_i[1]", k.L_x_i[1], 3.0},
               {"L_alpha_i[1]", k.L_alpha_i[1], 10.0},
               {"L_x", k.L_x, s10}});
  const double Lv = 10.0 + 0.8 * s10;
  expect_near({{"L_v", k.L_v, Lv},
               {"Delta1_z_i[1]", k.Delta1_z_i[1], 3.0},
               {"Delta2_z_i[1]", k.Delta2_z_i[1], 5.0},
               {"Delta1_z", k.Delta1_z, s10},
               {"Delta2_z", k.Delta2_z, s26},
               {"Delta1_alpha_i[1]", k.Delta1_alpha_i[1], 12.0},
               {"Delta2_alpha_i[1]", k.Delta2_alpha_i[1], 22.0}});
  const double B1 = 0.3 + 0.3 * (0.01 * 5.0 + 1.01 * s10 * 3.0);
  const double B2 = 0.3 * s10 + 0.3 * 1.01 * s10 * 5.0;
  expect_near({{"B0", k.B0, 0.9},
               {"B1", k.B1, B1},
               {"B2", k.B2, B2},
               {"beta1", k.beta1, Lv * (1.0 + 0.01 * s26)},
               {"beta2", k.beta2, 22.0 + 0.5 * s10 + B2},
               {"margin", res.margin, 2.0 - 0.02 * Lv * (1.0 + 0.01 * s26) - 0.01 * (22.0 + 0.5 * s10 + B2)}});
  EXPECT_TRUE(res.condition_holds);

  in.printed_sums = true;  // the print of (47): |d alpha1/dx1| L_x1
  EXPECT_NEAR(ncs::theorem1_constants(in).Delta2_alpha_i[1], 18.0, kTol);
  EXPECT_NEAR(ncs::theorem1_constants(in).L_alpha_i[1], 10.0, kTol);  // (34): same for n = 2
}

// n = 3, c = (1, 1, 1): alpha1 = -x1, alpha2 = -2x1 - 2x2, alpha3 = -3x1 - 5x2 - 3x3.
//   L_x = (1, 2, 5); L_alpha = (1, 4, 1 + 1 + 2 L_x2 + 2 L_x3 = 16) as derived; the print of (34) (L_x3 in both
//   terms) gives 1 + 1 + 2*5 + 2*5 = 22.
//   Delta^1_z = (1, 2, 5), Delta^1_alpha = (1, 1*2 + 1 + 1 = 4, 1*5 + 2 + 2 + 2 = 11).
//   Delta^2_z = (1, 2 + 1 = 3, 5 + 6 = 11), Delta^2_alpha = (1, 3 + 1 + 1*L_x2 = 6, 11 + 3 + 2 L_x2 + 2 L_x3 = 28).
//   Printed (47) (L_x_k): Delta^2_alpha2 = 3 + 1 + L_x1 = 5, Delta^2_z3 = 5 + 5 = 10, Delta^2_alpha3 = 10 + 3 + 2 + 4
//   = 19.
TEST(Theorem1, ThirdOrderByHandAndTheIndexOfTheSums) {
  Theorem1Input in;
  in.c = vec({1.0, 1.0, 1.0});
  const auto k = ncs::theorem1_constants(in);
  EXPECT_TRUE(k.dalpha.isApprox((Eigen::MatrixXd(3, 3) << -1, 0, 0, -2, -2, 0, -3, -5, -3).finished(), 1e-14));
  EXPECT_TRUE(k.dalpha.isApprox(ncs::backstepping_gains(in.c), 1e-14));
  EXPECT_TRUE(k.L_x_i.isApprox(vec({1, 2, 5})));
  EXPECT_TRUE(k.L_alpha_i.isApprox(vec({1, 4, 16})));
  EXPECT_TRUE(k.Delta1_z_i.isApprox(vec({1, 2, 5})));
  EXPECT_TRUE(k.Delta1_alpha_i.isApprox(vec({1, 4, 11})));
  EXPECT_TRUE(k.Delta2_z_i.isApprox(vec({1, 3, 11})));
  EXPECT_TRUE(k.Delta2_alpha_i.isApprox(vec({1, 6, 28})));
  in.printed_sums = true;
  const auto kp = ncs::theorem1_constants(in);
  EXPECT_NEAR(kp.L_alpha_i[2], 22.0, kTol);
  EXPECT_NEAR(kp.Delta2_alpha_i[2], 19.0, kTol);
}

// The Lemma 1 / Lemma 2 inequalities themselves, sampled: for random states x and quantization errors allowed by
// (6) (worst case: |e_i| = delta1 |x_i| + Delta1 with random signs), the true z, z^q, alpha, alpha^q obey
// (27), (37), (38), (39). This is what decides between the printed and derived sums: the derived constants must
// never be violated; the printed (47) (L_x_k in the sum) is, which is why it is not the default.
TEST(Theorem1, LemmaInequalitiesHoldOnSamples) {
  std::mt19937_64 rng(3);
  auto uni = [&](double lo, double hi) { return lo + (hi - lo) * (static_cast<double>(rng() >> 11) * 0x1.0p-53); };
  long printed_violations = 0;
  for (const Eigen::VectorXd& c : {vec({1.0, 1.0, 1.0}), vec({0.3, 4.0, 0.5, 2.0}), vec({5.0, 0.2, 0.2})}) {
    Theorem1Input in;
    in.c = c;
    in.delta1 = 0.05;
    in.Delta1 = 0.01;
    const auto k = ncs::theorem1_constants(in);
    Theorem1Input in_printed = in;
    in_printed.printed_sums = true;
    const auto kp = ncs::theorem1_constants(in_printed);
    const Eigen::MatrixXd T = ncs::backstepping_error_matrix(c);  // z = T x
    const Eigen::MatrixXd A = ncs::backstepping_gains(c);         // alpha = A x (row i-1: alpha_i)
    const int n = static_cast<int>(c.size());
    for (int s = 0; s < 20000; ++s) {
      Eigen::VectorXd x(n), xq(n);
      const double scale = std::pow(10.0, uni(-3.0, 1.0));
      for (int i = 0; i < n; ++i) {
        x[i] = scale * uni(-1.0, 1.0);
        const double e = (in.delta1 * std::abs(x[i]) + in.Delta1) * (uni(0, 1) < 0.5 ? -1.0 : 1.0) * uni(0.9, 1.0);
        xq[i] = x[i] + e;
      }
      // alpha^q of (21)-(22) is the same linear map applied to x^q (errors enter only through x^q).
      const Eigen::VectorXd z = T * x, zq = T * xq, al = A * x, alq = A * xq;
      ASSERT_LE(x.norm(), k.L_x * z.norm() * (1 + 1e-12) + 1e-15);  // (27)
      for (int i = 0; i < n; ++i) {
        const double zbar = z.head(i + 1).norm();
        ASSERT_LE(std::abs(x[i]), k.L_x_i[i] * zbar * (1 + 1e-12) + 1e-15);       // (70)
        ASSERT_LE(std::abs(al[i]), k.L_alpha_i[i] * zbar * (1 + 1e-12) + 1e-15);  // (71)
        ASSERT_LE(std::abs(zq[i] - z[i]), in.Delta1 * k.Delta1_z_i[i] + in.delta1 * k.Delta2_z_i[i] * zbar + 1e-12);
        ASSERT_LE(std::abs(alq[i] - al[i]),
                  in.Delta1 * k.Delta1_alpha_i[i] + in.delta1 * k.Delta2_alpha_i[i] * zbar + 1e-12);
        if (std::abs(alq[i] - al[i]) > in.Delta1 * kp.Delta1_alpha_i[i] + in.delta1 * kp.Delta2_alpha_i[i] * zbar)
          ++printed_violations;
      }
      ASSERT_LE((zq - z).norm(), in.Delta1 * k.Delta1_z + in.delta1 * k.Delta2_z * z.norm() + 1e-12);  // (39)
    }
  }
  EXPECT_GT(printed_violations, 0) << "the printed (47) was expected to under-estimate |alpha^q - alpha| somewhere";
}

// ---------------------------------------------------------------------------------------------------------------
// Section V.

// The robot of Section V: c = (1.5, 0.9), log quantizers delta = 0.06 (both), y_min = 0.04 (state) and 0.08
// (input), L_theta = 0.2, psi = 0, phi = -x2^2 (L_phi = 2 v_max on |x2| <= v_max), x_s = 1.
Theorem1Input section_v(double L_phi, const std::string& source) {
  Theorem1Input in = input(vec({1.5, 0.9}), {0.06, 0.04}, {0.06, 0.08}, 0.0, L_phi, 0.2);
  in.lipschitz_source = source;
  in.setpoint = 1.0;
  in.gamma_min = 0.1;
  return in;
}

TEST(Theorem1, SectionVConditionDoesNotHold) {
  // L_phi estimated for phi = -x2^2 on the operating region x1 in [0, 2], |x2| <= 1: sup |d phi/d x2| = 2.
  const auto phi = [](const Eigen::VectorXd& x) { return vec({-x[1] * x[1]}); };
  const auto est = ncs::estimate_lipschitz_detailed(phi, vec({0.0, -1.0}), vec({2.0, 1.0}), 20000, 1);
  EXPECT_NEAR(est.value, 2.0, 1e-6);
  EXPECT_THAT(est.how, HasSubstr("[0, 2] x [-1, 1]"));
  const Theorem1Result res = ncs::theorem1(section_v(est.value, est.how));
  std::cout << res.table();

  // By hand (derived sums): L_x2 = 2.5, L_alpha2 = 0.9 + 1 + 1.5 * 2.5 = 5.65, L_x = sqrt(7.25),
  // L_v = 5.65 + 0.2 * 2 * sqrt(7.25) = 6.72703; Delta^2_z = (1, 4) -> sqrt(17); beta1 = L_v (1 + 0.06 sqrt(17))
  // = 8.39121; Delta^2_alpha2 = 0.9 * 4 + 1 + 1.5 * 2.5 = 8.35; B2 = 0.2 * 2 sqrt(7.25) + 0.2 * 2 * 1.06 sqrt(7.25) * 4
  // = 5.64365; beta2 = 8.35 + 0 + 5.64365 = 13.99365; margin = 0.9 - 0.06 * 8.39121 - 0.06 * 13.99365 = -0.44309.
  EXPECT_NEAR(res.constants.L_v, 5.65 + 0.4 * std::sqrt(7.25), 1e-5);
  EXPECT_NEAR(res.constants.beta1, 8.391209, 1e-5);
  EXPECT_NEAR(res.constants.beta2, 13.993653, 1e-5);
  EXPECT_NEAR(res.margin, -0.443092, 1e-5);
  // The paper says "(49) is satisfied" for these parameters. With the constants as defined in Lemmas 1-2 and
  // Theorem 1 (docs/paper/errata.md readings) it is not: the maths gives margin < 0, so no eps > 0, r_i > 0 exist.
  EXPECT_FALSE(res.condition_holds);
  EXPECT_TRUE(std::isinf(res.bound));

  // It fails even without the unknown-parameter terms (L_phi = 0): delta1 beta2 = 0.06 * 8.35 alone uses up more
  // than c - delta2 beta1 = 0.9 - 0.42286.
  const Theorem1Result no_phi = ncs::theorem1(section_v(0.0, "hypothetical L_phi = 0"));
  EXPECT_NEAR(no_phi.margin, 0.9 - 0.06 * 5.65 * (1 + 0.06 * std::sqrt(17.0)) - 0.06 * 8.35, 1e-12);
  EXPECT_FALSE(no_phi.condition_holds);

  // Only with the printed (47) (L_x_k, Delta^2_alpha2 = 6.1) and L_phi small enough does it hold. margin is
  // affine in L_phi; the largest admissible L_phi corresponds to |x2| <= L_phi/2.
  Theorem1Input printed = section_v(0.0, "printed sums");
  printed.printed_sums = true;
  const double m0 = ncs::theorem1(printed).margin;
  printed.L_phi = 1.0;
  const double m1 = ncs::theorem1(printed).margin;
  EXPECT_GT(m0, 0.0);
  const double L_phi_max = m0 / (m0 - m1);
  std::cout << "Section V with the printed sums of (47): (49) holds only for L_phi < " << L_phi_max
            << ", i.e. on |x2| <= " << L_phi_max / 2 << "\n";
  EXPECT_NEAR(L_phi_max, 0.530, 0.005);
}

// ---------------------------------------------------------------------------------------------------------------
// The choice of eps and r_i.

Theorem1Input third_order() {
  // x3' = u - 0.5 sin(x1) + theta * (-x3): L_psi = 0.5 and L_phi = 1 globally; theta = 0.5, L_theta = 1;
  // large-ish c = 1 and fine quantizers (delta = 0.003, Delta = 1e-3).
  Theorem1Input in = input(vec({1.0, 1.0, 1.0}), {0.003, 1e-3}, {0.003, 1e-3}, 0.5, 1.0, 1.0);
  in.gamma_min = 1.0;
  in.lipschitz_source = "scenario (global: psi = -0.5 sin(x1), phi = -x3)";
  return in;
}

void check_choice_is_optimal(const Theorem1Result& res) {
  ASSERT_TRUE(res.condition_holds);
  // (49) with equality: c - delta2 beta1 - delta1 beta2 - sum r_i = eps > 0.
  double sum_r = 0.0;
  for (double r : res.r) {
    EXPECT_GT(r, 0.0);
    sum_r += r;
  }
  EXPECT_GT(res.epsilon, 0.0);
  const double residual = res.constants.c_min - res.in.delta2 * res.constants.beta1 -
                          res.in.delta1 * res.constants.beta2 - sum_r - res.epsilon;
  EXPECT_NEAR(residual, 0.0, 1e-14);
  EXPECT_NEAR(res.residual, 0.0, 1e-14);
  // The bound is reproduced by the evaluator, which refuses choices that violate (49).
  EXPECT_NEAR(ncs::theorem1_bound_for(res, res.epsilon, res.r), res.bound, 1e-14 * res.bound);
  std::array<double, 5> r = res.r;
  r[0] *= 1.01;
  EXPECT_TRUE(std::isinf(ncs::theorem1_bound_for(res, res.epsilon, r)));  // sum r + eps > margin
  // Random perturbations (of every r_i, and eps taking the rest of the budget or less) never do better.
  std::mt19937_64 rng(11);
  auto uni = [&](double lo, double hi) { return lo + (hi - lo) * (static_cast<double>(rng() >> 11) * 0x1.0p-53); };
  for (int s = 0; s < 5000; ++s) {
    std::array<double, 5> rp;
    double sum = 0.0;
    const double spread = s < 2500 ? 0.05 : 1.0;  // small and large perturbations
    for (int j = 0; j < 5; ++j) {
      rp[j] = res.r[j] * std::exp(uni(-spread, spread));
      sum += rp[j];
    }
    if (sum >= res.margin) continue;
    const double eps = (res.margin - sum) * (s % 3 == 0 ? uni(0.5, 1.0) : 1.0);
    const double b = ncs::theorem1_bound_for(res, eps, rp);
    ASSERT_GE(b, res.bound * (1.0 - 1e-9)) << "perturbation " << s;
  }
  // Golden-section search over the budget S (with r proportional to a) lands on the same bound.
  double A = 0.0;
  for (double a : res.a) A += a;
  auto f = [&](double S) {
    std::array<double, 5> rr;
    double used = 0.0;
    for (int j = 0; j < 5; ++j) {
      rr[j] = res.a[j] > 0 ? S * res.a[j] / A : res.r[j];
      used += rr[j];
    }
    return ncs::theorem1_bound_for(res, res.margin - used, rr);
  };
  double lo = 1e-9 * res.margin, hi = res.margin * (1 - 1e-9);
  const double g = (std::sqrt(5.0) - 1) / 2;
  for (int it = 0; it < 200; ++it) {
    const double m1 = hi - g * (hi - lo), m2 = lo + g * (hi - lo);
    if (f(m1) < f(m2))
      hi = m2;
    else
      lo = m1;
  }
  EXPECT_NEAR(f(0.5 * (lo + hi)), res.bound, 1e-9 * res.bound);
}

TEST(Theorem1, ChoiceSatisfies49ExactlyAndIsOptimal) {
  {
    SCOPED_TRACE("first order");
    check_choice_is_optimal(ncs::theorem1(first_order()));
  }
  {
    SCOPED_TRACE("third order");
    const Theorem1Result res = ncs::theorem1(third_order());
    std::cout << res.table();
    EXPECT_TRUE(res.condition_holds);
    check_choice_is_optimal(res);
  }
  {
    SCOPED_TRACE("no offsets: Delta1 = Delta2 = 0 gives M = 0, bound 0");
    Theorem1Input in = third_order();
    in.Delta1 = in.Delta2 = 0.0;
    const Theorem1Result res = ncs::theorem1(in);
    ASSERT_TRUE(res.condition_holds);
    EXPECT_EQ(res.M, 0.0);
    EXPECT_EQ(res.bound, 0.0);
    EXPECT_NEAR(res.epsilon, res.margin, 1e-9 * res.margin);
  }
}

TEST(Theorem1, BoundShrinksWithFinerQuantizers) {
  // Remark 7: smaller delta_i and Delta_i with c unchanged decrease the bound.
  Theorem1Input in = third_order();
  const double b0 = ncs::theorem1(in).bound;
  in.Delta1 *= 0.5;
  const double b1 = ncs::theorem1(in).bound;
  in.delta2 *= 0.5;
  const double b2 = ncs::theorem1(in).bound;
  EXPECT_LT(b1, b0);
  EXPECT_LT(b2, b1);
  // Rigorous ||theta_tilde|| <= 2 L_theta: bigger constants, bigger bound.
  Theorem1Input strict = third_order();
  strict.theta_tilde_factor = 2.0;
  const Theorem1Result rs = ncs::theorem1(strict);
  EXPECT_GT(rs.constants.B2, ncs::theorem1(third_order()).constants.B2);
  EXPECT_GT(rs.bound, b0);
}

TEST(Theorem1, ReportsContainEveryConstant) {
  const Theorem1Result res = ncs::theorem1(third_order());
  const std::string t = res.table();
  for (const char* key : {"L_x_i", "L_alpha_i", "Delta1_z_i", "Delta2_alpha_i",
                          "L_x =", "L_v =", "B0 =", "B1 =", "B2 =", "beta1 =", "beta2 =", "c = min c_i", "margin",
                          "eps =", "r = [", "M =", "sqrt(M/eps)", "Lipschitz constants: scenario (global"})
    EXPECT_THAT(t, HasSubstr(key));
  const std::string j = res.json();
  for (const char* key : {"\"L_x_i\": [1, 2, 5]", "\"L_v\":", "\"Delta1_z\":", "\"Delta2_z\":", "\"Delta1_psi\":",
                          "\"Delta2_phi\":", "\"B0\":", "\"beta2\":", "\"c_min\": 1", "\"condition_holds\": true",
                          "\"epsilon\":", "\"r\": [", "\"M\":", "\"bound\":", "\"lipschitz_source\": \"scenario"})
    EXPECT_THAT(j, HasSubstr(key));
  EXPECT_EQ(j.front(), '{');
  EXPECT_EQ(j.back(), '}');
  // A failing condition writes a null bound (JSON has no infinity) and says FAILS in the table.
  const Theorem1Result bad = ncs::theorem1(section_v(2.0, "|x2| <= 1"));
  EXPECT_THAT(bad.json(), HasSubstr("\"bound\": null"));
  EXPECT_THAT(bad.json(), HasSubstr("\"condition_holds\": false"));
  EXPECT_THAT(bad.table(), HasSubstr("FAILS"));
}

TEST(Theorem1, InputValidationNamesTheField) {
  auto msg = [](Theorem1Input in) {
    try {
      (void)ncs::theorem1(in);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  Theorem1Input in = first_order();
  EXPECT_EQ(msg(in), "");
  in.c = Eigen::VectorXd();
  EXPECT_THAT(msg(in), StartsWith("theorem1.c:"));
  in = first_order();
  in.c = vec({1.0, -1.0});
  EXPECT_THAT(msg(in), StartsWith("theorem1.c: expected c_2 > 0"));
  in = first_order();
  in.delta1 = 1.5;
  EXPECT_EQ(msg(in), "theorem1.delta1: expected 0 <= delta1 < 1, got 1.5");
  in = first_order();
  in.Delta2 = -0.1;
  EXPECT_THAT(msg(in), StartsWith("theorem1.Delta2:"));
  in = first_order();
  in.L_phi = std::nan("");
  EXPECT_THAT(msg(in), StartsWith("theorem1.L_phi:"));
}

// ---------------------------------------------------------------------------------------------------------------
// Lipschitz estimator.

TEST(Lipschitz, KnownConstants) {
  // Linear maps: the constant is the spectral norm. [[1, 2], [0, 1]] has ||.||_2 = 1 + sqrt(2).
  const auto lin = [](const Eigen::VectorXd& x) { return vec({x[0] + 2 * x[1], x[1]}); };
  EXPECT_NEAR(ncs::estimate_lipschitz(lin, vec({-1, -1}), vec({1, 1}), 2000, 5), 1 + std::sqrt(2.0), 1e-6);
  // sin(x1) on [-1, 1]^2: sup |cos| = 1 at x1 = 0 (interior, found by sampling + refinement).
  const auto s = [](const Eigen::VectorXd& x) { return vec({std::sin(x[0])}); };
  EXPECT_NEAR(ncs::estimate_lipschitz(s, vec({-1, -1}), vec({1, 1}), 2000, 5), 1.0, 1e-6);
  // -x2^2 on |x2| <= 0.5: 2 * 0.5 = 1 (at the boundary).
  const auto q = [](const Eigen::VectorXd& x) { return vec({-x[1] * x[1]}); };
  EXPECT_NEAR(ncs::estimate_lipschitz(q, vec({0, -0.5}), vec({2, 0.5}), 2000, 5), 1.0, 1e-6);
  // Seeded: the same seed gives the same number.
  const auto g = [](const Eigen::VectorXd& x) { return vec({std::sin(3 * x[0]) * x[1], std::exp(0.3 * x[1])}); };
  EXPECT_EQ(ncs::estimate_lipschitz(g, vec({-1, -1}), vec({1, 1}), 500, 9),
            ncs::estimate_lipschitz(g, vec({-1, -1}), vec({1, 1}), 500, 9));
  EXPECT_THROW(ncs::estimate_lipschitz(g, vec({1, -1}), vec({-1, 1}), 500, 9), std::invalid_argument);
  EXPECT_THROW(ncs::estimate_lipschitz(g, vec({-1, -1}), vec({1, 1}), 0, 9), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------------------------
// Closed loop: Plant + Quantizer + BacksteppingController sampled at 1 ms with ZOH.

// The robot of Section V from rest (theta = 0.1), and its controller (gamma = 0.1, x_s = 1).
ncs::PlantConfig robot() {
  ncs::PlantConfig p;
  p.model = "qbot";
  p.order = 2;
  p.theta = vec({0.1});
  p.x0 = vec({0.0, 0.0});
  return p;
}
ncs::ControllerConfig robot_controller(const Eigen::VectorXd& gains, double L_theta) {
  ncs::ControllerConfig c;
  c.c = gains;
  c.gamma = Eigen::MatrixXd::Constant(1, 1, 0.1);
  c.L_theta = L_theta;
  c.theta_hat0 = vec({0.0});
  c.setpoint = 1.0;
  return c;
}

struct LoopResult {
  double max_z_after{0.0};  // max ||z(t)|| for t >= transient
  double max_abs_x2{0.0};   // over the whole run
  double final_z{0.0};
  double max_theta_hat{0.0};
};

LoopResult run_loop(const ncs::PlantConfig& pcfg, const ncs::ControllerConfig& ccfg, const ncs::QuantizerConfig& qs,
                    const ncs::QuantizerConfig& qi, double duration, double transient) {
  const double T = 1e-3;
  ncs::Plant plant(pcfg);
  ncs::BacksteppingController ctl(ccfg, plant.model());
  const int n = pcfg.order;
  std::vector<ncs::Quantizer> qx;
  for (int i = 0; i < n; ++i) qx.emplace_back(qs);
  ncs::Quantizer qu(qi);
  Eigen::VectorXd theta_hat = ccfg.theta_hat0, xq(n);
  LoopResult out;
  const long steps = std::lround(duration / T);
  for (long k = 0; k <= steps; ++k) {
    const double t = k * T;
    const Eigen::VectorXd& x = plant.x();
    const double zn = ctl.errors(x).norm();
    if (t >= transient) out.max_z_after = std::max(out.max_z_after, zn);
    if (n >= 2) out.max_abs_x2 = std::max(out.max_abs_x2, std::abs(x[1]));
    out.final_z = zn;
    if (k == steps) break;
    for (int i = 0; i < n; ++i) xq[i] = qx[static_cast<std::size_t>(i)](x[i]).value;  // uplink (2)
    const ncs::ControlStep st = ctl.step(xq, theta_hat, T);                           // (24)-(25)
    const double u = qu(st.v).value;                                                  // downlink (3)
    theta_hat = st.theta_hat_next;
    out.max_theta_hat = std::max(out.max_theta_hat, theta_hat.norm());
    plant.advance(u, T);
  }
  return out;
}

ncs::QuantizerConfig log_quantizer(double delta, double y_min) {
  ncs::QuantizerConfig q;
  q.kind = ncs::QuantizerKind::Logarithmic;
  q.delta = delta;
  q.y_min = y_min;
  return q;
}

TEST(Theorem1ClosedLoop, ThirdOrderStaysWithinTheBound) {
  const Theorem1Input in = third_order();
  const Theorem1Result res = ncs::theorem1(in);
  ASSERT_TRUE(res.condition_holds);

  ncs::PlantConfig p;
  p.model = "nth-order";
  p.order = 3;
  p.psi = "-0.5*sin(x1)";
  p.phi = {"-x3"};
  p.theta = vec({0.5});
  p.x0 = vec({0.5, -0.3, 0.2});
  ncs::ControllerConfig c;
  c.c = in.c;
  c.gamma = Eigen::MatrixXd::Identity(1, 1);  // gamma_min = 1
  c.L_theta = in.L_theta;
  c.theta_hat0 = vec({0.0});
  const LoopResult r =
      run_loop(p, c, log_quantizer(in.delta1, in.Delta1), log_quantizer(in.delta2, in.Delta2), 30.0, 15.0);
  std::cout << "third order: max ||z|| after 15 s = " << r.max_z_after << ", final " << r.final_z
            << ", bound sqrt(M/eps) = " << res.bound << ", with the estimator term " << res.bound_lyapunov << "\n";
  EXPECT_LE(r.max_theta_hat, in.L_theta + 1e-12);
  EXPECT_LE(r.max_z_after, res.bound);
  EXPECT_LE(r.max_z_after, res.bound_lyapunov);
}

TEST(Theorem1ClosedLoop, RobotWithFineQuantizersStaysWithinTheBound) {
  // The Section V robot, regulated to x_s = 1 from rest, but with quantizers fine enough for (49):
  // delta = 0.005, y_min = 0.005 (state) and 0.01 (input). L_phi = 2 is valid on |x2| <= 1, which the run
  // must (and is checked to) respect for the bound to apply.
  Theorem1Input in = section_v(2.0, "phi = -x2^2 on |x2| <= 1 (checked along the run)");
  in.delta1 = in.delta2 = 0.005;
  in.Delta1 = 0.005;
  in.Delta2 = 0.01;
  const Theorem1Result res = ncs::theorem1(in);
  std::cout << res.table();
  ASSERT_TRUE(res.condition_holds);

  const LoopResult r = run_loop(robot(), robot_controller(in.c, in.L_theta), log_quantizer(in.delta1, in.Delta1),
                                log_quantizer(in.delta2, in.Delta2), 30.0, 15.0);
  std::cout << "robot: max |x2| = " << r.max_abs_x2 << ", max ||z|| after 15 s = " << r.max_z_after
            << ", bound = " << res.bound << "\n";
  ASSERT_LE(r.max_abs_x2, 1.0);  // the Lipschitz region the bound was computed for
  EXPECT_LE(r.max_z_after, res.bound);
}

TEST(Theorem1ClosedLoop, SectionVRunLeavesThePrintedReadingRegion) {
  // The Section V loop itself (where (49) fails): bounded and regulated in simulation, but its velocity exceeds
  // the |x2| <= 0.265 on which even the printed sums would make (49) hold, so the theorem does not cover it.
  const LoopResult r = run_loop(robot(), robot_controller(vec({1.5, 0.9}), 0.2), log_quantizer(0.06, 0.04),
                                log_quantizer(0.06, 0.08), 30.0, 15.0);
  std::cout << "Section V loop: max |x2| = " << r.max_abs_x2 << ", max ||z|| after 15 s = " << r.max_z_after << "\n";
  EXPECT_GT(r.max_abs_x2, 0.265);
  // It does stay bounded near the set point (the theorem is only sufficient). With y_min = 0.04 and rho = 0.887
  // no level of the state quantizer is exactly x_s = 1, so z^q never vanishes and a residual offset/limit cycle of
  // roughly one level spacing (~0.1 in x1 near 1) remains.
  EXPECT_LT(r.max_z_after, 0.5);
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Certified design: (49) solved for delta1 = delta2 = delta, and for a common gain scale.

TEST(Theorem1Solve, SectionVLargestCertifiedDelta) {
  const Theorem1Input in = section_v(2.0, "L_phi = 2 on |x2| <= 1");
  const ncs::Theorem1Solution sol = ncs::theorem1_solve_delta(in);
  std::cout << sol.table();
  ASSERT_TRUE(sol.found);
  EXPECT_GT(sol.value, 0.0);
  EXPECT_LT(sol.value, 0.06);  // the printed delta = 0.06 is not certified (margin -0.443)
  EXPECT_GE(ncs::theorem1_margin_at_delta(in, sol.value), 0.0);
  EXPECT_LT(ncs::theorem1_margin_at_delta(in, 1.01 * sol.value), 0.0);
  EXPECT_LT(ncs::theorem1_margin_at_delta(in, 1.0001 * sol.value), 0.0);  // the bisection is tight
  // Every smaller delta is certified, and (Remark 7) the bound grows towards the boundary.
  double prev_bound = 0.0;
  for (int k = 1; k <= 20; ++k) {
    const double d = sol.value * k / 21.0;
    Theorem1Input at = in;
    at.delta1 = at.delta2 = d;
    const Theorem1Result r = ncs::theorem1(at);
    EXPECT_TRUE(r.condition_holds) << d;
    EXPECT_GT(r.bound, prev_bound) << d;
    prev_bound = r.bound;
  }
  ASSERT_EQ(sol.ladder.size(), 4u);
  EXPECT_NEAR(sol.ladder[1][0], 0.5 * sol.value, 1e-15);
  EXPECT_GT(sol.ladder[1][1], 0.0);
  EXPECT_TRUE(std::isfinite(sol.ladder[1][2]));
  EXPECT_THAT(sol.json(), HasSubstr("\"parameter\": \"delta\""));
}

TEST(Theorem1Solve, DeltaAgainstAClosedForm) {
  // n = 1, L_psi = L_phi = 0: beta1 = L_v (1 + delta Delta2_z) = c (1 + delta), beta2 = Delta2_alpha1 = c; the margin
  // c - delta c (1 + delta) - delta c vanishes at delta^2 + 2 delta - 1 = 0: delta* = sqrt(2) - 1.
  const Theorem1Input in = input(vec({2.0}), {0.1, 0.02}, {0.1, 0.04}, 0.0, 0.0, 0.3);
  const ncs::Theorem1Solution sol = ncs::theorem1_solve_delta(in);
  ASSERT_TRUE(sol.found);
  EXPECT_NEAR(sol.value, std::sqrt(2.0) - 1.0, 1e-12);
  EXPECT_GE(sol.margin, 0.0);
}

TEST(Theorem1Solve, GainScale) {
  // n = 1 with the same closed form: the margin is s c (1 - 2 delta - delta^2) - delta L (L = L_psi + L_theta L_phi
  // terms, constant in s), so with L > 0 the smallest certified scale is where it crosses 0, and every larger one
  // is certified.
  const Theorem1Input in = input(vec({2.0}), {0.1, 0.02}, {0.1, 0.04}, 0.5, 0.0, 0.3);
  const ncs::Theorem1Solution sol = ncs::theorem1_solve_gain_scale(in);
  std::cout << sol.table();
  ASSERT_TRUE(sol.found);
  EXPECT_GT(ncs::theorem1_margin_at_scale(in, sol.value), 0.0);
  EXPECT_LT(ncs::theorem1_margin_at_scale(in, 0.99 * sol.value), 0.0);
  EXPECT_GT(ncs::theorem1_margin_at_scale(in, 10.0 * sol.value), 0.0);
  // Section V (n = 2): the alphas' derivatives grow like s^2, so a larger scale does not rescue delta = 0.06.
  const ncs::Theorem1Solution v = ncs::theorem1_solve_gain_scale(section_v(2.0, "L_phi = 2"));
  std::cout << v.table();
  if (v.found) {
    EXPECT_GT(ncs::theorem1_margin_at_scale(section_v(2.0, ""), v.value), 0.0);
    EXPECT_LE(v.value, v.upper);
  } else {
    EXPECT_LT(v.best_margin, 0.0);
    EXPECT_THAT(v.note, HasSubstr("no common gain scale"));
  }
}

TEST(Theorem1Solve, RefusesBadInput) {
  Theorem1Input in = input(vec({2.0}), {0.1, 0.02}, {0.1, 0.04}, 0.5, 0.0, 0.3);
  in.L_psi = -1.0;
  EXPECT_THROW(ncs::theorem1_solve_delta(in), std::invalid_argument);
  EXPECT_THROW(ncs::theorem1_solve_gain_scale(in), std::invalid_argument);
}
