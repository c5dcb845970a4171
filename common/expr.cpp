#include "common/expr.hpp"

#include <muParser.h>

#include <algorithm>
#include <cassert>
#include <cctype>
#include <cmath>
#include <sstream>
#include <utility>

namespace ncs {
namespace {

mu::value_type fn_sat(mu::value_type y) { return y > 1.0 ? 1.0 : (y < -1.0 ? -1.0 : y); }
mu::value_type fn_clip(mu::value_type y, mu::value_type lo, mu::value_type hi) {
  return y < lo ? lo : (y > hi ? hi : y);
}
mu::value_type fn_sq(mu::value_type y) { return y * y; }
mu::value_type fn_heaviside(mu::value_type y) { return y > 0.0 ? 1.0 : 0.0; }
mu::value_type fn_atan2(mu::value_type y, mu::value_type x) { return std::atan2(y, x); }

// Position of the first standalone identifier `t` in text, -1 if none.
int find_time_token(const std::string& text) {
  auto ident = [](char ch) { return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'; };
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == 't' && (i == 0 || !ident(text[i - 1])) && (i + 1 == text.size() || !ident(text[i + 1]))) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

std::string format_error(const std::string& what, const std::string& text, int pos, const std::string& msg) {
  std::ostringstream os;
  os << what << ": in expression '" << text << "' at position " << pos << ": " << msg;
  return os.str();
}

// The variables of an expression, as its errors list them: "x1..x3 and t", "x1 and t", "t only", "d".
std::string variables_hint(const std::vector<std::string>& names, int n, bool with_time) {
  if (!with_time) {
    std::string s;
    for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + names[i];
    return s.empty() ? "none" : s;
  }
  if (n >= 2) return "x1..x" + std::to_string(n) + " and t";
  if (n == 1) return "x1 and t";
  return "t only";
}

// Turn a muparser error into ours, with a hint for the most common mistake (a variable that is not defined).
ExpressionError translate(const mu::ParserError& e, const std::string& what, const std::string& text,
                          const std::string& variables) {
  std::string msg = e.GetMsg();
  if (e.GetCode() == mu::ecUNASSIGNABLE_TOKEN)
    msg += " (unknown name '" + e.GetToken() + "'; variables are " + variables + ")";
  return ExpressionError(format_error(what, text, e.GetPos(), msg), text, e.GetPos());
}

}  // namespace

ExpressionError::ExpressionError(const std::string& msg, std::string text, int position)
    : std::invalid_argument(msg), text_(std::move(text)), position_(position) {}

Expression::Expression(const std::string& text, int n, const std::string& what) : text_(text), what_(what), n_(n) {
  if (n < 0) throw std::invalid_argument(what + ": expected n >= 0 state variables, got " + std::to_string(n));
  for (int k = 0; k < n; ++k) names_.push_back("x" + std::to_string(k + 1));
  compile(true);
}

Expression::Expression(const std::string& text, const std::vector<std::string>& names, const std::string& what)
    : text_(text), what_(what), n_(static_cast<int>(names.size())), names_(names) {
  compile(false);
}

void Expression::compile(bool with_time) {
  const std::string hint = variables_hint(names_, n_, with_time);
  buf_ = std::make_unique<double[]>(static_cast<std::size_t>(n_) + 1);
  for (int k = 0; k <= n_; ++k) buf_[k] = 0.0;
  parser_ = std::make_unique<mu::Parser>();
  try {
    for (int k = 0; k < n_; ++k) parser_->DefineVar(names_[static_cast<std::size_t>(k)], &buf_[k]);
    if (with_time) {
      parser_->DefineVar("t", &buf_[n_]);
      names_.push_back("t");
    }
    // muparser 2.3.3 defines _pi as 3.141592653589 (12 digits): redefine both constants at full precision.
    parser_->DefineConst("_pi", 3.14159265358979323846);
    parser_->DefineConst("_e", 2.71828182845904523536);
    parser_->DefineFun("sat", fn_sat);
    parser_->DefineFun("clip", fn_clip);
    parser_->DefineFun("sq", fn_sq);
    parser_->DefineFun("heaviside", fn_heaviside);
    parser_->DefineFun("atan2", fn_atan2);
    parser_->SetExpr(text_);
    // muparser parses lazily: force the full parse now so that bad text (including undefined names) fails here,
    // not in the hot path. Only then ask for the used variables (GetUsedVar accepts undefined names).
    parser_->Eval();
    const mu::varmap_type& used = parser_->GetUsedVar();
    for (const auto& kv : used) {
      if (with_time && kv.first == "t") {
        uses_time_ = true;
      } else {
        const auto at = std::find(names_.begin(), names_.end(), kv.first);
        used_states_.push_back(static_cast<int>(at - names_.begin()) + 1);
      }
    }
    std::sort(used_states_.begin(), used_states_.end());
    parser_->Eval();  // leave the parser in its evaluated (bytecode) state
  } catch (const mu::ParserError& e) {
    throw translate(e, what_, text_, hint);
  }
}

Expression::~Expression() = default;
Expression::Expression(Expression&&) noexcept = default;
Expression& Expression::operator=(Expression&&) noexcept = default;

double Expression::operator()(const Eigen::Ref<const Eigen::VectorXd>& x, double t) const {
  assert(x.size() == n_);
  for (int k = 0; k < n_; ++k) buf_[k] = x[k];
  buf_[n_] = t;
  try {
    return parser_->Eval();
  } catch (const mu::ParserError& e) {
    throw translate(e, what_, text_, "");
  }
}

double Expression::eval_checked(const Eigen::Ref<const Eigen::VectorXd>& x, double t) const {
  if (x.size() != n_) {
    throw std::invalid_argument(what_ + ": expression '" + text_ + "' expects a state of size " + std::to_string(n_) +
                                ", got " + std::to_string(x.size()));
  }
  return (*this)(x, t);
}

ModelFunctions make_model(const std::string& psi, const std::vector<std::string>& phi, int n) {
  if (n < 1) throw std::invalid_argument("model.n: expected plant order n >= 1, got " + std::to_string(n));
  auto check_autonomous = [](const Expression& e, const std::string& what) {
    if (e.uses_time()) {
      const int pos = find_time_token(e.text());
      throw ExpressionError(
          format_error(what, e.text(), pos, "the plant (7) is autonomous: psi and phi may use x1..xn only, not t"),
          e.text(), pos);
    }
  };
  auto psi_expr = std::make_shared<Expression>(psi, n, "model.psi");
  check_autonomous(*psi_expr, "model.psi");
  auto phi_expr = std::make_shared<std::vector<Expression>>();
  phi_expr->reserve(phi.size());
  for (std::size_t j = 0; j < phi.size(); ++j) {
    const std::string what = "model.phi[" + std::to_string(j) + "]";
    phi_expr->emplace_back(phi[j], n, what);
    check_autonomous(phi_expr->back(), what);
  }

  ModelFunctions m;
  m.n = n;
  m.r = static_cast<int>(phi.size());
  m.psi_text = psi;
  m.phi_text = phi;
  m.psi = [psi_expr](const Eigen::VectorXd& x) { return (*psi_expr)(x); };
  m.phi = [phi_expr](const Eigen::VectorXd& x) {
    Eigen::VectorXd out(static_cast<Eigen::Index>(phi_expr->size()));
    for (std::size_t j = 0; j < phi_expr->size(); ++j) out[static_cast<Eigen::Index>(j)] = (*phi_expr)[j](x);
    return out;
  };
  return m;
}

const std::vector<std::string>& model_preset_names() {
  static const std::vector<std::string> names{"qbot", "qbot-abs", "linear", "pendulum", "integrator"};
  return names;
}

ModelFunctions make_model_preset(const std::string& name, int n) {
  auto require_n = [&](int expected) {
    if (n != expected) {
      throw std::invalid_argument("model preset '" + name + "': expected plant order n = " + std::to_string(expected) +
                                  ", got " + std::to_string(n));
    }
  };
  if (name == "qbot") {
    require_n(2);
    return make_model("0", {"-x2^2"}, n);  // (65): x2' = -theta x2^2 + u
  }
  if (name == "qbot-abs") {
    require_n(2);
    return make_model("0", {"-x2*abs(x2)"}, n);
  }
  if (name == "pendulum") {
    require_n(2);
    return make_model("0", {"-sin(x1)", "-x2"}, n);
  }
  if (name == "linear" || name == "integrator") {
    if (n < 1) {
      throw std::invalid_argument("model preset '" + name + "': expected plant order n >= 1, got " + std::to_string(n));
    }
    std::vector<std::string> phi;
    if (name == "linear") {
      for (int k = 1; k <= n; ++k) phi.push_back("x" + std::to_string(k));
    }
    return make_model("0", phi, n);
  }
  std::string valid;
  for (const auto& s : model_preset_names()) valid += (valid.empty() ? "" : ", ") + s;
  throw std::invalid_argument("model preset: unknown name '" + name + "', expected one of: " + valid);
}

}  // namespace ncs
