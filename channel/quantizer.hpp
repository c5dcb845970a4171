// Scalar quantizers of the networked channel (paper (2), (3), (6); the quantizer kinds and their parameters are
// described in docs/SCENARIOS.md).
#pragma once

#include <string>

#include "channel/channel_config.hpp"

namespace ncs {

struct QuantizedValue {
  double value{0.0};  // Q(y)
  int sign{0};        // -1, 0, +1 (sign of value)
  // Symbol index:
  //   logarithmic: level i >= 1 of y_i (0 means output 0);
  //   hysteresis: alphabet index j: j = 2i-1 for y_i, j = 2i for the upper value y_i(1+delta), 0 for output 0
  //     (so level_value((j+1)/2) is y_i of the band; decode(sign, j) gives the value);
  //   uniform: signed integer code round(y/q);
  //   uniform-hysteresis: number of output updates since reset (the value itself is sent raw);
  //   none: 0.
  long level{0};
  bool saturated{false};  // the output was clamped to the finite range (sector bound (6) not guaranteed)
};

// One scalar component; stateful for the hysteresis kinds (memory of the last input/output).
class Quantizer {
 public:
  explicit Quantizer(const QuantizerConfig& cfg);  // validates
  // Quantize and update memory. Throws std::invalid_argument for NaN (any kind except none) and for +-inf
  // unless the range is finite (then it saturates). Kind none passes y through unchanged.
  QuantizedValue operator()(double y);
  void reset();  // forget memory (next sample is a "first sample")
  const QuantizerConfig& config() const;

  double sector_delta() const;       // delta in |Q(y)-y| <= delta|y| + Delta, (6): delta for log kinds, 0 otherwise
  double sector_Delta() const;       // Delta: y_min for log kinds, q/2 uniform, D uniform-hysteresis, 0 none
  double level_value(long i) const;  // log kinds: y_i = rho^(1-i) y_min (0 for i = 0); uniform: i*q; else throws
  // Bits to transmit this symbol. Finite range: fixed length ceil(log2(#symbols)) (zero and both signs counted).
  // Unbounded range: prefix-free variable length: 1 bit for the zero symbol, otherwise sign bit + Elias-gamma of
  // (|index|+1). none and uniform-hysteresis send the raw double: 64.
  int symbol_bits(const QuantizedValue& q) const;

  // Additions.
  double rho() const;                         // (1-delta)/(1+delta) for log kinds, 0 otherwise
  double decode(int sign, long level) const;  // value of a symbol (receiver side); throws for none/uniform-hysteresis
  long max_index() const;     // largest allowed |level| after applying max_level/max_magnitude (0 = unbounded)
  long symbol_count() const;  // number of distinct symbols for a finite range (0 = unbounded/raw)

 private:
  double edge(long i) const;      // static log band edge e_i: band i is (e_{i-1}, e_i]; e_0 = y_min/(1+delta)
  double grid(long m) const;      // hysteresis grid G_m: G_0 = y_min/(1+delta), G_{2i-1} = y_i, G_{2i} = y_i/(1-delta)
  double alphabet(long j) const;  // hysteresis alphabet a_0 = 0, a_{2i-1} = y_i, a_{2i} = y_i(1+delta)
  long static_level(double a) const;  // i with e_{i-1} < a <= e_i, for a > e_0 (from logarithms, then corrected)
  long interval(double a) const;      // m with G_m < a <= G_{m+1}, for a > G_0
  bool within_sector(double out, double y) const;
  QuantizedValue logarithmic(double y) const;
  QuantizedValue hysteresis_value(long j, int sign, bool saturated) const;
  QuantizedValue hysteresis(double y);
  QuantizedValue uniform(double y) const;
  QuantizedValue uniform_hysteresis(double y);

  QuantizerConfig cfg_;
  double rho_{0.0};
  double log_inv_rho_{0.0};
  long max_index_{0};
  bool has_prev_{false};
  double prev_y_{0.0};
  QuantizedValue prev_q_{};
};

}  // namespace ncs
