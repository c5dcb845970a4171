#include "channel/wireless.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace ncs {

double distance(const Point& a, const Point& b) { return std::hypot(a.x - b.x, a.y - b.y); }

double received_dbm(const MediumConfig& c, double d) {
  const double r = std::max(d, c.path_loss_d0) / c.path_loss_d0;
  return c.tx_power - c.path_loss_p0 - 10.0 * c.path_loss_exponent * std::log10(r);
}

double sensitivity_distance(const MediumConfig& c) {
  const double margin = c.tx_power - c.path_loss_p0 - c.sensitivity;  // [dB] at d0
  if (margin < 0) return 0.0;                                         // not even at d0
  if (c.path_loss_exponent <= 0) return std::numeric_limits<double>::infinity();
  return c.path_loss_d0 * std::pow(10.0, margin / (10.0 * c.path_loss_exponent));
}

double bit_error_rate(BerModel m, double sinr) {
  if (!(sinr > 0)) return 0.5;
  if (m == BerModel::Dbpsk) return std::min(0.5, 0.5 * std::exp(-sinr));
  // IEEE 802.15.4 Annex E, 2.4 GHz O-QPSK: BER = 8/15 * 1/16 * sum_{k=2}^{16} (-1)^k C(16,k) exp(20 SINR (1/k - 1)).
  double sum = 0.0, binom = 1.0;  // C(16, k)
  for (int k = 1; k <= 16; ++k) {
    binom = binom * static_cast<double>(16 - k + 1) / static_cast<double>(k);
    if (k < 2) continue;
    sum += (k % 2 == 0 ? 1.0 : -1.0) * binom * std::exp(20.0 * sinr * (1.0 / static_cast<double>(k) - 1.0));
  }
  return std::clamp(8.0 / 15.0 / 16.0 * sum, 0.0, 0.5);
}

double frame_error_rate(BerModel m, double sinr, unsigned bits) {
  const double ber = bit_error_rate(m, sinr);
  if (ber <= 0) return 0.0;
  return std::clamp(-std::expm1(static_cast<double>(bits) * std::log1p(-ber)), 0.0, 1.0);
}

std::unique_ptr<Expression> compile_path_loss(const std::string& text) {
  return std::make_unique<Expression>(text, std::vector<std::string>{"d"},
                                      "expected the path loss [dB] as an expression of the distance d [m]");
}

std::string path_loss_expr_error(const std::string& text) {
  if (text.empty()) return "";
  try {
    compile_path_loss(text);
  } catch (const ExpressionError& e) {
    return e.what();
  }
  return "";
}

WirelessAir::WirelessAir(const MediumConfig& cfg, std::size_t channels)
    : cfg_(cfg),
      loss_(cfg.path_loss_expr.empty() ? nullptr : compile_path_loss(cfg.path_loss_expr)),
      ch_(channels),
      noise_mw_(dbm_to_mw(cfg.noise_floor)),
      rng_(cfg.seed) {
  if (cfg_.max_be < cfg_.min_be) throw std::invalid_argument("max_be: expected max_be >= min_be");
  if (cfg_.min_be < 0 || cfg_.max_be > 30) throw std::invalid_argument("max_be: expected 0 <= min_be <= max_be <= 30");
}

double WirelessAir::frame_time(unsigned payload_bits) const {
  return cfg_.preamble + (static_cast<double>(payload_bits) + static_cast<double>(cfg_.overhead_bits)) / cfg_.bit_rate;
}
double WirelessAir::ack_time() const { return cfg_.preamble + static_cast<double>(cfg_.ack_bits) / cfg_.bit_rate; }

double WirelessAir::uniform01() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }

std::size_t WirelessAir::waiting() const {
  std::size_t n = 0;
  for (const auto& c : ch_) n += c.q.size();
  return n;
}

std::size_t WirelessAir::waiting(int channel) const { return ch_.at(static_cast<std::size_t>(channel)).q.size(); }

void WirelessAir::still_waiting(std::vector<FrameOutcome>& out) const {
  for (std::size_t c = 0; c < ch_.size(); ++c)
    for (std::size_t i = 0; i < ch_[c].q.size(); ++i) {
      if (i == 0 && ch_[c].phase != Phase::Idle && ch_[c].delivered) continue;  // already reported
      FrameOutcome o;
      const MediumFrame& f = ch_[c].q[i];
      o.channel = f.channel;
      o.k = f.k;
      o.offer = o.start = o.finish = f.offer;
      o.payload_bits = f.payload_bits;
      o.frame_bits = f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits);
      o.fate = FrameFate::Waiting;
      o.collisions = i == 0 ? ch_[c].failed : 0;
      out.push_back(o);
    }
}

FrameOutcome WirelessAir::outcome(std::size_t c, FrameFate fate) const {
  const Chan& h = ch_[c];
  const MediumFrame& f = h.q.front();
  FrameOutcome o;
  o.channel = f.channel;
  o.k = f.k;
  o.offer = f.offer;
  o.start = fate == FrameFate::Delivered ? h.data.start : f.offer;
  o.finish = fate == FrameFate::Delivered ? h.data.end : f.offer;
  o.payload_bits = f.payload_bits;
  o.frame_bits = f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits);
  o.fate = fate;
  o.collisions = h.failed;
  return o;
}

void WirelessAir::offer(const MediumFrame& f) {
  Chan& h = ch_.at(static_cast<std::size_t>(f.channel));
  h.q.push_back(f);
  if (h.phase == Phase::Idle) start_frame(static_cast<std::size_t>(f.channel), f.offer);
}

void WirelessAir::start_frame(std::size_t c, double t) {
  Chan& h = ch_[c];
  h.nb = 0;
  h.retries = 0;
  h.failed = 0;
  h.delivered = false;
  backoff(c, t);
}

// A random backoff of 0..2^BE - 1 units (BE = min_be at each new attempt), then the CCA.
void WirelessAir::backoff(std::size_t c, double t) {
  Chan& h = ch_[c];
  if (h.nb == 0) h.be = static_cast<int>(cfg_.min_be);
  const std::uint64_t window = std::uint64_t{1} << h.be;
  const auto r = static_cast<double>(rng_() % window);
  h.phase = Phase::Cca;
  h.next = t + r * cfg_.unit_backoff + cfg_.cca_time;
}

// The power on the air at `at` during the CCA that ends at t, against the threshold.
bool WirelessAir::busy(const Point& at, double t) const {
  double mw = 0.0;
  for (const Tx& o : air_)
    if (o.start < t && o.end > t - cfg_.cca_time) mw += dbm_to_mw(rx_dbm(o.from, at));
  return mw > 0.0 && 10.0 * std::log10(mw) >= cfg_.cca_threshold;
}

double WirelessAir::rx_dbm(const Point& from, const Point& to) const {
  const double d = distance(from, to);
  if (!loss_) return received_dbm(cfg_, d);
  const Eigen::Matrix<double, 1, 1> v(d);
  return cfg_.tx_power - (*loss_)(v);
}

// Whether a transmission is received at `at`: sensitivity, then SINR against the noise floor and
// every other transmission overlapping it; one draw whatever the error probability.
bool WirelessAir::received(const Tx& tx, const Point& at, unsigned bits) {
  const double p_rx = rx_dbm(tx.from, at);
  double interference = 0.0;
  for (const Tx& o : air_)
    if (o.id != tx.id && o.start < tx.end && o.end > tx.start) interference += dbm_to_mw(rx_dbm(o.from, at));
  const double sinr = dbm_to_mw(p_rx) / (noise_mw_ + interference);
  const double per = p_rx < cfg_.sensitivity ? 1.0 : frame_error_rate(cfg_.ber, sinr, bits);
  return uniform01() >= per;
}

void WirelessAir::done(std::size_t c, FrameFate fate, double t, std::vector<FrameOutcome>& out, MediumStats& st) {
  Chan& h = ch_[c];
  if (fate != FrameFate::Delivered && !h.delivered) {
    out.push_back(outcome(c, fate));
    ++st.drops;
  }
  h.q.pop_front();
  h.phase = Phase::Idle;
  if (!h.q.empty()) start_frame(c, std::max(t, h.q.front().offer));
}

void WirelessAir::step(std::size_t c, std::vector<FrameOutcome>& out, MediumStats& st) {
  Chan& h = ch_[c];
  const double t = h.next;
  const MediumFrame& f = h.q.front();
  switch (h.phase) {
    case Phase::Idle: return;
    case Phase::Cca:
      if (!busy(f.from, t)) {
        h.data = Tx{next_id_++, t + cfg_.turnaround, t + cfg_.turnaround + frame_time(f.payload_bits), f.from};
        air_.push_back(h.data);
        ++wstats_.transmissions;
        st.busy_time += h.data.end - h.data.start;
        h.phase = Phase::DataEnd;
        h.next = h.data.end;
        return;
      }
      ++wstats_.busy_cca;
      ++h.nb;
      h.be = std::min(h.be + 1, static_cast<int>(cfg_.max_be));
      if (h.nb > cfg_.max_backoffs) return done(c, FrameFate::ChannelAccess, t, out, st);
      return backoff(c, t);
    case Phase::DataEnd:
      if (received(h.data, f.to, f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits))) {
        if (!h.delivered) {
          h.delivered = true;
          out.push_back(outcome(c, FrameFate::Delivered));
          ++st.delivered;
        }
        h.ack = Tx{next_id_++, t + cfg_.ack_delay, t + cfg_.ack_delay + ack_time(), f.to};
        air_.push_back(h.ack);
        ++wstats_.acks;
        st.busy_time += h.ack.end - h.ack.start;
        h.phase = Phase::AckEnd;
        h.next = h.ack.end;
      } else {
        ++wstats_.data_lost;
        ++h.failed;
        ++st.collisions;
        h.phase = Phase::Retry;
        h.next = t + cfg_.ack_wait;
      }
      prune(t);
      return;
    case Phase::AckEnd:
      if (received(h.ack, f.from, static_cast<unsigned>(cfg_.ack_bits)))
        return done(c, FrameFate::Delivered, t, out, st);
      ++wstats_.acks_lost;
      ++h.failed;
      ++st.collisions;
      h.phase = Phase::Retry;
      h.next = std::max(t, h.data.end + cfg_.ack_wait);
      return;
    case Phase::Retry:
      if (h.retries >= cfg_.max_retries) return done(c, FrameFate::Retries, t, out, st);
      ++h.retries;
      h.nb = 0;
      return backoff(c, t);
  }
}

void WirelessAir::run(double horizon, std::vector<FrameOutcome>& out, MediumStats& st) {
  while (true) {
    std::size_t best = ch_.size();
    double t = std::numeric_limits<double>::infinity();
    for (std::size_t c = 0; c < ch_.size(); ++c)
      if (ch_[c].phase != Phase::Idle && ch_[c].next < t) t = ch_[c].next, best = c;
    if (best == ch_.size() || !(t < horizon)) return;
    step(best, out, st);
  }
}

// Drops the transmissions that ended before anything still to be decided: a CCA from now on looks
// back cca_time, a frame or ACK on the air overlaps only what ends after its start.
void WirelessAir::prune(double now) {
  if (air_.size() < 64) return;
  double keep = now - cfg_.cca_time;
  for (const Chan& h : ch_) {
    if (h.phase == Phase::DataEnd) keep = std::min(keep, h.data.start);
    if (h.phase == Phase::AckEnd) keep = std::min(keep, h.ack.start);
  }
  air_.erase(std::remove_if(air_.begin(), air_.end(), [keep](const Tx& o) { return o.end <= keep; }), air_.end());
}

}  // namespace ncs
