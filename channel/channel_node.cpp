#include "channel/channel_node.hpp"

#include <optional>

#include "channel/network.hpp"
#include "channel/realtime_link.hpp"
#include "common/dds_loop.hpp"
#include "common/lateness.hpp"
#include "common/records.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"

namespace ncs {
namespace {

void fill_signal(msg::QuantizedSignal& out, const Eigen::VectorXd& value, const std::vector<int>& sign,
                 const std::vector<long>& level) {
  dds::to_seq(value, out.value());
  out.sign().assign(sign.begin(), sign.end());
  out.level().assign(level.begin(), level.end());
}

// The DDS adapter of one channel of Fig. 1. Lockstep (LockstepLink, network.hpp): every input
// sample yields exactly one delivered sample (fresh, or held with the reason in flags), delays
// in whole periods. Real time (RealtimeLink, realtime_link.hpp): packets are published when
// they arrive (after delay + jitter); nothing is published for a dropped or suppressed packet,
// and the receiver holds its last value.
// On a shared medium (network.medium, docs/NETWORKS.md) a transmitted packet is first offered to
// the medium's process (ncs-medium) on <direction>_offer and goes on only once the medium reported
// its frame on <direction>_medium: lockstep, the step's report completes the step (the medium has
// decided everything up to the end of this channel's half period) and the delivery is published
// then; real time, the packet leaves the medium when its report comes and then takes the
// channel's own delay.
class ChannelNode : public Node {
 public:
  ChannelNode(ProcessContext& ctx, const LoopConfig& loop, bool uplink)
      : ctx_(ctx),
        loop_(loop),
        uplink_(uplink),
        cfg_(uplink ? loop.uplink : loop.downlink),
        check_(sample_rules(ctx.scenario.clock, loop.name, uplink ? topic::kMeasurement : topic::kCommand)),
        anchored_(ctx.scenario.clock.anchoring),
        late_(ctx.scenario.clock) {
    const int dim = uplink ? loop.plant.order : 1;
    const double T = ctx.scenario.clock.period;
    if (ctx.scenario.clock.mode == ClockMode::Lockstep)
      link_ = std::make_unique<LockstepLink>(cfg_.quantizer, cfg_.network, dim, T, initial_value(dim));
    else
      rt_ = std::make_unique<RealtimeLink<msg::SampleHeader>>(cfg_.quantizer, cfg_.network, dim, T);
    if (rt_) rt_->set_lead(delivery_lead_ns(ctx.scenario, loop, uplink));  // the consumer holds until the delivery
    auto& p = *ctx.participant;
    out_ = own(p.writer<msg::QuantizedSignal>(
        dds::topic_name(loop.name, uplink ? topic::kMeasurementQ : topic::kCommandQ), dds::TopicClass::Sample));
    stats_ =
        own(p.writer<msg::ChannelStats>(dds::topic_name(loop.name, topic::stats(uplink)), dds::TopicClass::Status));
    if (uplink)
      in_m_ = own(p.reader<msg::Measurement>(
          dds::topic_name(loop.name, topic::kMeasurement), dds::TopicClass::Sample, [this](const msg::Measurement& m) {
            if (!check_sample(check_, m, static_cast<std::size_t>(loop_.plant.order)).accept()) return;
            on_input(m.header(), dds::from_seq(m.y()));
          }));
    else
      in_c_ = own(p.reader<msg::Command>(dds::topic_name(loop.name, topic::kCommand), dds::TopicClass::Sample,
                                         [this](const msg::Command& c) {
                                           if (!check_sample(check_, c).accept()) return;
                                           on_input(c.header(), Eigen::VectorXd::Constant(1, c.v()));
                                         }));
    if (!cfg_.network.medium.empty()) {
      offer_ =
          own(p.writer<msg::MediumOffer>(dds::topic_name(loop.name, topic::offer(uplink)), dds::TopicClass::Sample));
      medium_in_ =
          own(p.reader<msg::MediumOutcome>(dds::topic_name(loop.name, topic::medium(uplink)), dds::TopicClass::Sample,
                                           [this](const msg::MediumOutcome& o) { on_outcome(o); }));
    }
  }

  bool ready() const override {
    const bool in = uplink_ ? dds::reader_ready(in_m_, ctx_, loop_, topic::kMeasurement)
                            : dds::reader_ready(in_c_, ctx_, loop_, topic::kCommand);
    if (offer_ && !(dds::reader_ready(medium_in_, ctx_, loop_, topic::medium(uplink_)) && dds::writer_ready(offer_, 1)))
      return false;
    return in && dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1), loop_,
                                   uplink_ ? topic::kMeasurementQ : topic::kCommandQ);
  }

  void tick(std::int64_t now) override {
    if (link_) return publish_stats_if_due(now);
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& d : rt_->poll(now)) deliver(d);
    publish_stats_if_due(now);
  }

  std::int64_t next_tick(std::int64_t now) const override {
    const std::int64_t stats_due = last_stats_ns_ + kStatsPeriodNs;
    if (link_) return std::min(stats_due, Node::next_tick(now));
    std::lock_guard<std::mutex> lock(mutex_);
    return std::min({stats_due, Node::next_tick(now), rt_->next_due()});
  }

  void finish() override {
    check_.report_pending();
    std::lock_guard<std::mutex> lock(mutex_);
    publish_stats(true);
    stats_->flush(1.0);
  }
  std::string detail() const override { return rejection_detail({&check_, &heartbeats().check()}); }
  std::uint64_t last_k() const override { return k_; }
  // Real time: deliveries published later than their intended time + clock.timing_tolerance.
  std::uint64_t deadline_misses() const override {
    if (rt_) return late_.late();
    return uplink_ ? in_m_->status.deadline_misses.load() : in_c_->status.deadline_misses.load();
  }

 private:
  // Before the first delivery the receiver holds the plant's initial state (uplink) or 0 (downlink).
  Eigen::VectorXd initial_value(int dim) const {
    if (!uplink_) return Eigen::VectorXd::Zero(1);
    Eigen::VectorXd x0 = loop_.plant.x0;
    return x0.size() == dim ? x0 : Eigen::VectorXd::Zero(dim);
  }

  void on_input(const msg::SampleHeader& h, const Eigen::VectorXd& y) {
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      k_ = h.k();
      if (offer_) return offer_to_medium(h, y);
      if (link_) return publish_lockstep(h, link_->step(h.k(), y));
      bool first = false;
      const std::int64_t now = dds::monotonic_ns();
      for (const auto& d : rt_->send(h.k(), y, h, now, base_of(h, now), anchored_, &first)) deliver(d);
      if (first) ctx_.wake();  // due before whatever the main thread sleeps for
    } catch (const std::exception& e) {
      fail(std::string(uplink_ ? "uplink" : "downlink") + ": " + e.what());
    }
  }

  // Lockstep (under mutex_): what the receiver holds at step h.k.
  void publish_lockstep(const msg::SampleHeader& h, const Delivery& d) {
    out_msg_.header() = h;
    fill_signal(out_msg_, d.value, d.sign, d.level);
    out_msg_.flags(flags_of(d));
    out_msg_.source_k(d.source_k);
    out_msg_.bits(d.bits);
    out_->publish(out_msg_);
  }

  // Shared medium (under mutex_): the packet waits for the medium's report (on_outcome).
  void offer_to_medium(const msg::SampleHeader& h, const Eigen::VectorXd& y) {
    offer_msg_.header() = h;
    dds::to_seq(y, offer_msg_.y());  // a wireless medium places the loop's radios with it
    if (link_) {
      const Packet& pk = link_->offer(h.k(), y);
      offer_msg_.transmitted(pk.transmitted);
      offer_msg_.bits(pk.bits);
      waiting_ = h;
    } else {
      const Packet* pk = rt_->offer(h.k(), y, h, base_of(h, dds::monotonic_ns()));
      if (!pk) return;  // real time: only a frame is offered
      offer_msg_.transmitted(true);
      offer_msg_.bits(pk->bits);
    }
    offer_->publish(offer_msg_);
  }

  void on_outcome(const msg::MediumOutcome& o) {
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      if (o.header().loop().to_string() != loop_.name)
        throw std::runtime_error("medium report for loop '" + o.header().loop().to_string() + "' on this loop's topic");
      if (link_) {
        if (!waiting_ || o.header().k() != waiting_->k())
          throw std::runtime_error("medium report of step " + std::to_string(o.header().k()) +
                                   (waiting_ ? ", expected step " + std::to_string(waiting_->k())
                                             : ", before this channel offered its sample"));
        for (const auto& f : o.frames())
          link_->outcome(f.k(), f.fate() == msg::FRAME_DELIVERED, f.finish() - f.offer());
        const msg::SampleHeader h = *waiting_;
        waiting_.reset();
        return publish_lockstep(h, link_->deliver(h.k()));
      }
      bool first = false;
      for (const auto& f : o.frames())
        for (const auto& d : rt_->outcome(f.k(), f.fate() == msg::FRAME_DELIVERED, dds::monotonic_ns(),
                                          f.finish() - f.offer(), anchored_, &first))
          deliver(d);
      if (first) ctx_.wake();
    } catch (const std::exception& e) {
      fail(std::string(uplink_ ? "uplink" : "downlink") + ": medium " + cfg_.network.medium + ": " + e.what());
    }
  }

  // Real time: the base the channel's delay counts from (docs/TOPICS.md, "Timing"). Uplink: the
  // sensor's stamp (when it sampled); downlink: the command's intended publication (the uplink's
  // delivery + the controller's computation). A sender that sets neither: the arrival.
  std::int64_t base_of(const msg::SampleHeader& h, std::int64_t now) const {
    if (uplink_ && h.sensor_stamp_ns() > 0) return h.sensor_stamp_ns();
    return h.intended_ns() > 0 ? h.intended_ns() : now;
  }

  // Real-time delivery (under mutex_): the link discarded what is older than the receiver holds.
  void deliver(const RealtimeLink<msg::SampleHeader>::Delivery& p) {
    out_msg_.header() = p.tag;
    out_msg_.header().intended_ns(p.intended_ns);
    late_.add(p.intended_ns, dds::monotonic_ns());
    fill_signal(out_msg_, p.packet.value, p.packet.sign, p.packet.level);
    out_msg_.flags(msg::FLAG_TRANSMITTED | (p.packet.saturated ? msg::FLAG_SATURATED : 0));
    out_msg_.source_k(p.packet.k);
    out_msg_.bits(p.packet.bits);
    out_->publish(out_msg_);
  }

  void publish_stats_if_due(std::int64_t now) {
    if (now - last_stats_ns_ < kStatsPeriodNs) return;
    last_stats_ns_ = now;
    if (link_) {
      std::lock_guard<std::mutex> lock(mutex_);
      publish_stats(false);
    } else {
      publish_stats(false);
    }
  }
  void publish_stats(bool final_report) {
    const ChannelCounters c = link_ ? link_->counters() : rt_->counters();
    msg::ChannelStats s;
    s.loop(loop_.name);
    s.direction(uplink_ ? "uplink" : "downlink");
    s.samples(c.samples);
    s.transmissions(c.transmissions);
    s.bits_sent(c.bits_sent);
    s.raw_bits(c.raw_bits);
    s.drops(c.drops);
    s.holds(c.holds);
    s.saturations(c.saturations);
    s.late(c.late);
    s.final_report(final_report);
    stats_->publish(s);
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  bool uplink_;
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::QuantizedSignal>* out_{nullptr};
  dds::Writer<msg::ChannelStats>* stats_{nullptr};
  dds::Reader<msg::Measurement>* in_m_{nullptr};
  dds::Reader<msg::Command>* in_c_{nullptr};
  dds::Writer<msg::MediumOffer>* offer_{nullptr};  // shared medium only
  dds::Reader<msg::MediumOutcome>* medium_in_{nullptr};
  ChannelConfig cfg_;
  SampleCheck check_;   // the input reader's callback only: lockstep k = last + 1, real time newer than the last
  bool anchored_;       // clock.anchoring
  LatenessCount late_;  // real time: deliveries later than intended + tolerance
  std::unique_ptr<LockstepLink> link_;                   // lockstep
  std::unique_ptr<RealtimeLink<msg::SampleHeader>> rt_;  // real time
  static constexpr std::int64_t kStatsPeriodNs = 1000000000LL;
  mutable std::mutex mutex_;  // the links, out_msg_
  msg::QuantizedSignal out_msg_;
  msg::MediumOffer offer_msg_;
  std::optional<msg::SampleHeader> waiting_;  // lockstep on a medium: the input sample waiting for the medium's report
  std::int64_t last_stats_ns_{0};
  std::atomic<std::uint64_t> k_{0};
};

}  // namespace

std::unique_ptr<Node> make_channel_node(ProcessContext& ctx, const LoopConfig& loop) {
  if (ctx.role != "uplink" && ctx.role != "downlink")
    throw ScenarioError("ncs-channel: --role must be uplink or downlink, got '" + ctx.role + "'");
  return std::make_unique<ChannelNode>(ctx, loop, ctx.role == "uplink");
}

}  // namespace ncs
