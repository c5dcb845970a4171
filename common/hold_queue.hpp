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
  std::int64_t next_due() const { return held_.empty() ? std::numeric_limits<std::int64_t>::max() : held_.front().first; }
  std::size_t size() const { return held_.size(); }

 private:
  std::deque<std::pair<std::int64_t, T>> held_;
};

}  // namespace ncs
