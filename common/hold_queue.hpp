// Real time: the samples a consumer received before their intended delivery (the channel published
// them clock.delivery_lead early, docs/TOPICS.md "Timing"), held until then. The consumer's main
// thread sleeps until next_due() on an absolute timer and acts on what pop_due() returns; a sample
// that arrives after its delivery instant is acted on at once by the caller and never held.
#pragma once

#include <cstdint>
#include <deque>
#include <iterator>
#include <limits>
#include <utility>
#include <vector>

namespace ncs {

template <typename T>
class HoldQueue {
 public:
  // lead_ns: how much before the delivery instant the channel publishes (delivery_lead_ns).
  explicit HoldQueue(std::int64_t lead_ns = 0) : lead_ns_(lead_ns) {}

  // A sample its channel intended for publication at intended_ns (0: no intended time, lockstep or
  // an external unit's), received at now_ns: held when its delivery instant (intended + the lead)
  // is still ahead, wake() called when the caller's timer must fire sooner; else act(item,
  // delivery) at once (delivery 0: none).
  template <typename Act, typename Wake>
  void receive(const T& item, std::int64_t intended_ns, std::int64_t now_ns, Act&& act, Wake&& wake) {
    const std::int64_t due = intended_ns > 0 ? intended_ns + lead_ns_ : 0;
    if (due <= now_ns) return act(item, due);
    if (push(due, item)) wake();
  }
  // act(item, delivery) for every held item due at now_ns, earliest first.
  template <typename Act>
  void release(std::int64_t now_ns, Act&& act) {
    for (const auto& [due, item] : pop_due(now_ns)) act(item, due);
  }

  // Holds `item` until due_ns (in due order; equal times keep their arrival order). True when it is
  // now the earliest held: the caller's timer must wake sooner.
  bool push(std::int64_t due_ns, T item) {
    auto it = held_.end();
    while (it != held_.begin() && std::prev(it)->first > due_ns) --it;
    const bool first = it == held_.begin();
    held_.insert(it, {due_ns, std::move(item)});
    return first;
  }
  // The items due at now_ns, earliest first, with their delivery instants.
  std::vector<std::pair<std::int64_t, T>> pop_due(std::int64_t now_ns) {
    std::vector<std::pair<std::int64_t, T>> out;
    while (!held_.empty() && held_.front().first <= now_ns) {
      out.push_back(std::move(held_.front()));
      held_.pop_front();
    }
    return out;
  }
  // When the earliest held item is due; the far future when none is held.
  std::int64_t next_due() const {
    return held_.empty() ? std::numeric_limits<std::int64_t>::max() : held_.front().first;
  }
  std::size_t size() const { return held_.size(); }

 private:
  std::int64_t lead_ns_;
  std::deque<std::pair<std::int64_t, T>> held_;
};

}  // namespace ncs
