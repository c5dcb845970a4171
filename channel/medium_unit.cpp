#include "channel/medium_unit.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace ncs {
namespace {
constexpr std::int64_t kDecideNs = 200000LL;  // real time: a decision while frames wait

std::vector<std::string> names_of(const std::vector<MediumChannel>& channels) {
  std::vector<std::string> out;
  for (const auto& c : channels) out.push_back(c.name);
  return out;
}
std::vector<std::pair<std::string, std::string>> ports_of(const std::vector<MediumChannel>& channels) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& c : channels) out.emplace_back(c.port_from, c.port_to);
  return out;
}
}  // namespace

MediumUnit::MediumUnit(const MediumConfig& cfg, std::vector<MediumChannel> channels, double period,
                       std::uint64_t last_step)
    : channels_(std::move(channels)),
      T_(period),
      last_step_(last_step),
      medium_(std::make_unique<Medium>(cfg, names_of(channels_), ports_of(channels_))),
      positions_(std::make_unique<MediumPositions>(channels_, cfg.mac == MacKind::Wireless)),
      pending_(channels_.size()),
      unreported_(channels_.size()) {}

std::vector<ChannelReport> MediumUnit::offer_lockstep(std::size_t c, std::uint64_t k, bool transmitted, unsigned bits,
                                                      const Eigen::VectorXd& y) {
  if (done_)
    throw std::runtime_error("an offer of sample " + std::to_string(k) + " after the last step " +
                             std::to_string(last_step_));
  const bool uplink = channels_.at(c).uplink;
  if (k < k_ || (k == k_ && !uplink_phase_ && uplink))
    throw std::runtime_error("an offer of sample " + std::to_string(k) + " for a phase the medium has already run");
  if (!pending_[c].emplace(k, Offered{transmitted, bits, y}).second)
    throw std::runtime_error("a second offer of sample " + std::to_string(k));
  std::vector<ChannelReport> out;
  while (!done_ && phase_ready()) run_phase(out);
  return out;
}

bool MediumUnit::phase_ready() const {
  for (std::size_t c = 0; c < channels_.size(); ++c)
    if (channels_[c].uplink == uplink_phase_ && !pending_[c].count(k_)) return false;
  return true;
}

void MediumUnit::run_phase(std::vector<ChannelReport>& out) {
  const double t = static_cast<double>(k_) * T_;
  const double at = uplink_phase_ ? t : t + 0.5 * T_;
  const double horizon = uplink_phase_ ? t + 0.5 * T_ : static_cast<double>(k_ + 1) * T_;
  for (std::size_t c = 0; c < channels_.size(); ++c) {
    if (channels_[c].uplink != uplink_phase_) continue;
    const auto it = pending_[c].find(k_);
    if (channels_[c].uplink) positions_->sample(c, it->second.y, t);  // the sample time kT
    if (it->second.transmitted)
      medium_->offer(positions_->place(
          {static_cast<int>(c), k_, at, it->second.bits, static_cast<int>(channels_[c].priority), {}, {}}));
    pending_[c].erase(it);
  }
  for (const FrameOutcome& o : medium_->advance(horizon)) {
    if (decided_) decided_(o);
    unreported_[static_cast<std::size_t>(o.channel)].push_back(o);
  }
  for (std::size_t c = 0; c < channels_.size(); ++c) {
    if (channels_[c].uplink != uplink_phase_) continue;
    out.push_back({c, k_, std::move(unreported_[c])});
    unreported_[c].clear();
  }
  if (uplink_phase_) {
    uplink_phase_ = false;
  } else if (k_ == last_step_) {
    done_ = true;
  } else {
    ++k_;
    uplink_phase_ = true;
  }
}

void MediumUnit::offer_realtime(std::size_t c, std::uint64_t k, double t_k, unsigned bits, const Eigen::VectorXd& y,
                                std::int64_t now_ns) {
  // Medium time is the loops' time: the first offer (sample time t_k) sets its origin.
  if (t0_ == 0) t0_ = now_ns - static_cast<std::int64_t>(std::llround(t_k * 1e9));
  const double t = std::max(seconds(now_ns), last_offer_);
  last_offer_ = t;
  if (channels_.at(c).uplink) positions_->sample(c, y, t_k);
  medium_->offer(positions_->place({static_cast<int>(c), k, t, bits, static_cast<int>(channels_[c].priority), {}, {}}));
  decided(medium_->advance(t), now_ns);
}

void MediumUnit::decided(const std::vector<FrameOutcome>& frames, std::int64_t now_ns) {
  for (const FrameOutcome& o : frames) {
    if (decided_) decided_(o);
    const std::int64_t due = o.delivered() ? t0_ + static_cast<std::int64_t>(o.finish * 1e9) : now_ns;
    releases_.emplace(due, o);
  }
}

std::vector<ChannelReport> MediumUnit::due(std::int64_t now_ns) {
  if (t0_ == 0) return {};
  decided(medium_->advance(seconds(now_ns)), now_ns);
  std::map<std::size_t, ChannelReport> per_channel;
  while (!releases_.empty() && releases_.begin()->first <= now_ns) {
    const FrameOutcome& o = releases_.begin()->second;
    ChannelReport& r = per_channel[static_cast<std::size_t>(o.channel)];
    r.channel = static_cast<std::size_t>(o.channel);
    r.k = o.k;
    r.frames.push_back(o);
    releases_.erase(releases_.begin());
  }
  std::vector<ChannelReport> out;
  for (auto& [c, r] : per_channel) out.push_back(std::move(r));
  return out;
}

std::int64_t MediumUnit::next_due(std::int64_t now_ns, std::int64_t idle_ns) const {
  std::int64_t next = idle_ns;
  if (!releases_.empty()) next = std::min(next, releases_.begin()->first);
  if (medium_->waiting() > 0) next = std::min(next, now_ns + kDecideNs);
  return next;
}

}  // namespace ncs
