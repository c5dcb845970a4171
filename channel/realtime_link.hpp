// The real-time channel of Fig. 1 without DDS: each sample is encoded (quantizer, send-on-change,
// loss, delay + jitter: ChannelEncoder) and, unless suppressed or dropped, delivered when its
// delay has passed; packets are delivered in arrival order (jitter may reorder them) and a
// packet older than what the receiver already holds is discarded (the receiver keeps the newer
// value). ncs-channel (channel_node.cpp) publishes what poll() returns and sleeps until
// next_due(); Tag is what travels with the packet untouched (the node's sample header).
// The lockstep channel is LockstepLink (network.hpp).
#pragma once

#include <cstdint>
#include <deque>
#include <iterator>
#include <limits>
#include <vector>

#include "channel/network.hpp"

namespace ncs {

template <typename Tag>
class RealtimeLink {
 public:
  struct Delivery {
    Tag tag;
    Packet packet;
  };

  // period: the sample period (send-on-change refresh in samples; 0: no refresh).
  RealtimeLink(const QuantizerConfig& q, const NetworkConfig& net, int dim, double period = 0.0)
      : encoder_(q, net, dim, period) {}

  // Sample k arrives at now_ns. Returns the deliveries due at once (a packet without delay when
  // nothing is queued); otherwise the packet waits in the queue. first_due: set true when the
  // packet became the earliest queued (the caller's timer must wake earlier).
  std::vector<Delivery> send(std::uint64_t k, const Eigen::VectorXd& y, const Tag& tag, std::int64_t now_ns,
                             bool* first_due = nullptr) {
    std::vector<Delivery> out;
    Packet pk = encoder_.encode(k, y);
    if (!pk.transmitted || pk.dropped) return out;
    Pending p{now_ns + static_cast<std::int64_t>(pk.delay * 1e9), Delivery{tag, std::move(pk)}};
    if (p.due_ns <= now_ns && queue_.empty()) {
      if (accept(p.d.packet)) out.push_back(std::move(p.d));
      return out;
    }
    auto it = queue_.end();
    while (it != queue_.begin() && std::prev(it)->due_ns > p.due_ns) --it;
    if (first_due) *first_due = it == queue_.begin();
    queue_.insert(it, std::move(p));
    return out;
  }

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
    return c;
  }
  std::uint64_t delivered() const { return delivered_; }
  std::uint64_t late_discards() const { return late_discards_; }
  std::size_t queued() const { return queue_.size(); }

 private:
  struct Pending {
    std::int64_t due_ns;
    Delivery d;
  };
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
  bool delivered_any_{false};
  std::uint64_t last_delivered_k_{0};
  std::uint64_t delivered_{0};
  std::uint64_t late_discards_{0};
};

}  // namespace ncs
