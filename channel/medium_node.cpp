#include "channel/medium_node.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>

#include "channel/medium.hpp"
#include "channel/medium_positions.hpp"
#include "common/dds_loop.hpp"
#include "common/records.hpp"

namespace ncs {
namespace {

short fate_code(FrameFate f) {
  switch (f) {
    case FrameFate::Delivered: return msg::FRAME_DELIVERED;
    case FrameFate::QueueFull: return msg::FRAME_QUEUE_FULL;
    case FrameFate::SlotTooShort: return msg::FRAME_SLOT_TOO_SHORT;
    case FrameFate::Collisions: return msg::FRAME_COLLISIONS;
    case FrameFate::Retries: return msg::FRAME_RETRIES;
    case FrameFate::ChannelAccess: return msg::FRAME_CHANNEL_ACCESS;
    case FrameFate::Waiting: break;
  }
  throw std::logic_error("a waiting frame has no report");
}

msg::FrameReport report_of(const FrameOutcome& o) {
  msg::FrameReport r;
  r.k(o.k);
  r.fate(fate_code(o.fate));
  r.offer(o.offer);
  r.start(o.start);
  r.finish(o.finish);
  r.collisions(static_cast<std::uint32_t>(o.collisions));
  return r;
}

// One shared medium of the scenario (channel/medium.hpp) between the channel processes, shared by
// the process's per-loop nodes (one per loop with a channel on the medium, each with that loop's
// offer readers and report writers).
//
// Lockstep: the schedule of docs/NETWORKS.md, the same as ncs-sim's. Step k has two phases: the
// uplinks offer at kT and the medium decides everything before kT + T/2; the downlinks offer at
// kT + T/2 and it decides everything before (k+1)T. A phase runs once every channel of that phase
// offered its sample k (transmitted or not), in channel order (the order of ncs-sim's offers); then
// each of the phase's channels gets one report: what was decided about its frames since its last
// report. The phases run strictly in order, so the loops on one medium advance together.
//
// Real time: a frame is offered when its offer arrives (medium time: the loops' sample time, its
// origin set by the first offer: arrival minus its t_k), the medium decides on the wall clock, and
// a frame's report is published when it leaves the medium (its finish), a dropped frame's at once
// (the reports due at one tick go out as one per channel: the control path keeps the latest sample).
class MediumEngine {
 public:
  explicit MediumEngine(ProcessContext& ctx)
      : ctx_(ctx),
        named_(*find_medium(ctx.scenario, ctx.medium)),
        channels_(medium_channels(ctx.scenario, ctx.medium)),
        lockstep_(ctx.scenario.clock.mode == ClockMode::Lockstep),
        T_(ctx.scenario.clock.period),
        last_step_(ctx.scenario.clock.last_sample()) {
    std::vector<std::string> names;
    for (const auto& c : channels_) names.push_back(c.name);
    medium_ = std::make_unique<Medium>(named_.config, std::move(names), medium_ports(channels_));
    positions_ = std::make_unique<MediumPositions>(channels_, named_.config.mac == MacKind::Wireless);
    if (!ctx.out_dir.empty()) {  // the frame file, streamed: a killed medium leaves its rows up to the last flush
      namespace fs = std::filesystem;
      fs::create_directories(fs::path(ctx.out_dir) / "media");
      csv_ = std::make_unique<CsvStream>((fs::path(ctx.out_dir) / "media" / (named_.name + ".csv")).string(),
                                         medium_header());
    }
    writers_.assign(channels_.size(), nullptr);
    pending_.resize(channels_.size());
    reports_.resize(channels_.size());
  }

  const std::vector<MediumChannel>& channels() const { return channels_; }
  // The report writer of a channel (nullptr: detached, its node closes its endpoints).
  void attach(std::size_t channel, dds::Writer<msg::MediumOutcome>* w) {
    std::lock_guard<std::mutex> lock(mutex_);
    writers_.at(channel) = w;
  }

  void on_offer(std::size_t c, const msg::MediumOffer& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!failure_.empty()) return;
    try {
      if (m.header().loop().to_string() != ctx_.scenario.loops[channels_[c].loop].name)
        throw std::runtime_error("an offer of loop '" + m.header().loop().to_string() + "' on " + channels_[c].name +
                                 "'s topic");
      if (lockstep_) return offer_lockstep(c, m);
      if (!m.transmitted()) return;
      const std::int64_t now = dds::monotonic_ns();
      // Medium time is the loops' time: the first offer (sample time t_k) sets its origin.
      if (t0_ == 0) t0_ = now - static_cast<std::int64_t>(std::llround(m.header().t() * 1e9));
      const double t = std::max(seconds(now), last_offer_);
      last_offer_ = t;
      if (channels_[c].uplink) positions_->sample(c, dds::from_seq(m.y()), m.header().t());
      medium_->offer(positions_->place(
          {static_cast<int>(c), m.header().k(), t, m.bits(), static_cast<int>(channels_[c].priority), {}, {}}));
      take(medium_->advance(t), now);
      ctx_.wake();
    } catch (const std::exception& e) {
      failure_ = "medium " + named_.name + ": " + channels_[c].name + ": " + e.what();
      ctx_.wake();
    }
  }

  // Real time: decides up to now and publishes the reports that are due.
  void tick(std::int64_t now) {
    if (lockstep_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    if (t0_ == 0 || !failure_.empty()) return;
    try {
      take(medium_->advance(seconds(now)), now);
      // One report per channel and tick: the control path's readers keep only the latest sample.
      std::map<std::size_t, std::vector<FrameOutcome>> due;
      while (!releases_.empty() && releases_.begin()->first <= now) {
        const FrameOutcome& o = releases_.begin()->second;
        due[static_cast<std::size_t>(o.channel)].push_back(o);
        releases_.erase(releases_.begin());
      }
      for (const auto& [c, frames] : due) publish(c, frames.back().k, frames);
    } catch (const std::exception& e) {
      failure_ = "medium " + named_.name + ": " + e.what();
    }
  }
  // Real time: the next report due, or a decision while frames wait (every 200 us).
  std::int64_t next_tick(std::int64_t now, std::int64_t idle) const {
    if (lockstep_) return idle;
    std::lock_guard<std::mutex> lock(mutex_);
    std::int64_t next = idle;
    if (!releases_.empty()) next = std::min(next, releases_.begin()->first);
    if (medium_->waiting() > 0) next = std::min(next, now + kDecideNs);
    return next;
  }

  std::string failure() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return failure_;
  }
  std::uint64_t step() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return k_;
  }
  std::string detail() const {
    std::lock_guard<std::mutex> lock(mutex_);
    const MediumStats& st = medium_->stats();
    return "frames=" + std::to_string(st.frames) + " drops=" + std::to_string(st.drops) +
           " collisions=" + std::to_string(st.collisions) + " waiting=" + std::to_string(medium_->waiting());
  }

  // The end of the frame file <out>/media/<name>.csv (what ncs-sim writes for the same run): the
  // frames still waiting, once.
  void finish() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (written_ || !csv_) return;
    written_ = true;
    for (const auto& o : medium_->still_waiting()) row(o);
    csv_->flush();
  }
  // Rows reach the file every 100 ms (main thread).
  void flush_if_due(std::int64_t now) {
    if (!csv_ || now - last_flush_ < kFlushNs) return;
    last_flush_ = now;
    csv_->flush();
  }

 private:
  static constexpr std::int64_t kDecideNs = 200000LL;
  static constexpr std::int64_t kFlushNs = 100000000LL;

  void row(const FrameOutcome& o) {
    if (!csv_) return;
    std::string r;
    append_frame_row(r, medium_->channels().at(static_cast<std::size_t>(o.channel)), o);
    csv_->append_rows(r);
  }

  struct Offered {
    bool transmitted{false};
    unsigned bits{0};
    Eigen::VectorXd y;  // the channel's input sample (positions)
  };

  double seconds(std::int64_t now) const { return static_cast<double>(now - t0_) * 1e-9; }

  void offer_lockstep(std::size_t c, const msg::MediumOffer& m) {
    const std::uint64_t k = m.header().k();
    if (done_)
      throw std::runtime_error("an offer of sample " + std::to_string(k) + " after the last step " +
                               std::to_string(last_step_));
    const bool uplink = channels_[c].uplink;
    if (k < k_ || (k == k_ && !uplink_phase_ && uplink))
      throw std::runtime_error("an offer of sample " + std::to_string(k) + " for a phase the medium has already run");
    if (!pending_[c].emplace(k, Offered{m.transmitted(), m.bits(), dds::from_seq(m.y())}).second)
      throw std::runtime_error("a second offer of sample " + std::to_string(k));
    while (!done_ && phase_ready()) run_phase();
  }

  bool phase_ready() const {
    for (std::size_t c = 0; c < channels_.size(); ++c)
      if (channels_[c].uplink == uplink_phase_ && !pending_[c].count(k_)) return false;
    return true;
  }

  void run_phase() {
    const double t = static_cast<double>(k_) * T_;
    const double at = uplink_phase_ ? t : t + 0.5 * T_;
    const double horizon = uplink_phase_ ? t + 0.5 * T_ : static_cast<double>(k_ + 1) * T_;
    for (std::size_t c = 0; c < channels_.size(); ++c) {
      if (channels_[c].uplink != uplink_phase_) continue;
      const auto it = pending_[c].find(k_);
      if (channels_[c].uplink) positions_->sample(c, it->second.y, t);  // as ncs-sim: the sample time kT
      if (it->second.transmitted)
        medium_->offer(positions_->place(
            {static_cast<int>(c), k_, at, it->second.bits, static_cast<int>(channels_[c].priority), {}, {}}));
      pending_[c].erase(it);
    }
    for (const FrameOutcome& o : medium_->advance(horizon)) {
      row(o);
      reports_[static_cast<std::size_t>(o.channel)].push_back(o);
    }
    for (std::size_t c = 0; c < channels_.size(); ++c) {
      if (channels_[c].uplink != uplink_phase_) continue;
      publish(c, k_, reports_[c]);
      reports_[c].clear();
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

  // Real time: decided frames are reported when they leave the medium (dropped ones at once).
  void take(const std::vector<FrameOutcome>& decided, std::int64_t now) {
    for (const FrameOutcome& o : decided) {
      row(o);
      const std::int64_t due = o.delivered() ? t0_ + static_cast<std::int64_t>(o.finish * 1e9) : now;
      releases_.emplace(due, o);
    }
  }

  void publish(std::size_t c, std::uint64_t k, const std::vector<FrameOutcome>& frames) {
    if (frames.size() > msg::MAX_FRAME_REPORTS)
      throw std::runtime_error(std::to_string(frames.size()) + " frames of " + channels_[c].name +
                               " were decided in one period, more than a report carries (" +
                               std::to_string(msg::MAX_FRAME_REPORTS) + "): lower networks." + named_.name + ".queue");
    auto* w = writers_[c];
    if (!w) return;  // closing
    out_.header().loop(ctx_.scenario.loops[channels_[c].loop].name);
    out_.header().k(k);
    out_.header().t(static_cast<double>(k) * T_);
    out_.header().send_stamp_ns(dds::monotonic_ns());
    out_.frames().clear();
    for (const auto& o : frames) out_.frames().push_back(report_of(o));
    w->publish(out_);
  }

  ProcessContext& ctx_;
  const NamedMedium& named_;
  std::vector<MediumChannel> channels_;
  bool lockstep_;
  double T_;
  std::uint64_t last_step_;
  mutable std::mutex mutex_;
  std::unique_ptr<Medium> medium_;
  std::unique_ptr<MediumPositions> positions_;
  std::unique_ptr<CsvStream> csv_;
  std::int64_t last_flush_{0};
  std::vector<dds::Writer<msg::MediumOutcome>*> writers_;
  std::vector<std::map<std::uint64_t, Offered>> pending_;  // lockstep: offers by sample, per channel
  std::vector<std::vector<FrameOutcome>> reports_;         // lockstep: decided, not yet reported, per channel
  std::uint64_t k_{0};
  bool uplink_phase_{true};
  bool done_{false};
  std::int64_t t0_{0};
  double last_offer_{0.0};
  std::multimap<std::int64_t, FrameOutcome> releases_;  // real time: reports by due time
  msg::MediumOutcome out_;
  std::string failure_;
  bool written_{false};
};

// The medium's endpoints in one loop: an offer reader and a report writer per attached channel.
class MediumPort : public Node {
 public:
  MediumPort(ProcessContext& ctx, const LoopConfig& loop, std::shared_ptr<MediumEngine> engine)
      : ctx_(ctx), loop_(loop), engine_(std::move(engine)) {
    auto& p = *ctx.participant;
    const auto& ch = engine_->channels();
    for (std::size_t c = 0; c < ch.size(); ++c) {
      if (ctx.scenario.loops[ch[c].loop].name != loop.name) continue;
      const std::string dir = ch[c].uplink ? "uplink" : "downlink";
      auto* w = own(p.writer<msg::MediumOutcome>(dds::topic_name(loop.name, dir + "_medium"), dds::TopicClass::Sample));
      engine_->attach(c, w);
      attached_.push_back(c);
      writers_.push_back(w);
      signals_.push_back(dir + "_offer");
      readers_.push_back(
          own(p.reader<msg::MediumOffer>(dds::topic_name(loop.name, dir + "_offer"), dds::TopicClass::Sample,
                                         [e = engine_.get(), c](const msg::MediumOffer& m) { e->on_offer(c, m); })));
    }
  }
  bool ready() const override {
    for (std::size_t i = 0; i < readers_.size(); ++i)
      if (!dds::reader_ready(readers_[i], ctx_, loop_, signals_[i])) return false;
    for (const auto* w : writers_)
      if (!dds::writer_ready(w, 1)) return false;
    return true;
  }
  void tick(std::int64_t now) override {
    engine_->tick(now);
    engine_->flush_if_due(now);
  }
  std::int64_t next_tick(std::int64_t now) const override { return engine_->next_tick(now, Node::next_tick(now)); }
  std::string failure() const override {
    const std::string f = Node::failure();
    return f.empty() ? engine_->failure() : f;
  }
  void finish() override { engine_->finish(); }
  std::uint64_t last_k() const override { return engine_->step(); }
  std::string detail() const override { return engine_->detail(); }

 private:
  // Another loop's offer may complete a phase and report on this loop's writers: detach them first.
  void before_close() override {
    for (const std::size_t c : attached_) engine_->attach(c, nullptr);
  }
  ProcessContext& ctx_;
  const LoopConfig& loop_;
  std::shared_ptr<MediumEngine> engine_;
  std::vector<dds::Writer<msg::MediumOutcome>*> writers_;
  std::vector<dds::Reader<msg::MediumOffer>*> readers_;
  std::vector<std::string> signals_;   // each reader's signal (<direction>_offer)
  std::vector<std::size_t> attached_;  // the engine's channel indices of this loop
};

}  // namespace

NodeFactory medium_node_factory() {
  auto engine = std::make_shared<std::shared_ptr<MediumEngine>>();
  return [engine](ProcessContext& ctx, const LoopConfig& loop) -> std::unique_ptr<Node> {
    if (ctx.medium.empty()) throw ScenarioError("ncs-medium: --medium NAME is required (a medium under networks:)");
    const auto loops = medium_loops(ctx.scenario, ctx.medium);
    if (std::find(loops.begin(), loops.end(), loop.name) == loops.end()) return nullptr;  // no channel on this medium
    if (!*engine) *engine = std::make_shared<MediumEngine>(ctx);
    return std::make_unique<MediumPort>(ctx, loop, *engine);
  };
}

}  // namespace ncs
