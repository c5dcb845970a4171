// Quantizers: sector bound (6), reference levels of Section V (docs/paper/errata.md), hysteresis table
// (docs/paper/quantizers.md), saturation, validation, symbol lengths.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "channel/quantizer.hpp"

namespace ncs {
namespace {

using ::testing::HasSubstr;

constexpr double kDelta = 0.06;  // Section V
constexpr double kYminState = 0.04;
constexpr double kYminInput = 0.08;

QuantizerConfig make(QuantizerKind kind, double delta = kDelta, double y_min = kYminState, double step = 0.0,
                     long max_level = 0, double max_magnitude = 0.0, bool latch = true) {
  QuantizerConfig c;
  c.kind = kind;
  c.delta = delta;
  c.y_min = y_min;
  c.step = step;
  c.max_level = max_level;
  c.max_magnitude = max_magnitude;
  c.latch = latch;
  return c;
}
QuantizerConfig log_cfg(double y_min = kYminState, long max_level = 0, double mm = 0.0) {
  return make(QuantizerKind::Logarithmic, kDelta, y_min, 0.0, max_level, mm);
}
QuantizerConfig hyst_cfg(bool latch = false, long max_level = 0, double mm = 0.0) {
  return make(QuantizerKind::Hysteresis, kDelta, kYminState, 0.0, max_level, mm, latch);
}
QuantizerConfig uni_cfg(double q = 0.01, long max_level = 0, double mm = 0.0) {
  return make(QuantizerKind::Uniform, 0.0, 0.0, q, max_level, mm);
}
QuantizerConfig uh_cfg(double d = 0.01, double mm = 0.0) {
  return make(QuantizerKind::UniformHysteresis, 0.0, 0.0, d, 0, mm);
}

// All unbounded kinds whose sector bound is tested, with a readable name.
std::vector<std::pair<std::string, QuantizerConfig>> all_kinds() {
  return {{"none", QuantizerConfig{}},
          {"logarithmic", log_cfg()},
          {"logarithmic(y_min=0.08)", log_cfg(kYminInput)},
          {"logarithmic(delta=0.5)", make(QuantizerKind::Logarithmic, 0.5, 1e-3)},
          {"hysteresis", hyst_cfg(false)},
          {"hysteresis(latch)", hyst_cfg(true)},
          {"hysteresis(delta=0.3)", make(QuantizerKind::Hysteresis, 0.3, 1e-2)},
          {"uniform", uni_cfg(0.01)},
          {"uniform(q=0.3)", uni_cfg(0.3)},
          {"uniform-hysteresis", uh_cfg(0.01)}};
}

bool is_log(const Quantizer& q) {
  return q.config().kind == QuantizerKind::Logarithmic || q.config().kind == QuantizerKind::Hysteresis;
}

// |Q(y) - y| <= delta|y| + Delta (6), with a relative tolerance of 1e-12. For the uniform kinds the tolerance is
// also relative to |y|: the midpoint between two representable multiples of q is itself only known to an ulp of y.
::testing::AssertionResult in_sector(const Quantizer& q, double y, const QuantizedValue& v) {
  const double bound = q.sector_delta() * std::fabs(y) + q.sector_Delta();
  const double tol = 1e-12 * (bound + (is_log(q) ? 0.0 : std::fabs(y)));
  const double err = std::fabs(v.value - y);
  if (err <= bound + tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << std::setprecision(17) << to_string(q.config().kind) << ": y=" << y
                                       << " Q=" << v.value << " |Q-y|=" << err << " > bound " << bound;
}

// Feeds a sequence through a fresh quantizer and checks (6) at every sample; returns the number of samples.
std::size_t check_sequence(const QuantizerConfig& c, const std::vector<double>& ys, const std::string& what) {
  Quantizer q(c);
  std::size_t bad = 0;
  for (double y : ys) {
    const QuantizedValue v = q(y);
    const auto r = in_sector(q, y, v);
    if (!r && ++bad <= 5) ADD_FAILURE() << what << ": " << r.message();
    EXPECT_FALSE(v.saturated) << what;
  }
  EXPECT_EQ(bad, 0U) << what;
  return ys.size();
}

std::vector<double> random_log_uniform(std::size_t n, std::uint64_t seed) {  // |y| log-uniform in 1e-6..1e6, +-
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> e(-6.0, 6.0);
  std::bernoulli_distribution neg(0.5);
  std::vector<double> ys(n);
  for (auto& y : ys) y = (neg(g) ? -1.0 : 1.0) * std::pow(10.0, e(g));
  return ys;
}

std::vector<double> sweep(double from, double to, std::size_t n) {
  std::vector<double> ys(n);
  for (std::size_t k = 0; k < n; ++k) ys[k] = from + (to - from) * static_cast<double>(k) / static_cast<double>(n - 1);
  return ys;
}

std::vector<double> random_walk(std::size_t n, std::uint64_t seed) {
  // Additive steps of log-uniform size (1e-7..1e-2) plus a slow multiplicative drift to visit many magnitudes.
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> e(-7.0, -2.0);
  std::normal_distribution<double> drift(0.0, 0.02);
  std::bernoulli_distribution up(0.5);
  std::vector<double> ys(n);
  double y = 0.0;
  for (auto& v : ys) {
    y = y * std::exp(drift(g)) + (up(g) ? 1.0 : -1.0) * std::pow(10.0, e(g));
    if (std::fabs(y) > 1e5) y *= 0.5;
    v = y;
  }
  return ys;
}

// Band edges y_i/(1+-delta), levels, hysteresis grid points and their floating-point neighbours, both signs.
std::vector<double> edge_points(double delta, double y_min, long levels) {
  const double rho = (1 - delta) / (1 + delta);
  std::vector<double> base;
  for (long i = 1; i <= levels; ++i) {
    const double yi = y_min * std::pow(rho, static_cast<double>(1 - i));
    for (double x : {yi / (1 + delta), yi / (1 - delta), yi, yi * (1 + delta), yi * (1 + delta) / (1 - delta)}) {
      base.push_back(x);
      double lo = x, hi = x;
      for (int k = 0; k < 3; ++k) {
        lo = std::nextafter(lo, 0.0);
        hi = std::nextafter(hi, HUGE_VAL);
        base.push_back(lo);
        base.push_back(hi);
      }
    }
  }
  std::vector<double> out;
  for (double x : base) {
    out.push_back(x);
    out.push_back(-x);
  }
  return out;
}

std::vector<double> near_zero() {
  const double dmin = std::numeric_limits<double>::denorm_min();
  std::vector<double> v{0.0, -0.0, dmin, -dmin, 1e-300, -1e-300, 1e-12, -1e-12, 1e-9, -1e-9};
  return v;
}

// --------------------------------------------------------------------------------------------------------------
TEST(QuantizerParse, NamesRoundTripAndUnknownNameListsAccepted) {
  for (auto k : {QuantizerKind::None, QuantizerKind::Logarithmic, QuantizerKind::Hysteresis, QuantizerKind::Uniform,
                 QuantizerKind::UniformHysteresis})
    EXPECT_EQ(parse_quantizer_kind(to_string(k)), k);
  EXPECT_EQ(to_string(QuantizerKind::UniformHysteresis), "uniform-hysteresis");
  try {
    parse_quantizer_kind("log");
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    for (const char* name : {"none", "logarithmic", "hysteresis", "uniform", "uniform-hysteresis", "\"log\""})
      EXPECT_THAT(m, HasSubstr(name));
  }
}

TEST(QuantizerValidate, MessagesNameTheField) {
  auto message = [](const QuantizerConfig& c) -> std::string {
    try {
      validate(c);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "(no exception)";
  };
  EXPECT_EQ(message(make(QuantizerKind::Logarithmic, 1.5)), "delta: expected 0 < delta < 1, got 1.5");
  EXPECT_THAT(message(make(QuantizerKind::Hysteresis, 0.0)), HasSubstr("delta:"));
  EXPECT_THAT(message(make(QuantizerKind::Logarithmic, std::nan(""))), HasSubstr("delta:"));
  EXPECT_THAT(message(make(QuantizerKind::Logarithmic, 0.1, 0.0)), HasSubstr("y_min: expected"));
  EXPECT_THAT(message(make(QuantizerKind::Hysteresis, 0.1, -1.0)), HasSubstr("y_min: expected"));
  EXPECT_THAT(message(uni_cfg(0.0)), HasSubstr("step: expected"));
  EXPECT_THAT(message(uh_cfg(-0.1)), HasSubstr("step: expected"));
  EXPECT_THAT(message(log_cfg(kYminState, -1)), HasSubstr("max_level: expected"));
  EXPECT_THAT(message(log_cfg(kYminState, 0, -2.0)), HasSubstr("max_magnitude: expected"));
  EXPECT_THAT(message(log_cfg(kYminState, 0, 0.01)), HasSubstr("max_magnitude: expected 0 (unbounded) or >= y_min"));
  EXPECT_THAT(message(uni_cfg(0.1, 0, 0.05)), HasSubstr("max_magnitude: expected 0 (unbounded) or >= step"));
  QuantizerConfig none;
  none.max_level = 3;
  EXPECT_THAT(message(none), HasSubstr("max_level:"));
  EXPECT_THAT(message(make(QuantizerKind::UniformHysteresis, 0, 0, 0.1, 5)), HasSubstr("max_level:"));
  EXPECT_THAT(message(make(QuantizerKind::Logarithmic, 0.1, 0.1, 0, 0, 0, false)), HasSubstr("latch:"));
  EXPECT_THAT(message(make(QuantizerKind::Uniform, 0, 0, 0.1, 0, 0, false)), HasSubstr("latch:"));
  EXPECT_EQ(message(log_cfg()), "(no exception)");
  EXPECT_EQ(message(uni_cfg(0.0, 0, 0.0)).rfind("step", 0), 0U);
  // Irrelevant fields are ignored (a uniform quantizer does not need delta).
  EXPECT_EQ(message(make(QuantizerKind::Uniform, 7.0, -1.0, 0.1)), "(no exception)");
  EXPECT_THROW(Quantizer{make(QuantizerKind::Logarithmic, 1.5)}, std::invalid_argument);
}

TEST(QuantizerInput, NonFiniteInputs) {
  Quantizer none(QuantizerConfig{});
  EXPECT_TRUE(std::isnan(none(std::nan("")).value));
  Quantizer lg(log_cfg());
  EXPECT_THROW(lg(std::nan("")), std::invalid_argument);
  EXPECT_THROW(lg(HUGE_VAL), std::invalid_argument);  // unbounded range cannot represent inf
  Quantizer fin(log_cfg(kYminState, 15));
  const auto v = fin(-HUGE_VAL);
  EXPECT_TRUE(v.saturated);
  EXPECT_EQ(v.value, -fin.level_value(15));
  Quantizer uh(uh_cfg(0.1, 2.0));
  EXPECT_EQ(uh(HUGE_VAL).value, 2.0);
}

// --------------------------------------------------------------------------------------------------------------
TEST(QuantizerSectionV, ReferenceLevelsAndDeadZones) {
  Quantizer s(log_cfg(kYminState));
  Quantizer u(log_cfg(kYminInput));
  EXPECT_NEAR(s.rho(), 0.886792, 5e-7);
  const double ref_state[] = {0.04, 0.045106, 0.050865, 0.057358};
  const double ref_input[] = {0.08, 0.090213, 0.101729, 0.114716};
  for (long i = 1; i <= 4; ++i) {
    EXPECT_NEAR(s.level_value(i), ref_state[i - 1], 5e-7) << "state level " << i;
    EXPECT_NEAR(u.level_value(i), ref_input[i - 1], 5e-7) << "input level " << i;
  }
  // Dead zones |y| <= y_min/(1+delta): 0.037736 and 0.075472 (rounded).
  const double dz_s = kYminState / (1 + kDelta), dz_u = kYminInput / (1 + kDelta);
  EXPECT_NEAR(dz_s, 0.037736, 5e-7);
  EXPECT_NEAR(dz_u, 0.075472, 5e-7);
  for (double sign : {1.0, -1.0}) {
    EXPECT_EQ(s(sign * dz_s).value, 0.0);
    EXPECT_EQ(s(sign * std::nextafter(dz_s, 1.0)).value, sign * 0.04);
    EXPECT_EQ(u(sign * dz_u).value, 0.0);
    EXPECT_EQ(u(sign * std::nextafter(dz_u, 1.0)).value, sign * 0.08);
    EXPECT_EQ(s(sign * 0.0377).value, 0.0);
    EXPECT_EQ(s(sign * 0.0378).level, 1);
    EXPECT_EQ(s(sign * 0.0425).level, 1);  // 0.04/(1-0.06) = 0.042553 is the edge to level 2
    EXPECT_EQ(s(sign * 0.0426).level, 2);
    EXPECT_EQ(s(sign * 0.0426).sign, sign > 0 ? 1 : -1);
    EXPECT_NEAR(s(sign * 0.0430).value, sign * 0.045106, 5e-7);
    EXPECT_NEAR(u(sign * 0.1).value, sign * 0.101729, 5e-7);
  }
  EXPECT_DOUBLE_EQ(s.sector_delta(), 0.06);
  EXPECT_DOUBLE_EQ(s.sector_Delta(), 0.04);
}

TEST(QuantizerSector, ConstantsPerKind) {
  EXPECT_EQ(Quantizer(QuantizerConfig{}).sector_delta(), 0.0);
  EXPECT_EQ(Quantizer(QuantizerConfig{}).sector_Delta(), 0.0);
  EXPECT_EQ(Quantizer(hyst_cfg()).sector_delta(), kDelta);
  EXPECT_EQ(Quantizer(hyst_cfg()).sector_Delta(), kYminState);
  EXPECT_EQ(Quantizer(uni_cfg(0.2)).sector_delta(), 0.0);
  EXPECT_EQ(Quantizer(uni_cfg(0.2)).sector_Delta(), 0.1);
  EXPECT_EQ(Quantizer(uh_cfg(0.2)).sector_Delta(), 0.2);
}

// At least 10^6 inputs per kind: random, swept both ways, random walks, band edges, near zero.
TEST(QuantizerSector, BoundHoldsForEveryKind) {
  for (const auto& [name, cfg] : all_kinds()) {
    std::size_t n = 0;
    n += check_sequence(cfg, random_log_uniform(400000, 11), name + " random");
    n += check_sequence(cfg, sweep(-3.0, 3.0, 200000), name + " up-sweep");
    n += check_sequence(cfg, sweep(3.0, -3.0, 200000), name + " down-sweep");
    n += check_sequence(cfg, sweep(0.0, 1e4, 100000), name + " coarse up-sweep");
    n += check_sequence(cfg, random_walk(200000, 12), name + " random walk");
    const double d = cfg.delta > 0 ? cfg.delta : kDelta, ym = cfg.y_min > 0 ? cfg.y_min : kYminState;
    auto edges = edge_points(d, ym, 150);
    n += check_sequence(cfg, edges, name + " band edges");
    std::vector<double> rev(edges.rbegin(), edges.rend());
    n += check_sequence(cfg, rev, name + " band edges reversed");
    n += check_sequence(cfg, near_zero(), name + " near zero");
    EXPECT_GE(n, 1000000U) << name;
  }
}

// Every edge point approached from below and from above (for the hysteresis kinds this selects the band).
TEST(QuantizerSector, BandEdgesFromBothDirections) {
  for (const auto& [name, cfg] : all_kinds()) {
    Quantizer q(cfg);
    for (double x : edge_points(kDelta, kYminState, 200)) {
      for (double before : {x * (1 - 1e-9), x * (1 + 1e-9), std::nextafter(x, 0.0), std::nextafter(x, HUGE_VAL), -x}) {
        q.reset();
        q(before);
        const QuantizedValue v = q(x);
        EXPECT_TRUE(in_sector(q, x, v)) << name << " after " << before;
      }
    }
  }
}

TEST(QuantizerLogarithmic, LevelIndexSatisfiesBandInequalities) {
  for (double delta : {0.06, 0.2, 0.5, 0.9, 1e-3}) {
    Quantizer q(make(QuantizerKind::Logarithmic, delta, 0.04));
    std::vector<double> ys = random_log_uniform(50000, 5);
    for (double y : {1e-1, 1.0, 1e50, 1e200, 1e300}) ys.push_back(y);
    for (double y : edge_points(delta, 0.04, 60)) ys.push_back(y);
    for (double y : ys) {
      const QuantizedValue v = q(y);
      const double a = std::fabs(y);
      if (a <= 0.04 / (1 + delta)) {
        EXPECT_EQ(v.level, 0);
        EXPECT_EQ(v.value, 0.0);
        continue;
      }
      ASSERT_GE(v.level, 1);
      const double yi = q.level_value(v.level);
      // y_i/(1+delta) < |y| <= y_i/(1-delta); the lower edge is computed as y_{i-1}/(1-delta), a few ulp apart.
      EXPECT_LE(a, yi / (1 - delta)) << "y=" << y << " delta=" << delta;
      EXPECT_GT(a, yi / (1 + delta) * (1 - 1e-14)) << "y=" << y << " delta=" << delta;
      if (v.level > 1) {
        EXPECT_GT(a, q.level_value(v.level - 1) / (1 - delta)) << "y=" << y;
      }
      EXPECT_EQ(v.value, (y > 0 ? 1 : -1) * yi);
    }
  }
}

TEST(QuantizerStatic, OutputsAreOdd) {
  for (const auto& cfg : {log_cfg(), log_cfg(kYminInput, 15), uni_cfg(0.01), uni_cfg(0.1, 20)}) {
    Quantizer q(cfg);
    auto ys = random_log_uniform(100000, 21);
    for (double y : edge_points(kDelta, kYminState, 60)) ys.push_back(y);
    for (double k = -50; k <= 50; k += 0.5) ys.push_back(k * cfg.step);  // uniform ties at (k+1/2)q
    for (double y : ys) {
      const QuantizedValue p = q(y), m = q(-y);
      ASSERT_EQ(m.value, -p.value) << to_string(cfg.kind) << " y=" << y;
      EXPECT_EQ(m.sign, -p.sign);
      EXPECT_EQ(m.saturated, p.saturated);
      EXPECT_EQ(m.level, cfg.kind == QuantizerKind::Uniform ? -p.level : p.level);
    }
  }
}

TEST(QuantizerUniform, CodesAndValues) {
  Quantizer q(uni_cfg(0.25));
  EXPECT_EQ(q(0.0).level, 0);
  EXPECT_EQ(q(0.12).value, 0.0);
  EXPECT_EQ(q(0.13).value, 0.25);
  EXPECT_EQ(q(0.13).level, 1);
  EXPECT_EQ(q(-1.1).level, -4);
  EXPECT_EQ(q(-1.1).value, -1.0);
  EXPECT_EQ(q(-1.1).sign, -1);
  EXPECT_EQ(q(0.375).level, 2);  // ties away from zero
}

// --------------------------------------------------------------------------------------------------------------
// The hysteresis table of docs/paper/quantizers.md, point by point. Grid G_0 = y_min/(1+d), G_{2i-1} = y_i, G_{2i} =
// y_i/(1-d); y increasing on (G_m, G_{m+1}] gives a_m, decreasing gives a_{m+1}; a_0 = 0, a_{2i-1} = y_i, a_{2i} =
// y_i(1+d).
TEST(QuantizerHysteresis, FollowsTheTableOfQuantizersMd) {
  const double d = kDelta, ym = kYminState, rho = (1 - d) / (1 + d);
  auto y = [&](long i) { return ym * std::pow(rho, static_cast<double>(1 - i)); };
  struct Row {
    double lo, hi, inc, dec;  // interval (lo, hi], expected output increasing / decreasing
  };
  std::vector<Row> rows{{ym / (1 + d), y(1), 0.0, y(1)}};
  for (long i = 1; i <= 6; ++i) {
    rows.push_back({y(i), y(i) / (1 - d), y(i), y(i) * (1 + d)});          // y_i < |y| <= y_i/(1-d)
    rows.push_back({y(i) / (1 - d), y(i + 1), y(i) * (1 + d), y(i + 1)});  // up to y_i(1+d)/(1-d) = y_{i+1}
  }
  Quantizer q(hyst_cfg(false));
  for (const Row& r : rows) {
    for (double t : {0.5, 0.01, 0.99, 1.0}) {
      const double x = t == 1.0 ? r.hi : r.lo + t * (r.hi - r.lo);  // t = 1: exactly the closed end
      q.reset();
      q(x * 0.9999);
      EXPECT_NEAR(q(x).value, r.inc, 1e-12) << "increasing to " << x;
      q.reset();
      q(x * 1.0001);
      EXPECT_NEAR(q(x).value, r.dec, 1e-12) << "decreasing to " << x;
      // Negative y: sgn(y') is the sign of the change of y itself (literal reading): y increasing towards zero.
      q.reset();
      q(-x * 1.0001);
      EXPECT_NEAR(q(-x).value, -r.inc, 1e-12) << "increasing to " << -x;
    }
  }
  // Zero: decreasing below y_min/(1+d) gives 0; increasing in [y_min/(1+d), y_min] gives 0.
  q.reset();
  q(0.03);
  EXPECT_EQ(q(0.02).value, 0.0);
  EXPECT_EQ(q(ym / (1 + d)).value, 0.0);  // increasing, at the closed end
  EXPECT_EQ(q(0.039).value, 0.0);
  EXPECT_EQ(q(0.04).value, 0.0);
  EXPECT_NEAR(q(0.0401).value, y(1), 1e-15);
  // y' = 0: keep the previous output.
  q.reset();
  q(0.0425);
  q(0.0424);  // decreasing in (y_1, y_1/(1-d)]: y_1(1+d)
  EXPECT_NEAR(q(0.0424).value, y(1) * (1 + d), 1e-15);
  EXPECT_EQ(q(0.0424).level, 2);
}

TEST(QuantizerHysteresis, FirstSampleIsStaticAndResetForgets) {
  for (bool latch : {false, true}) {
    Quantizer h(hyst_cfg(latch));
    Quantizer s(log_cfg());
    for (double y : {0.5, -0.0426, 0.02, 3.0}) {
      h.reset();
      const QuantizedValue a = h(y), b = s(y);
      EXPECT_EQ(a.value, b.value) << y;
      EXPECT_EQ(a.level, b.level == 0 ? 0 : 2 * b.level - 1) << y;  // y_i has alphabet index 2i-1
    }
  }
}

TEST(QuantizerHysteresis, UncoveredCaseAfterAJumpFallsBackToStatic) {
  Quantizer q(hyst_cfg(false));
  q(-5.0);                           // output near -5
  const QuantizedValue v = q(0.01);  // y' > 0 and |y| < y_min/(1+d): "keep previous" would break (6)
  EXPECT_EQ(v.value, 0.0);
  EXPECT_TRUE(in_sector(q, 0.01, v));
  q.reset();
  q(0.5);
  EXPECT_EQ(q(0.0).value, 0.0);  // decreasing to 0
  q(-0.5);
  EXPECT_EQ(q(0.0).value, 0.0);  // increasing to 0: uncovered, previous output -0.5ish violates (6) -> 0
}

TEST(QuantizerHysteresis, LatchedKeepsOutputInsideItsBand) {
  const double d = kDelta, ym = kYminState;
  Quantizer q(hyst_cfg(true));
  const double y3 = q.level_value(3);
  q(0.9 * y3);
  const QuantizedValue up = q(1.01 * y3);  // increasing in (y_3, y_3/(1-d)] -> y_3
  EXPECT_NEAR(up.value, y3, 1e-15);
  // Ripple inside the band of y_3, (y_3/(1+d), y_3/(1-d)], in both directions: no change.
  for (double f : {1.03, 0.97, 1.05, 0.95, 1.0, 1.06, 0.944}) EXPECT_EQ(q(f * y3).value, up.value) << f;
  // Leaving the band upwards: a_6 = y_3(1+d); downwards: a_4 = y_2(1+d).
  EXPECT_NEAR(q(y3 / (1 - d) * 1.001).value, y3 * (1 + d), 1e-15);
  q.reset();
  q(1.01 * y3);
  EXPECT_NEAR(q(y3 / (1 + d) * 0.999).value, q.level_value(2) * (1 + d), 1e-15);
  // Through zero.
  q.reset();
  q(0.03);
  EXPECT_EQ(q(-0.03).value, 0.0);
  EXPECT_EQ(q(-ym).value, 0.0);
  EXPECT_NEAR(q(-ym * 1.001).value, -ym, 1e-15);
}

// Counting output changes on a slow sinusoid (2 periods, 10^5 samples), static vs hysteresis with the same delta.
int count_changes(const QuantizerConfig& c, double noise, std::uint64_t seed = 3) {
  Quantizer q(c);
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  const int N = 100000;
  int changes = 0;
  double prev = 0.0;
  for (int k = 0; k < N; ++k) {
    const double y = 1.0 + std::sin(2 * M_PI * 2.0 * k / N) + noise * n(g);
    const double v = q(y).value;
    if (k > 0 && v != prev) ++changes;
    prev = v;
  }
  return changes;
}

TEST(QuantizerHysteresis, LatchedChangesFewerTimesThanStaticOnANoisySlowSinusoid) {
  // Noise of the order of the per-sample change (1e-4) up to larger than the small bands near zero (1e-2).
  for (double noise : {1e-4, 1e-3, 1e-2}) {
    const int s = count_changes(log_cfg(), noise);
    const int h = count_changes(hyst_cfg(true), noise);
    EXPECT_LT(h, s) << "noise " << noise << ": static " << s << ", latched hysteresis " << h;
    if (noise == 1e-3) {
      EXPECT_LT(3 * h, s) << "static " << s << ", latched hysteresis " << h;
    }
  }
}

// Characterisation of the table as printed: its alphabet has twice the values of the static quantizer, so a clean
// monotone sweep changes the output about twice as often; with sampled noise sgn(y_k - y_{k-1}) flips every sample
// and the output flips with it (chattering). This is what the latched variant fixes.
TEST(QuantizerHysteresis, LiteralTableChangesTwiceAsOftenAndChattersWithNoise) {
  const int s = count_changes(log_cfg(), 0.0);
  const int h = count_changes(hyst_cfg(false), 0.0);
  const int l = count_changes(hyst_cfg(true), 0.0);
  std::cout << "clean slow sinusoid, output changes: static " << s << ", literal table " << h << ", latched " << l
            << "\n";
  EXPECT_GT(h, 18 * s / 10) << "static " << s << ", literal " << h;
  EXPECT_LE(h, 2 * s + 8);
  EXPECT_LE(l, h);  // the latched one does not jump at the turning points
  // On a clean monotone stretch the latched one, too, passes every value of its alphabet, which (6) forces to be
  // twice as dense as the static one (docs/paper/quantizers.md: y_i satisfies (6) exactly on its static band, so a
  // loop needs the values y_i (1 + delta) in between). Fewer changes than static needs a noisy input (next test).
  EXPECT_GT(l, 18 * s / 10) << "static " << s << ", latched " << l;
  EXPECT_GT(count_changes(hyst_cfg(false), 1e-4), 10 * count_changes(log_cfg(), 1e-4));
}

// The default reading is the latched one; `latch: false` selects the literal table.
TEST(QuantizerHysteresis, LatchedIsTheDefault) {
  QuantizerConfig c;
  c.kind = QuantizerKind::Hysteresis;
  c.delta = kDelta;
  c.y_min = kYminState;
  EXPECT_TRUE(c.latch);
  EXPECT_EQ(count_changes(c, 1e-3), count_changes(hyst_cfg(true), 1e-3));
  EXPECT_NE(count_changes(c, 1e-3), count_changes(hyst_cfg(false), 1e-3));
}

// A true hysteresis loop: sweeping |y| slowly up and then down, the latched quantizer changes its output only when
// y leaves the band of the current output, and the thresholds depend on the direction: going up it leaves a_j at
// G_{j+1}, going down at G_{j-1}. So every up-switch point differs from every down-switch point between the same two
// outputs (the loop has width), and the output on the way down is the larger one of the band.
TEST(QuantizerHysteresis, LatchedSwitchesOnlyWhenLeavingTheBandWithDirectionDependentThresholds) {
  const double d = kDelta;
  Quantizer q(hyst_cfg(true));
  const double top = q.level_value(6);
  const int N = 200000;
  std::map<std::pair<double, double>, double> up, down;  // (from, to) -> input at the switch
  double prev = q(0.0).value;
  auto step = [&](double y, std::map<std::pair<double, double>, double>& where) {
    const QuantizedValue v = q(y);
    if (v.value != prev) {
      where[{prev, v.value}] = y;
      prev = v.value;
    }
    EXPECT_TRUE(in_sector(q, y, v)) << y;
  };
  for (int k = 0; k <= N; ++k) step(top * k / N, up);
  for (int k = N; k >= 0; --k) step(top * k / N, down);
  ASSERT_GE(up.size(), 8u);
  ASSERT_GE(down.size(), 8u);
  // Up: from y_i the output moves on when |y| passes y_i/(1-d) (the top of its band), from y_i(1+d) when |y| passes
  // y_{i+1} = y_i(1+d)/(1-d). Down: from y_i(1+d) it moves on when |y| falls below y_i, from y_i below y_i/(1+d).
  for (long i = 1; i <= 4; ++i) {
    const double yi = q.level_value(i), yi1 = q.level_value(i + 1);
    const auto u1 = up.find({yi, yi * (1 + d)});
    ASSERT_NE(u1, up.end()) << "up from y_" << i;
    EXPECT_NEAR(u1->second, yi / (1 - d), 2 * top / N) << i;
    const auto u2 = up.find({yi * (1 + d), yi1});
    ASSERT_NE(u2, up.end()) << "up from y_" << i << "(1+d)";
    EXPECT_NEAR(u2->second, yi1, 2 * top / N) << i;
    const auto d1 = down.find({yi1, yi * (1 + d)});
    ASSERT_NE(d1, down.end()) << "down from y_" << i + 1;
    EXPECT_NEAR(d1->second, yi1 / (1 + d), 2 * top / N) << i;
    const auto d2 = down.find({yi * (1 + d), yi});
    ASSERT_NE(d2, down.end()) << "down from y_" << i << "(1+d)";
    EXPECT_NEAR(d2->second, yi, 2 * top / N) << i;
    // The loop has width: switching up between y_i and y_i(1+d) happens at y_i/(1-d), switching back down at y_i.
    EXPECT_GT(u1->second - d2->second, 0.9 * (yi / (1 - d) - yi)) << i;
  }
  // No change without leaving the band: a ripple of 1% around any level keeps the output.
  for (long i = 2; i <= 5; ++i) {
    const double yi = q.level_value(i);
    q.reset();
    q(0.99 * yi);
    const double hold = q(yi).value;
    for (int k = 0; k < 100; ++k) EXPECT_EQ(q(yi * (1.0 + 0.01 * std::sin(0.7 * k))).value, hold) << i << " " << k;
  }
}

TEST(QuantizerUniformHysteresis, UpdatesOnlyWhenTheErrorReachesD) {
  Quantizer q(uh_cfg(0.1));
  auto v = q(0.0);
  EXPECT_EQ(v.value, 0.0);
  EXPECT_EQ(v.level, 1);
  EXPECT_EQ(q(0.05).value, 0.0);
  EXPECT_EQ(q(-0.0999).value, 0.0);
  v = q(0.1);
  EXPECT_EQ(v.value, 0.1);  // |0.1 - 0| >= D
  EXPECT_EQ(v.level, 2);
  EXPECT_EQ(q(0.15).value, 0.1);
  v = q(-0.2);
  EXPECT_EQ(v.value, -0.2);
  EXPECT_EQ(v.sign, -1);
  EXPECT_EQ(v.level, 3);
}

// --------------------------------------------------------------------------------------------------------------
TEST(QuantizerSaturation, ReportedAndOutputClamps) {
  {  // logarithmic, 15 levels
    Quantizer q(log_cfg(kYminState, 15));
    const double y15 = q.level_value(15), top = y15 / (1 - kDelta);
    for (double s : {1.0, -1.0}) {
      auto v = q(s * top);
      EXPECT_FALSE(v.saturated);
      EXPECT_EQ(v.level, 15);
      v = q(s * std::nextafter(top, HUGE_VAL));
      EXPECT_TRUE(v.saturated);
      EXPECT_EQ(v.value, s * y15);
      EXPECT_EQ(v.level, 15);
      v = q(s * 1e9);
      EXPECT_TRUE(v.saturated);
      EXPECT_EQ(v.value, s * y15);
    }
  }
  {  // logarithmic, max_magnitude: largest level y_i <= 1
    Quantizer q(log_cfg(kYminState, 0, 1.0));
    const long m = q.max_index();
    EXPECT_LE(q.level_value(m), 1.0);
    EXPECT_GT(q.level_value(m + 1), 1.0);
    EXPECT_TRUE(q(2.0).saturated);
    EXPECT_EQ(q(2.0).value, q.level_value(m));
    EXPECT_FALSE(q(q.level_value(m) / (1 - kDelta)).saturated);  // top of the last band
    EXPECT_TRUE(q(std::nextafter(q.level_value(m) / (1 - kDelta), 2.0)).saturated);
  }
  {  // uniform, |code| <= 7
    Quantizer q(uni_cfg(0.1, 7));
    EXPECT_FALSE(q(0.74).saturated);
    EXPECT_NEAR(q(0.74).value, 0.7, 1e-15);
    EXPECT_TRUE(q(0.76).saturated);
    EXPECT_EQ(q(-5.0).level, -7);
    EXPECT_NEAR(q(-5.0).value, -0.7, 1e-15);
    EXPECT_TRUE(q(-5.0).saturated);
  }
  {  // uniform, max_magnitude 0.3 with q = 0.1 gives 3 codes
    Quantizer q(uni_cfg(0.1, 0, 0.3));
    EXPECT_EQ(q.max_index(), 3);
    EXPECT_EQ(q(1.0).level, 3);
    EXPECT_TRUE(q(1.0).saturated);
  }
  for (bool latch : {false, true}) {  // hysteresis: y_i and y_i(1+d) for i <= 3, largest a_6 = y_3(1+d)
    Quantizer q(hyst_cfg(latch, 3));
    EXPECT_EQ(q.max_index(), 6);
    q(0.0);
    for (double y : {1.0, 2.0, 2.0, 1.5, -3.0}) {
      const auto v = q(y);
      EXPECT_TRUE(v.saturated) << y;
      EXPECT_NEAR(std::fabs(v.value), q.level_value(3) * (1 + kDelta), 1e-15) << y;
    }
  }
  {  // uniform-hysteresis, |Q| <= 1
    Quantizer q(uh_cfg(0.1, 1.0));
    auto v = q(3.0);
    EXPECT_TRUE(v.saturated);
    EXPECT_EQ(v.value, 1.0);
    EXPECT_EQ(q(-3.0).value, -1.0);
  }
}

// Saturation is exactly the loss of (6): unsaturated outputs always satisfy it, outputs never exceed the range.
TEST(QuantizerSaturation, UnsaturatedOutputsSatisfyTheBoundNearTheLimit) {
  const std::vector<QuantizerConfig> cfgs{log_cfg(kYminState, 15), log_cfg(kYminInput, 0, 0.5), hyst_cfg(false, 10),
                                          hyst_cfg(true, 0, 0.3),  uni_cfg(0.05, 20),           uh_cfg(0.05, 0.7)};
  for (const auto& c : cfgs) {
    Quantizer q(c);
    double limit = 0.0;  // largest allowed |output|
    switch (c.kind) {
      case QuantizerKind::Logarithmic: limit = q.level_value(q.max_index()); break;
      case QuantizerKind::Hysteresis: limit = q.decode(1, q.max_index()); break;
      case QuantizerKind::Uniform: limit = q.level_value(q.max_index()); break;
      default: limit = c.max_magnitude;
    }
    std::mt19937_64 g(8);
    std::uniform_real_distribution<double> f(0.5, 2.0);
    std::size_t sat = 0;
    for (int k = 0; k < 200000; ++k) {
      const double y = (k % 2 ? -1 : 1) * limit * f(g);
      const auto v = q(y);
      EXPECT_LE(std::fabs(v.value), limit);
      if (v.saturated) {
        ++sat;
      } else {
        ASSERT_TRUE(in_sector(q, y, v)) << to_string(c.kind);
      }
    }
    EXPECT_GT(sat, 1000U) << to_string(c.kind);
  }
}

// --------------------------------------------------------------------------------------------------------------
TEST(QuantizerBits, FixedLengthForFiniteRange) {
  QuantizedValue any;
  EXPECT_EQ(Quantizer(log_cfg(kYminState, 15)).symbol_bits(any), 5);  // ceil(log2(2*15+1))
  EXPECT_EQ(Quantizer(log_cfg(kYminState, 16)).symbol_bits(any), 6);  // 33 symbols
  EXPECT_EQ(Quantizer(log_cfg(kYminState, 1)).symbol_bits(any), 2);   // {-y_1, 0, y_1}
  EXPECT_EQ(Quantizer(hyst_cfg(false, 15)).symbol_bits(any), 6);      // 2*30+1 = 61 symbols
  EXPECT_EQ(Quantizer(uni_cfg(0.1, 7)).symbol_bits(any), 4);          // 15 codes
  EXPECT_EQ(Quantizer(uni_cfg(0.1, 8)).symbol_bits(any), 5);          // 17 codes
  EXPECT_EQ(Quantizer(QuantizerConfig{}).symbol_bits(any), 64);
  EXPECT_EQ(Quantizer(uh_cfg(0.1, 1.0)).symbol_bits(any), 64);
  Quantizer q(log_cfg(kYminState, 15));
  EXPECT_EQ(q.symbol_bits(q(1e6)), 5);
  EXPECT_EQ(q.symbol_count(), 31);
}

TEST(QuantizerBits, VariableLengthCodeForUnboundedRangeIsPrefixFree) {
  Quantizer lg(log_cfg());
  Quantizer un(uni_cfg(0.1));
  auto sym = [](int s, long l) { return QuantizedValue{0.0, s, l, false}; };
  EXPECT_EQ(lg.symbol_bits(sym(0, 0)), 1);
  EXPECT_EQ(lg.symbol_bits(sym(1, 1)), 4);   // sign + gamma(2) = 1 + 3
  EXPECT_EQ(lg.symbol_bits(sym(-1, 2)), 4);  // gamma(3) = 3 bits
  EXPECT_EQ(lg.symbol_bits(sym(1, 3)), 6);   // gamma(4) = 5 bits
  EXPECT_EQ(un.symbol_bits(sym(-1, -3)), 6);
  EXPECT_EQ(lg.symbol_bits(lg(1.0)), 1 + 2 * static_cast<int>(std::floor(std::log2(lg(1.0).level + 1))) + 1);
  // Kraft: sum over all symbols (zero, +-level) of 2^-bits must not exceed 1 for a prefix-free code.
  double kraft = std::ldexp(1.0, -lg.symbol_bits(sym(0, 0)));
  for (long l = 1; l <= 1000000; ++l) kraft += 2 * std::ldexp(1.0, -lg.symbol_bits(sym(1, l)));
  EXPECT_LE(kraft, 1.0);
  EXPECT_GT(kraft, 0.999);
}

TEST(QuantizerDecode, SymbolsDecodeToTheQuantizedValue) {
  for (const auto& cfg :
       {log_cfg(), log_cfg(kYminState, 15), hyst_cfg(false), hyst_cfg(true, 12), uni_cfg(0.01), uni_cfg(0.3, 9)}) {
    Quantizer q(cfg);
    for (double y : random_walk(50000, 4)) {
      const auto v = q(y);
      ASSERT_EQ(q.decode(v.sign, v.level), v.value) << to_string(cfg.kind) << " y=" << y;
    }
  }
  EXPECT_THROW(Quantizer(log_cfg(kYminState, 15)).decode(1, 16), std::invalid_argument);
  EXPECT_THROW(Quantizer(QuantizerConfig{}).decode(1, 1), std::logic_error);
  EXPECT_EQ(Quantizer(log_cfg()).level_value(0), 0.0);
  EXPECT_THROW(Quantizer(log_cfg()).level_value(-1), std::invalid_argument);
}

}  // namespace
}  // namespace ncs
