// Quantized adaptive backstepping law (19)-(25) of the paper; with identity quantizers it is the unquantized
// design (10)-(13). Set-point regulation per docs/paper/errata.md: z_1 = x_1 - x_s, z_1^q = x_1^q - x_s.
#pragma once

#include "common/expr.hpp"
#include "controller/controller_config.hpp"

#include <Eigen/Dense>

namespace ncs {

struct ControlStep {
  double v{0.0};                   // (24)
  Eigen::VectorXd theta_hat_next;  // after one step of (25) of length dt, projected
  Eigen::VectorXd z;               // z^q (19)-(20)
  double alpha_n{0.0};             // alpha_n^q (22)
  double V{0.0};                   // 0.5 ||z^q||^2 (the part of (58) the controller can know)
  Eigen::VectorXd tau;             // Gamma phi(x^q) z_n^q, the unprojected update direction of (25)
  bool projected{false};           // did the projection of (25) (or the radial map) act in this step?
};

// Projection (25) per docs/paper/quantizers.md: Proj(tau) = tau if ||theta_hat|| < L or theta_hat^T tau <= 0, else
// (I - Gamma g g^T / (g^T Gamma g)) tau with g = grad P = 2 theta_hat. Sizes must agree (throws otherwise).
Eigen::VectorXd project_ball(const Eigen::VectorXd& theta_hat, const Eigen::VectorXd& tau, const Eigen::MatrixXd& gamma,
                             double L);
// Radial map back into the closed ball ||theta|| <= L (in place); returns true if theta was outside.
// Guarantees ||theta|| <= L exactly in floating point afterwards.
bool clamp_to_ball(Eigen::VectorXd& theta, double L);

// Thread safety: step() is const and holds no state, but evaluates the model expressions, which are not
// thread-safe (see ModelFunctions). Use one controller per thread.
class BacksteppingController {
 public:
  BacksteppingController(ControllerConfig cfg, ModelFunctions model);  // validates; precomputes gains

  // Pure, no hidden state: given the quantized sample xq (n), the current estimate (r) and the step length
  // dt >= 0, return v, the next estimate and telemetry. theta_next = theta + dt * Proj(Gamma phi(xq) z_n^q),
  // then radial map back into the ball. Throws std::invalid_argument on size mismatch or dt < 0.
  ControlStep step(const Eigen::VectorXd& xq, const Eigen::VectorXd& theta_hat, double dt) const;
  // Same, writing into `out` (reuses its vectors: no allocation besides the model's phi()).
  void step(const Eigen::VectorXd& xq, const Eigen::VectorXd& theta_hat, double dt, ControlStep& out) const;

  // z from (8)-(9) evaluated on the TRUE state (for records and bounds).
  Eigen::VectorXd errors(const Eigen::VectorXd& x) const;
  // alpha_1..alpha_n of (10)-(11) at x (the same linear maps as (21)-(22) at x^q).
  Eigen::VectorXd virtual_controls(const Eigen::VectorXd& x) const;
  // Unquantized control (12) at the true state: alpha_n - psi(x) - theta_hat^T phi(x).
  double control(const Eigen::VectorXd& x, const Eigen::VectorXd& theta_hat) const;
  // (58): 0.5 ||z(x)||^2 + 0.5 (theta - theta_hat)^T Gamma^{-1} (theta - theta_hat).
  double lyapunov(const Eigen::VectorXd& x, const Eigen::VectorXd& theta_hat, const Eigen::VectorXd& theta) const;

  const Eigen::MatrixXd& gains() const { return A_; }         // backstepping_gains(c)
  const Eigen::MatrixXd& error_matrix() const { return T_; }  // backstepping_error_matrix(c)
  const Eigen::MatrixXd& gamma_inverse() const { return gamma_inv_; }
  const ControllerConfig& config() const { return cfg_; }
  const ModelFunctions& model() const { return model_; }
  int n() const { return n_; }
  int r() const { return r_; }

 private:
  // (19)-(22) (or (8)-(11) when given the true state): fills z and returns alpha_n.
  double compute_errors(const Eigen::VectorXd& x, Eigen::VectorXd& z) const;
  void check_sizes(const Eigen::VectorXd& x, const char* what) const;
  void check_theta(const Eigen::VectorXd& theta, const char* what) const;

  ControllerConfig cfg_;
  ModelFunctions model_;
  int n_{0};
  int r_{0};
  Eigen::MatrixXd A_;
  Eigen::MatrixXd T_;
  Eigen::MatrixXd gamma_inv_;
};

}  // namespace ncs
