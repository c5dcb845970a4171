// The configuration of a channel of Fig. 1 (the uplink sensor -> controller and the downlink
// controller -> actuator): its quantizer and its network, with their field lists (common/config_archive.hpp)
// and their validation. The quantizer kinds are defined in docs/paper/quantizers.md.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "common/config_archive.hpp"

namespace ncs {

enum class QuantizerKind { None, Logarithmic, Hysteresis, Uniform, UniformHysteresis };

// "none", "logarithmic", "hysteresis", "uniform", "uniform-hysteresis"; throws std::invalid_argument listing them.
QuantizerKind parse_quantizer_kind(const std::string& s);
std::string to_string(QuantizerKind);

struct QuantizerConfig {
  QuantizerKind kind{QuantizerKind::None};
  double delta{0.0};  // logarithmic/hysteresis: 0 < delta < 1
  double y_min{0.0};  // logarithmic/hysteresis: > 0
  double step{0.0};   // uniform: q > 0 ; uniform-hysteresis: threshold D > 0
  long max_level{0};  // finite range as a level count (0 = unbounded):
                      //   logarithmic: levels i = 1..max_level; hysteresis: y_i and y_i(1+delta), i = 1..max_level;
                      //   uniform: |code| <= max_level; not allowed for none / uniform-hysteresis
  double max_magnitude{0.0};  // finite range as a magnitude: |output| <= max_magnitude (0 = unbounded);
                              //   if both limits are given the stricter one applies
  // Hysteresis only. true (default): the latched ("true") hysteresis: the previous output is kept while |y| stays
  // inside that output's band (the union of the two half-intervals where the table may output it), and the table
  // is applied only when y leaves the band, so the switching thresholds depend on the direction of the crossing.
  // false: the direction-dependent table of docs/paper/quantizers.md taken literally, with sgn(y') = sgn(y_k - y_{k-1})
  // (switches at every change of direction). Same alphabet, same sector bound. false is refused for other kinds.
  bool latch{true};

  // Also for the kinds that do not use them, a negative or out-of-range value is refused (it is a mistake).
  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(kind)
                 .doc("none, logarithmic, hysteresis, uniform or uniform-hysteresis")
                 .text_as(parse_quantizer_kind, [](const QuantizerKind& k) { return to_string(k); }));
    a->Visit(NCS_NVP(delta)
                 .doc("logarithmic/hysteresis: 0 < delta < 1 (rho = (1-delta)/(1+delta))")
                 .check([](const double& v) {
                   return expect(
                       v >= 0 && v < 1,
                       "expected 0 <= delta < 1 (0 < delta < 1 for logarithmic/hysteresis), got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(y_min).doc("logarithmic/hysteresis: smallest nonzero level > 0").check([](const double& v) {
      return expect(v >= 0, "expected y_min >= 0 (> 0 for logarithmic/hysteresis), got " + config_number(v));
    }));
    a->Visit(NCS_NVP(step).doc("uniform: step q > 0; uniform-hysteresis: threshold D > 0").check([](const double& v) {
      return expect(v >= 0, "expected step >= 0 (> 0 for uniform/uniform-hysteresis), got " + config_number(v));
    }));
    a->Visit(NCS_NVP(max_level).doc("finite range as a level count (0: unbounded)"));
    a->Visit(NCS_NVP(max_magnitude).doc("finite range as a magnitude |output| <= max_magnitude (0: unbounded)"));
    a->Visit(NCS_NVP(latch).doc(
        "hysteresis: true (default) keeps the output while |y| stays in its band; false: the literal direction table"));
  }
};

// Throws std::invalid_argument naming the field, e.g. "delta: expected 0 < delta < 1, got 1.5".
void validate(const QuantizerConfig&);

enum class LossModel { None, Bernoulli, GilbertElliott };

LossModel parse_loss_model(const std::string&);  // "none", "bernoulli", "gilbert-elliott"
std::string to_string(LossModel);

// A radio's position on a wireless medium (docs/NETWORKS.md): x and y [m] as expressions of the
// loop's plant state x1..xn and t (common/expr.hpp), evaluated on the uplink's sample at each offer;
// a number is a fixed position. In a scenario `{x: "x1", y: "0"}` or `[x, y]`; "" : the default.
struct PositionConfig {
  std::string x, y;
  bool empty() const { return x.empty() && y.empty(); }

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(x).doc("[m] an expression of x1..xn and t, or a number (\"\": the default)"));
    a->Visit(NCS_NVP(y).doc("[m] an expression of x1..xn and t, or a number (\"\": the default)"));
  }
};

struct NetworkConfig {
  double delay{0.0};   // fixed delay [s], >= 0
  double jitter{0.0};  // extra delay uniform in [0, jitter] [s], >= 0
  LossModel loss{LossModel::None};
  double loss_probability{0.0};  // Bernoulli: P(drop) per transmitted packet
  // Gilbert-Elliott: two-state Markov chain advanced once per sample (starts Good); P(drop) = loss_good / loss_bad.
  double p_good_to_bad{0.0}, p_bad_to_good{1.0}, loss_good{0.0}, loss_bad{1.0};
  bool send_on_change{false};  // transmit only when some component's symbol (sign, level) or value changed
  // Send-on-change refresh [s]: an unchanged value is re-sent at least this often (0: never), so a lost
  // packet cannot leave the receiver holding a stale value for the rest of the run.
  double send_on_change_refresh{1.0};
  std::uint64_t seed{1};
  // A shared medium of the scenario's `networks:` (docs/NETWORKS.md); "" : the channel's own ideal link.
  std::string medium;
  long priority{0};  // on a priority medium the lower value wins
  // On a switched medium, the ports of the switch this channel's frames enter and leave by ("":
  // the loop's own, LOOP.plant for the uplink's from and the downlink's to, LOOP.controller else).
  std::string port_from, port_to;
  // On a wireless medium, where this channel's sender and receiver are ("": the uplink's from is
  // its plant's end at [0, 0] and its to the controller's end at [0, 0]; a downlink's are its
  // loop's uplink's the other way round when the uplink is on the same medium, else [0, 0]).
  PositionConfig position_from, position_to;

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(delay).doc("fixed delay [s]").check([](const double& v) {
      return expect(v <= kConfigMaxTimeout, "expected 0 <= delay <= 3600 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(jitter).doc("extra delay uniform in [0, jitter] [s]").check([](const double& v) {
      return expect(v <= kConfigMaxTimeout, "expected 0 <= jitter <= 3600 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(loss).doc("none, bernoulli or gilbert-elliott").text_as(parse_loss_model, [](const LossModel& m) {
      return to_string(m);
    }));
    a->Visit(NCS_NVP(loss_probability).doc("bernoulli: P(drop) per transmitted packet"));
    a->Visit(NCS_NVP(p_good_to_bad).doc("gilbert-elliott: P(good -> bad) per sample"));
    a->Visit(NCS_NVP(p_bad_to_good).doc("gilbert-elliott: P(bad -> good) per sample"));
    a->Visit(NCS_NVP(loss_good).doc("gilbert-elliott: P(drop) in the good state"));
    a->Visit(NCS_NVP(loss_bad).doc("gilbert-elliott: P(drop) in the bad state"));
    a->Visit(NCS_NVP(send_on_change).doc("transmit only when a component's symbol or value changed"));
    a->Visit(NCS_NVP(send_on_change_refresh)
                 .doc("send-on-change: re-send an unchanged value at least every this many s (0: never)")
                 .check([](const double& v) {
                   return expect(v >= 0 && v <= kConfigMaxTimeout,
                                 "expected 0 (never) <= send_on_change_refresh <= 3600 s, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(seed).doc("seed of the loss and jitter streams"));
    a->Visit(NCS_NVP(medium).doc("name of a shared medium under `networks:` (\"\": an own ideal link)"));
    a->Visit(
        NCS_NVP(priority).doc("priority medium: arbitration priority, the lower value wins").check([](const long& v) {
          return expect(v >= 0 && v <= 1000000, "expected 0..1000000, got " + std::to_string(v));
        }));
    a->Visit(
        NCS_NVP(port_from).doc("switched medium: the switch port the frames come in by (\"\": LOOP.plant for an "
                               "uplink, LOOP.controller for a downlink)"));
    a->Visit(
        NCS_NVP(port_to).doc("switched medium: the switch port the frames go out by (\"\": LOOP.controller for an "
                             "uplink, LOOP.plant for a downlink)"));
    a->Visit(NCS_NVP(position_from)
                 .doc("wireless medium: the sender's position {x, y} or [x, y], expressions of the plant state (\"\": "
                      "docs/NETWORKS.md)"));
    a->Visit(
        NCS_NVP(position_to).doc("wireless medium: the receiver's position {x, y} or [x, y] (\"\": docs/NETWORKS.md)"));
  }
};

void validate(const NetworkConfig&);  // throws std::invalid_argument naming the field

struct ChannelConfig {
  QuantizerConfig quantizer;
  NetworkConfig network;
  bool external{false};  // served by the user's own program (docs/EXTERNAL.md)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(quantizer).doc("the quantizer of every component"));
    a->Visit(NCS_NVP(network).doc("delay, jitter, loss and send-on-change"));
    a->Visit(NCS_NVP(external).doc(
        "true: your own program serves this unit over the topics (docs/EXTERNAL.md); the launcher does not start it"));
  }
};

}  // namespace ncs
