#include "channel/medium_node.hpp"

#include <algorithm>
#include <filesystem>
#include <memory>
#include <mutex>

#include "channel/medium_unit.hpp"
#include "common/dds_loop.hpp"
#include "common/records.hpp"
#include "common/topics.hpp"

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

// One shared medium of the scenario between the channel processes (the schedule is MediumUnit's,
// channel/medium_unit.hpp, the same as ncs-sim's), shared by the process's per-loop nodes (one per
// loop with a channel on the medium, each with that loop's offer readers and report writers). The
// middleware's listener threads offer under the lock; the main thread decides in real time.
class MediumEngine {
 public:
  explicit MediumEngine(ProcessContext& ctx)
      : ctx_(ctx),
        named_(*find_medium(ctx.scenario, ctx.medium)),
        lockstep_(ctx.scenario.clock.mode == ClockMode::Lockstep),
        T_(ctx.scenario.clock.period),
        unit_(named_.config, medium_channels(ctx.scenario, ctx.medium), T_, ctx.scenario.clock.last_sample()) {
    if (!ctx.out_dir.empty()) {  // the frame file, streamed: a killed medium leaves its rows up to the last flush
      namespace fs = std::filesystem;
      fs::create_directories(fs::path(ctx.out_dir) / "media");
      csv_ = std::make_unique<CsvStream>((fs::path(ctx.out_dir) / "media" / (named_.name + ".csv")).string(),
                                         medium_header());
      unit_.on_decided([this](const FrameOutcome& o) { row(o); });
    }
    writers_.assign(channels().size(), nullptr);
  }

  const std::vector<MediumChannel>& channels() const { return unit_.channels(); }
  // The report writer of a channel (nullptr: detached, its node closes its endpoints).
  void attach(std::size_t channel, dds::Writer<msg::MediumOutcome>* w) {
    std::lock_guard<std::mutex> lock(mutex_);
    writers_.at(channel) = w;
  }

  void on_offer(std::size_t c, const msg::MediumOffer& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!failure_.empty()) return;
    try {
      if (m.header().loop().to_string() != ctx_.scenario.loops[channels()[c].loop].name)
        throw std::runtime_error("an offer of loop '" + m.header().loop().to_string() + "' on " + channels()[c].name +
                                 "'s topic");
      if (lockstep_) {
        const std::uint64_t k = m.header().k();
        for (const ChannelReport& r : unit_.offer_lockstep(c, k, m.transmitted(), m.bits(), dds::from_seq(m.y())))
          publish(r);
        return;
      }
      if (!m.transmitted()) return;
      unit_.offer_realtime(c, m.header().k(), m.header().t(), m.bits(), dds::from_seq(m.y()), dds::monotonic_ns());
      ctx_.wake();
    } catch (const std::exception& e) {
      failure_ = "medium " + named_.name + ": " + channels()[c].name + ": " + e.what();
      ctx_.wake();
    }
  }

  // Real time: decides up to now and publishes the reports that are due.
  void tick(std::int64_t now) {
    if (lockstep_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!failure_.empty()) return;
    try {
      for (const ChannelReport& r : unit_.due(now)) publish(r);
    } catch (const std::exception& e) {
      failure_ = "medium " + named_.name + ": " + e.what();
    }
  }
  std::int64_t next_tick(std::int64_t now, std::int64_t idle) const {
    if (lockstep_) return idle;
    std::lock_guard<std::mutex> lock(mutex_);
    return unit_.next_due(now, idle);
  }

  std::string failure() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return failure_;
  }
  std::uint64_t step() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return unit_.step();
  }
  std::string detail() const {
    std::lock_guard<std::mutex> lock(mutex_);
    const MediumStats& st = unit_.medium().stats();
    return "frames=" + std::to_string(st.frames) + " drops=" + std::to_string(st.drops) +
           " collisions=" + std::to_string(st.collisions) + " waiting=" + std::to_string(unit_.medium().waiting());
  }

  // The end of the frame file <out>/media/<name>.csv (what ncs-sim writes for the same run): the
  // frames still waiting, once.
  void finish() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (written_ || !csv_) return;
    written_ = true;
    for (const auto& o : unit_.still_waiting()) row(o);
    csv_->flush();
  }
  // Rows reach the file every 100 ms (main thread).
  void flush_if_due(std::int64_t now) {
    if (!csv_ || now - last_flush_ < kFlushNs) return;
    last_flush_ = now;
    csv_->flush();
  }

 private:
  static constexpr std::int64_t kFlushNs = 100000000LL;

  void row(const FrameOutcome& o) {
    std::string r;
    append_frame_row(r, unit_.medium().channels().at(static_cast<std::size_t>(o.channel)), o);
    csv_->append_rows(r);
  }

  void publish(const ChannelReport& r) {
    const std::size_t c = r.channel;
    if (r.frames.size() > msg::MAX_FRAME_REPORTS)
      throw std::runtime_error(std::to_string(r.frames.size()) + " frames of " + channels()[c].name +
                               " were decided in one period, more than a report carries (" +
                               std::to_string(msg::MAX_FRAME_REPORTS) + "): lower networks." + named_.name + ".queue");
    auto* w = writers_[c];
    if (!w) return;  // closing
    out_.header().loop(ctx_.scenario.loops[channels()[c].loop].name);
    out_.header().k(r.k);
    out_.header().t(static_cast<double>(r.k) * T_);
    out_.header().send_stamp_ns(dds::monotonic_ns());
    out_.frames().clear();
    for (const auto& o : r.frames) out_.frames().push_back(report_of(o));
    w->publish(out_);
  }

  ProcessContext& ctx_;
  const NamedMedium& named_;
  bool lockstep_;
  double T_;
  mutable std::mutex mutex_;
  MediumUnit unit_;
  std::unique_ptr<CsvStream> csv_;
  std::int64_t last_flush_{0};
  std::vector<dds::Writer<msg::MediumOutcome>*> writers_;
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
      const bool up = ch[c].uplink;
      auto* w =
          own(p.writer<msg::MediumOutcome>(dds::topic_name(loop.name, topic::medium(up)), dds::TopicClass::Sample));
      engine_->attach(c, w);
      attached_.push_back(c);
      writers_.push_back(w);
      signals_.push_back(topic::offer(up));
      readers_.push_back(
          own(p.reader<msg::MediumOffer>(dds::topic_name(loop.name, topic::offer(up)), dds::TopicClass::Sample,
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
  std::string detail() const override {
    const std::string rejected = rejection_detail({&heartbeats().check()});
    return engine_->detail() + (rejected.empty() ? "" : " " + rejected);
  }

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
