#include "tests/eigen_test_util.hpp"
#include "common/expr.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>

using ncs::Expression;
using ncs::ExpressionError;
using ::testing::HasSubstr;

namespace {

using ncs::testing::vec;

}  // namespace

TEST(Expression, EvaluatesStateAndTime) {
  Expression e("-x2^2 + 3*x1 - t", 2);
  EXPECT_DOUBLE_EQ(e(vec({1.0, 2.0}), 0.5), -4.0 + 3.0 - 0.5);
  EXPECT_DOUBLE_EQ(e(vec({-1.0, 0.5})), -0.25 - 3.0);
  EXPECT_TRUE(e.uses_time());
  EXPECT_EQ(e.used_states(), (std::vector<int>{1, 2}));
  EXPECT_EQ(e.text(), "-x2^2 + 3*x1 - t");
}

TEST(Expression, RepeatedEvaluationUsesCurrentValues) {
  Expression e("x1*cos(x3)", 3);
  for (int k = 0; k < 100; ++k) {
    const double a = 0.1 * k;
    EXPECT_NEAR(e(vec({a, 7.0, a})), a * std::cos(a), 1e-14) << "k = " << k;
  }
}

TEST(Expression, BuiltinAndExtraFunctions) {
  const Eigen::VectorXd x = vec({-2.5, 0.3});
  EXPECT_DOUBLE_EQ(Expression("abs(x1)", 2)(x), 2.5);
  EXPECT_DOUBLE_EQ(Expression("sign(x1)", 2)(x), -1.0);
  EXPECT_DOUBLE_EQ(Expression("sign(0*x1)", 2)(x), 0.0);
  EXPECT_DOUBLE_EQ(Expression("sat(x1)", 2)(x), -1.0);
  EXPECT_DOUBLE_EQ(Expression("sat(x2)", 2)(x), 0.3);
  EXPECT_DOUBLE_EQ(Expression("sat(-x1)", 2)(x), 1.0);
  EXPECT_DOUBLE_EQ(Expression("clip(x1, -2, 2)", 2)(x), -2.0);
  EXPECT_DOUBLE_EQ(Expression("clip(x2, -2, 0.1)", 2)(x), 0.1);
  EXPECT_DOUBLE_EQ(Expression("sq(x1)", 2)(x), 6.25);
  EXPECT_DOUBLE_EQ(Expression("heaviside(x1) + 2*heaviside(x2)", 2)(x), 2.0);
  EXPECT_DOUBLE_EQ(Expression("atan2(x2, x1)", 2)(x), std::atan2(0.3, -2.5));
  EXPECT_DOUBLE_EQ(Expression("min(x1, x2, 1)", 2)(x), -2.5);
  EXPECT_DOUBLE_EQ(Expression("x1 < 0 ? 10 : 20", 2)(x), 10.0);
  EXPECT_DOUBLE_EQ(Expression("exp(0*x1) + sqrt(4)", 2)(x), 3.0);
  EXPECT_DOUBLE_EQ(Expression("_pi", 2)(x), M_PI);  // full precision (muparser 2.3.3 has 12 digits)
  EXPECT_DOUBLE_EQ(Expression("_e", 2)(x), std::exp(1.0));
}

TEST(Expression, ConstantExpression) {
  Expression e("0", 2);
  EXPECT_DOUBLE_EQ(e(vec({5.0, 6.0})), 0.0);
  EXPECT_FALSE(e.uses_time());
  EXPECT_TRUE(e.used_states().empty());
}

TEST(Expression, UnknownVariableRejected) {
  try {
    Expression e("x1 + x3", 2, "model.psi");
    FAIL() << "x3 accepted with n = 2";
  } catch (const ExpressionError& err) {
    const std::string msg = err.what();
    EXPECT_THAT(msg, HasSubstr("model.psi"));
    EXPECT_THAT(msg, HasSubstr("'x1 + x3'"));
    EXPECT_THAT(msg, HasSubstr("x3"));
    EXPECT_THAT(msg, HasSubstr("x1..x2"));
    EXPECT_EQ(err.position(), 5);
    EXPECT_THAT(msg, HasSubstr("at position 5"));
    EXPECT_EQ(err.text(), "x1 + x3");
  }
  EXPECT_NO_THROW(Expression("x1 + x3", 3));
  EXPECT_THROW(Expression("x0", 2), ExpressionError);
  EXPECT_THROW(Expression("y", 2), ExpressionError);
}

TEST(Expression, SyntaxErrorHasTextAndPosition) {
  try {
    Expression e("x1 * (x2 + ", 2);
    FAIL() << "syntax error accepted";
  } catch (const ExpressionError& err) {
    const std::string msg = err.what();
    EXPECT_THAT(msg, HasSubstr("expression: in expression 'x1 * (x2 + ' at position "));
    EXPECT_GE(err.position(), 0);
    EXPECT_THAT(msg, HasSubstr("at position " + std::to_string(err.position()) + ": "));
  }
  EXPECT_THROW(Expression("x1 +* x2", 2), ExpressionError);
  EXPECT_THROW(Expression("sin(x1", 2), ExpressionError);
  EXPECT_THROW(Expression("", 2), ExpressionError);
  EXPECT_THROW(Expression("sat(x1, x2)", 2), ExpressionError);
  // ExpressionError is an invalid_argument, as every configuration error.
  EXPECT_THROW(Expression("x1 +", 2), std::invalid_argument);
}

TEST(Expression, CheckedVariantRejectsWrongSize) {
  Expression e("x1 + x2", 2);
  EXPECT_DOUBLE_EQ(e.eval_checked(vec({1.0, 2.0})), 3.0);
  try {
    e.eval_checked(vec({1.0, 2.0, 3.0}));
    FAIL();
  } catch (const std::invalid_argument& err) {
    EXPECT_THAT(err.what(), HasSubstr("size 2, got 3"));
  }
}

TEST(Expression, MoveKeepsBindings) {
  Expression a("10*x1 + x2", 2);
  Expression b = std::move(a);
  EXPECT_DOUBLE_EQ(b(vec({1.0, 2.0})), 12.0);
  Expression c("0", 2);
  c = std::move(b);
  EXPECT_DOUBLE_EQ(c(vec({2.0, 1.0})), 21.0);
  auto p = std::make_unique<Expression>(std::move(c));
  EXPECT_DOUBLE_EQ((*p)(vec({0.0, -1.0})), -1.0);
}

TEST(Expression, AcceptsEigenSegments) {
  Expression e("x1 - x2", 2);
  Eigen::VectorXd big = vec({5.0, 3.0, 1.0, 0.5});
  EXPECT_DOUBLE_EQ(e(big.segment(1, 2)), 2.0);
}

TEST(ModelFunctions, FromExpressions) {
  auto m = ncs::make_model("-x1 + 0.5*sin(x2)", {"x1", "x3*cos(x1)"}, 3);
  EXPECT_EQ(m.n, 3);
  EXPECT_EQ(m.r, 2);
  EXPECT_EQ(m.psi_text, "-x1 + 0.5*sin(x2)");
  ASSERT_EQ(m.phi_text.size(), 2u);
  EXPECT_EQ(m.phi_text[1], "x3*cos(x1)");
  const Eigen::VectorXd x = vec({0.4, -1.2, 2.0});
  EXPECT_NEAR(m.psi(x), -0.4 + 0.5 * std::sin(-1.2), 1e-15);
  const Eigen::VectorXd phi = m.phi(x);
  ASSERT_EQ(phi.size(), 2);
  EXPECT_DOUBLE_EQ(phi[0], 0.4);
  EXPECT_NEAR(phi[1], 2.0 * std::cos(0.4), 1e-15);
  // copies share the compiled expressions and stay valid after the original is gone
  ncs::ModelFunctions copy;
  {
    auto tmp = ncs::make_model("x1", {"x2"}, 2);
    copy = tmp;
  }
  EXPECT_DOUBLE_EQ(copy.psi(vec({3.0, 4.0})), 3.0);
  EXPECT_DOUBLE_EQ(copy.phi(vec({3.0, 4.0}))[0], 4.0);
}

TEST(ModelFunctions, ErrorsNameTheComponent) {
  try {
    ncs::make_model("0", {"x1", "x2 + x3"}, 2);
    FAIL();
  } catch (const ExpressionError& err) {
    EXPECT_THAT(err.what(), HasSubstr("model.phi[1]"));
    EXPECT_THAT(err.what(), HasSubstr("'x2 + x3'"));
    EXPECT_EQ(err.position(), 5);
  }
  try {
    ncs::make_model("sin(t) + x1", {}, 2);
    FAIL() << "time accepted in an autonomous model";
  } catch (const ExpressionError& err) {
    EXPECT_THAT(err.what(), HasSubstr("model.psi"));
    EXPECT_THAT(err.what(), HasSubstr("autonomous"));
    EXPECT_EQ(err.position(), 4);
  }
  EXPECT_THROW(ncs::make_model("0", {"x1"}, 0), std::invalid_argument);
}

TEST(ModelFunctions, Presets) {
  const Eigen::VectorXd x = vec({0.7, -0.5});
  auto q = ncs::make_model_preset("qbot", 2);
  EXPECT_EQ(q.n, 2);
  EXPECT_EQ(q.r, 1);
  EXPECT_DOUBLE_EQ(q.psi(x), 0.0);
  EXPECT_DOUBLE_EQ(q.phi(x)[0], -0.25);  // (65): -x2^2
  EXPECT_EQ(q.phi_text[0], "-x2^2");

  auto qa = ncs::make_model_preset("qbot-abs", 2);
  EXPECT_DOUBLE_EQ(qa.phi(x)[0], 0.25);  // -x2|x2|, odd

  auto lin = ncs::make_model_preset("linear", 3);
  EXPECT_EQ(lin.r, 3);
  const Eigen::VectorXd x3 = vec({1.0, 2.0, 3.0});
  EXPECT_TRUE(lin.phi(x3).isApprox(x3));

  auto pend = ncs::make_model_preset("pendulum", 2);
  EXPECT_EQ(pend.r, 2);
  EXPECT_NEAR(pend.phi(x)[0], -std::sin(0.7), 1e-15);
  EXPECT_DOUBLE_EQ(pend.phi(x)[1], 0.5);

  auto integ = ncs::make_model_preset("integrator", 4);
  EXPECT_EQ(integ.r, 0);
  EXPECT_EQ(integ.phi(vec({1, 2, 3, 4})).size(), 0);

  EXPECT_EQ(ncs::model_preset_names().size(), 5u);
}

TEST(ModelFunctions, PresetErrors) {
  try {
    ncs::make_model_preset("qbott", 2);
    FAIL();
  } catch (const std::invalid_argument& err) {
    const std::string msg = err.what();
    EXPECT_THAT(msg, HasSubstr("'qbott'"));
    for (const auto& name : ncs::model_preset_names()) EXPECT_THAT(msg, HasSubstr(name));
  }
  try {
    ncs::make_model_preset("qbot", 3);
    FAIL();
  } catch (const std::invalid_argument& err) {
    EXPECT_THAT(err.what(), HasSubstr("n = 2, got 3"));
  }
}
