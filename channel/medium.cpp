#include "channel/medium.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "channel/wireless.hpp"
#include "common/enum_names.hpp"

namespace ncs {

namespace {
constexpr std::pair<MacKind, const char*> kMacNames[] = {
    {MacKind::Fifo, "fifo"},         {MacKind::Priority, "priority"},      {MacKind::Tdma, "tdma"},
    {MacKind::Csma, "csma"},         {MacKind::RoundRobin, "round_robin"}, {MacKind::Fdma, "fdma"},
    {MacKind::Switched, "switched"}, {MacKind::Wireless, "wireless"}};
constexpr std::pair<WirelessProfile, const char*> kProfileNames[] = {{WirelessProfile::Ieee802154, "802.15.4"},
                                                                     {WirelessProfile::Ieee80211b, "802.11b"}};
constexpr std::pair<BerModel, const char*> kBerNames[] = {{BerModel::Oqpsk, "oqpsk"}, {BerModel::Dbpsk, "dbpsk"}};
constexpr std::pair<FrameFate, const char*> kFateNames[] = {{FrameFate::Delivered, "delivered"},
                                                            {FrameFate::QueueFull, "queue_full"},
                                                            {FrameFate::SlotTooShort, "slot_too_short"},
                                                            {FrameFate::Collisions, "collisions"},
                                                            {FrameFate::Waiting, "waiting"},
                                                            {FrameFate::Retries, "retries"},
                                                            {FrameFate::ChannelAccess, "channel_access"}};
}  // namespace

MacKind parse_mac_kind(const std::string& s) {
  if (const auto m = enum_parse(kMacNames, s)) return *m;
  throw std::invalid_argument(
      "mac: expected one of fifo, priority, tdma, csma, round_robin, fdma, switched, wireless, got \"" + s + "\"");
}
WirelessProfile parse_wireless_profile(const std::string& s) {
  if (const auto p = enum_parse(kProfileNames, s)) return *p;
  throw std::invalid_argument("profile: expected 802.15.4 or 802.11b, got \"" + s + "\"");
}
std::string to_string(WirelessProfile p) { return enum_name(kProfileNames, p, "unknown"); }
BerModel parse_ber_model(const std::string& s) {
  if (const auto m = enum_parse(kBerNames, s)) return *m;
  throw std::invalid_argument("ber: expected oqpsk or dbpsk, got \"" + s + "\"");
}
std::string to_string(BerModel m) { return enum_name(kBerNames, m, "unknown"); }
std::string to_string(MacKind m) { return enum_name(kMacNames, m, "unknown"); }
std::string to_string(FrameFate f) { return enum_name(kFateNames, f, "unknown"); }

Medium::Medium(const MediumConfig& cfg, std::vector<std::string> channels,
               std::vector<std::pair<std::string, std::string>> ports)
    : cfg_(cfg), channels_(std::move(channels)), queues_(channels_.size()), rng_(cfg.seed) {
  if (cfg_.mac == MacKind::Switched) setup_ports(std::move(ports));
  if (cfg_.mac == MacKind::Wireless) air_ = std::make_unique<WirelessAir>(cfg_, channels_.size());
  if (!(cfg_.bit_rate > 0 && std::isfinite(cfg_.bit_rate)))
    throw std::invalid_argument("bit_rate: expected a finite bit rate > 0 bit/s");
  if (cfg_.queue < 1) throw std::invalid_argument("queue: expected at least 1 frame");
  backoff_slot_ =
      cfg_.backoff_slot > 0 ? cfg_.backoff_slot : static_cast<double>(cfg_.overhead_bits + 1) / cfg_.bit_rate;
  token_time_ = static_cast<double>(cfg_.overhead_bits + 1) / cfg_.bit_rate;
  if (cfg_.mac == MacKind::Tdma || cfg_.mac == MacKind::RoundRobin || cfg_.mac == MacKind::Fdma) {
    if (cfg_.mac == MacKind::Tdma && !(cfg_.slot > 0))
      throw std::invalid_argument("slot: expected a slot length > 0 s for mac tdma");
    const char* what = cfg_.mac == MacKind::Tdma ? "slot" : cfg_.mac == MacKind::RoundRobin ? "turn" : "band";
    owned_slots_.resize(channels_.size());
    if (cfg_.schedule.empty()) {
      for (std::size_t c = 0; c < channels_.size(); ++c) slot_owner_.push_back(static_cast<int>(c));
    } else {
      for (const auto& name : cfg_.schedule) {
        const auto it = std::find(channels_.begin(), channels_.end(), name);
        if (it == channels_.end())
          throw std::invalid_argument("schedule: '" + name +
                                      "' is no channel attached to this medium (LOOP.uplink or LOOP.downlink)");
        slot_owner_.push_back(static_cast<int>(it - channels_.begin()));
      }
    }
    for (std::size_t p = 0; p < slot_owner_.size(); ++p)
      owned_slots_[static_cast<std::size_t>(slot_owner_[p])].push_back(static_cast<long>(p));
    for (std::size_t c = 0; c < channels_.size(); ++c)
      if (owned_slots_[c].empty())
        throw std::invalid_argument("schedule: channel '" + channels_[c] + "' is attached to this medium but owns no " +
                                    what);
    channel_busy_.assign(channels_.size(), 0.0);
    for (std::size_t c = 0; c < channels_.size(); ++c)
      band_rate_.push_back(cfg_.bit_rate * static_cast<double>(owned_slots_[c].size()) /
                           static_cast<double>(slot_owner_.size()));
  }
}

Medium::~Medium() = default;
Medium::Medium(Medium&&) noexcept = default;
Medium& Medium::operator=(Medium&&) noexcept = default;

void Medium::setup_ports(std::vector<std::pair<std::string, std::string>> ports) {
  if (ports.empty())
    for (const auto& c : channels_) ports.emplace_back(c + ".from", c + ".to");
  if (ports.size() != channels_.size())
    throw std::invalid_argument("ports: expected a (from, to) pair for each of the " +
                                std::to_string(channels_.size()) + " attached channels, got " +
                                std::to_string(ports.size()));
  const auto index = [this](const std::string& name) {
    const auto it = std::find(port_names_.begin(), port_names_.end(), name);
    if (it != port_names_.end()) return static_cast<int>(it - port_names_.begin());
    port_names_.push_back(name);
    return static_cast<int>(port_names_.size() - 1);
  };
  for (std::size_t c = 0; c < channels_.size(); ++c) {
    if (ports[c].first == ports[c].second)
      throw std::invalid_argument("port_to: channel '" + channels_[c] + "' sends from and to the same port '" +
                                  ports[c].first + "'");
    in_port_.push_back(index(ports[c].first));
    out_port_.push_back(index(ports[c].second));
  }
  in_busy_.assign(port_names_.size(), 0.0);
  out_busy_.assign(port_names_.size(), 0.0);
  out_queue_.resize(port_names_.size());
}

std::size_t Medium::queued_out() const {
  std::size_t n = 0;
  for (const auto& q : out_queue_) n += q.size();
  return n;
}

double Medium::frame_time_on(int channel, unsigned payload_bits) const {
  if (cfg_.mac != MacKind::Fdma) return frame_time(payload_bits);
  return (static_cast<double>(payload_bits) + static_cast<double>(cfg_.overhead_bits)) /
         band_rate_[static_cast<std::size_t>(channel)];
}

double Medium::earliest_offer() const {
  double e = std::numeric_limits<double>::infinity();
  for (const auto& q : queues_)
    if (!q.empty()) e = std::min(e, q.front().f.offer);
  return e;
}

double Medium::frame_time(unsigned payload_bits) const {
  if (air_) return air_->frame_time(payload_bits);
  return (static_cast<double>(payload_bits) + static_cast<double>(cfg_.overhead_bits)) / cfg_.bit_rate;
}

std::size_t Medium::waiting() const {
  std::size_t n = 0;
  for (const auto& q : queues_) n += q.size();
  if (air_) n += air_->waiting();
  return n;
}

std::vector<FrameOutcome> Medium::still_waiting() const {
  std::vector<FrameOutcome> out;
  if (air_) air_->still_waiting(out);
  for (const auto& q : queues_)
    for (const auto& w : q) out.push_back(unsent(w, FrameFate::Waiting));
  for (const auto& x : crossing_) out.push_back(unsent(x.w, FrameFate::Waiting));  // switched: in the switch
  for (const auto& q : out_queue_)
    for (const auto& x : q) out.push_back(unsent(x.w, FrameFate::Waiting));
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
  // (switched: the sending hosts' queues are not bounded; the switch's output queues are)
  // (wireless: each radio's own buffer, `queue` frames not done per channel)
  if (air_ && air_->waiting(f.channel) >= static_cast<std::size_t>(cfg_.queue)) return drop(w, FrameFate::QueueFull);
  if (!air_ && cfg_.mac != MacKind::Switched && waiting() >= static_cast<std::size_t>(cfg_.queue))
    return drop(w, FrameFate::QueueFull);
  if (cfg_.mac == MacKind::Tdma && tx > cfg_.slot) return drop(w, FrameFate::SlotTooShort);
  if (air_) return air_->offer(f);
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
  if (air_) {
    air_->run(horizon, out_, stats_);
    decided_ = horizon;
    return;
  }
  bool (Medium::*step)(double) = &Medium::step_queue;  // fifo, priority
  switch (cfg_.mac) {
    case MacKind::Fifo:
    case MacKind::Priority: break;
    case MacKind::Tdma: step = &Medium::step_tdma; break;
    case MacKind::Csma: step = &Medium::step_csma; break;
    case MacKind::RoundRobin: step = &Medium::step_round_robin; break;
    case MacKind::Fdma: step = &Medium::step_fdma; break;
    case MacKind::Switched: step = &Medium::step_switched; break;
    case MacKind::Wireless: break;  // handled above
  }
  while ((this->*step)(horizon)) {
  }
  // csma decides a start only when every frame that could collide with it has been offered.
  decided_ = cfg_.mac == MacKind::Csma ? std::max(decided_, horizon - cfg_.propagation) : horizon;
}

void Medium::drop(const Waiting& w, FrameFate why) {
  ++stats_.drops;
  out_.push_back(unsent(w, why));
}

void Medium::start(int channel, double t) {
  auto& q = queues_[static_cast<std::size_t>(channel)];
  const Waiting w = q.front();
  q.pop_front();
  const double tx = frame_time_on(channel, w.f.payload_bits);
  FrameOutcome o;
  o.channel = channel;
  o.k = w.f.k;
  o.offer = w.f.offer;
  o.start = t;
  o.finish = t + tx;
  o.payload_bits = w.f.payload_bits;
  o.frame_bits = w.f.payload_bits + static_cast<unsigned>(cfg_.overhead_bits);
  o.collisions = w.collisions;
  if (cfg_.mac == MacKind::Fdma)
    channel_busy_[static_cast<std::size_t>(channel)] = o.finish;  // the other bands stay free
  else
    busy_until_ = o.finish;
  ++stats_.delivered;
  stats_.busy_time +=
      frame_time(w.f.payload_bits);  // the frame's bits at the whole bit rate (fdma: its share of the time)
  if (!q.empty()) q.front().ready = std::max(q.front().f.offer, o.finish);
  out_.push_back(o);
}

// fifo and priority: when the medium is free, the best waiting frame offered by then starts.
bool Medium::step_queue(double horizon) {
  const double earliest = earliest_offer();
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

// The channel whose head can start first (`when`: its start time; ties: the lower index) starts
// then, if that is before the horizon.
template <typename When>
bool Medium::start_earliest(double horizon, When when) {
  int best = -1;
  double best_t = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < queues_.size(); ++c) {
    if (queues_[c].empty()) continue;
    const double t = when(c);
    if (t < best_t) {
      best_t = t;
      best = static_cast<int>(c);
    }
  }
  if (best < 0 || !(best_t < horizon)) return false;
  start(best, best_t);
  return true;
}

// tdma: each channel's head starts at its next own slot once the medium is free.
bool Medium::step_tdma(double horizon) {
  return start_earliest(horizon, [this](std::size_t c) {
    return next_slot_start(static_cast<int>(c), std::max(queues_[c].front().f.offer, busy_until_));
  });
}

// round_robin: the token's holder sends its head if it was offered by the token's arrival, else
// the token moves on; passes in which no head was offered yet are skipped at once.
bool Medium::step_round_robin(double horizon) {
  const auto n = static_cast<std::int64_t>(slot_owner_.size());
  while (true) {
    if (waiting() == 0) return false;  // where the token is then is computed when a frame comes
    const double at = anchor_t_ + static_cast<double>(hops_) * token_time_;
    if (!(at < horizon)) return false;
    const int owner = slot_owner_[static_cast<std::size_t>((anchor_pos_ + hops_) % n)];
    const auto& q = queues_[static_cast<std::size_t>(owner)];
    if (!q.empty() && q.front().f.offer <= at) {
      start(owner, at);
      anchor_t_ = busy_until_;
      anchor_pos_ = static_cast<long>((anchor_pos_ + hops_) % n);
      hops_ = 1;  // the token passes on after the frame
      return true;
    }
    // Every visit before the first offer (or the horizon) finds nothing: go to the first visit at
    // or after it, counted in passes from the anchor (the same times however the horizons split).
    const double until = std::min(earliest_offer(), horizon);
    std::int64_t h = hops_ + 1;
    if (std::isfinite(until) && until > anchor_t_ + static_cast<double>(h) * token_time_) {
      h = std::max(h, static_cast<std::int64_t>(std::ceil((until - anchor_t_) / token_time_)));
      while (h > hops_ + 1 && anchor_t_ + static_cast<double>(h - 1) * token_time_ >= until) --h;
      while (anchor_t_ + static_cast<double>(h) * token_time_ < until) ++h;
    }
    hops_ = h;
  }
}

// fdma: every channel's head starts once its band is free; the earliest start is decided first.
bool Medium::step_fdma(double horizon) {
  return start_earliest(horizon,
                        [this](std::size_t c) { return std::max(queues_[c].front().f.offer, channel_busy_[c]); });
}

// switched: the earliest of three events, and at equal times in this order: a frame starts on its
// output port's link (freeing its place in the queue), a frame reaches its output queue (or is
// dropped there), a frame starts on its input port's link (each port's frames in offer order).
// Ties within a kind go to the lower index.
bool Medium::step_switched(double horizon) {
  constexpr double kNever = std::numeric_limits<double>::infinity();
  double t_out = kNever, t_arr = kNever, t_in = kNever;
  std::size_t q_out = 0, i_arr = 0, c_in = 0;
  for (std::size_t q = 0; q < out_queue_.size(); ++q)
    if (!out_queue_[q].empty()) {
      const double t = std::max(out_queue_[q].front().arrive, out_busy_[q]);
      if (t < t_out) t_out = t, q_out = q;
    }
  for (std::size_t i = 0; i < crossing_.size(); ++i)
    if (crossing_[i].arrive < t_arr ||
        (crossing_[i].arrive == t_arr && crossing_[i].w.f.channel < crossing_[i_arr].w.f.channel))
      t_arr = crossing_[i].arrive, i_arr = i;
  for (std::size_t c = 0; c < queues_.size(); ++c) {
    if (queues_[c].empty()) continue;
    const int p = in_port_[c];
    bool first = true;  // the oldest frame of its input port
    for (std::size_t d = 0; d < queues_.size() && first; ++d)
      first = d == c || in_port_[d] != p || queues_[d].empty() || queues_[d].front().seq > queues_[c].front().seq;
    const double t = std::max(queues_[c].front().f.offer, in_busy_[static_cast<std::size_t>(p)]);
    if (first && t < t_in) t_in = t, c_in = c;
  }
  const double t = std::min({t_out, t_arr, t_in});
  if (!(t < horizon)) return false;
  if (t_out == t) {
    const InSwitch x = out_queue_[q_out].front();
    out_queue_[q_out].pop_front();
    FrameOutcome o = unsent(x.w, FrameFate::Delivered);
    o.start = x.start;
    o.finish = t_out + frame_time(x.w.f.payload_bits);
    out_busy_[q_out] = o.finish;
    ++stats_.delivered;
    stats_.busy_time += frame_time(x.w.f.payload_bits);
    out_.push_back(o);
  } else if (t_arr == t) {
    const InSwitch x = crossing_[i_arr];
    crossing_.erase(crossing_.begin() + static_cast<std::ptrdiff_t>(i_arr));
    auto& q = out_queue_[static_cast<std::size_t>(out_port_[static_cast<std::size_t>(x.w.f.channel)])];
    const std::size_t held = cfg_.shared_buffer ? queued_out() : q.size();
    if (held >= static_cast<std::size_t>(cfg_.queue))
      drop(x.w, FrameFate::QueueFull);
    else
      q.push_back(x);
  } else {
    const Waiting w = queues_[c_in].front();
    queues_[c_in].pop_front();
    const double end_in = t_in + frame_time(w.f.payload_bits);
    in_busy_[static_cast<std::size_t>(in_port_[c_in])] = end_in;
    crossing_.push_back({w, t_in, end_in + cfg_.switch_latency});
  }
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
