// The controller of Fig. 1 as a unit without DDS: the adaptive backstepping law (23)-(25) with
// its one state, the estimate theta_hat. ncs-controller (controller_node.cpp) feeds it what the
// uplink delivers and publishes what it returns; ncs-sim (sim/reference_run.cpp) composes the
// same unit, so the lockstep step exists once.
#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Dense>

#include "controller/backstepping.hpp"

namespace ncs {

struct ControllerOutput {
  double v{0.0};              // (24), to the downlink
  Eigen::VectorXd theta_hat;  // the estimate the step used (recorded with it)
  Eigen::VectorXd z;          // z^q
  double alpha_n{0.0};
  double V{0.0};
  std::string failure;  // non-empty: the law gave a non-finite value; nothing is to go out
};

class ControllerUnit {
 public:
  // realtime: dt is the sensor's sampling interval (t of consecutive samples, clamped to
  // [0, 10 T]); lockstep: dt = T exactly.
  ControllerUnit(const ControllerConfig& cfg, ModelFunctions model, double period, bool realtime);

  // One sample x^q of time t (sample k): the law's step, then theta_hat moves on. A non-finite
  // result leaves theta_hat as it was and says so in failure (quantity, x^q, theta_hat, model).
  ControllerOutput step(std::uint64_t k, double t, const Eigen::VectorXd& xq);

  const Eigen::VectorXd& theta_hat() const { return theta_hat_; }

 private:
  BacksteppingController law_;
  Eigen::VectorXd theta_hat_;
  double period_;
  bool realtime_;
  bool have_prev_{false};
  double prev_t_{0.0};
  ControlStep step_;
};

}  // namespace ncs
