// The wireless medium of channel/medium.hpp (mac: wireless, docs/NETWORKS.md): unslotted CSMA/CA
// with acknowledgements and retries after IEEE 802.15.4, over a radio channel with positions.
//
// Every attached channel is a sender and a receiver at the positions its frame carries (evaluated
// by the caller at the frame's offer, channel/medium_positions.hpp). A channel sends its frames one
// after another; for each frame:
//   CSMA/CA   NB = 0, BE = min_be; wait r * unit_backoff, r uniform in 0..2^BE - 1 (one draw), then
//             a clear channel assessment of cca_time: busy when the power of the transmissions on
//             the air during it, summed at the sender, reaches cca_threshold; busy: NB + 1,
//             BE = min(BE + 1, max_be), a new backoff, or the frame is dropped (channel_access)
//             once NB > max_backoffs; clear: the frame goes on the air turnaround later and lasts
//             preamble + (payload + overhead_bits) / bit_rate.
//   reception at its end: P_rx = tx_power - path_loss_p0 - 10 a log10(max(d, d0) / d0) [dBm]
//             (path_loss_expr: P_rx = tx_power - L(d), L the user's expression of d);
//             below sensitivity the frame is lost (PER = 1); else SINR = P_rx / (noise + the sum
//             of every other transmission overlapping it, at the receiver), PER = 1 - (1 - BER(SINR))^bits
//             (bits: payload + overhead), and one uniform draw u decides: received when u >= PER.
//   ACK       a received frame is delivered (its outcome: start and finish of this transmission)
//             and acknowledged: the ACK (preamble + ack_bits / bit_rate) starts ack_delay after
//             the frame and is received at the sender by the same rule (one draw). Acknowledged:
//             the frame is done. No ACK by ack_wait after the frame's end (or the ACK's end):
//             a retry (CSMA/CA anew), at most max_retries; then the frame is dropped (retries),
//             unless one of its transmissions was received already (delivered; the ACKs were lost).
// Events are handled in time order (equal times: the lower channel index) and every random draw
// comes from one seeded stream in that order, so a schedule depends only on the offers, not on how
// the caller splits the evaluation into horizons.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <random>
#include <vector>

#include "channel/medium.hpp"
#include "common/expr.hpp"

namespace ncs {

// The radio maths (docs/NETWORKS.md).
double distance(const Point& a, const Point& b);
double received_dbm(const MediumConfig& c, double d);  // P_rx at distance d [m] (the log-distance model)
// The distance beyond which P_rx < sensitivity: no frame is ever received there (the log-distance
// model; with path_loss_expr, where L(d) > tx_power - sensitivity).
double sensitivity_distance(const MediumConfig& c);
// path_loss_expr compiled: L(d) [dB] (throws ExpressionError naming the field).
std::unique_ptr<Expression> compile_path_loss(const std::string& text);
double bit_error_rate(BerModel m, double sinr);  // sinr: linear power ratio
double frame_error_rate(BerModel m, double sinr, unsigned bits);
inline double dbm_to_mw(double dbm) { return std::pow(10.0, dbm / 10.0); }

struct WirelessStats {
  std::uint64_t transmissions{0};  // data transmissions (every attempt)
  std::uint64_t data_lost{0};      // of those, not received
  std::uint64_t acks{0};
  std::uint64_t acks_lost{0};
  std::uint64_t busy_cca{0};  // CCAs that found the channel busy
};

class WirelessAir {
 public:
  WirelessAir(const MediumConfig& cfg, std::size_t channels);
  // Queues the frame; an idle channel starts CSMA/CA with it at its offer time. The caller has
  // handled every event before f.offer (Medium::offer).
  void offer(const MediumFrame& f);
  // Handles every event before horizon; delivered and dropped frames go to out.
  void run(double horizon, std::vector<FrameOutcome>& out, MediumStats& st);
  std::size_t waiting() const;             // frames not done (queued, in CSMA/CA, on the air, awaiting an ACK)
  std::size_t waiting(int channel) const;  // of one channel (its radio's buffer)
  // The frames not done and not delivered (fate Waiting, start = finish = offer), in channel order.
  void still_waiting(std::vector<FrameOutcome>& out) const;
  double frame_time(unsigned payload_bits) const;  // preamble + (payload + overhead) / bit_rate
  double ack_time() const;                         // preamble + ack_bits / bit_rate
  const WirelessStats& stats() const { return wstats_; }

 private:
  enum class Phase { Idle, Cca, DataEnd, AckEnd, Retry };
  struct Tx {
    std::uint64_t id{0};
    double start{0.0}, end{0.0};
    Point from;
  };
  struct Chan {
    std::deque<MediumFrame> q;  // the head is in progress unless phase is Idle
    Phase phase{Phase::Idle};
    double next{0.0};  // the time of the next event
    int nb{0}, be{0}, retries{0}, failed{0};
    bool delivered{false};
    Tx data, ack;  // the head's current transmission and ACK
  };
  void step(std::size_t c, std::vector<FrameOutcome>& out, MediumStats& st);
  void start_frame(std::size_t c, double t);
  void backoff(std::size_t c, double t);
  void done(std::size_t c, FrameFate fate, double t, std::vector<FrameOutcome>& out, MediumStats& st);
  bool busy(const Point& at, double t) const;
  bool received(const Tx& tx, const Point& at, unsigned bits);
  double rx_dbm(const Point& from, const Point& to) const;  // P_rx: the model or path_loss_expr
  void prune(double now);
  FrameOutcome outcome(std::size_t c, FrameFate fate) const;
  double uniform01();

  MediumConfig cfg_;
  std::unique_ptr<Expression> loss_;  // path_loss_expr (empty: the log-distance model)
  std::vector<Chan> ch_;
  std::vector<Tx> air_;  // transmissions (frames and ACKs) that may still overlap one that matters
  std::uint64_t next_id_{1};
  double noise_mw_{0.0};
  std::mt19937_64 rng_;
  WirelessStats wstats_;
};

}  // namespace ncs
