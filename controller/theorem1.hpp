// Theorem 1 of the paper: the constants of Lemmas 1-2, the sufficient condition (49) and the ultimate bound (53),
// with the free constants epsilon, r_1..r_5 chosen to minimise the bound; plus a sampled Lipschitz estimator.
//
// Readings taken (see theorem1.cpp for the derivations):
//  * docs/paper/errata.md: (44) Delta^1_{z_i} = 1 + Delta^1_{alpha_{i-1}}; (45) Delta^2_{z_i} = L_{x_i} +
//  Delta^2_{alpha_{i-1}};
//    (50) c = min c_i; (52) beta_2 = Delta^2_{alpha_n} + Delta^2_psi + B_2.
//  * (34) and (47): the sums over k of |d alpha_{i-1}/d x_k| multiply |x_{k+1}|, so the factor is L_{x_{k+1}}
//    (as (69) and (83) have it for i = 2), not the printed L_{x_i} in (34) / L_{x_k} in (47). The printed
//    L_{x_k} of (47) is not a valid bound (it under-estimates |x_{k+1}|); `printed_sums` reproduces the print.
//  * (62), cut off in print, is reconstructed from (59)-(61) (see theorem1.cpp):
//      V' <= -(c - delta2 beta1 - delta1 beta2) ||z||^2 + sum_j a_j ||z|| + Delta1^2 B0,
//      a = (Delta2, delta2 L_v Delta1 Delta^1_z, Delta1 Delta^1_{alpha_n}, Delta1 Delta^1_psi, Delta1 B1),
//    and Young a_j ||z|| <= r_j ||z||^2 + a_j^2 / (4 r_j) gives (49) and M of (54) term by term.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <vector>

namespace ncs {

struct Theorem1Input {
  Eigen::VectorXd c;            // c_1..c_n
  double delta1{0}, Delta1{0};  // state quantizer sector constants
  double delta2{0}, Delta2{0};  // input quantizer sector constants
  double L_psi{0}, L_phi{0}, L_theta{0};
  std::string lipschitz_source;  // "scenario" or e.g. "estimated on |x_i - x_s| <= 2 (box ...), 20000 samples"
  // Beyond the paper:
  // Set point x_s (docs/paper/errata.md: z_1 = x_1 - x_s while the uplink quantizes the absolute x_1). Then
  // |Q1(x_1) - x_1| <= delta1 |z_1| + (Delta1 + delta1 |x_s|), so Lemmas 1-2 and Theorem 1 hold about the set
  // point with Delta1 replaced by Delta1_eff = Delta1 + delta1 |x_s|, provided psi and phi vanish at
  // (x_s, 0, ..., 0) (as they must vanish at the origin for (77) and (60) as printed). 0 = the paper's origin.
  double setpoint{0};
  // Bound on ||theta - theta_hat||. Remark 3 claims ||theta_tilde|| <= L_theta (factor 1, the default, as the
  // paper's (55)-(57) use it); with the projection ball ||theta_hat|| <= L_theta and ||theta|| <= L_theta the
  // rigorous bound is 2 L_theta (factor 2). Multiplies the ||theta_tilde|| term of (60), i.e. the L_phi-parts of
  // B0, B1, B2 that come from ||theta_tilde|| ||phi(x^q)|| |z_n - z_n^q|.
  double theta_tilde_factor{1};
  // Smallest eigenvalue of Gamma (optional, 0 = unknown). If > 0, also report bound_lyapunov (see Result).
  double gamma_min{0};
  // true: use the sums exactly as printed in (34) (L_{x_i}) and (47) (L_{x_k}) instead of L_{x_{k+1}}.
  bool printed_sums{false};
};

// Every constant of Lemma 1, Lemma 2 and Theorem 1. Vectors are indexed i-1 for i = 1..n.
struct Theorem1Constants {
  int n{0};
  Eigen::MatrixXd dalpha;               // dalpha(i-1, k-1) = d alpha_i / d x_k (backstepping_gains(c))
  Eigen::VectorXd L_x_i;                // (32)-(33)
  Eigen::VectorXd L_alpha_i;            // (32), (34)
  double L_x{0};                        // (30)
  double L_v{0};                        // (31)
  Eigen::VectorXd Delta1_z_i;           // Delta^1_{z_i}, (42), (44)
  Eigen::VectorXd Delta2_z_i;           // Delta^2_{z_i}, (42), (45)
  Eigen::VectorXd Delta1_alpha_i;       // Delta^1_{alpha_i}, (43), (46)
  Eigen::VectorXd Delta2_alpha_i;       // Delta^2_{alpha_i}, (43), (47)
  double Delta1_z{0}, Delta2_z{0};      // (48)
  double Delta1_psi{0}, Delta2_psi{0};  // (40)
  double Delta1_phi{0}, Delta2_phi{0};  // (41)
  double B0{0}, B1{0}, B2{0};           // (55)-(57)
  double beta1{0}, beta2{0};            // (51), (52)
  double c_min{0};                      // (50)
  double Delta1_eff{0};                 // Delta1 + delta1 |x_s|: the Delta1 used in M (= Delta1 at the origin)
};

struct Theorem1Result {
  Theorem1Input in;             // the input (for the reports)
  Theorem1Constants constants;  // the constants of the proof, (40)-(57)
  bool condition_holds{false};  // (49) feasible for some eps>0, r_i>0
  double margin{0};             // c - delta2 beta1 - delta1 beta2 (must be > 0 for (49) to be satisfiable)
  double epsilon{0};
  std::array<double, 5> r{};  // chosen to minimise sqrt(M/eps) subject to (49); report the choice
  double M{0};
  double bound{std::numeric_limits<double>::infinity()};  // sqrt(M/eps) (53), inf if (49) fails
  // Beyond the paper:
  std::array<double, 5> a{};  // the ||z||-coefficients whose Young split gives the terms of M (see header)
  double M0{0};               // Delta1_eff^2 B0, the part of M no r_i can reduce
  double residual{0};         // c - delta2 beta1 - delta1 beta2 - sum r_i - eps (0: (49) is tight)
  // With gamma_min > 0: sqrt(M/eps + (theta_tilde_factor L_theta)^2 / gamma_min). V of (58) includes the
  // estimator term W = theta_tilde^T Gamma^-1 theta_tilde / 2 <= (factor L_theta)^2 / (2 gamma_min), so
  // V' <= -eps ||z||^2 + M makes the level set V <= M/(2 eps) + max W invariant and attractive, which gives
  // ||z||^2 <= M/eps + 2 max W: the bound the Lyapunov argument of the proof actually yields (the printed (53)
  // drops the estimator term). inf if gamma_min is unknown or (49) fails.
  double bound_lyapunov{std::numeric_limits<double>::infinity()};
  std::string table() const;  // readable multi-line table of every constant and the choice
  std::string json() const;   // JSON object with the same content (infinite values are written as null)
};

// Throws std::invalid_argument naming the field ("theorem1.c", "theorem1.delta1", ...) on: empty c, c_i <= 0,
// delta not in [0, 1), Delta < 0, Lipschitz constants or L_theta < 0, non-finite values, theta_tilde_factor < 1,
// gamma_min < 0.
Theorem1Constants theorem1_constants(const Theorem1Input&);
Theorem1Result theorem1(const Theorem1Input&);

// The optimal choice for given constants: for a budget S = sum r_i the sum of a_j^2/(4 r_j) is least with
// r_j = S a_j / sum(a); then eps = margin - S and S minimises (sum(a)^2/(4S) + M0) / (margin - S), whose
// stationarity condition M0 S^2 + 2 p S - p margin = 0 (p = sum(a)^2/4) has the root used here.
// Exposed for tests: evaluates sqrt(M/eps) for an arbitrary choice (inf if the choice violates (49)).
double theorem1_bound_for(const Theorem1Result& res, double epsilon, const std::array<double, 5>& r);

// Certified design (beyond the paper): solve condition (49) for one design parameter, the others fixed.
//  * delta: delta1 = delta2 = delta (both quantizers' sector constant; Delta1, Delta2 unchanged). The margin
//    c - delta2 beta1 - delta1 beta2 is c_min > 0 at delta = 0; the answer is the end delta* of the interval
//    [0, delta*) on which it stays > 0 (every smaller delta is certified): a scan of (0, 1) in steps of 1e-3
//    brackets the first sign change, bisection narrows it to ~1e-15. value = the last certified point (margin > 0,
//    so `result` has a finite, though for value -> delta* unboundedly large, bound).
//  * gain scale: c -> s c for a common s > 0. The margin is not monotone in s (c_min grows like s, beta1 and
//    beta2 up to like s^n through the derivatives of the alphas), so the certified set of s is scanned on a
//    logarithmic grid over [1e-3, 1e3] (100 points per decade); the answer is the smallest s of the first certified
//    run of grid points, refined by bisection against its failing neighbour; upper = the end of that run (refined
//    the same way; inf if it reaches 1e3). If no grid point is certified, found = false and best_* give the
//    largest margin seen (and where).
struct Theorem1Solution {
  std::string parameter;  // "delta" or "c" (common gain scale)
  bool found{false};      // a certified value exists (within the scanned range)
  double value{0};        // delta* (sup of the certified [0, delta*)) or s* (inf of the certified s)
  double upper{0};        // gain scale: end of the certified interval of s (inf: beyond 1e3); delta: = value
  double margin{0};       // the margin of (49) at value (> 0 when found)
  double best_value{0}, best_margin{0};  // largest margin on the scan grid and where (useful when not found)
  int evaluations{0};                    // calls of theorem1()
  Theorem1Result result;                 // theorem1() at value (or at best_value when not found)
  // Design points inside the certified set, as {parameter, margin, bound}: delta = 0.25, 0.5, 0.75, 0.9 x delta*;
  // gain scale = 1.1, 1.25, 1.5, 2 x s* (those below `upper`). Remark 7: the bound shrinks away from the boundary.
  std::vector<std::array<double, 3>> ladder;
  std::string note;  // how the answer was obtained / why there is none
  std::string table() const;
  std::string json() const;  // {"parameter", "found", "value", "upper", "margin", ..., "result": {...}}
};
Theorem1Solution theorem1_solve_delta(const Theorem1Input& base);
Theorem1Solution theorem1_solve_gain_scale(const Theorem1Input& base);
// The margin of (49) as a function of the parameter (for the solvers and their tests).
double theorem1_margin_at_delta(const Theorem1Input& base, double delta);
double theorem1_margin_at_scale(const Theorem1Input& base, double scale);

// Lipschitz constant of f on a box (sampling pairs + gradient norms by finite differences), seeded.
// The estimate is the largest of: ||f(x)-f(y)|| / ||x-y|| over random pairs, and the spectral norm of the
// central-difference Jacobian at the box corners (n <= 10), at random points and along a local refinement
// (coordinate search) from the best point. It is a sampled estimate, not a certified bound.
struct LipschitzEstimate {
  double value{0};         // max of the two below
  double pair_max{0};      // largest difference quotient over random pairs
  double jacobian_max{0};  // largest ||J||_2 found
  Eigen::VectorXd argmax;  // where jacobian_max was found
  int evaluations{0};      // calls of f
  std::string how;         // e.g. "estimated on box [-1, 1] x [-2, 2]: 20000 random pairs, ..., seed 1"
};
LipschitzEstimate estimate_lipschitz_detailed(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
                                              const Eigen::VectorXd& lower, const Eigen::VectorXd& upper, int samples,
                                              std::uint64_t seed);
double estimate_lipschitz(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& lower,
                          const Eigen::VectorXd& upper, int samples, std::uint64_t seed);

}  // namespace ncs
