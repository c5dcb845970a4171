// Plant models of the emulator: the n-th order strict-feedback chain (7) of the paper and the hardware-in-the-loop
// robot model (63)-(65) of Section V, integrated with Boost.Odeint under a zero-order-hold input.
#pragma once

#include <Eigen/Dense>

#include <memory>
#include <string>
#include <vector>

#include "common/expr.hpp"
#include "plant/plant_config.hpp"

namespace ncs {

namespace detail {
struct PlantImpl;  // compiled expressions and integrator work space (plant_model.cpp)
}

// Plant (7):  x_i' = x_{i+1} (i < n),  x_n' = u + psi(x) + theta^T phi(x) + d(t, x)
// or the robot (64)-(65):  x' = v,  v' = -theta v^2 + u  (or -theta v|v| + u), with d(t, x) added to v'.
// Not thread-safe (compiled expressions carry evaluation buffers); copying rebuilds the expressions.
class Plant {
 public:
  explicit Plant(const PlantConfig& cfg);  // validates cfg
  Plant(const Plant& other);
  Plant& operator=(const Plant& other);
  Plant(Plant&&) noexcept;
  Plant& operator=(Plant&&) noexcept;
  ~Plant();

  // Integrate over [t, t+T] with the input u held constant (zero-order hold). Uses boost::numeric::odeint.
  // rk4: exactly `substeps` classical RK4 steps of T/substeps (bit-reproducible); dopri5: adaptive, ends exactly at
  // t+T. T == 0 is a no-op; throws std::invalid_argument for T < 0, non-finite T or u.
  void advance(double u, double T);

  const Eigen::VectorXd& x() const { return x_; }
  double t() const { return t_; }
  int order() const { return n_; }
  const Eigen::VectorXd& theta() const { return cfg_.theta; }
  const PlantConfig& config() const { return cfg_; }

  // Planar pose (x, y, heading). qbot: (63) with omega = 0 and heading(0) = 0, i.e. x' = v, y = 0, heading = 0,
  // so the pose is (x1, 0, 0). nth-order: (x1, 0, 0) as well (x1 is read as a position along the x axis).
  Eigen::Vector3d pose() const;

  // Right-hand side of (7) / (64)-(65) at (x, u, t), including the disturbance. Allocates; not the hot path.
  Eigen::VectorXd derivative(const Eigen::VectorXd& x, double u, double t) const;

  // psi/phi as the controller would know them: nth-order: the configured expressions;
  // qbot: psi = 0, phi = {-x2^2} ("v2") or {-x2|x2|} ("v-abs-v").
  const ModelFunctions& model() const { return model_; }

  // Back to x0 at t = 0.
  void reset();
  // Overwrite the state (e.g. to start a test from a given point); throws on a size mismatch.
  void set_state(const Eigen::VectorXd& x, double t);

  // Number of right-hand-side evaluations since construction (diagnostics; reset() does not clear it).
  long long rhs_evaluations() const { return rhs_evals_; }

 private:
  void rhs(const Eigen::VectorXd& x, Eigen::VectorXd& dxdt, double u, double t) const;

  PlantConfig cfg_;
  int n_{0};
  Eigen::VectorXd x_;
  double t_{0.0};
  ModelFunctions model_;
  std::unique_ptr<detail::PlantImpl> impl_;
  mutable long long rhs_evals_{0};
};

}  // namespace ncs
