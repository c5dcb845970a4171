#include "channel/quantizer.hpp"
#include "common/field_text.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace ncs {

namespace {

std::string num(double v) { return field_num(v); }
[[noreturn]] void fail(const std::string& field, const std::string& expected, const std::string& got) {
  field_error(field, expected, got);
}

int sgn(double v) { return (v > 0.0) - (v < 0.0); }

bool is_log_kind(QuantizerKind k) { return k == QuantizerKind::Logarithmic || k == QuantizerKind::Hysteresis; }

// Relative slack when turning a decimal max_magnitude into a level/code count (0.3 with q = 0.1 gives 3 codes).
constexpr double kMagnitudeSlack = 1e-9;
// Level indices are kept exactly representable as doubles.
constexpr double kMaxIndex = 9007199254740992.0;  // 2^53
constexpr long kMaxLevelConfig = 1L << 60;

int elias_gamma_bits(unsigned long n) {  // n >= 1: 2*floor(log2 n) + 1
  int lg = 0;
  while (n >>= 1) ++lg;
  return 2 * lg + 1;
}

}  // namespace

QuantizerKind parse_quantizer_kind(const std::string& s) {
  if (s == "none") return QuantizerKind::None;
  if (s == "logarithmic") return QuantizerKind::Logarithmic;
  if (s == "hysteresis") return QuantizerKind::Hysteresis;
  if (s == "uniform") return QuantizerKind::Uniform;
  if (s == "uniform-hysteresis") return QuantizerKind::UniformHysteresis;
  throw std::invalid_argument(
      "kind: expected one of none, logarithmic, hysteresis, uniform, uniform-hysteresis, got \"" + s + "\"");
}

std::string to_string(QuantizerKind k) {
  switch (k) {
    case QuantizerKind::None: return "none";
    case QuantizerKind::Logarithmic: return "logarithmic";
    case QuantizerKind::Hysteresis: return "hysteresis";
    case QuantizerKind::Uniform: return "uniform";
    case QuantizerKind::UniformHysteresis: return "uniform-hysteresis";
  }
  return "unknown";
}

void validate(const QuantizerConfig& c) {
  const std::string kind = to_string(c.kind);
  if (kind == "unknown") throw std::invalid_argument("kind: expected a valid QuantizerKind");
  if (is_log_kind(c.kind)) {
    if (!(c.delta > 0.0 && c.delta < 1.0)) fail("delta", "0 < delta < 1", num(c.delta));
    if (!(c.y_min > 0.0 && std::isfinite(c.y_min))) fail("y_min", "a finite y_min > 0", num(c.y_min));
  }
  if (c.kind == QuantizerKind::Uniform || c.kind == QuantizerKind::UniformHysteresis) {
    if (!(c.step > 0.0 && std::isfinite(c.step))) fail("step", "a finite step > 0", num(c.step));
  }
  if (c.max_level < 0 || c.max_level > kMaxLevelConfig)
    fail("max_level", "0 (unbounded) or a level count 1..2^60", std::to_string(c.max_level));
  if (!(c.max_magnitude >= 0.0 && std::isfinite(c.max_magnitude)))
    fail("max_magnitude", "0 (unbounded) or a finite magnitude > 0", num(c.max_magnitude));
  if (c.kind == QuantizerKind::None) {
    if (c.max_level != 0) fail("max_level", "0 for kind none (no quantization)", std::to_string(c.max_level));
    if (c.max_magnitude != 0.0) fail("max_magnitude", "0 for kind none (no quantization)", num(c.max_magnitude));
  }
  if (c.kind == QuantizerKind::UniformHysteresis && c.max_level != 0)
    fail("max_level", "0 for kind uniform-hysteresis (it sends raw values; limit the range with max_magnitude)",
         std::to_string(c.max_level));
  if (is_log_kind(c.kind) && c.max_magnitude != 0.0 && c.max_magnitude < c.y_min * (1.0 - kMagnitudeSlack))
    fail("max_magnitude", "0 (unbounded) or >= y_min (" + num(c.y_min) + ")", num(c.max_magnitude));
  if (c.kind == QuantizerKind::Uniform && c.max_magnitude != 0.0 && c.max_magnitude < c.step * (1.0 - kMagnitudeSlack))
    fail("max_magnitude", "0 (unbounded) or >= step (" + num(c.step) + ")", num(c.max_magnitude));
  if (!c.latch && c.kind != QuantizerKind::Hysteresis)
    fail("latch", "true (the default) unless kind is hysteresis (false selects the literal hysteresis table)",
         "false with kind " + kind);
}

Quantizer::Quantizer(const QuantizerConfig& cfg) : cfg_(cfg) {
  validate(cfg_);
  if (is_log_kind(cfg_.kind)) {
    rho_ = (1.0 - cfg_.delta) / (1.0 + cfg_.delta);  // rho = (1-delta)/(1+delta)
    log_inv_rho_ = std::log1p(cfg_.delta) - std::log1p(-cfg_.delta);
  }
  long limit = 0;
  auto tighten = [&limit](long v) { limit = (limit == 0) ? v : std::min(limit, v); };
  switch (cfg_.kind) {
    case QuantizerKind::Logarithmic:
    case QuantizerKind::Hysteresis: {
      const bool hyst = cfg_.kind == QuantizerKind::Hysteresis;
      if (cfg_.max_level > 0) tighten(hyst ? 2 * cfg_.max_level : cfg_.max_level);
      if (cfg_.max_magnitude > 0.0) {
        const double cap = cfg_.max_magnitude * (1.0 + kMagnitudeSlack);
        // largest i with y_i <= cap, from logarithms then corrected
        double x = std::floor(std::log(cap / cfg_.y_min) / log_inv_rho_);
        long i = 1 + static_cast<long>(std::min(std::max(x, 0.0), kMaxIndex));
        while (level_value(i + 1) <= cap) ++i;
        while (i > 1 && level_value(i) > cap) --i;
        long j = i;
        if (hyst) j = (level_value(i) * (1.0 + cfg_.delta) <= cap) ? 2 * i : 2 * i - 1;
        tighten(j);
      }
      break;
    }
    case QuantizerKind::Uniform:
      if (cfg_.max_level > 0) tighten(cfg_.max_level);
      if (cfg_.max_magnitude > 0.0)
        tighten(static_cast<long>(std::min(std::floor(cfg_.max_magnitude / cfg_.step + kMagnitudeSlack), kMaxIndex)));
      break;
    case QuantizerKind::None:
    case QuantizerKind::UniformHysteresis: break;
  }
  max_index_ = limit;
}

void Quantizer::reset() {
  has_prev_ = false;
  prev_y_ = 0.0;
  prev_q_ = QuantizedValue{};
}

const QuantizerConfig& Quantizer::config() const { return cfg_; }
double Quantizer::rho() const { return rho_; }
long Quantizer::max_index() const { return max_index_; }

double Quantizer::sector_delta() const { return is_log_kind(cfg_.kind) ? cfg_.delta : 0.0; }

double Quantizer::sector_Delta() const {
  switch (cfg_.kind) {
    case QuantizerKind::Logarithmic:
    case QuantizerKind::Hysteresis: return cfg_.y_min;        // (6) with Delta = y_min
    case QuantizerKind::Uniform: return 0.5 * cfg_.step;      // |q round(y/q) - y| <= q/2
    case QuantizerKind::UniformHysteresis: return cfg_.step;  // |Q - y| < D
    case QuantizerKind::None: return 0.0;
  }
  return 0.0;
}

double Quantizer::level_value(long i) const {
  if (is_log_kind(cfg_.kind)) {
    if (i < 0) throw std::invalid_argument("level: expected >= 0, got " + std::to_string(i));
    if (i == 0) return 0.0;
    return cfg_.y_min * std::pow(rho_, static_cast<double>(1 - i));  // y_i = rho^(1-i) y_min
  }
  if (cfg_.kind == QuantizerKind::Uniform) return static_cast<double>(i) * cfg_.step;
  throw std::logic_error("level_value: kind " + to_string(cfg_.kind) + " has no levels");
}

long Quantizer::symbol_count() const {
  if (max_index_ == 0) return 0;
  return 2 * max_index_ + 1;  // 0 and +-1..max (log: levels, hysteresis: alphabet, uniform: codes)
}

int Quantizer::symbol_bits(const QuantizedValue& q) const {
  if (cfg_.kind == QuantizerKind::None || cfg_.kind == QuantizerKind::UniformHysteresis) return 64;
  if (const long n = symbol_count(); n > 0) {  // fixed length ceil(log2(#symbols))
    int bits = 0;
    while ((1L << bits) < n) ++bits;
    return bits;
  }
  // Unbounded: "1" for zero; otherwise Elias-gamma(|index|+1) (starts with 0) followed by a sign bit. Prefix-free.
  const unsigned long idx = static_cast<unsigned long>(q.level < 0 ? -q.level : q.level);
  if (idx == 0) return 1;
  return 1 + elias_gamma_bits(idx + 1);
}

double Quantizer::decode(int sign, long level) const {
  if (sign < -1 || sign > 1) throw std::invalid_argument("sign: expected -1, 0 or +1, got " + std::to_string(sign));
  const long mag = level < 0 ? -level : level;
  if (max_index_ > 0 && mag > max_index_)
    throw std::invalid_argument("level: expected |level| <= " + std::to_string(max_index_) + ", got " +
                                std::to_string(level));
  switch (cfg_.kind) {
    case QuantizerKind::Logarithmic:
      if (level < 0) throw std::invalid_argument("level: expected >= 0, got " + std::to_string(level));
      return sign * level_value(level);
    case QuantizerKind::Hysteresis:
      if (level < 0) throw std::invalid_argument("level: expected >= 0, got " + std::to_string(level));
      return sign * alphabet(level);
    case QuantizerKind::Uniform: return static_cast<double>(level) * cfg_.step;
    case QuantizerKind::None:
    case QuantizerKind::UniformHysteresis: break;
  }
  throw std::logic_error("decode: kind " + to_string(cfg_.kind) + " transmits raw values, not symbols");
}

double Quantizer::edge(long i) const {
  if (i == 0) return cfg_.y_min / (1.0 + cfg_.delta);  // dead zone |y| <= y_min/(1+delta)
  return level_value(i) / (1.0 - cfg_.delta);          // y_i/(1-delta) = y_{i+1}/(1+delta): one number per edge
}

double Quantizer::grid(long m) const {
  if (m == 0) return edge(0);
  if (m % 2 == 1) return level_value((m + 1) / 2);  // G_{2i-1} = y_i
  return edge(m / 2);                               // G_{2i} = y_i/(1-delta)
}

double Quantizer::alphabet(long j) const {
  if (j == 0) return 0.0;
  if (j % 2 == 1) return level_value((j + 1) / 2);  // a_{2i-1} = y_i
  return level_value(j / 2) * (1.0 + cfg_.delta);   // a_{2i} = y_i (1+delta)
}

long Quantizer::static_level(double a) const {
  // e_{i-1} < a <= e_i  <=>  i - 1 >= log(a (1-delta)/y_min) / log(1/rho): take the smallest such i ...
  const double x = std::ceil((std::log(a) - std::log(cfg_.y_min) + std::log1p(-cfg_.delta)) / log_inv_rho_);
  if (!(x < kMaxIndex)) throw std::out_of_range("quantizer input " + num(a) + ": level index out of range");
  long i = 1 + static_cast<long>(std::max(x, 0.0));
  // ... then correct for rounding in the logarithms so that the band inequalities hold exactly in floating point.
  while (a > edge(i)) ++i;
  while (i > 1 && a <= edge(i - 1)) --i;
  return i;
}

long Quantizer::interval(double a) const {
  const long i = static_level(a);                      // a in (G_{2i-2}, G_{2i}]
  return a <= level_value(i) ? 2 * i - 2 : 2 * i - 1;  // split at G_{2i-1} = y_i
}

bool Quantizer::within_sector(double out, double y) const {
  return std::fabs(out - y) <= sector_delta() * std::fabs(y) + sector_Delta();  // (6)
}

QuantizedValue Quantizer::logarithmic(double y) const {
  const double a = std::fabs(y);
  const int s = sgn(y);
  if (a <= edge(0)) return QuantizedValue{0.0, 0, 0, false};  // Q(y) = 0 for |y| <= y_min/(1+delta)
  long i =
      std::isinf(a) ? max_index_ + 1 : static_level(a);  // Q(y) = y_i sgn(y) on y_i/(1+delta) < |y| <= y_i/(1-delta)
  bool sat = false;
  if (max_index_ > 0 && i > max_index_) {
    i = max_index_;
    sat = true;
  }
  return QuantizedValue{s * level_value(i), s, i, sat};
}

QuantizedValue Quantizer::hysteresis_value(long j, int sign, bool saturated) const {
  if (max_index_ > 0 && j > max_index_) {
    j = max_index_;
    saturated = true;
  }
  if (j == 0) return QuantizedValue{0.0, 0, 0, saturated};
  return QuantizedValue{sign * alphabet(j), sign, j, saturated};
}

QuantizedValue Quantizer::hysteresis(double y) {
  const double a = std::fabs(y);
  const int s = sgn(y);
  auto from_static = [&]() {  // first sample, or fallback: static logarithmic output y_i (alphabet index 2i-1)
    if (a <= edge(0)) return QuantizedValue{};
    const long i = std::isinf(a) ? max_index_ + 1 : static_level(a);
    return hysteresis_value(2 * i - 1, s, false);
  };
  auto keep_previous = [&]() {
    // Keep Q(t-). In sampled time a jump can make Q(t-) violate (6) or have the wrong sign; then use the static output.
    if ((prev_q_.sign == 0 || prev_q_.sign == s) && within_sector(prev_q_.value, y)) {
      QuantizedValue q = prev_q_;
      q.saturated = false;
      return q;
    }
    return from_static();
  };
  // Table of docs/paper/quantizers.md on the grid G_m, intervals I_m = (G_m, G_{m+1}]: increasing -> a_m, decreasing ->
  // a_{m+1}.
  auto table = [&](bool increasing) {
    const long m = std::isinf(a) ? max_index_ + 1 : interval(a);
    return hysteresis_value(increasing ? m : m + 1, s, false);
  };

  if (!has_prev_) return from_static();
  if (!cfg_.latch) {
    const int dir = sgn(y - prev_y_);  // sgn(y') = sgn(y_k - y_{k-1})
    if (dir == 0) return keep_previous();
    if (a <= edge(0)) {
      // 0 if (y' < 0 and |y| < y_min/(1+delta)) or (y' > 0 and |y| = y_min/(1+delta)); otherwise keep Q(t-)
      if ((dir < 0 && a < edge(0)) || (dir > 0 && a == edge(0))) return QuantizedValue{};
      return keep_previous();
    }
    return table(dir > 0);
  }
  // Latched: a_j may be output on its band I_{j-1} u I_j (a_0 on [0, G_1]); keep it while |y| stays there.
  const long jp = prev_q_.level;
  const bool in_band = (jp == 0) ? a <= grid(1) : (s == prev_q_.sign && a > grid(jp - 1) && a <= grid(jp + 1));
  if (in_band) {
    QuantizedValue q = prev_q_;
    q.saturated = false;
    return q;
  }
  if (a <= edge(0)) return QuantizedValue{};
  const bool up = jp == 0 || s != prev_q_.sign || a > grid(jp + 1);  // left the band upwards (or through zero)
  return table(up);
}

QuantizedValue Quantizer::uniform(double y) const {
  const double q = cfg_.step;
  const long cmax = max_index_;
  double c;
  bool sat = false;
  if (std::isinf(y)) {
    c = sgn(y) * static_cast<double>(cmax + 1);
  } else {
    const double r = y / q;
    if (!(std::fabs(r) < kMaxIndex)) throw std::out_of_range("quantizer input " + num(y) + ": code out of range");
    c = std::round(r);  // Q(y) = q round(y/q); std::round is odd (halves away from zero)
  }
  if (cmax > 0 && std::fabs(c) > static_cast<double>(cmax)) {
    c = sgn(y) * static_cast<double>(cmax);
    sat = true;
  } else {
    // y/q is rounded: move to a neighbouring code if it is strictly closer in floating point (keeps |Q - y| <= q/2).
    for (double d : {-1.0, 1.0}) {
      const double cn = c + d;
      if (cmax > 0 && std::fabs(cn) > static_cast<double>(cmax)) continue;
      if (std::fabs(cn * q - y) < std::fabs(c * q - y)) c = cn;
    }
  }
  const long code = static_cast<long>(c);
  return QuantizedValue{c * q, sgn(c), code, sat};
}

QuantizedValue Quantizer::uniform_hysteresis(double y) {
  // Q(t) = y(t) if |y(t) - Q(t-)| >= D, else Q(t-); the first sample transmits y.
  if (has_prev_ && !(std::fabs(y - prev_q_.value) >= cfg_.step)) {
    QuantizedValue q = prev_q_;
    q.saturated = false;
    return q;
  }
  double out = y;
  bool sat = false;
  const double mm = cfg_.max_magnitude;
  if (mm > 0.0 && std::fabs(out) > mm) {
    out = sgn(y) * mm;
    sat = true;
  }
  const long updates = prev_q_.level + ((!has_prev_ || out != prev_q_.value) ? 1 : 0);
  return QuantizedValue{out, sgn(out), updates, sat};
}

QuantizedValue Quantizer::operator()(double y) {
  if (cfg_.kind == QuantizerKind::None) return QuantizedValue{y, sgn(y), 0, false};
  if (std::isnan(y)) throw std::invalid_argument("quantizer input: expected a finite number, got nan");
  if (std::isinf(y)) {
    const bool finite_range = cfg_.kind == QuantizerKind::UniformHysteresis ? cfg_.max_magnitude > 0.0 : max_index_ > 0;
    if (!finite_range)
      throw std::invalid_argument("quantizer input: expected a finite number (the range is unbounded), got " + num(y));
  }
  QuantizedValue q;
  switch (cfg_.kind) {
    case QuantizerKind::Logarithmic: q = logarithmic(y); break;
    case QuantizerKind::Hysteresis: q = hysteresis(y); break;
    case QuantizerKind::Uniform: q = uniform(y); break;
    case QuantizerKind::UniformHysteresis: q = uniform_hysteresis(y); break;
    case QuantizerKind::None: break;
  }
  has_prev_ = true;
  prev_y_ = y;
  prev_q_ = q;
  return q;
}

}  // namespace ncs
