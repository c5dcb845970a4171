// Known functions psi(x), phi(x) of plant (7) given as text expressions (muparser).
#pragma once

#include <Eigen/Dense>

#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace mu {
class Parser;
}

namespace ncs {

// Bad expression text. what() = "<what>: in expression '<text>' at position <pos>: <muparser message>".
class ExpressionError : public std::invalid_argument {
 public:
  ExpressionError(const std::string& msg, std::string text, int position);
  const std::string& text() const { return text_; }
  int position() const { return position_; }  // 0-based character offset in text(), -1 if unknown

 private:
  std::string text_;
  int position_;
};

// A compiled scalar expression of the state x1..xn and the time t.
//
// Language: muparser (operators + - * / ^, comparisons, && ||, ternary `c ? a : b`, constants _pi _e at
// full precision) with its built-ins sin cos tan asin acos atan sinh cosh tanh asinh acosh atanh log2 log10 ln exp sqrt
// sign rint abs (log = ln, natural), variadic min max sum avg, plus:
//   sat(y)          clip y to [-1, 1]
//   clip(y, lo, hi) clip y to [lo, hi]
//   sq(y)           y^2
//   heaviside(y)    1 for y > 0, 0 otherwise
//   atan2(y, x)     as std::atan2
// Variables: x1 .. xn (1-based, as in the paper) and t. Any other name is rejected at construction.
//
// Not thread-safe (muparser binds variable addresses; evaluation writes a member buffer): one Expression per
// thread. Movable, not copyable.
class Expression {
 public:
  // `what` names the expression in error messages (e.g. "model.psi"). Throws ExpressionError.
  Expression(const std::string& text, int n, const std::string& what = "expression");
  // An expression of the named variables (e.g. {"d"}: a path loss of the distance), in that
  // order in x; no t (uses_time() false), used_states() 1-based positions in `names`.
  Expression(const std::string& text, const std::vector<std::string>& names, const std::string& what);
  ~Expression();
  Expression(Expression&&) noexcept;
  Expression& operator=(Expression&&) noexcept;
  Expression(const Expression&) = delete;
  Expression& operator=(const Expression&) = delete;

  // Hot path: x.size() must equal n() (assert only). No allocation.
  double operator()(const Eigen::Ref<const Eigen::VectorXd>& x, double t = 0.0) const;
  // Checked variant: throws std::invalid_argument if x.size() != n().
  double eval_checked(const Eigen::Ref<const Eigen::VectorXd>& x, double t = 0.0) const;

  const std::string& text() const { return text_; }
  int n() const { return n_; }
  bool uses_time() const { return uses_time_; }                         // does the text reference t?
  const std::vector<int>& used_states() const { return used_states_; }  // sorted 1-based indices k of used x_k

 private:
  std::string text_;
  std::string what_;
  int n_{0};
  bool uses_time_{false};
  std::vector<int> used_states_;
  std::unique_ptr<double[]> buf_;  // x1..xn, then t (stable address bound into the parser)
  std::unique_ptr<mu::Parser> parser_;
  std::vector<std::string> names_;  // the variables in buf_ order (t last when time is defined)

  void compile(bool with_time);
};

// The known functions of plant (7): psi: R^n -> R, phi: R^n -> R^r.
// Copies share the underlying compiled expressions, so a ModelFunctions (and its copies) must be used from one
// thread at a time; build another with make_model(psi_text, phi_text, n) for another thread.
struct ModelFunctions {
  int n{0};
  int r{0};
  std::function<double(const Eigen::VectorXd&)> psi;
  std::function<Eigen::VectorXd(const Eigen::VectorXd&)> phi;
  std::string psi_text;
  std::vector<std::string> phi_text;  // for reports
};

// Build psi and phi (r = phi.size(), r = 0 allowed: no unknown parameters) from expressions of x1..xn.
// The plant (7) is autonomous: expressions using t are rejected. Errors name "model.psi" / "model.phi[k]" (0-based).
// Throws ExpressionError on bad text and std::invalid_argument on n < 1.
ModelFunctions make_model(const std::string& psi, const std::vector<std::string>& phi, int n);

// Named presets (names are case-sensitive):
//   "qbot"      n = 2: psi = 0, phi = {-x2^2}          robot of Section V, (64)-(65): x2' = -theta x2^2 + u
//   "qbot-abs"  n = 2: psi = 0, phi = {-x2*abs(x2)}    odd damping variant (docs/paper/errata.md)
//   "linear"    n >= 1: psi = 0, phi = {x1, ..., xn}   x_n' = theta^T x + u (unknown linear plant)
//   "pendulum"  n = 2: psi = 0, phi = {-sin(x1), -x2}  x2' = -theta1 sin(x1) - theta2 x2 + u
//   "integrator" n >= 1: psi = 0, phi = {} (r = 0)     chain of integrators, nothing to adapt
// Throws std::invalid_argument on an unknown name (listing the valid ones) or an unsupported n.
ModelFunctions make_model_preset(const std::string& name, int n);
// The valid preset names, in the order above.
const std::vector<std::string>& model_preset_names();

}  // namespace ncs
