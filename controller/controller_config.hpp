// The configuration of the controller of Fig. 1 (the quantized adaptive backstepping law of
// controller/backstepping.hpp), its field list (common/config_archive.hpp) and its validation.
// Defaults of c, gamma and theta_hat0 depend on the plant (n and r): the scenario sets them
// (ones(n), identity(r), zeros(r)) before decoding; a scalar gamma stands for gamma * identity(r).
#pragma once

#include <Eigen/Dense>

#include "common/config_archive.hpp"
#include "common/expr.hpp"

namespace ncs {

struct ControllerConfig {
  Eigen::VectorXd c;           // c_1..c_n > 0
  Eigen::MatrixXd gamma;       // r x r symmetric positive definite
  double L_theta{1.0};         // projection radius ||theta_hat|| <= L_theta
  Eigen::VectorXd theta_hat0;  // r, must satisfy ||theta_hat0|| <= L_theta
  double setpoint{0.0};        // x_s: z_1 = x_1 - x_s
  bool projection{true};       // false: plain integrator theta' = tau (no ball, no radial map)
  bool external{false};        // served by the user's own program (docs/EXTERNAL.md)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(c).doc("gains c_1..c_n > 0"));
    a->Visit(NCS_NVP(gamma).doc(
        "adaptation gain: r x r symmetric positive definite (scalar: times identity, list: diagonal)"));
    a->Visit(NCS_NVP(L_theta).doc("projection radius: ||theta_hat|| <= L_theta"));
    a->Visit(NCS_NVP(theta_hat0).doc("initial estimate (r values), ||theta_hat0|| <= L_theta"));
    a->Visit(NCS_NVP(setpoint).doc("x_s: z_1 = x_1 - x_s"));
    a->Visit(NCS_NVP(projection).doc("false: plain integrator theta' = tau (no ball, no radial map)"));
    a->Visit(NCS_NVP(external).doc(
        "true: your own program serves this unit over the topics (docs/EXTERNAL.md); the launcher does not start it"));
  }
};

// Throws std::invalid_argument naming the field and both sizes on: c size != n, gamma not r x r,
// theta_hat0 size != r, model psi/phi missing or r/n inconsistent, c_i <= 0, gamma not symmetric or not
// positive definite, L_theta <= 0 (or not finite), ||theta_hat0|| > L_theta (with projection), setpoint not finite.
void validate(const ControllerConfig&, const ModelFunctions&);

}  // namespace ncs
