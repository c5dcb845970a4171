#include "actuator/actuator_node.hpp"

#include <cmath>

#include "actuator/actuator_unit.hpp"
#include "common/dds_loop.hpp"
#include "common/hold_queue.hpp"
#include "common/lateness.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"

namespace ncs {
namespace {

// The DDS adapter of the actuator unit (actuator_unit.hpp): command_q in, input out; the
// watchdog's timer is the unit's next_tick. Real time: a command that arrives before its intended
// delivery (the downlink publishes clock.delivery_lead early, docs/TOPICS.md "Timing") is held and
// applied by the main thread's timer at that instant; one that arrives later is applied at once.
class ActuatorNode : public Node {
 public:
  ActuatorNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        unit_(loop.actuator, ctx.scenario.clock.period, ctx.scenario.clock.last_sample(),
              ctx.scenario.clock.mode == ClockMode::Realtime),
        check_(sample_rules(ctx.scenario.clock, loop.name, topic::kCommandQ)),
        late_(ctx.scenario.clock),
        held_(delivery_lead_ns(ctx.scenario, loop, false)) {
    auto& p = *ctx.participant;
    out_ = own(p.writer<msg::AppliedInput>(dds::topic_name(loop.name, topic::kInput), dds::TopicClass::Sample));
    in_ = own(p.reader<msg::QuantizedSignal>(dds::topic_name(loop.name, topic::kCommandQ), dds::TopicClass::Sample,
                                             [this](const msg::QuantizedSignal& q) { on_command(q); }));
  }
  bool ready() const override {
    return dds::reader_ready(in_, ctx_, loop_, topic::kCommandQ) &&
           dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1));
  }
  void tick(std::int64_t now) override {
    std::lock_guard<std::mutex> lock(mutex_);
    try {
      held_.release(now, [this](const msg::QuantizedSignal& s, std::int64_t due) { apply(s, due); });
    } catch (const std::exception& e) {
      fail(std::string("actuator: ") + e.what());
    }
    if (const auto o = unit_.tick(now)) publish(*o);
  }
  std::int64_t next_tick(std::int64_t now) const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::min({unit_.next_tick(), held_.next_due(), Node::next_tick(now)});
  }
  std::uint64_t last_k() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return unit_.last_k();
  }
  std::uint64_t timeouts() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return unit_.timeouts();
  }
  // Real time: commands applied later than their intended delivery + clock.timing_tolerance.
  std::uint64_t deadline_misses() const override {
    return ctx_.scenario.clock.mode == ClockMode::Realtime ? late_.late() : in_->status.deadline_misses.load();
  }
  std::string detail() const override { return rejection_detail({&check_, &heartbeats().check()}); }
  void finish() override { check_.report_pending(); }

 private:
  void on_command(const msg::QuantizedSignal& q) {
    // Checked before anything else: a rejected command neither feeds the watchdog nor the plant.
    if (!check_sample(check_, q, 1).accept()) return;
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      held_.receive(
          q, q.header().intended_ns(), dds::monotonic_ns(),
          [this](const msg::QuantizedSignal& s, std::int64_t due) { apply(s, due); }, [this] { ctx_.wake(); });
    } catch (const std::exception& e) {
      fail(std::string("actuator: ") + e.what());
    }
  }
  // Under mutex_: q applied now; due its intended delivery (0: none, e.g. an external downlink's).
  void apply(const msg::QuantizedSignal& q, std::int64_t due) {
    const std::int64_t now = dds::monotonic_ns();
    late_.add(due, now);
    msg_.header() = q.header();
    msg_.header().intended_ns(due);  // the input is intended when the downlink means to deliver the command
    publish(unit_.command(q.header().k(), q.header().t(), q.value().empty() ? 0.0 : q.value()[0],
                          (q.flags() & msg::FLAG_HELD) != 0, now));
  }
  // Under mutex_. A command keeps the downlink's header; a timeout re-stamps the last one's k, t.
  void publish(const AppliedOutput& o) {
    if (o.flags & kFlagTimeout) {
      dds::fill_header(msg_.header(), loop_.name, o.k, o.t, 0);
      msg_.header().intended_ns(0);  // the safe input has no intended time (left out of the timing figures)
    }
    msg_.u(o.u);
    msg_.u_requested(o.u_requested);
    msg_.flags(o.flags);
    out_->publish(msg_);
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  mutable std::mutex mutex_;  // unit_, msg_
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::AppliedInput>* out_{nullptr};
  dds::Reader<msg::QuantizedSignal>* in_{nullptr};
  ActuatorUnit unit_;
  SampleCheck check_;                     // the command_q reader's callback only
  LatenessCount late_;                    // real time: commands applied later than intended + tolerance
  HoldQueue<msg::QuantizedSignal> held_;  // commands that came before their intended delivery (the downlink's lead)
  msg::AppliedInput msg_;
};

}  // namespace

std::unique_ptr<Node> make_actuator_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<ActuatorNode>(ctx, loop);
}

}  // namespace ncs
