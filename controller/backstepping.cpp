#include "controller/backstepping.hpp"

#include "controller/gains.hpp"

#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace ncs {
namespace {

[[noreturn]] void fail(const std::string& msg) { throw std::invalid_argument(msg); }

std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

}  // namespace

void validate(const ControllerConfig& cfg, const ModelFunctions& m) {
  if (m.n < 1) fail("model.n: expected plant order n >= 1, got " + std::to_string(m.n));
  if (m.r < 0) fail("model.r: expected r >= 0 unknown parameters, got " + std::to_string(m.r));
  if (!m.psi) fail("model.psi: expected a function, got none");
  if (m.r > 0 && !m.phi) fail("model.phi: expected a function of r = " + std::to_string(m.r) + " components, got none");
  if (cfg.c.size() != m.n) {
    fail("controller.c: expected n = " + std::to_string(m.n) + " gains (plant order), got " +
         std::to_string(cfg.c.size()));
  }
  for (Eigen::Index i = 0; i < cfg.c.size(); ++i) {
    if (!(std::isfinite(cfg.c[i]) && cfg.c[i] > 0.0)) {
      fail("controller.c: expected c_" + std::to_string(i + 1) + " > 0, got " + num(cfg.c[i]));
    }
  }
  if (cfg.gamma.rows() != m.r || cfg.gamma.cols() != m.r) {
    fail("controller.gamma: expected r x r = " + std::to_string(m.r) + " x " + std::to_string(m.r) +
         " (r = number of phi components), got " + std::to_string(cfg.gamma.rows()) + " x " +
         std::to_string(cfg.gamma.cols()));
  }
  if (!cfg.gamma.allFinite()) fail("controller.gamma: expected finite entries");
  if (m.r > 0) {
    const double scale = cfg.gamma.cwiseAbs().maxCoeff();
    if (!((cfg.gamma - cfg.gamma.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * scale)) {
      fail("controller.gamma: expected a symmetric matrix");
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(cfg.gamma);
    const double lmin = es.eigenvalues().minCoeff();
    if (!(lmin > 0.0) || Eigen::LLT<Eigen::MatrixXd>(cfg.gamma).info() != Eigen::Success) {
      fail("controller.gamma: expected positive definite, smallest eigenvalue is " + num(lmin));
    }
  }
  if (!(std::isfinite(cfg.L_theta) && cfg.L_theta > 0.0)) {
    fail("controller.L_theta: expected L_theta > 0, got " + num(cfg.L_theta));
  }
  if (cfg.theta_hat0.size() != m.r) {
    fail("controller.theta_hat0: expected r = " + std::to_string(m.r) + " entries (number of phi components), got " +
         std::to_string(cfg.theta_hat0.size()));
  }
  if (!cfg.theta_hat0.allFinite()) fail("controller.theta_hat0: expected finite entries");
  if (cfg.projection && cfg.theta_hat0.norm() > cfg.L_theta) {
    fail("controller.theta_hat0: expected ||theta_hat0|| <= L_theta = " + num(cfg.L_theta) + ", got " +
         num(cfg.theta_hat0.norm()));
  }
  if (!std::isfinite(cfg.setpoint)) fail("controller.setpoint: expected a finite value, got " + num(cfg.setpoint));
  if (static_cast<Eigen::Index>(m.phi_text.size()) != m.r && !m.phi_text.empty()) {
    fail("model.phi_text: expected r = " + std::to_string(m.r) + " entries, got " + std::to_string(m.phi_text.size()));
  }
}

Eigen::VectorXd project_ball(const Eigen::VectorXd& theta_hat, const Eigen::VectorXd& tau, const Eigen::MatrixXd& gamma,
                             double L) {
  if (tau.size() != theta_hat.size() || gamma.rows() != theta_hat.size() || gamma.cols() != theta_hat.size()) {
    fail("project_ball: expected theta_hat (" + std::to_string(theta_hat.size()) + "), tau (" +
         std::to_string(tau.size()) + ") and gamma (" + std::to_string(gamma.rows()) + " x " +
         std::to_string(gamma.cols()) + ") of the same size");
  }
  const double P = theta_hat.squaredNorm() - L * L;  // (25) P(theta) = theta^T theta - L^2
  const double gtau = theta_hat.dot(tau);            // grad P^T tau / 2
  if (P < 0.0 || gtau <= 0.0) return tau;            // (25) interior, or pointing inward
  const Eigen::VectorXd Gg = gamma * theta_hat;      // Gamma grad P / 2
  const double gGg = theta_hat.dot(Gg);              // grad P^T Gamma grad P / 4 > 0 (||theta_hat|| >= L > 0)
  return tau - Gg * (gtau / gGg);                    // (25) (I - Gamma g g^T / (g^T Gamma g)) tau
}

bool clamp_to_ball(Eigen::VectorXd& theta, double L) {
  const double nrm = theta.norm();
  if (!(nrm > L)) return false;
  theta *= L / nrm;  // radial map (docs/paper/quantizers.md)
  // Rounding may leave the norm a few ulps above L; shrink until it is not.
  while (theta.norm() > L) theta *= (1.0 - std::numeric_limits<double>::epsilon());
  return true;
}

BacksteppingController::BacksteppingController(ControllerConfig cfg, ModelFunctions model)
    : cfg_(std::move(cfg)), model_(std::move(model)) {
  validate(cfg_, model_);
  n_ = model_.n;
  r_ = model_.r;
  A_ = backstepping_gains(cfg_.c);
  T_ = backstepping_error_matrix(cfg_.c);
  gamma_inv_ =
      r_ > 0 ? Eigen::MatrixXd(cfg_.gamma.llt().solve(Eigen::MatrixXd::Identity(r_, r_))) : Eigen::MatrixXd(0, 0);
}

void BacksteppingController::check_sizes(const Eigen::VectorXd& x, const char* what) const {
  if (x.size() != n_) {
    fail(std::string(what) + ": expected a state of size n = " + std::to_string(n_) + ", got " +
         std::to_string(x.size()));
  }
}

void BacksteppingController::check_theta(const Eigen::VectorXd& theta, const char* what) const {
  if (theta.size() != r_) {
    fail(std::string(what) + ": expected a parameter vector of size r = " + std::to_string(r_) + ", got " +
         std::to_string(theta.size()));
  }
}

double BacksteppingController::compute_errors(const Eigen::VectorXd& x, Eigen::VectorXd& z) const {
  z.resize(n_);
  const Eigen::VectorXd& c = cfg_.c;
  z[0] = x[0] - cfg_.setpoint;    // (19) z_1^q = x_1^q - x_s  ((8) on the true state)
  double alpha = -c[0] * z[0];    // (21) alpha_1^q = -c_1 z_1^q
  for (int i = 1; i < n_; ++i) {  // 0-based i: step i+1 of the recursion
    z[i] = x[i] - alpha;          // (20) z_i^q = x_i^q - alpha_{i-1}^q
    double sum = 0.0;             // (22) sum_k d alpha_{i-1}/d x_k * x_{k+1}^q
    for (int k = 0; k < i; ++k) sum += A_(i - 1, k) * x[k + 1];
    alpha = -c[i] * z[i] - z[i - 1] + sum;  // (22)
  }
  return alpha;
}

void BacksteppingController::step(const Eigen::VectorXd& xq, const Eigen::VectorXd& theta_hat, double dt,
                                  ControlStep& out) const {
  check_sizes(xq, "BacksteppingController::step: xq");
  check_theta(theta_hat, "BacksteppingController::step: theta_hat");
  if (!(dt >= 0.0)) fail("BacksteppingController::step: dt: expected dt >= 0, got " + num(dt));

  out.alpha_n = compute_errors(xq, out.z);  // (19)-(22)
  out.V = 0.5 * out.z.squaredNorm();
  const double psi = model_.psi(xq);
  out.theta_hat_next = theta_hat;
  out.projected = false;
  if (r_ == 0) {
    out.tau.resize(0);
    out.v = out.alpha_n - psi;  // (24) with no unknown parameters
    return;
  }
  const Eigen::VectorXd phi = model_.phi(xq);
  if (phi.size() != r_) {
    fail("model.phi: expected r = " + std::to_string(r_) + " components, got " + std::to_string(phi.size()));
  }
  out.v = out.alpha_n - psi - theta_hat.dot(phi);  // (24) v = alpha_n^q - psi(x^q) - theta_hat^T phi(x^q)
  out.tau.noalias() = cfg_.gamma * phi;
  out.tau *= out.z[n_ - 1];  // (25) tau = Gamma phi(x^q) z_n^q
  if (cfg_.projection) {
    const Eigen::VectorXd p = project_ball(theta_hat, out.tau, cfg_.gamma, cfg_.L_theta);  // (25) Proj{tau}
    out.projected = (p.array() != out.tau.array()).any();
    out.theta_hat_next.noalias() += dt * p;                                     // explicit Euler step of (25)
    if (clamp_to_ball(out.theta_hat_next, cfg_.L_theta)) out.projected = true;  // keep ||theta_hat|| <= L_theta
  } else {
    out.theta_hat_next.noalias() += dt * out.tau;
  }
}

ControlStep BacksteppingController::step(const Eigen::VectorXd& xq, const Eigen::VectorXd& theta_hat, double dt) const {
  ControlStep out;
  step(xq, theta_hat, dt, out);
  return out;
}

Eigen::VectorXd BacksteppingController::errors(const Eigen::VectorXd& x) const {
  check_sizes(x, "BacksteppingController::errors: x");
  Eigen::VectorXd z;
  compute_errors(x, z);  // (8)-(9)
  return z;
}

Eigen::VectorXd BacksteppingController::virtual_controls(const Eigen::VectorXd& x) const {
  check_sizes(x, "BacksteppingController::virtual_controls: x");
  Eigen::VectorXd xs = x;
  xs[0] -= cfg_.setpoint;
  return A_ * xs;  // (10)-(11): alpha_i = sum_k (d alpha_i / d x_k) (x_k - x_s [k == 1])
}

double BacksteppingController::control(const Eigen::VectorXd& x, const Eigen::VectorXd& theta_hat) const {
  check_sizes(x, "BacksteppingController::control: x");
  check_theta(theta_hat, "BacksteppingController::control: theta_hat");
  Eigen::VectorXd z;
  const double alpha_n = compute_errors(x, z);
  double v = alpha_n - model_.psi(x);  // (12)
  if (r_ > 0) v -= theta_hat.dot(model_.phi(x));
  return v;
}

double BacksteppingController::lyapunov(const Eigen::VectorXd& x, const Eigen::VectorXd& theta_hat,
                                        const Eigen::VectorXd& theta) const {
  check_sizes(x, "BacksteppingController::lyapunov: x");
  check_theta(theta_hat, "BacksteppingController::lyapunov: theta_hat");
  check_theta(theta, "BacksteppingController::lyapunov: theta");
  Eigen::VectorXd z;
  compute_errors(x, z);
  double V = 0.5 * z.squaredNorm();  // (58) sum 1/2 z_i^2
  if (r_ > 0) {
    const Eigen::VectorXd tt = theta - theta_hat;  // theta_tilde = theta - theta_hat
    V += 0.5 * tt.dot(gamma_inv_ * tt);            // (58) + 1/2 theta_tilde^T Gamma^-1 theta_tilde
  }
  return V;
}

}  // namespace ncs
