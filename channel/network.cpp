#include "channel/network.hpp"
#include "common/enum_names.hpp"
#include "common/field_text.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace ncs {

namespace {

std::string num(double v) { return field_num(v); }
[[noreturn]] void fail(const std::string& field, const std::string& expected, const std::string& got) {
  field_error(field, expected, got);
}

void check_probability(const std::string& field, double p) {
  if (!(p >= 0.0 && p <= 1.0)) fail(field, "a probability in [0, 1]", num(p));
}

std::uint64_t splitmix64(std::uint64_t x) {  // decorrelates the jitter stream's seed from the loss stream's
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

int sgn(double v) { return (v > 0.0) - (v < 0.0); }

}  // namespace

namespace {
constexpr std::pair<LossModel, const char*> kLossNames[] = {
    {LossModel::None, "none"}, {LossModel::Bernoulli, "bernoulli"}, {LossModel::GilbertElliott, "gilbert-elliott"}};
}  // namespace

LossModel parse_loss_model(const std::string& s) {
  if (const auto m = enum_parse(kLossNames, s)) return *m;
  throw std::invalid_argument("loss: expected one of none, bernoulli, gilbert-elliott, got \"" + s + "\"");
}

std::string to_string(LossModel m) { return enum_name(kLossNames, m, "unknown"); }

void validate(const NetworkConfig& n) {
  if (!(n.delay >= 0.0 && std::isfinite(n.delay))) fail("delay", "a finite delay >= 0 [s]", num(n.delay));
  if (!(n.jitter >= 0.0 && std::isfinite(n.jitter))) fail("jitter", "a finite jitter >= 0 [s]", num(n.jitter));
  if (!(n.send_on_change_refresh >= 0.0 && std::isfinite(n.send_on_change_refresh)))
    fail("send_on_change_refresh", "a finite refresh >= 0 [s] (0: never)", num(n.send_on_change_refresh));
  if (to_string(n.loss) == "unknown") throw std::invalid_argument("loss: expected a valid LossModel");
  check_probability("loss_probability", n.loss_probability);
  check_probability("p_good_to_bad", n.p_good_to_bad);
  check_probability("p_bad_to_good", n.p_bad_to_good);
  check_probability("loss_good", n.loss_good);
  check_probability("loss_bad", n.loss_bad);
}

// ---------------------------------------------------------------------------------------------------------------
ChannelEncoder::ChannelEncoder(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period)
    : net_(net), dim_(dim) {
  validate(net_);
  if (net_.send_on_change && net_.send_on_change_refresh > 0 && period > 0)
    refresh_steps_ = static_cast<std::uint64_t>(std::max(1LL, std::llround(net_.send_on_change_refresh / period)));
  if (dim < 1) fail("dim", "at least 1 component", std::to_string(dim));
  q_.reserve(static_cast<std::size_t>(dim));
  for (int i = 0; i < dim; ++i) q_.emplace_back(q);  // validates q
  reset();
}

void ChannelEncoder::reset() {
  for (auto& q : q_) q.reset();
  loss_rng_.seed(net_.seed);
  jitter_rng_.seed(splitmix64(net_.seed));
  bad_ = false;
  have_last_ = false;
  last_tx_k_.reset();
  last_sign_.assign(static_cast<std::size_t>(dim_), 0);
  last_level_.assign(static_cast<std::size_t>(dim_), 0);
  last_value_ = Eigen::VectorXd::Zero(dim_);
  counters_ = ChannelCounters{};
}

double ChannelEncoder::uniform01(std::mt19937_64& g) {
  // 53 random bits -> [0, 1); portable, unlike std::uniform_real_distribution.
  return std::ldexp(static_cast<double>(g() >> 11), -53);
}

Packet ChannelEncoder::encode(std::uint64_t k, const Eigen::VectorXd& y) {
  if (y.size() != dim_)
    throw std::invalid_argument("channel input: expected " + std::to_string(dim_) + " component(s), got " +
                                std::to_string(y.size()));
  Packet p;
  p.k = k;
  p.value.resize(dim_);
  p.sign.resize(static_cast<std::size_t>(dim_));
  p.level.resize(static_cast<std::size_t>(dim_));
  unsigned bits = 0;
  bool changed = !have_last_;
  for (int i = 0; i < dim_; ++i) {
    const auto u = static_cast<std::size_t>(i);
    const QuantizedValue qv = q_[u](y[i]);  // (2): component-wise quantization
    p.value[i] = qv.value;
    p.sign[u] = qv.sign;
    p.level[u] = qv.level;
    if (qv.saturated) {
      p.saturated = true;
      ++counters_.saturated_components;
    }
    bits += static_cast<unsigned>(q_[u].symbol_bits(qv));
    // For none/uniform-hysteresis the value is the symbol, so compare it too (exactly: a new value is a new symbol).
    if (qv.sign != last_sign_[u] || qv.level != last_level_[u] || !(qv.value == last_value_[i])) changed = true;
  }
  // Without loss feedback "changed since the last transmission" equals "changed since the previous sample".
  have_last_ = true;
  last_sign_ = p.sign;
  last_level_ = p.level;
  last_value_ = p.value;
  // Refresh: an unchanged value goes again once refresh_steps_ samples passed without a transmission.
  const bool refresh_due = refresh_steps_ > 0 && last_tx_k_ && k - *last_tx_k_ >= refresh_steps_;
  p.transmitted = !net_.send_on_change || changed || refresh_due;
  if (p.transmitted) last_tx_k_ = k;

  // Loss: the loss stream is drawn once per sample (twice for Gilbert-Elliott), transmitted or not.
  bool lost = false;
  const double u = uniform01(loss_rng_);
  switch (net_.loss) {
    case LossModel::None: break;
    case LossModel::Bernoulli: lost = u < net_.loss_probability; break;
    case LossModel::GilbertElliott: {
      lost = u < (bad_ ? net_.loss_bad : net_.loss_good);
      const double v = uniform01(loss_rng_);  // state transition for the next sample
      bad_ = bad_ ? !(v < net_.p_bad_to_good) : (v < net_.p_good_to_bad);
      break;
    }
  }
  p.dropped = p.transmitted && lost;
  p.delay = net_.delay + net_.jitter * uniform01(jitter_rng_);  // delay + U[0, jitter]
  p.bits = p.transmitted ? bits : 0U;

  ++counters_.samples;
  counters_.raw_bits += 64U * static_cast<std::uint64_t>(dim_);
  if (p.transmitted) ++counters_.transmissions;
  counters_.bits_sent += p.bits;
  if (p.dropped) ++counters_.drops;
  if (p.saturated) ++counters_.saturations;
  return p;
}

ChannelCounters& ChannelEncoder::counters() { return counters_; }
const ChannelCounters& ChannelEncoder::counters() const { return counters_; }
int ChannelEncoder::dim() const { return dim_; }
const NetworkConfig& ChannelEncoder::network() const { return net_; }
const Quantizer& ChannelEncoder::quantizer(int component) const { return q_.at(static_cast<std::size_t>(component)); }
bool ChannelEncoder::channel_bad() const { return bad_; }

// ---------------------------------------------------------------------------------------------------------------
LockstepLink::LockstepLink(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period,
                           Eigen::VectorXd initial)
    : enc_(q, net, dim, period), period_(period) {
  if (!(period > 0.0 && std::isfinite(period))) fail("period", "a finite period > 0 [s]", num(period));
  if (initial.size() != dim)
    fail("initial", std::to_string(dim) + " component(s)", std::to_string(initial.size()) + " component(s)");
  held_.value = std::move(initial);
  held_.sign.resize(static_cast<std::size_t>(dim));
  held_.level.assign(static_cast<std::size_t>(dim), 0);
  for (int i = 0; i < dim; ++i) held_.sign[static_cast<std::size_t>(i)] = sgn(held_.value[i]);
  held_.initial = true;
}

Delivery LockstepLink::step(std::uint64_t k, const Eigen::VectorXd& y) {
  const Packet& p = offer(k, y);
  if (p.transmitted) outcome(k, true, 0.0);
  return deliver(k);
}

const Packet& LockstepLink::offer(std::uint64_t k, const Eigen::VectorXd& y) {
  if (last_step_ && k <= *last_step_)
    throw std::invalid_argument("step: expected k > " + std::to_string(*last_step_) + ", got " + std::to_string(k));
  last_step_ = k;
  current_ = enc_.encode(k, y);
  if (current_.transmitted) on_medium_[k] = current_;
  return current_;
}

void LockstepLink::outcome(std::uint64_t source_k, bool delivered, double medium_delay) {
  const auto it = on_medium_.find(source_k);
  if (it == on_medium_.end())
    throw std::invalid_argument("outcome: no transmitted packet of sample " + std::to_string(source_k) +
                                " waits for the medium");
  if (delivered && !it->second.dropped) {
    const auto d =
        static_cast<std::uint64_t>(std::llround((it->second.delay + medium_delay) / period_));  // whole periods
    pending_.emplace(source_k + d, std::move(it->second));
  }
  on_medium_.erase(it);
}

Delivery LockstepLink::deliver(std::uint64_t k) {
  if (!last_step_ || k != *last_step_)
    throw std::invalid_argument("deliver: expected the step of the last offer, got " + std::to_string(k));
  const Packet& p = current_;
  // Of everything arriving by step k keep the newest sample, if it is newer than what is held.
  const Packet* best = nullptr;
  const auto end = pending_.upper_bound(k);
  for (auto it = pending_.begin(); it != end; ++it) {
    const Packet& c = it->second;
    if (held_source_ && c.k <= *held_source_) {
      ++discarded_;
      continue;
    }
    if (best) ++discarded_;
    if (!best || c.k > best->k) best = &c;
  }
  Delivery d;
  if (best) {
    held_.source_k = best->k;
    held_.value = best->value;
    held_.sign = best->sign;
    held_.level = best->level;
    held_.initial = false;
    held_.value_saturated = best->saturated;
    held_source_ = best->k;
    d = held_;
    d.fresh = true;
  } else {
    d = held_;
    d.held = true;
    ++holds_;
  }
  pending_.erase(pending_.begin(), end);
  d.k = k;
  d.dropped = p.dropped;
  d.saturated = p.saturated;
  d.transmitted = p.transmitted;
  d.bits = p.bits;
  return d;
}

const ChannelCounters& LockstepLink::counters() const {
  counters_ = enc_.counters();
  counters_.holds = holds_;
  counters_.discarded = discarded_;
  return counters_;
}

const ChannelEncoder& LockstepLink::encoder() const { return enc_; }
double LockstepLink::period() const { return period_; }
std::uint64_t LockstepLink::delay_steps() const {
  return static_cast<std::uint64_t>(std::llround(enc_.network().delay / period_));
}

}  // namespace ncs
