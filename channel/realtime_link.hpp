// The real-time channel of Fig. 1 without DDS: each sample is encoded (quantizer, send-on-change,
// loss, delay + jitter: ChannelEncoder) and, unless suppressed or dropped, delivered when its
// delay has passed; packets are delivered in arrival order (jitter may reorder them) and a
// packet older than what the receiver already holds is discarded (the receiver keeps the newer
// value). ncs-channel (channel_node.cpp) publishes what poll() returns and sleeps until
// next_due(); Tag is what travels with the packet untouched (the node's sample header).
// Anchoring (clock.anchoring, docs/TOPICS.md "Timing"): a packet is intended at its base time (the
// intended publication of the sample it carries, the sender's header.intended_ns) plus its delay
// (network delay + jitter, + the medium's delay on a shared medium); anchored, it is due then, so
// the emulator's own hops before it are absorbed while they are shorter than the delay; a packet
// whose hops alone exceed it is late: due at once, and counted. Not anchored: due at arrival +
// delay (the hops add to the delay), still intended at base + delay.
// Lead (clock.delivery_lead, downlink only): a packet is intended for publication `lead` before its
// delivery (base + delay - lead); the receiver (the actuator) holds it until the delivery, so the
// hop to the receiver is absorbed as well while it is shorter than the lead.
// The lockstep channel is LockstepLink (network.hpp).
#pragma once

#include <cmath>
#include <cstdint>
#include <deque>
#include <iterator>
#include <limits>
#include <map>
#include <vector>

#include "channel/network.hpp"

namespace ncs {

template <typename Tag>
class RealtimeLink {
 public:
  struct Delivery {
    Tag tag;
    Packet packet;
    std::int64_t intended_ns{0};  // its intended publication: the emulated delivery (base + delay) less the lead
  };

  // period: the sample period (send-on-change refresh in samples; 0: no refresh).
  RealtimeLink(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period = 0.0)
      : encoder_(q, net, dim, period) {}

  // Publish each packet lead_ns before its intended delivery (anchored only; see above).
  void set_lead(std::int64_t lead_ns) { lead_ns_ = lead_ns; }

  // Sample k arrives at now_ns. Returns the deliveries due at once (a packet without delay when
  // nothing is queued); otherwise the packet waits in the queue. first_due: set true when the
  // packet became the earliest queued (the caller's timer must wake earlier).
  std::vector<Delivery> send(std::uint64_t k, const Eigen::VectorXd& y, const Tag& tag, std::int64_t now_ns,
                             bool* first_due = nullptr) {
    return send(k, y, tag, now_ns, now_ns, true, first_due);
  }
  // The same, anchored at base_ns (the sample's intended arrival) or, with anchored false, at now_ns.
  std::vector<Delivery> send(std::uint64_t k, const Eigen::VectorXd& y, const Tag& tag, std::int64_t now_ns,
                             std::int64_t base_ns, bool anchored, bool* first_due = nullptr) {
    std::vector<Delivery> out;
    Packet pk = encoder_.encode(k, y);
    if (!pk.transmitted || pk.dropped) return out;
    schedule(Delivery{tag, std::move(pk), 0}, base_ns, anchored, now_ns, first_due, out);
    return out;
  }

  // A channel on a shared medium (docs/NETWORKS.md), in two parts. offer(): sample k arrives and is
  // encoded; a transmitted packet (lost by the loss model or not: it occupies the medium either
  // way) waits for the medium and offer() returns it (nullptr: nothing to send). outcome(): the
  // medium reports at now_ns what became of the frame of sample k; a delivered frame not lost by the
  // loss model is then delivered after the channel's own delay + jitter, like send().
  // base_ns: the sample's intended arrival (see anchoring above; 0: its offer is the base).
  const Packet* offer(std::uint64_t k, const Eigen::VectorXd& y, const Tag& tag, std::int64_t base_ns = 0) {
    Packet pk = encoder_.encode(k, y);
    if (!pk.transmitted) return nullptr;
    // A report the best-effort control path lost leaves a packet behind: forget it after 1024 samples.
    if (k > kMediumMemory) on_medium_.erase(on_medium_.begin(), on_medium_.lower_bound(k - kMediumMemory));
    const auto it = on_medium_.insert_or_assign(k, OnMedium{Delivery{tag, std::move(pk), 0}, base_ns}).first;
    return &it->second.d.packet;
  }
  std::vector<Delivery> outcome(std::uint64_t k, bool delivered, std::int64_t now_ns, bool* first_due = nullptr) {
    return outcome(k, delivered, now_ns, -1.0, true, first_due);
  }
  // medium_delay: the frame's time on the medium [s] (finish - offer); < 0: unknown, the report's
  // arrival is the base. Anchored, the packet is due at its base + medium delay + its own delay.
  std::vector<Delivery> outcome(std::uint64_t k, bool delivered, std::int64_t now_ns, double medium_delay,
                                bool anchored, bool* first_due = nullptr) {
    std::vector<Delivery> out;
    const auto it = on_medium_.find(k);
    if (it == on_medium_.end()) return out;  // already reported, or forgotten (older than kMediumMemory samples)
    OnMedium m = std::move(it->second);
    on_medium_.erase(it);
    const std::int64_t base = medium_delay >= 0 && m.base_ns > 0
                                  ? m.base_ns + static_cast<std::int64_t>(std::llround(medium_delay * 1e9))
                                  : now_ns;
    if (delivered && !m.d.packet.dropped) schedule(std::move(m.d), base, anchored, now_ns, first_due, out);
    return out;
  }
  std::size_t on_medium() const { return on_medium_.size(); }

  // The queued packets due at now_ns, in arrival order, late ones discarded.
  std::vector<Delivery> poll(std::int64_t now_ns) {
    std::vector<Delivery> out;
    while (!queue_.empty() && queue_.front().due_ns <= now_ns) {
      if (accept(queue_.front().d.packet)) out.push_back(std::move(queue_.front().d));
      queue_.pop_front();
    }
    return out;
  }

  // When the earliest queued packet is due; the far future when none is.
  std::int64_t next_due() const {
    return queue_.empty() ? std::numeric_limits<std::int64_t>::max() : queue_.front().due_ns;
  }

  // The encoder's counters; holds = samples the receiver did not get fresh (not delivered).
  ChannelCounters counters() const {
    ChannelCounters c = encoder_.counters();
    c.holds = c.samples - delivered_;
    c.late = late_;
    return c;
  }
  std::uint64_t delivered() const { return delivered_; }
  std::uint64_t late_discards() const { return late_discards_; }
  // Anchored packets whose hops alone took longer than their delay less the lead (published at once, late).
  std::uint64_t late() const { return late_; }
  std::size_t queued() const { return queue_.size(); }

 private:
  struct Pending {
    std::int64_t due_ns;
    Delivery d;
  };
  struct OnMedium {
    Delivery d;
    std::int64_t base_ns{0};
  };
  // Delivers d after its delay from base_ns (anchored) or now_ns: at once when it is due and nothing
  // is queued, else in arrival order.
  void schedule(Delivery d, std::int64_t base_ns, bool anchored, std::int64_t now_ns, bool* first_due,
                std::vector<Delivery>& out) {
    const auto delay_ns = static_cast<std::int64_t>(d.packet.delay * 1e9);
    d.intended_ns = base_ns + delay_ns - (anchored ? lead_ns_ : 0);
    const std::int64_t due = anchored ? d.intended_ns : now_ns + delay_ns;
    if (anchored && due < now_ns) late_++;
    Pending p{due, std::move(d)};
    if (p.due_ns <= now_ns && queue_.empty()) {
      if (accept(p.d.packet)) out.push_back(std::move(p.d));
      return;
    }
    auto it = queue_.end();
    while (it != queue_.begin() && std::prev(it)->due_ns > p.due_ns) --it;
    if (first_due) *first_due = it == queue_.begin();
    queue_.insert(it, std::move(p));
  }
  bool accept(const Packet& p) {
    if (delivered_any_ && p.k <= last_delivered_k_) {
      late_discards_++;
      return false;
    }
    delivered_any_ = true;
    last_delivered_k_ = p.k;
    delivered_++;
    return true;
  }

  ChannelEncoder encoder_;
  std::deque<Pending> queue_;
  std::map<std::uint64_t, OnMedium> on_medium_;  // transmitted packets waiting for the medium, by k
  static constexpr std::uint64_t kMediumMemory = 1024;
  bool delivered_any_{false};
  std::uint64_t last_delivered_k_{0};
  std::uint64_t delivered_{0};
  std::uint64_t late_discards_{0};
  std::uint64_t late_{0};
  std::int64_t lead_ns_{0};
};

}  // namespace ncs
