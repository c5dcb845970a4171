// Theorem 1 calculator. Derivation notes (equation numbers are the paper's; docs/paper/errata.md overrides the print).
//
// Lemma 1 (Appendix A). |x_i| <= L_{x_i} ||zbar_i|| and |alpha_i| <= L_{alpha_i} ||zbar_i|| by induction:
//   L_{x_1} = 1, L_{alpha_1} = c_1, L_{x_i} = 1 + L_{alpha_{i-1}},
//   |alpha_i| <= c_i |z_i| + |z_{i-1}| + sum_{k<i} |d alpha_{i-1}/d x_k| |x_{k+1}|
//            <= (c_i + 1 + sum_{k<i} |d alpha_{i-1}/d x_k| L_{x_{k+1}}) ||zbar_i||.
//   The printed (34)/(71) put L_{x_i} in the sum. Each term of the sum multiplies x_{k+1}, so the derivation gives
//   L_{x_{k+1}} (for i = 2 both coincide: (69) has L_{x_2}). L_{x_i} is an upper bound only if L_{x_k} is
//   non-decreasing, which the recursion does not guarantee; L_{x_{k+1}} is the bound the argument proves and is
//   never larger when it is. Default: L_{x_{k+1}}; `printed_sums` selects L_{x_i}.
//   L_x = sqrt(sum L_{x_i}^2) (30), L_v = L_{alpha_n} + L_psi L_x + L_theta L_phi L_x (31), from (77), which
//   (like (60)) uses |psi(y)| <= L_psi ||y||, ||phi(y)|| <= L_phi ||y||: psi(0) = 0, phi(0) = 0 is implied.
//
// Lemma 2 (Appendix B). |Q1(x_i) - x_i| <= Delta1 + delta1 |x_i| with |x_i| <= L_{x_i} ||zbar_i||:
//   |z_i^q - z_i| <= |x_i^q - x_i| + |alpha_{i-1}^q - alpha_{i-1}|  ->  (42), (44), (45) (docs/paper/errata.md
//   reading), |alpha_i^q - alpha_i| <= c_i |z_i^q - z_i| + |z_{i-1}^q - z_{i-1}| + sum_k |d alpha_{i-1}/d x_k|
//   |x_{k+1}^q - x_{k+1}|
//     -> (46) and (47) with L_{x_{k+1}} in the last sum: (83) has exactly that for i = 2 (|d alpha_1/dx_1| L_{x_2});
//   the printed L_{x_k} of (47) would under-estimate delta1 |x_{k+1}|. `printed_sums` reproduces the print.
//
// Theorem 1, the cut-off (62), reconstructed. From (59), (26):
//   V' <= -sum c_i z_i^2 + |z_n||alpha_n^q - alpha_n| + |z_n||psi(x) - psi(x^q)| + |z_n d_u| + T_theta,
// and with |z_n| <= ||z||, ||zbar_n|| = ||z||:
//   |z_n||alpha_n^q - alpha_n| <= Delta1 Delta^1_{alpha_n} ||z|| + delta1 Delta^2_{alpha_n} ||z||^2      (38)
//   |z_n||psi - psi^q|        <= Delta1 Delta^1_psi ||z||      + delta1 Delta^2_psi ||z||^2            (35)
//   |z_n d_u|                 <= (Delta2 + delta2 L_v Delta1 Delta^1_z) ||z|| + delta2 beta1 ||z||^2    (61)
//   T_theta                   <= Delta1^2 B0 + Delta1 B1 ||z|| + delta1 B2 ||z||^2                      (60)
// So V' <= -(c - delta2 beta1 - delta1 beta2) ||z||^2 + sum_{j=1..5} a_j ||z|| + Delta1^2 B0 with
//   a_1 = Delta2 (r_1), a_2 = delta2 L_v Delta1 Delta^1_z (r_2), a_3 = Delta1 Delta^1_{alpha_n} (r_3),
//   a_4 = Delta1 Delta^1_psi (r_4), a_5 = Delta1 B1 (r_5),
// and Young's inequality a_j ||z|| <= r_j ||z||^2 + a_j^2/(4 r_j) gives
//   V' <= -(c - delta2 beta1 - delta1 beta2 - sum r_i) ||z||^2 + M <= -eps ||z||^2 + M,
// which is (49) with M of (54): the i-th term of (54) is a_i^2/(4 r_i), in the printed order.
//
// (60) in detail (with ||theta|| <= L_theta, ||theta_tilde|| <= kappa L_theta, kappa = theta_tilde_factor):
//   L_theta ||z|| (Delta1 L_phi + delta1 L_phi L_x ||z||)
//   + kappa L_theta L_phi ((1 + delta1) L_x ||z|| + Delta1) (Delta1 Delta^1_{z_n} + delta1 Delta^2_{z_n} ||z||)
// whose constant, linear and quadratic coefficients are B0, B1, B2 of (55)-(57) for kappa = 1.
//
// The choice. For a fixed budget S = sum r_i, sum a_j^2/(4 r_j) is least at r_j = S a_j / A (A = sum a_j), where it
// equals A^2/(4S) (Cauchy-Schwarz). The bound decreases in eps, so eps = margin - S, and
//   f(S) = (p/S + M0) / (margin - S),  p = A^2/4,  M0 = Delta1^2 B0,
// has f'(S) = 0 <=> M0 S^2 + 2 p S - p margin = 0, root S* = p margin / (p + sqrt(p^2 + M0 p margin)) in (0, margin/2]
// (S* = margin/2 when M0 = 0). f -> inf at both ends and has one stationary point, so S* is the minimiser.
// a_j = 0 terms need no budget; their r_j get a negligible 1e-12 margin (r_i > 0 is required).
//
// Set point x_s (docs/paper/errata.md: z_1 = x_1 - x_s, the uplink quantizes the absolute x_1). With xbar_s = (x_s, 0,
// .., 0) every bound above holds for xbar - xbar_s in place of xbar, except |Q1(x_1) - x_1| <= Delta1 + delta1 |x_1|
// <= (Delta1 + delta1 |x_s|) + delta1 |z_1|. So the whole theorem holds with Delta1_eff = Delta1 + delta1 |x_s| for
// Delta1 (only M changes, (49) does not), provided psi(xbar_s) = 0 and phi(xbar_s) = 0 (true for the robot).
//
// Two further remarks on the proof, offered as options rather than changes to the printed constants:
//  * Remark 3's ||theta_tilde|| <= L_theta does not follow from ||theta||, ||theta_hat|| <= L_theta (2 L_theta
//    does): Theorem1Input::theta_tilde_factor.
//  * V of (58) contains the estimator term, so V' <= -eps ||z||^2 + M yields ||z||^2 <= M/eps + 2 max W
//    ultimately, not (53) itself: Theorem1Result::bound_lyapunov (needs gamma_min).
#include "controller/theorem1.hpp"

#include "controller/gains.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace ncs {

namespace {

std::string fmt(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

std::string json_num(double v) { return std::isfinite(v) ? fmt(v) : "null"; }

std::string json_str(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) {
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(ch) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(static_cast<unsigned char>(ch)));
          out += buf;
        } else {
          out += ch;
        }
    }
  }
  return out + "\"";
}

// "[a, b, ...]" with each element written by `one`.
template <class Vec, class One>
std::string list_of(const Vec& v, One one) {
  std::string out = "[";
  for (Eigen::Index i = 0; i < static_cast<Eigen::Index>(v.size()); ++i) {
    if (i) out += ", ";
    out += one(v[i]);
  }
  return out + "]";
}
template <class Vec>
std::string json_vec(const Vec& v) {
  return list_of(v, [](double x) { return json_num(x); });
}
template <class Vec>
std::string text_vec(const Vec& v) {
  return list_of(v, [](double x) { return fmt(x); });
}

[[noreturn]] void bad(const std::string& field, const std::string& expected, double got) {
  throw std::invalid_argument("theorem1." + field + ": expected " + expected + ", got " + fmt(got));
}

void check_input(const Theorem1Input& in) {
  if (in.c.size() == 0) throw std::invalid_argument("theorem1.c: expected at least one gain c_1 > 0, got none");
  for (Eigen::Index i = 0; i < in.c.size(); ++i)
    if (!(std::isfinite(in.c[i]) && in.c[i] > 0.0)) bad("c", "c_" + std::to_string(i + 1) + " > 0 (finite)", in.c[i]);
  auto unit = [](const char* name, double v) {
    if (!(std::isfinite(v) && v >= 0.0 && v < 1.0)) bad(name, std::string("0 <= ") + name + " < 1", v);
  };
  auto nonneg = [](const char* name, double v) {
    if (!(std::isfinite(v) && v >= 0.0)) bad(name, std::string("a finite ") + name + " >= 0", v);
  };
  unit("delta1", in.delta1);
  unit("delta2", in.delta2);
  nonneg("Delta1", in.Delta1);
  nonneg("Delta2", in.Delta2);
  nonneg("L_psi", in.L_psi);
  nonneg("L_phi", in.L_phi);
  nonneg("L_theta", in.L_theta);
  nonneg("gamma_min", in.gamma_min);
  if (!std::isfinite(in.setpoint)) bad("setpoint", "a finite set point", in.setpoint);
  if (!(std::isfinite(in.theta_tilde_factor) && in.theta_tilde_factor >= 1.0))
    bad("theta_tilde_factor", "a finite factor >= 1 (1: Remark 3 as printed, 2: rigorous)", in.theta_tilde_factor);
}

}  // namespace

Theorem1Constants theorem1_constants(const Theorem1Input& in) {
  check_input(in);
  Theorem1Constants k;
  const int n = static_cast<int>(in.c.size());
  const Eigen::VectorXd& c = in.c;
  k.n = n;
  k.dalpha = backstepping_gains(c);
  const Eigen::MatrixXd& A = k.dalpha;  // A(i, j): d alpha_{i+1} / d x_{j+1} (0-based indices below)

  // Lemma 1: (32)-(34).
  k.L_x_i = Eigen::VectorXd::Zero(n);
  k.L_alpha_i = Eigen::VectorXd::Zero(n);
  k.L_x_i[0] = 1.0;
  k.L_alpha_i[0] = c[0];
  for (int i = 1; i < n; ++i) {  // paper index i+1
    k.L_x_i[i] = 1.0 + k.L_alpha_i[i - 1];
    double sum = 0.0;
    for (int j = 0; j < i; ++j)  // paper k = j+1 multiplies x_{k+1} = x[j+1]
      sum += std::abs(A(i - 1, j)) * (in.printed_sums ? k.L_x_i[i] : k.L_x_i[j + 1]);
    k.L_alpha_i[i] = c[i] + 1.0 + sum;
  }
  k.L_x = k.L_x_i.norm();                                                         // (30)
  k.L_v = k.L_alpha_i[n - 1] + in.L_psi * k.L_x + in.L_theta * in.L_phi * k.L_x;  // (31)

  // Lemma 2: (40)-(48).
  k.Delta1_psi = in.L_psi;
  k.Delta2_psi = in.L_psi * k.L_x;
  k.Delta1_phi = in.L_phi;
  k.Delta2_phi = in.L_phi * k.L_x;
  k.Delta1_z_i = Eigen::VectorXd::Zero(n);
  k.Delta2_z_i = Eigen::VectorXd::Zero(n);
  k.Delta1_alpha_i = Eigen::VectorXd::Zero(n);
  k.Delta2_alpha_i = Eigen::VectorXd::Zero(n);
  k.Delta1_z_i[0] = k.Delta2_z_i[0] = 1.0;           // (42)
  k.Delta1_alpha_i[0] = k.Delta2_alpha_i[0] = c[0];  // (43)
  for (int i = 1; i < n; ++i) {
    k.Delta1_z_i[i] = 1.0 + k.Delta1_alpha_i[i - 1];         // (44), docs/paper/errata.md
    k.Delta2_z_i[i] = k.L_x_i[i] + k.Delta2_alpha_i[i - 1];  // (45)
    double s1 = 0.0, s2 = 0.0;
    for (int j = 0; j < i; ++j) {
      const double g = std::abs(A(i - 1, j));
      s1 += g;
      s2 += g * (in.printed_sums ? k.L_x_i[j] : k.L_x_i[j + 1]);
    }
    k.Delta1_alpha_i[i] = c[i] * k.Delta1_z_i[i] + k.Delta1_z_i[i - 1] + s1;  // (46)
    k.Delta2_alpha_i[i] = c[i] * k.Delta2_z_i[i] + k.Delta2_z_i[i - 1] + s2;  // (47)
  }
  k.Delta1_z = k.Delta1_z_i.norm();  // (48)
  k.Delta2_z = k.Delta2_z_i.norm();

  // Theorem 1: (50)-(52), (55)-(57).
  const double kappa = in.theta_tilde_factor;
  const double d1 = in.delta1;
  const double Dz1n = k.Delta1_z_i[n - 1], Dz2n = k.Delta2_z_i[n - 1];
  k.B0 = kappa * in.L_theta * k.Delta1_phi * Dz1n;
  k.B1 = in.L_theta * k.Delta1_phi + kappa * in.L_theta * in.L_phi * (d1 * Dz2n + (1.0 + d1) * k.L_x * Dz1n);
  k.B2 = in.L_theta * k.Delta2_phi + kappa * in.L_theta * in.L_phi * (1.0 + d1) * k.L_x * Dz2n;
  k.beta1 = k.L_v * (1.0 + d1 * k.Delta2_z);
  k.beta2 = k.Delta2_alpha_i[n - 1] + k.Delta2_psi + k.B2;  // (52), docs/paper/errata.md
  k.c_min = c.minCoeff();                                   // (50), docs/paper/errata.md
  k.Delta1_eff = in.Delta1 + d1 * std::abs(in.setpoint);
  return k;
}

namespace {

double M_for(const Theorem1Result& res, const std::array<double, 5>& r) {
  double M = res.M0;
  for (int j = 0; j < 5; ++j)
    if (res.a[j] != 0.0) M += res.a[j] * res.a[j] / (4.0 * r[j]);
  return M;
}

}  // namespace

Theorem1Result theorem1(const Theorem1Input& in) {
  Theorem1Result res;
  res.in = in;
  res.constants = theorem1_constants(in);
  const Theorem1Constants& k = res.constants;
  const int n = k.n;
  const double D1 = k.Delta1_eff;
  res.margin = k.c_min - in.delta2 * k.beta1 - in.delta1 * k.beta2;
  res.a = {in.Delta2, in.delta2 * k.L_v * D1 * k.Delta1_z, D1 * k.Delta1_alpha_i[n - 1], D1 * k.Delta1_psi, D1 * k.B1};
  res.M0 = D1 * D1 * k.B0;
  res.condition_holds = res.margin > 0.0;
  if (!res.condition_holds) {
    res.epsilon = 0.0;
    res.r.fill(0.0);
    res.M = 0.0;
    res.bound = std::numeric_limits<double>::infinity();
    res.bound_lyapunov = std::numeric_limits<double>::infinity();
    res.residual = 0.0;
    return res;
  }
  const double m = res.margin;
  double A = 0.0;
  for (double aj : res.a) A += aj;
  const double p = A * A / 4.0;
  const double S = p > 0.0 ? p * m / (p + std::sqrt(p * p + res.M0 * p * m)) : 0.0;
  const double tiny = 1e-12 * m;
  for (int j = 0; j < 5; ++j) res.r[j] = res.a[j] > 0.0 ? S * (res.a[j] / A) : tiny;
  double sum_r = 0.0;
  for (double rj : res.r) sum_r += rj;
  res.epsilon = m - sum_r;
  res.M = M_for(res, res.r);
  res.bound = std::sqrt(res.M / res.epsilon);
  res.residual = k.c_min - in.delta2 * k.beta1 - in.delta1 * k.beta2 - sum_r - res.epsilon;
  if (in.gamma_min > 0.0) {
    const double w = in.theta_tilde_factor * in.L_theta;
    res.bound_lyapunov = std::sqrt(res.M / res.epsilon + w * w / in.gamma_min);
  }
  return res;
}

double theorem1_bound_for(const Theorem1Result& res, double epsilon, const std::array<double, 5>& r) {
  if (!res.condition_holds || !(epsilon > 0.0)) return std::numeric_limits<double>::infinity();
  double sum_r = 0.0;
  for (double rj : r) {
    if (!(rj > 0.0)) return std::numeric_limits<double>::infinity();
    sum_r += rj;
  }
  // (49): margin - sum r - eps >= 0, with a rounding allowance so the reported (tight) choice is admissible.
  if (res.margin - sum_r - epsilon < -1e-12 * std::max(1.0, std::abs(res.margin)))
    return std::numeric_limits<double>::infinity();
  return std::sqrt(M_for(res, r) / epsilon);
}

std::string Theorem1Result::table() const {
  const Theorem1Constants& K = constants;
  std::ostringstream os;
  os << "Theorem 1 (sufficient condition (49), ultimate bound (53))\n";
  os << "  inputs:  n = " << K.n << ", c = " << text_vec(in.c) << "\n";
  os << "           delta1 = " << fmt(in.delta1) << ", Delta1 = " << fmt(in.Delta1) << ", delta2 = " << fmt(in.delta2)
     << ", Delta2 = " << fmt(in.Delta2) << "\n";
  if (in.setpoint != 0.0)
    os << "           set point x_s = " << fmt(in.setpoint)
       << ": Delta1_eff = Delta1 + delta1 |x_s| = " << fmt(K.Delta1_eff) << " (used for Delta1 below)\n";
  os << "           L_psi = " << fmt(in.L_psi) << ", L_phi = " << fmt(in.L_phi) << ", L_theta = " << fmt(in.L_theta)
     << "  [Lipschitz constants: " << (in.lipschitz_source.empty() ? "not stated" : in.lipschitz_source) << "]\n";
  os << "           ||theta_tilde|| <= " << fmt(in.theta_tilde_factor) << " L_theta"
     << (in.theta_tilde_factor == 1.0 ? " (Remark 3 as printed)" : "")
     << "; sums of (34)/(47): " << (in.printed_sums ? "as printed (L_{x_i} / L_{x_k})" : "L_{x_{k+1}} (as derived)")
     << "\n";
  os << "  Lemma 1 / Lemma 2, per step i:\n";
  os << "    i      L_x_i   L_alpha_i  Delta1_z_i  Delta2_z_i  Delta1_alpha_i  Delta2_alpha_i\n";
  for (int i = 0; i < K.n; ++i) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "    %-3d %10.6g  %10.6g  %10.6g  %10.6g  %14.6g  %14.6g\n", i + 1, K.L_x_i[i],
                  K.L_alpha_i[i], K.Delta1_z_i[i], K.Delta2_z_i[i], K.Delta1_alpha_i[i], K.Delta2_alpha_i[i]);
    os << buf;
  }
  os << "    L_x = " << fmt(K.L_x) << " (30), L_v = " << fmt(K.L_v) << " (31)\n";
  os << "    Delta1_z = " << fmt(K.Delta1_z) << ", Delta2_z = " << fmt(K.Delta2_z) << " (48)\n";
  os << "    Delta1_psi = " << fmt(K.Delta1_psi) << ", Delta2_psi = " << fmt(K.Delta2_psi)
     << " (40); Delta1_phi = " << fmt(K.Delta1_phi) << ", Delta2_phi = " << fmt(K.Delta2_phi) << " (41)\n";
  os << "  Theorem 1:\n";
  os << "    B0 = " << fmt(K.B0) << ", B1 = " << fmt(K.B1) << ", B2 = " << fmt(K.B2) << " (55)-(57)\n";
  os << "    beta1 = " << fmt(K.beta1) << " (51), beta2 = " << fmt(K.beta2) << " (52), c = min c_i = " << fmt(K.c_min)
     << " (50)\n";
  os << "    margin c - delta2 beta1 - delta1 beta2 = " << fmt(K.c_min) << " - " << fmt(in.delta2 * K.beta1) << " - "
     << fmt(in.delta1 * K.beta2) << " = " << fmt(margin) << "\n";
  if (!condition_holds) {
    os << "    condition (49): FAILS (margin <= 0: no eps > 0, r_i > 0 satisfy it); no bound\n";
    return os.str();
  }
  os << "    condition (49): holds\n";
  os << "    Young coefficients a = " << text_vec(a) << ", Delta1^2 B0 = " << fmt(M0) << "\n";
  os << "    choice (minimises sqrt(M/eps)): eps = " << fmt(epsilon) << ", r = " << text_vec(r)
     << " (sum r + eps = margin, residual " << fmt(residual) << ")\n";
  os << "    M = " << fmt(M) << " (54); ultimate bound ||z|| <= sqrt(M/eps) = " << fmt(bound) << " (53)\n";
  if (std::isfinite(bound_lyapunov))
    os << "    with the estimator term of V (gamma_min = " << fmt(in.gamma_min)
       << "): ||z|| <= sqrt(M/eps + (kappa L_theta)^2/gamma_min) = " << fmt(bound_lyapunov) << "\n";
  return os.str();
}

std::string Theorem1Result::json() const {
  const Theorem1Constants& K = constants;
  std::ostringstream os;
  os << "{\n";
  os << "  \"input\": {\"c\": " << json_vec(in.c) << ", \"delta1\": " << json_num(in.delta1)
     << ", \"Delta1\": " << json_num(in.Delta1) << ", \"delta2\": " << json_num(in.delta2)
     << ", \"Delta2\": " << json_num(in.Delta2) << ", \"L_psi\": " << json_num(in.L_psi)
     << ", \"L_phi\": " << json_num(in.L_phi) << ", \"L_theta\": " << json_num(in.L_theta)
     << ", \"lipschitz_source\": " << json_str(in.lipschitz_source) << ", \"setpoint\": " << json_num(in.setpoint)
     << ", \"theta_tilde_factor\": " << json_num(in.theta_tilde_factor) << ", \"gamma_min\": " << json_num(in.gamma_min)
     << ", \"printed_sums\": " << (in.printed_sums ? "true" : "false") << "},\n";
  os << "  \"constants\": {\"n\": " << K.n << ", \"L_x_i\": " << json_vec(K.L_x_i)
     << ", \"L_alpha_i\": " << json_vec(K.L_alpha_i) << ", \"L_x\": " << json_num(K.L_x)
     << ", \"L_v\": " << json_num(K.L_v) << ", \"Delta1_z_i\": " << json_vec(K.Delta1_z_i)
     << ", \"Delta2_z_i\": " << json_vec(K.Delta2_z_i) << ", \"Delta1_alpha_i\": " << json_vec(K.Delta1_alpha_i)
     << ", \"Delta2_alpha_i\": " << json_vec(K.Delta2_alpha_i) << ", \"Delta1_z\": " << json_num(K.Delta1_z)
     << ", \"Delta2_z\": " << json_num(K.Delta2_z) << ", \"Delta1_psi\": " << json_num(K.Delta1_psi)
     << ", \"Delta2_psi\": " << json_num(K.Delta2_psi) << ", \"Delta1_phi\": " << json_num(K.Delta1_phi)
     << ", \"Delta2_phi\": " << json_num(K.Delta2_phi) << ", \"B0\": " << json_num(K.B0)
     << ", \"B1\": " << json_num(K.B1) << ", \"B2\": " << json_num(K.B2) << ", \"beta1\": " << json_num(K.beta1)
     << ", \"beta2\": " << json_num(K.beta2) << ", \"c_min\": " << json_num(K.c_min)
     << ", \"Delta1_eff\": " << json_num(K.Delta1_eff) << "},\n";
  os << "  \"condition_holds\": " << (condition_holds ? "true" : "false") << ",\n";
  os << "  \"margin\": " << json_num(margin) << ",\n";
  os << "  \"epsilon\": " << json_num(epsilon) << ",\n";
  os << "  \"r\": " << json_vec(r) << ",\n";
  os << "  \"a\": " << json_vec(a) << ",\n";
  os << "  \"M0\": " << json_num(M0) << ",\n";
  os << "  \"M\": " << json_num(M) << ",\n";
  os << "  \"residual\": " << json_num(residual) << ",\n";
  os << "  \"bound\": " << json_num(bound) << ",\n";
  os << "  \"bound_lyapunov\": " << json_num(bound_lyapunov) << "\n";
  os << "}";
  return os.str();
}

// ---------------------------------------------------------------------------------------------------------------
// Certified design: (49) solved for delta1 = delta2 or for a common gain scale (theorem1.hpp).

namespace {

Theorem1Input with_delta(Theorem1Input in, double delta) {
  in.delta1 = in.delta2 = delta;
  return in;
}
Theorem1Input with_scale(Theorem1Input in, double scale) {
  in.c = in.c * scale;
  return in;
}

// Bisection between a certified point `good` (margin > 0) and a failing one `bad`, to a relative width of ~1e-15.
template <class Margin>
double bisect(Margin margin, double good, double bad, int& evals) {
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (good + bad);
    if (mid == good || mid == bad || std::abs(bad - good) <= 1e-15 * std::max(std::abs(good), std::abs(bad))) break;
    ++evals;
    (margin(mid) > 0.0 ? good : bad) = mid;
  }
  return good;
}

}  // namespace

double theorem1_margin_at_delta(const Theorem1Input& base, double delta) {
  return theorem1(with_delta(base, delta)).margin;
}
double theorem1_margin_at_scale(const Theorem1Input& base, double scale) {
  return theorem1(with_scale(base, scale)).margin;
}

Theorem1Solution theorem1_solve_delta(const Theorem1Input& base) {
  theorem1_constants(base);  // validates the other inputs (throws naming the field)
  Theorem1Solution sol;
  sol.parameter = "delta";
  auto margin = [&](double d) {
    ++sol.evaluations;
    return theorem1_margin_at_delta(base, d);
  };
  const int steps = 1000;
  double good = 0.0, bad = -1.0;
  sol.best_value = 0.0;
  sol.best_margin = margin(0.0);
  if (!(sol.best_margin > 0.0)) {
    sol.note = "the margin is c_min <= 0 at delta = 0: no delta is certified";
    sol.result = theorem1(with_delta(base, 0.0));
    return sol;
  }
  for (int k = 1; k < steps; ++k) {
    const double d = static_cast<double>(k) / steps;
    if (margin(d) > 0.0) {
      good = d;
    } else {
      bad = d;
      break;
    }
  }
  sol.found = true;
  if (bad < 0.0) {
    sol.value = sol.upper = good;
    sol.note = "(49) holds on the whole scan 0 < delta <= 0.999";
  } else {
    sol.value = sol.upper = bisect(margin, good, bad, sol.evaluations);
    sol.note = "largest delta1 = delta2 of the certified interval [0, delta*): scan in steps of 1e-3, then bisection";
  }
  sol.result = theorem1(with_delta(base, sol.value));
  sol.margin = sol.result.margin;
  for (double f : {0.25, 0.5, 0.75, 0.9}) {
    const Theorem1Result r = theorem1(with_delta(base, f * sol.value));
    sol.ladder.push_back({f * sol.value, r.margin, r.bound});
  }
  return sol;
}

Theorem1Solution theorem1_solve_gain_scale(const Theorem1Input& base) {
  theorem1_constants(base);
  Theorem1Solution sol;
  sol.parameter = "c";
  auto margin = [&](double s) {
    ++sol.evaluations;
    return theorem1_margin_at_scale(base, s);
  };
  const int per_decade = 100, lo_exp = -3, hi_exp = 3;
  auto grid = [&](int k) { return std::pow(10.0, lo_exp + static_cast<double>(k) / per_decade); };
  const int last = (hi_exp - lo_exp) * per_decade;
  int first_ok = -1, end_ok = -1;
  sol.best_margin = -std::numeric_limits<double>::infinity();
  for (int k = 0; k <= last; ++k) {
    const double s = grid(k), m = margin(s);
    if (m > sol.best_margin) {
      sol.best_margin = m;
      sol.best_value = s;
    }
    if (m > 0.0) {
      if (first_ok < 0) first_ok = k;
      end_ok = k;
    } else if (first_ok >= 0) {
      break;
    }
  }
  if (first_ok < 0) {
    sol.note = "no common gain scale s in [1e-3, 1e3] satisfies (49); best margin " + fmt(sol.best_margin) +
               " at s = " + fmt(sol.best_value);
    sol.result = theorem1(with_scale(base, sol.best_value));
    sol.margin = sol.result.margin;
    return sol;
  }
  sol.found = true;
  sol.value = first_ok == 0 ? grid(0) : bisect(margin, grid(first_ok), grid(first_ok - 1), sol.evaluations);
  sol.upper = end_ok == last ? std::numeric_limits<double>::infinity()
                             : bisect(margin, grid(end_ok), grid(end_ok + 1), sol.evaluations);
  sol.note = std::string("smallest common gain scale s (c -> s c) with (49): log scan of [1e-3, 1e3], then bisection") +
             (first_ok == 0 ? " (certified already at the scan's lower end 1e-3)" : "") + "; certified for s in [" +
             fmt(sol.value) + ", " + fmt(sol.upper) + "]";
  sol.result = theorem1(with_scale(base, sol.value));
  sol.margin = sol.result.margin;
  for (double f : {1.1, 1.25, 1.5, 2.0}) {
    if (!(f * sol.value < sol.upper)) continue;
    const Theorem1Result r = theorem1(with_scale(base, f * sol.value));
    sol.ladder.push_back({f * sol.value, r.margin, r.bound});
  }
  return sol;
}

std::string Theorem1Solution::table() const {
  std::ostringstream os;
  const bool is_delta = parameter == "delta";
  os << "Certified design: solve (49) for "
     << (is_delta ? "delta1 = delta2 = delta" : "a common gain scale s (c -> s c)") << "\n  " << note << "\n";
  if (found) {
    os << "  " << (is_delta ? "delta* = " : "s* = ") << fmt(value);
    if (!is_delta) os << " (c = " << text_vec(result.in.c) << "), certified up to s = " << fmt(upper);
    os << "; margin there " << fmt(margin) << " (>= 0), bound sqrt(M/eps) = " << fmt(result.bound)
       << " (grows without limit at the boundary, where eps -> 0)\n";
  } else {
    os << "  not certified: best margin " << fmt(best_margin) << " at " << (is_delta ? "delta = " : "s = ")
       << fmt(best_value) << "\n";
  }
  for (const auto& p : ladder)
    os << "    " << (is_delta ? "delta = " : "s = ") << fmt(p[0]) << ": margin " << fmt(p[1]) << ", bound " << fmt(p[2])
       << "\n";
  os << "  " << evaluations << " evaluations of Theorem 1\n";
  return os.str();
}

std::string Theorem1Solution::json() const {
  std::ostringstream os;
  os << "{\"parameter\": " << json_str(parameter) << ", \"found\": " << (found ? "true" : "false")
     << ", \"value\": " << json_num(value) << ", \"upper\": " << json_num(upper) << ", \"margin\": " << json_num(margin)
     << ", \"best_value\": " << json_num(best_value) << ", \"best_margin\": " << json_num(best_margin)
     << ", \"evaluations\": " << evaluations << ", \"note\": " << json_str(note) << ", \"ladder\": [";
  for (std::size_t i = 0; i < ladder.size(); ++i)
    os << (i ? ", " : "") << "{\"value\": " << json_num(ladder[i][0]) << ", \"margin\": " << json_num(ladder[i][1])
       << ", \"bound\": " << json_num(ladder[i][2]) << "}";
  os << "],\n\"result\": " << result.json() << "}";
  return os.str();
}

// ---------------------------------------------------------------------------------------------------------------
// Lipschitz estimation.

namespace {

struct Sampler {
  explicit Sampler(std::uint64_t seed) : rng(seed) {}
  // Uniform in [0, 1) from 53 random bits: the same sequence on every platform (unlike the std distributions).
  double uniform() { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }
  Eigen::VectorXd point(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi) {
    Eigen::VectorXd x(lo.size());
    for (Eigen::Index i = 0; i < lo.size(); ++i) x[i] = lo[i] + uniform() * (hi[i] - lo[i]);
    return x;
  }
  std::mt19937_64 rng;
};

// Largest singular value of J: sqrt of the largest eigenvalue of the small symmetric J^T J by cyclic Jacobi
// rotations (self-contained; Eigen's dense solvers trip -Wmaybe-uninitialized in GCC 12 at -O2).
double spectral_norm(const Eigen::MatrixXd& J) {
  Eigen::MatrixXd S = J.rows() < J.cols() ? Eigen::MatrixXd(J * J.transpose()) : Eigen::MatrixXd(J.transpose() * J);
  const Eigen::Index m = S.rows();
  for (int sweep = 0; sweep < 100; ++sweep) {
    double off = 0.0;
    for (Eigen::Index p = 0; p < m; ++p)
      for (Eigen::Index q = p + 1; q < m; ++q) off += S(p, q) * S(p, q);
    if (off <= 1e-30 * std::max(1.0, S.squaredNorm())) break;
    for (Eigen::Index p = 0; p < m; ++p) {
      for (Eigen::Index q = p + 1; q < m; ++q) {
        if (S(p, q) == 0.0) continue;
        const double theta = (S(q, q) - S(p, p)) / (2.0 * S(p, q));
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double cs = 1.0 / std::sqrt(t * t + 1.0), sn = t * cs;
        for (Eigen::Index k = 0; k < m; ++k) {  // S <- G^T S G with the rotation G in the (p, q) plane
          const double skp = S(k, p), skq = S(k, q);
          S(k, p) = cs * skp - sn * skq;
          S(k, q) = sn * skp + cs * skq;
        }
        for (Eigen::Index k = 0; k < m; ++k) {
          const double spk = S(p, k), sqk = S(q, k);
          S(p, k) = cs * spk - sn * sqk;
          S(q, k) = sn * spk + cs * sqk;
        }
      }
    }
  }
  return std::sqrt(std::max(S.diagonal().maxCoeff(), 0.0));
}

using VectorFn = std::function<Eigen::VectorXd(const Eigen::VectorXd&)>;

void check_lipschitz_args(const VectorFn& f, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper, int samples) {
  if (!f) throw std::invalid_argument("lipschitz.f: expected a function, got none");
  if (lower.size() == 0 || lower.size() != upper.size())
    throw std::invalid_argument("lipschitz.box: expected lower and upper of the same size >= 1, got " +
                                std::to_string(lower.size()) + " and " + std::to_string(upper.size()));
  for (Eigen::Index i = 0; i < lower.size(); ++i)
    if (!(std::isfinite(lower[i]) && std::isfinite(upper[i]) && lower[i] <= upper[i]))
      throw std::invalid_argument("lipschitz.box: expected finite lower[" + std::to_string(i) + "] <= upper[" +
                                  std::to_string(i) + "], got " + fmt(lower[i]) + " and " + fmt(upper[i]));
  if (samples < 1) throw std::invalid_argument("lipschitz.samples: expected >= 1, got " + std::to_string(samples));
}

// The Jacobian norm search of estimate_lipschitz_detailed on the box [lower, upper]: every
// evaluation of f counted in est, the largest norm and where it was kept there.
struct JacobianSearch {
  const VectorFn& f;
  const Eigen::VectorXd& lower;
  const Eigen::VectorXd& upper;
  LipschitzEstimate& est;

  Eigen::VectorXd call(const Eigen::VectorXd& x) {
    ++est.evaluations;
    return f(x);
  }
  Eigen::VectorXd clamp(Eigen::VectorXd x) const {
    for (Eigen::Index i = 0; i < x.size(); ++i) x[i] = std::min(std::max(x[i], lower[i]), upper[i]);
    return x;
  }
  // Spectral norm of the central-difference Jacobian at x (steps may leave the box by h).
  double jac_norm(const Eigen::VectorXd& x) {
    const Eigen::Index n = x.size();
    Eigen::MatrixXd J;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double h = 1e-6 * std::max(1.0, std::abs(x[i]));
      Eigen::VectorXd xp = x, xm = x;
      xp[i] += h;
      xm[i] -= h;
      const Eigen::VectorXd d = (call(xp) - call(xm)) / (xp[i] - xm[i]);
      if (i == 0) J.resize(d.size(), n);
      J.col(i) = d;
    }
    if (J.rows() == 0) return 0.0;
    if (!J.allFinite()) return std::numeric_limits<double>::infinity();
    return spectral_norm(J);
  }
  void consider(const Eigen::VectorXd& x) {
    const double g = jac_norm(x);
    if (g > est.jacobian_max || est.argmax.size() == 0) {
      est.jacobian_max = g;
      est.argmax = x;
    }
  }
  // Local refinement: coordinate search from the best point, halving the step on failure.
  // Returns the points it tried.
  int refine() {
    const Eigen::VectorXd width = upper - lower;
    int refine_steps = 0;
    if (!(width.maxCoeff() > 0.0)) return refine_steps;
    double step = 0.1;
    Eigen::VectorXd x = est.argmax;
    double best = est.jacobian_max;
    while (step > 1e-6 && refine_steps < 400) {
      bool moved = false;
      for (Eigen::Index i = 0; i < x.size() && !moved; ++i) {
        for (double sgn : {1.0, -1.0}) {
          Eigen::VectorXd y = x;
          y[i] += sgn * step * width[i];
          y = clamp(y);
          if (y == x) continue;
          ++refine_steps;
          const double g = jac_norm(y);
          if (g > best) {
            best = g;
            x = y;
            moved = true;
            break;
          }
        }
      }
      if (!moved) step *= 0.5;
    }
    if (best > est.jacobian_max) {
      est.jacobian_max = best;
      est.argmax = x;
    }
    return refine_steps;
  }
};

}  // namespace

LipschitzEstimate estimate_lipschitz_detailed(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f,
                                              const Eigen::VectorXd& lower, const Eigen::VectorXd& upper, int samples,
                                              std::uint64_t seed) {
  check_lipschitz_args(f, lower, upper, samples);
  const Eigen::Index n = lower.size();
  LipschitzEstimate est;
  Sampler rng(seed);
  JacobianSearch search{f, lower, upper, est};
  // 1. Difference quotients over random pairs.
  for (int s = 0; s < samples; ++s) {
    const Eigen::VectorXd x = rng.point(lower, upper), y = rng.point(lower, upper);
    const double d = (x - y).norm();
    if (d > 0.0) est.pair_max = std::max(est.pair_max, (search.call(x) - search.call(y)).norm() / d);
  }
  // 2. Jacobian norms at the corners (n <= 10), then at random points.
  const bool corners = n <= 10;
  if (corners) {
    for (long mask = 0; mask < (1L << n); ++mask) {
      Eigen::VectorXd x(n);
      for (Eigen::Index i = 0; i < n; ++i) x[i] = (mask >> i) & 1 ? upper[i] : lower[i];
      search.consider(x);
    }
  }
  for (int s = 0; s < samples; ++s) search.consider(rng.point(lower, upper));
  // 3. Local refinement from the best point.
  const int refine_steps = search.refine();
  est.value = std::max(est.pair_max, est.jacobian_max);

  std::ostringstream how;
  how << "estimated on the box ";
  for (Eigen::Index i = 0; i < n; ++i) how << (i ? " x " : "") << "[" << fmt(lower[i]) << ", " << fmt(upper[i]) << "]";
  how << ": max of " << samples << " random difference quotients (" << fmt(est.pair_max)
      << ") and ||J||_2 by central differences at " << (corners ? std::to_string(1L << n) + " corners, " : "")
      << samples << " random points and " << refine_steps << " refinement points (" << fmt(est.jacobian_max) << " at "
      << text_vec(est.argmax) << "); seed " << seed << "; sampled, not certified";
  est.how = how.str();
  return est;
}

double estimate_lipschitz(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& f, const Eigen::VectorXd& lower,
                          const Eigen::VectorXd& upper, int samples, std::uint64_t seed) {
  return estimate_lipschitz_detailed(f, lower, upper, samples, seed).value;
}

}  // namespace ncs
