#include "plant/plant_model.hpp"

#include <boost/numeric/odeint.hpp>
#include <boost/numeric/odeint/external/eigen/eigen.hpp>

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace ncs {

namespace ode = boost::numeric::odeint;

namespace {

using State = Eigen::VectorXd;
using Rk4 = ode::runge_kutta4<State, double, State, double, ode::vector_space_algebra>;
using Dopri5 = ode::runge_kutta_dopri5<State, double, State, double, ode::vector_space_algebra>;

[[noreturn]] void fail(const std::string& field, const std::string& what) {
  throw std::invalid_argument(field + ": " + what);
}

std::string num(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

bool all_finite(const Eigen::VectorXd& v) { return v.allFinite(); }

// One compiled expression; constant expressions (no x_k, no t) are evaluated once and cached.
struct CompiledTerm {
  std::unique_ptr<Expression> expr;
  bool constant{true};
  double value{0.0};

  CompiledTerm() = default;
  CompiledTerm(const std::string& text, int n, const std::string& what) {
    expr = std::make_unique<Expression>(text, n, what);
    constant = expr->used_states().empty() && !expr->uses_time();
    if (constant) {
      const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
      value = (*expr)(zero, 0.0);
      if (!std::isfinite(value)) fail(what, "constant expression '" + text + "' is not finite");
    }
  }
  double operator()(const Eigen::VectorXd& x, double t) const { return constant ? value : (*expr)(x, t); }
};

bool is_qbot(const PlantConfig& cfg) { return cfg.model == "qbot"; }

}  // namespace

struct detail::PlantImpl {
  bool qbot{false};
  bool abs_damping{false};
  CompiledTerm psi;
  std::vector<CompiledTerm> phi;
  CompiledTerm disturbance;
  bool has_disturbance{false};
  Rk4 rk4;  // reused: its work vectors are sized once
};

int parameter_count(const PlantConfig& cfg) { return is_qbot(cfg) ? 1 : static_cast<int>(cfg.phi.size()); }

namespace {

// Compiles and checks everything in cfg; the basis of validate() and of the constructor.
std::unique_ptr<detail::PlantImpl> compile(const PlantConfig& cfg) {
  auto impl = std::make_unique<detail::PlantImpl>();
  if (cfg.model != "nth-order" && cfg.model != "qbot")
    fail("model", "expected \"nth-order\" or \"qbot\", got \"" + cfg.model + "\"");
  impl->qbot = is_qbot(cfg);
  if (cfg.order < 1) fail("order", "expected an integer >= 1, got " + std::to_string(cfg.order));
  if (impl->qbot && cfg.order != 2)
    fail("order", "model \"qbot\" is second order (64)-(65): expected 2, got " + std::to_string(cfg.order));
  const int n = cfg.order;

  if (cfg.x0.size() != n)
    fail("x0", "expected " + std::to_string(n) + " values (order), got " + std::to_string(cfg.x0.size()));
  if (!all_finite(cfg.x0)) fail("x0", "expected finite values");

  if (impl->qbot) {
    if (cfg.psi != "0" && !cfg.psi.empty())
      fail("psi", "not used by model \"qbot\" (psi = 0 there; remove it), got \"" + cfg.psi + "\"");
    if (!cfg.phi.empty())
      fail("phi", "not used by model \"qbot\" (phi is fixed by `damping`; remove it), got " +
                      std::to_string(cfg.phi.size()) + " expressions");
    if (cfg.damping != "v2" && cfg.damping != "v-abs-v")
      fail("damping", "expected \"v2\" or \"v-abs-v\", got \"" + cfg.damping + "\"");
    impl->abs_damping = cfg.damping == "v-abs-v";
  } else {
    impl->psi = CompiledTerm(cfg.psi.empty() ? "0" : cfg.psi, n, "psi");
    if (impl->psi.expr->uses_time())
      fail("psi", "must not depend on t (plant (7) is autonomous; put time-varying terms in `disturbance`)");
    impl->phi.reserve(cfg.phi.size());
    for (std::size_t k = 0; k < cfg.phi.size(); ++k) {
      const std::string field = "phi[" + std::to_string(k) + "]";
      impl->phi.emplace_back(cfg.phi[k], n, field);
      if (impl->phi.back().expr->uses_time())
        fail(field, "must not depend on t (plant (7) is autonomous; put time-varying terms in `disturbance`)");
    }
  }

  const int r = parameter_count(cfg);
  if (cfg.theta.size() != r)
    fail("theta", "expected " + std::to_string(r) + " values (" +
                      (impl->qbot ? std::string("the damping coefficient of model \"qbot\"")
                                  : std::string("one per phi expression")) +
                      "), got " + std::to_string(cfg.theta.size()));
  if (!all_finite(cfg.theta)) fail("theta", "expected finite values");

  impl->disturbance = CompiledTerm(cfg.disturbance.empty() ? "0" : cfg.disturbance, n, "disturbance");
  impl->has_disturbance = !(impl->disturbance.constant && impl->disturbance.value == 0.0);

  if (cfg.integrator != "rk4" && cfg.integrator != "dopri5")
    fail("integrator", "expected \"rk4\" or \"dopri5\", got \"" + cfg.integrator + "\"");
  if (cfg.substeps < 1) fail("substeps", "expected an integer >= 1, got " + std::to_string(cfg.substeps));
  if (!(cfg.abs_tol > 0.0) || !std::isfinite(cfg.abs_tol))
    fail("abs_tol", "expected a finite value > 0, got " + num(cfg.abs_tol));
  if (!(cfg.rel_tol >= 0.0) || !std::isfinite(cfg.rel_tol))
    fail("rel_tol", "expected a finite value >= 0, got " + num(cfg.rel_tol));
  return impl;
}

}  // namespace

void validate(const PlantConfig& cfg) { (void)compile(cfg); }

Plant::Plant(const PlantConfig& cfg) : cfg_(cfg), n_(cfg.order), impl_(compile(cfg)) {
  if (impl_->qbot)
    model_ = make_model_preset(impl_->abs_damping ? "qbot-abs" : "qbot", 2);
  else
    model_ = make_model(cfg_.psi.empty() ? "0" : cfg_.psi, cfg_.phi, n_);
  reset();
}

Plant::Plant(const Plant& other) : Plant(other.cfg_) {
  x_ = other.x_;
  t_ = other.t_;
}

Plant& Plant::operator=(const Plant& other) {
  if (this != &other) {
    Plant copy(other);
    *this = std::move(copy);
  }
  return *this;
}

Plant::Plant(Plant&&) noexcept = default;
Plant& Plant::operator=(Plant&&) noexcept = default;
Plant::~Plant() = default;

void Plant::reset() {
  x_ = cfg_.x0;
  t_ = 0.0;
}

void Plant::set_state(const Eigen::VectorXd& x, double t) {
  if (x.size() != n_) fail("x", "expected " + std::to_string(n_) + " values (order), got " + std::to_string(x.size()));
  if (!x.allFinite() || !std::isfinite(t)) fail("x", "expected a finite state and time");
  x_ = x;
  t_ = t;
}

void Plant::rhs(const Eigen::VectorXd& x, Eigen::VectorXd& dxdt, double u, double t) const {
  ++rhs_evals_;
  dxdt.resize(n_);  // no-op once sized
  for (int i = 0; i + 1 < n_; ++i) dxdt[i] = x[i + 1];
  double f = u;
  const detail::PlantImpl& m = *impl_;
  if (m.qbot) {
    const double v = x[1];
    f -= cfg_.theta[0] * (m.abs_damping ? v * std::abs(v) : v * v);
  } else {
    f += m.psi(x, t);
    for (std::size_t k = 0; k < m.phi.size(); ++k) f += cfg_.theta[static_cast<Eigen::Index>(k)] * m.phi[k](x, t);
  }
  if (m.has_disturbance) f += m.disturbance(x, t);
  dxdt[n_ - 1] = f;
}

Eigen::VectorXd Plant::derivative(const Eigen::VectorXd& x, double u, double t) const {
  if (x.size() != n_) fail("x", "expected " + std::to_string(n_) + " values (order), got " + std::to_string(x.size()));
  Eigen::VectorXd dxdt(n_);
  rhs(x, dxdt, u, t);
  return dxdt;
}

void Plant::advance(double u, double T) {
  if (!std::isfinite(u)) fail("u", "expected a finite input, got " + num(u));
  if (!std::isfinite(T) || T < 0.0) fail("T", "expected a finite period >= 0, got " + num(T));
  if (T == 0.0) return;
  const auto sys = [this, u](const State& x, State& dxdt, double t) { rhs(x, dxdt, u, t); };
  const double t0 = t_;
  if (cfg_.integrator == "rk4") {
    const double h = T / cfg_.substeps;
    for (int k = 0; k < cfg_.substeps; ++k) impl_->rk4.do_step(sys, x_, t0 + k * h, h);
  } else {
    // A fresh controlled stepper per interval: dopri5 is FSAL and would otherwise reuse the derivative of the
    // previous interval, computed with the previous (held) input.
    auto stepper = ode::make_controlled(cfg_.abs_tol, cfg_.rel_tol, Dopri5());
    ode::integrate_adaptive(stepper, sys, x_, t0, t0 + T, T / cfg_.substeps);
  }
  t_ = t0 + T;
  if (!x_.allFinite()) {
    std::ostringstream os;
    os << "state became non-finite while integrating over [" << num(t0) << ", " << num(t_) << "] with u = " << num(u);
    throw std::runtime_error(os.str());
  }
}

Eigen::Vector3d Plant::pose() const {
  // (63) with omega = 0, heading(0) = 0: heading stays 0, y' = v sin(0) = 0, x' = v cos(0) = v = x2, so the
  // position along the x axis is x1 itself (x1' = x2 by (64)).
  return Eigen::Vector3d(x_[0], 0.0, 0.0);
}

}  // namespace ncs
