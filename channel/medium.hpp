// A shared network medium without DDS: a discrete-event model of one rate-limited medium that
// several channels (a loop's uplink and downlink, several loops) contend for. A frame's time on
// the medium is (payload + overhead_bits) / bit_rate; the MAC decides who goes next:
//   fifo      one queue, first offered first served (a switched link);
//   priority  at every instant the medium falls idle the waiting frame of the lowest priority value
//             wins (CAN arbitration; equal values: the lower channel index), a started frame is not
//             pre-empted;
//   tdma      a cycle of fixed slots, each owned by one channel: a channel's frame starts at the
//             beginning of its next slot (one frame per slot; a frame longer than the slot is dropped);
//   csma      1-persistent carrier sense: a channel with a frame starts at once when the medium is
//             idle, waits for the end of a transmission it senses; starts closer than `propagation`
//             collide: the medium is busy until the last colliding start + propagation, each
//             colliding frame backs off r * backoff_slot, r uniform in [0, 2^min(attempts,10) - 1]
//             (seeded stream, drawn in channel order), and is dropped after max_attempts collisions;
//   round_robin  token passing: a token visits the channels in cycle order (`schedule`), starting
//             with the first at t = 0; its holder sends the head of its queue if it was offered by
//             then (one frame per visit), and passing the token on takes one minimum frame,
//             (overhead_bits + 1) / bit_rate, after the frame or at once;
//   fdma      frequency division: the bit rate is split into equal bands, owned as `schedule`
//             says (empty: one band per channel); each channel sends its frames one after another
//             at its bands' share of the bit rate, whatever the other channels do;
//   switched  a star of full-duplex links at bit_rate through a store-and-forward switch: a
//             channel's frame crosses the link of its `from` port (frames of one port one after
//             another, in offer order), waits switch_latency once wholly received, then joins the
//             output queue of its `to` port (first come first served; a full queue drops it:
//             `queue` per port, or all ports together with shared_buffer) and crosses that
//             port's link. start = the first bit on the input link, finish = the last bit out.
//   wireless  unslotted CSMA/CA with ACK and retries (IEEE 802.15.4-like, channel/wireless.hpp):
//             radios at positions, log-distance path loss, SINR against the noise floor and
//             every other transmission on the air, frame errors from SINR and length, seeded.
//             start/finish: the transmission that was received (its first and last bit).
// Each channel's frames keep their order. `queue` bounds the frames waiting (all channels
// together; switched: the output queues; wireless: each channel's radio): a frame offered to a full queue is dropped.
//
// Time only moves forward: offer() takes frames in non-decreasing offer time, advance(h) decides
// every start before h (csma: before h - propagation, so a start is decided only when every frame
// that could collide with it has been offered). A decision never depends on a frame offered later,
// so evaluating lazily to horizons gives the same schedule as any other order of the same calls:
// ncs-sim and ncs-medium (one process per medium, over DDS) drive the same class and get the same
// schedule (docs/NETWORKS.md).
#pragma once

#include <cstdint>
#include <deque>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <memory>

#include "channel/medium_config.hpp"

namespace ncs {

struct Point {  // [m]
  double x{0.0}, y{0.0};
};

struct MediumFrame {         // what a channel offers
  int channel{0};            // index of the channel on this medium
  std::uint64_t k{0};        // the sample
  double offer{0.0};         // when it is offered [s]
  unsigned payload_bits{0};  // the quantizer's symbol bits of the sample
  int priority{0};           // priority mac: the lower value wins
  Point from, to;            // wireless: the sender's and the receiver's position at the offer
};

// Waiting: at the end of the run. Retries and ChannelAccess: wireless, no ACK after the last retry
// and a busy channel at every CCA.
enum class FrameFate { Delivered, QueueFull, SlotTooShort, Collisions, Waiting, Retries, ChannelAccess };
std::string to_string(FrameFate f);

struct FrameOutcome {
  int channel{0};
  std::uint64_t k{0};
  double offer{0.0}, start{0.0}, finish{0.0};  // start/finish of the successful transmission (= offer when dropped)
  unsigned payload_bits{0}, frame_bits{0};
  FrameFate fate{FrameFate::Delivered};
  int collisions{0};  // csma: collisions; wireless: failed attempts (data or ACK lost)
  bool delivered() const { return fate == FrameFate::Delivered; }
  double queue_delay() const { return start - offer; }    // waiting (queue, arbitration, slots, backoff)
  double medium_delay() const { return finish - offer; }  // what the medium adds to the channel's delay
};

struct MediumStats {
  std::uint64_t frames{0};  // offered
  std::uint64_t delivered{0};
  std::uint64_t drops{0};       // queue full, too long for the slot, too many collisions
  std::uint64_t collisions{0};  // collision events (csma)
  double offered_time{0.0};     // sum of the frame times of every offered frame [s]
  double busy_time{0.0};        // frame times of the delivered frames plus time lost in collisions [s]
                                // (wireless: every transmission and ACK on the air)
};

class WirelessAir;

class Medium {
 public:
  // channels: the names of the attached channels by index ("LOOP.uplink"), used by tdma's schedule
  // (empty schedule: each channel owns one slot, in index order). Throws std::invalid_argument
  // naming the field for a schedule entry that is no attached channel or a channel without a slot.
  // ports (switched only): each channel's (from, to) port names, by index (empty: each channel
  // from a port of its own to a port of its own); a channel whose from and to are one port is refused.
  Medium(const MediumConfig& cfg, std::vector<std::string> channels,
         std::vector<std::pair<std::string, std::string>> ports = {});
  ~Medium();
  Medium(Medium&&) noexcept;
  Medium& operator=(Medium&&) noexcept;

  // Offers a frame (decides every start before its offer time first). Offer times must not
  // decrease; payload_bits > 0. Throws std::invalid_argument otherwise.
  void offer(const MediumFrame& f);
  // Decides every start before horizon and returns the outcomes that became known since the last
  // call (dropped frames and transmissions, in the order they were decided).
  std::vector<FrameOutcome> advance(double horizon);

  double frame_time(unsigned payload_bits) const;  // (payload + overhead_bits) / bit_rate
  // The frame's time as the channel sends it: frame_time, or over its bands' share (fdma).
  double frame_time_on(int channel, unsigned payload_bits) const;
  double token_time() const { return token_time_; }  // round_robin: passing the token on
  const MediumStats& stats() const { return stats_; }
  std::size_t waiting() const;  // frames offered, not yet started
  std::vector<FrameOutcome> still_waiting()
      const;  // those frames (fate Waiting, start = finish = offer), in channel order
  const MediumConfig& config() const { return cfg_; }
  const WirelessAir* air() const { return air_.get(); }  // wireless: the radio model (else nullptr)
  const std::vector<std::string>& channels() const { return channels_; }

 private:
  struct Waiting {
    MediumFrame f;
    std::uint64_t seq{0};  // offer order (fifo)
    double ready{0.0};     // csma: when it next tries
    int collisions{0};
  };
  void run(double horizon);
  bool step_queue(double horizon);  // fifo, priority
  template <typename When>
  bool start_earliest(double horizon, When when);
  bool step_tdma(double horizon);
  bool step_csma(double horizon);
  bool step_round_robin(double horizon);
  bool step_fdma(double horizon);
  bool step_switched(double horizon);
  std::unique_ptr<WirelessAir> air_;  // wireless
  void setup_ports(std::vector<std::pair<std::string, std::string>> ports);
  double earliest_offer() const;      // of the heads of the queues (infinity when none waits)
  void start(int channel, double t);  // the channel's head starts at t
  void drop(const Waiting& w, FrameFate why);
  // The outcome of a frame that never started (dropped or still waiting): start = finish = offer.
  FrameOutcome unsent(const Waiting& w, FrameFate fate) const;
  double next_slot_start(int channel, double t) const;

  MediumConfig cfg_;
  std::vector<std::string> channels_;
  std::vector<std::deque<Waiting>> queues_;  // per channel, in offer order
  std::uint64_t seq_{0};
  double busy_until_{0.0};
  double decided_{-std::numeric_limits<double>::infinity()};  // starts before this are decided
  double last_offer_{-std::numeric_limits<double>::infinity()};
  std::vector<int> slot_owner_;                 // tdma, round_robin, fdma: owner of each position of the cycle
  std::vector<std::vector<long>> owned_slots_;  // tdma: slot positions of each channel
  // round_robin: the token reaches cycle position (anchor_pos_ + hops_) % cycle at anchor_t_ +
  // hops_ * token_time_ (an integer count of passes since the last frame, so that the times are
  // the same however the evaluation is split into horizons).
  double token_time_{0.0}, anchor_t_{0.0};
  std::int64_t hops_{0};
  long anchor_pos_{0};
  std::vector<double> band_rate_;     // fdma: each channel's bit rate
  std::vector<double> channel_busy_;  // fdma: when each channel's band falls free
  // switched: ports by index, each channel's input and output port, the links' busy times, the
  // frames received by the switch (arriving at their output queue at `arrive`) and the queues.
  struct InSwitch {
    Waiting w;
    double start{0.0}, arrive{0.0};
  };
  std::vector<std::string> port_names_;
  std::vector<int> in_port_, out_port_;
  std::vector<double> in_busy_, out_busy_;
  std::vector<InSwitch> crossing_;               // through the switch, not yet in an output queue
  std::vector<std::deque<InSwitch>> out_queue_;  // per output port, in arrival order
  std::size_t queued_out() const;
  double backoff_slot_{0.0};
  std::mt19937_64 rng_;
  std::vector<FrameOutcome> out_;
  MediumStats stats_;
};

}  // namespace ncs
