#include "controller/controller_unit.hpp"

#include <algorithm>

#include "common/sample_check.hpp"

namespace ncs {

ControllerUnit::ControllerUnit(const ControllerConfig& cfg, ModelFunctions model, double period, bool realtime)
    : law_(cfg, std::move(model)), theta_hat_(cfg.theta_hat0), period_(period), realtime_(realtime) {}

ControllerOutput ControllerUnit::step(std::uint64_t k, double t, const Eigen::VectorXd& xq) {
  double dt = period_;
  if (realtime_ && have_prev_) dt = std::clamp(t - prev_t_, 0.0, 10.0 * period_);
  have_prev_ = true;
  prev_t_ = t;
  law_.step(xq, theta_hat_, dt, step_);
  ControllerOutput o;
  const std::string what = first_non_finite(
      {{"v", &step_.v, 1},
       {"theta_hat_next", step_.theta_hat_next.data(), static_cast<std::size_t>(step_.theta_hat_next.size())},
       {"alpha_n", &step_.alpha_n, 1},
       {"z", step_.z.data(), static_cast<std::size_t>(step_.z.size())},
       {"V", &step_.V, 1}});
  if (!what.empty()) {
    const ModelFunctions& m = law_.model();
    std::string phi;
    for (const auto& e : m.phi_text) phi += (phi.empty() ? "'" : ", '") + e + "'";
    o.failure = "control law gave a non-finite value at k = " + std::to_string(k) + ": " + what +
                " (x^q = " + format_values(xq.data(), static_cast<std::size_t>(xq.size())) +
                ", theta_hat = " + format_values(theta_hat_.data(), static_cast<std::size_t>(theta_hat_.size())) +
                "; model psi = '" + m.psi_text + "', phi = [" + phi + "])";
    return o;
  }
  o.v = step_.v;
  o.theta_hat = theta_hat_;
  o.z = step_.z;
  o.alpha_n = step_.alpha_n;
  o.V = step_.V;
  theta_hat_ = step_.theta_hat_next;
  return o;
}

}  // namespace ncs
