// What a channel does besides quantizing: send-on-change, packet loss, delay, hold-last-value at the receiver.
#pragma once

#include <Eigen/Dense>

#include <cstdint>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "channel/quantizer.hpp"

namespace ncs {

struct Packet {  // what the sender produces for sample k
  std::uint64_t k{0};
  Eigen::VectorXd value;  // quantized values
  std::vector<int> sign;
  std::vector<long> level;
  bool saturated{false};    // any component saturated
  bool transmitted{false};  // false when send-on-change suppressed it
  bool dropped{false};      // lost by the loss model (only if transmitted)
  double delay{0.0};        // delay + jitter drawn for this packet [s] (drawn for every sample)
  unsigned bits{0};         // sum of symbol_bits over components if transmitted, else 0
};

struct ChannelCounters {
  std::uint64_t samples{0}, transmissions{0}, bits_sent{0}, raw_bits{0}, drops{0}, holds{0}, saturations{0};
  // Additions.
  std::uint64_t saturated_components{0};  // component saturations (saturations counts samples with any)
  std::uint64_t discarded{0};             // LockstepLink: arrivals older than (or superseded by) what is held
  std::uint64_t late{0};                  // RealtimeLink: anchored packets whose hops alone exceeded their delay
};

// Sender side: quantize, send-on-change, loss, delay draw. Deterministic for a given seed: loss and jitter use
// separate mt19937_64 streams, each drawn once per sample whether or not the packet is transmitted, so enabling
// send-on-change or jitter does not change the loss pattern of the other samples.
class ChannelEncoder {
 public:
  // period > 0: the sample period, which turns network.send_on_change_refresh into samples (0: no refresh).
  ChannelEncoder(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period = 0.0);
  // Throws std::invalid_argument on dimension mismatch.
  Packet encode(std::uint64_t k, const Eigen::VectorXd& y);
  // samples, transmissions, bits_sent, raw_bits (= 64*dim per sample), drops, saturations
  ChannelCounters& counters();
  const ChannelCounters& counters() const;

  // Additions.
  int dim() const;
  const NetworkConfig& network() const;
  const Quantizer& quantizer(int component) const;
  bool channel_bad() const;  // Gilbert-Elliott state for the next sample
  void reset();              // quantizer memories, send-on-change memory, RNG streams, channel state, counters

 private:
  static double uniform01(std::mt19937_64& g);

  NetworkConfig net_;
  int dim_;
  std::vector<Quantizer> q_;
  std::mt19937_64 loss_rng_, jitter_rng_;
  bool bad_{false};
  bool have_last_{false};
  std::uint64_t refresh_steps_{0};  // send-on-change: re-send after this many samples without a transmission (0: never)
  std::optional<std::uint64_t> last_tx_k_;
  std::vector<int> last_sign_;
  std::vector<long> last_level_;
  Eigen::VectorXd last_value_;
  ChannelCounters counters_;
};

struct Delivery {             // what the receiver holds at step k
  std::uint64_t k{0};         // receiver step
  std::uint64_t source_k{0};  // sample the held value came from (0 while the initial value is held)
  Eigen::VectorXd value;
  std::vector<int> sign;    // for the initial value: signs of it
  std::vector<long> level;  // for the initial value: 0
  bool fresh{false};        // a packet arrived at this step
  bool held{false};         // !fresh: receiver holds the last value (initially the configured initial value)
  // The following describe the packet of sample k itself (sender-side events of this step):
  bool dropped{false};      // the packet of sample k itself was dropped
  bool saturated{false};    // sample k saturated
  bool transmitted{false};  // sample k was transmitted
  unsigned bits{0};         // bits of sample k's packet
  // Additions.
  bool initial{false};          // the held value is still the configured initial value
  bool value_saturated{false};  // the held value came from a saturated sample
};

// Receiver side for lockstep clocks: a packet of sample k with drawn delay d_k arrives at step k + round(d_k/T);
// arrivals older than what is held are discarded; hold-last-value on no arrival.
class LockstepLink {
 public:
  LockstepLink(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period, Eigen::VectorXd initial);
  // Encode sample k, deliver what arrives at step k. k must increase from call to call.
  Delivery step(std::uint64_t k, const Eigen::VectorXd& y);

  // The same step in three parts for a channel on a shared medium (channel/medium.hpp, docs/NETWORKS.md):
  // offer() encodes sample k (a transmitted packet, lost or not, then waits for the medium: its
  // bits are the frame's payload); outcome() tells what the medium did with the packet of sample
  // source_k (delivered: it left the medium medium_delay after it was offered; it arrives at step
  // source_k + round((delay + jitter + medium_delay) / T) unless the loss model drops it); deliver()
  // returns what the receiver holds at step k. step() is offer, outcome(k, true, 0), deliver.
  const Packet& offer(std::uint64_t k, const Eigen::VectorXd& y);
  void outcome(std::uint64_t source_k, bool delivered, double medium_delay);
  Delivery deliver(std::uint64_t k);
  const ChannelCounters& counters() const;  // encoder counters plus holds and discarded

  // Additions.
  const ChannelEncoder& encoder() const;
  double period() const;
  std::uint64_t delay_steps() const;  // round(delay/T) of the fixed part

 private:
  ChannelEncoder enc_;
  double period_;
  std::multimap<std::uint64_t, Packet> pending_;  // by arrival step
  std::map<std::uint64_t, Packet> on_medium_;     // transmitted packets waiting for the medium's outcome, by k
  Packet current_;                                // the packet of the last offered sample
  std::optional<std::uint64_t> last_step_;
  std::optional<std::uint64_t> held_source_;
  Delivery held_;
  std::uint64_t holds_{0}, discarded_{0};
  mutable ChannelCounters counters_;
};

}  // namespace ncs
