#include "channel/medium.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "common/enum_names.hpp"

namespace ncs {

namespace {
constexpr std::pair<MacKind, const char*> kMacNames[] = {
    {MacKind::Fifo, "fifo"}, {MacKind::Priority, "priority"}, {MacKind::Tdma, "tdma"}, {MacKind::Csma, "csma"}};
constexpr std::pair<FrameFate, const char*> kFateNames[] = {{FrameFate::Delivered, "delivered"},
                                                            {FrameFate::QueueFull, "queue_full"},
                                                            {FrameFate::SlotTooShort, "slot_too_short"},
                                                            {FrameFate::Collisions, "collisions"},
                                                            {FrameFate::Waiting, "waiting"}};
}  // namespace

MacKind parse_mac_kind(const std::string& s) {
  if (const auto m = enum_parse(kMacNames, s)) return *m;
  throw std::invalid_argument("mac: expected one of fifo, priority, tdma, csma, got \"" + s + "\"");
}
std::string to_string(MacKind m) { return enum_name(kMacNames, m, "unknown"); }
std::string to_string(FrameFate f) { return enum_name(kFateNames, f, "unknown"); }

Medium::Medium(const MediumConfig& cfg, std::vector<std::string> channels)
    : cfg_(cfg), channels_(std::move(channels)), queues_(channels_.size()), rng_(cfg.seed) {
  if (!(cfg_.bit_rate > 0 && std::isfinite(cfg_.bit_rate)))
    throw std::invalid_argument("bit_rate: expected a finite bit rate > 0 bit/s");
  if (cfg_.queue < 1) throw std::invalid_argument("queue: expected at least 1 frame");
  backoff_slot_ = cfg_.backoff_slot > 0 ? cfg_.backoff_slot : static_cast<double>(cfg_.overhead_bits + 1) / cfg_.bit_rate;
  if (cfg_.mac == MacKind::Tdma) {
    if (!(cfg_.slot > 0)) throw std::invalid_argument("slot: expected a slot length > 0 s for mac tdma");
    owned_slots_.resize(channels_.size());
    if (cfg_.schedule.empty()) {
      for (std::size_t c = 0; c < channels_.size(); ++c) slot_owner_.push_back(static_cast<int>(c));
    } else {
      for (const auto& name : cfg_.schedule) {
        const auto it = std::find(channels_.begin(), channels_.end(), name);
        if (it == channels_.end())
          throw std::invalid_argument("schedule: '" + name + "' is no channel attached to this medium (LOOP.uplink or LOOP.downlink)");
        slot_owner_.push_back(static_cast<int>(it - channels_.begin()));
      }
    }
    for (std::size_t p = 0; p < slot_owner_.size(); ++p)
      owned_slots_[static_cast<std::size_t>(slot_owner_[p])].push_back(static_cast<long>(p));
    for (std::size_t c = 0; c < channels_.size(); ++c)
      if (owned_slots_[c].empty())
        throw std::invalid_argument("schedule: channel '" + channels_[c] + "' is attached to this medium but owns no slot");
  }
}

double Medium::frame_time(unsigned payload_bits) const {
  return (static_cast<double>(payload_bits) + static_cast<double>(cfg_.overhead_bits)) / cfg_.bit_rate;
}

std::size_t Medium::waiting() const {
  std::size_t n = 0;
  for (const auto& q : queues_) n += q.size();
  return n;
}

std::vector<FrameOutcome> Medium::still_waiting() const {
  std::vector<FrameOutcome> out;
  for (const auto& q : queues_)
    for (const auto& w : q) out.push_back(unsent(w, FrameFate::Waiting));
  return out;
}

FrameOutcome Medium::unsent(const Waiting& w, FrameFate fate) const {
  FrameOutcome o;
  o.channel = w.f.channel;
  o.k = w.f.k;
  o.offer = o.start = o.finish = w.f.offer;
  o.payload_bits = w.f.payload_bits;
  o.frame_bits = w.f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits);
  o.fate = fate;
  o.collisions = w.collisions;
  return o;
}

void Medium::offer(const MediumFrame& f) {
  if (f.channel < 0 || static_cast<std::size_t>(f.channel) >= queues_.size())
    throw std::invalid_argument("offer: channel index " + std::to_string(f.channel) + " is not attached");
  if (!(f.offer >= last_offer_) || !std::isfinite(f.offer))
    throw std::invalid_argument("offer: offer times must not decrease");
  if (f.payload_bits == 0) throw std::invalid_argument("offer: a frame carries at least one payload bit");
  run(f.offer);
  if (f.offer < decided_) throw std::invalid_argument("offer: the medium has already decided past this offer time");
  last_offer_ = f.offer;
  const double tx = frame_time(f.payload_bits);
  ++stats_.frames;
  stats_.offered_time += tx;
  Waiting w{f, seq_++, f.offer, 0};
  if (waiting() >= static_cast<std::size_t>(cfg_.queue)) return drop(w, FrameFate::QueueFull);
  if (cfg_.mac == MacKind::Tdma && tx > cfg_.slot) return drop(w, FrameFate::SlotTooShort);
  queues_[static_cast<std::size_t>(f.channel)].push_back(w);
}

std::vector<FrameOutcome> Medium::advance(double horizon) {
  run(horizon);
  std::vector<FrameOutcome> out;
  out.swap(out_);
  return out;
}

void Medium::run(double horizon) {
  if (!(horizon > decided_)) return;
  switch (cfg_.mac) {
    case MacKind::Fifo:
    case MacKind::Priority:
      while (step_queue(horizon)) {
      }
      decided_ = horizon;
      break;
    case MacKind::Tdma:
      while (step_tdma(horizon)) {
      }
      decided_ = horizon;
      break;
    case MacKind::Csma:
      while (step_csma(horizon)) {
      }
      decided_ = std::max(decided_, horizon - cfg_.propagation);
      break;
  }
}

void Medium::drop(const Waiting& w, FrameFate why) {
  ++stats_.drops;
  out_.push_back(unsent(w, why));
}

void Medium::start(int channel, double t) {
  auto& q = queues_[static_cast<std::size_t>(channel)];
  const Waiting w = q.front();
  q.pop_front();
  const double tx = frame_time(w.f.payload_bits);
  FrameOutcome o;
  o.channel = channel;
  o.k = w.f.k;
  o.offer = w.f.offer;
  o.start = t;
  o.finish = t + tx;
  o.payload_bits = w.f.payload_bits;
  o.frame_bits = w.f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits);
  o.collisions = w.collisions;
  busy_until_ = o.finish;
  ++stats_.delivered;
  stats_.busy_time += tx;
  if (!q.empty()) q.front().ready = std::max(q.front().f.offer, o.finish);
  out_.push_back(o);
}

// fifo and priority: when the medium is free, the best waiting frame offered by then starts.
bool Medium::step_queue(double horizon) {
  double earliest = std::numeric_limits<double>::infinity();
  for (const auto& q : queues_)
    if (!q.empty()) earliest = std::min(earliest, q.front().f.offer);
  if (!std::isfinite(earliest)) return false;
  const double t = std::max(busy_until_, earliest);
  if (!(t < horizon)) return false;
  int best = -1;
  for (std::size_t c = 0; c < queues_.size(); ++c) {
    if (queues_[c].empty() || queues_[c].front().f.offer > t) continue;
    if (best < 0) {
      best = static_cast<int>(c);
      continue;
    }
    const Waiting& a = queues_[c].front();
    const Waiting& b = queues_[static_cast<std::size_t>(best)].front();
    const bool better = cfg_.mac == MacKind::Fifo ? a.seq < b.seq : a.f.priority < b.f.priority;  // ties: lower index
    if (better) best = static_cast<int>(c);
  }
  start(best, t);
  return true;
}

double Medium::next_slot_start(int channel, double t) const {
  const long n = static_cast<long>(slot_owner_.size());
  long idx = static_cast<long>(std::floor(t / cfg_.slot));
  while (static_cast<double>(idx) * cfg_.slot < t) ++idx;
  while (idx > 0 && static_cast<double>(idx - 1) * cfg_.slot >= t) --idx;
  const long cycle = idx / n, pos = idx % n;
  const auto& owned = owned_slots_[static_cast<std::size_t>(channel)];
  const auto it = std::lower_bound(owned.begin(), owned.end(), pos);
  const long slot = it != owned.end() ? cycle * n + *it : (cycle + 1) * n + owned.front();
  return static_cast<double>(slot) * cfg_.slot;
}

// tdma: each channel's head starts at its next own slot once the medium is free.
bool Medium::step_tdma(double horizon) {
  int best = -1;
  double best_t = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < queues_.size(); ++c) {
    if (queues_[c].empty()) continue;
    const double t = next_slot_start(static_cast<int>(c), std::max(queues_[c].front().f.offer, busy_until_));
    if (t < best_t) {
      best_t = t;
      best = static_cast<int>(c);
    }
  }
  if (best < 0 || !(best_t < horizon)) return false;
  start(best, best_t);
  return true;
}

// csma: the earliest ready head goes; a busy medium defers it; starts within propagation collide.
bool Medium::step_csma(double horizon) {
  double t = std::numeric_limits<double>::infinity();
  for (const auto& q : queues_)
    if (!q.empty()) t = std::min(t, q.front().ready);
  if (!std::isfinite(t) || !(t < horizon - cfg_.propagation)) return false;
  if (t < busy_until_) {  // sensed busy: wait for the end (1-persistent)
    for (auto& q : queues_)
      if (!q.empty() && q.front().ready < busy_until_) q.front().ready = busy_until_;
    return true;
  }
  std::vector<int> group;
  double last = t;
  for (std::size_t c = 0; c < queues_.size(); ++c) {
    if (queues_[c].empty()) continue;
    const double r = queues_[c].front().ready;
    if (r == t || r < t + cfg_.propagation) {
      group.push_back(static_cast<int>(c));
      last = std::max(last, r);
    }
  }
  if (group.size() == 1) {
    start(group.front(), queues_[static_cast<std::size_t>(group.front())].front().ready);
    return true;
  }
  ++stats_.collisions;
  const double end = last + cfg_.propagation;
  stats_.busy_time += end - t;
  busy_until_ = end;
  for (const int c : group) {
    auto& q = queues_[static_cast<std::size_t>(c)];
    Waiting& w = q.front();
    ++w.collisions;
    if (w.collisions >= cfg_.max_attempts) {
      const Waiting gone = w;
      q.pop_front();
      drop(gone, FrameFate::Collisions);
      if (!q.empty()) q.front().ready = std::max(q.front().f.offer, end);
      continue;
    }
    const std::uint64_t window = std::uint64_t{1} << std::min(w.collisions, 10);
    w.ready = end + static_cast<double>(rng_() % window) * backoff_slot_;
  }
  return true;
}

}  // namespace ncs
