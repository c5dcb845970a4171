#include "controller/controller_node.hpp"

#include "common/dds_loop.hpp"
#include "common/hold_queue.hpp"
#include "common/lateness.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"
#include "controller/controller_unit.hpp"

namespace ncs {
namespace {

// The DDS adapter of the controller unit (controller_unit.hpp): measurement_q in, command and
// telemetry out. Real time: a sample that arrives before its intended delivery (the uplink
// publishes clock.delivery_lead early, docs/TOPICS.md "Timing") is held and acted on by the main
// thread's timer at that instant; one that arrives later is acted on at once.
class ControllerNode : public Node {
 public:
  ControllerNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        unit_(loop.controller, controller_model(loop), ctx.scenario.clock.period,
              ctx.scenario.clock.mode == ClockMode::Realtime),
        check_(sample_rules(ctx.scenario.clock, loop.name, topic::kMeasurementQ)),
        late_(ctx.scenario.clock),
        held_(delivery_lead_ns(ctx.scenario, loop, true)) {
    auto& p = *ctx.participant;
    cmd_ = own(p.writer<msg::Command>(dds::topic_name(loop.name, topic::kCommand), dds::TopicClass::Sample));
    tel_ = own(p.writer<msg::Telemetry>(dds::topic_name(loop.name, topic::kTelemetry), dds::TopicClass::Sample));
    in_ = own(p.reader<msg::QuantizedSignal>(dds::topic_name(loop.name, topic::kMeasurementQ), dds::TopicClass::Sample,
                                             [this](const msg::QuantizedSignal& q) { on_sample(q); }));
  }
  bool ready() const override {
    return dds::reader_ready(in_, ctx_, loop_, topic::kMeasurementQ) &&
           dds::writer_ready(cmd_, dds::expected_readers(ctx_.scenario, 1), loop_, topic::kCommand) &&
           dds::writer_ready(tel_, dds::expected_readers(ctx_.scenario, 0));
  }
  std::uint64_t last_k() const override { return k_; }
  // Real time: samples acted on later than their intended arrival + clock.timing_tolerance.
  std::uint64_t deadline_misses() const override {
    return ctx_.scenario.clock.mode == ClockMode::Realtime ? late_.late() : in_->status.deadline_misses.load();
  }
  std::string detail() const override { return rejection_detail({&check_, &heartbeats().check()}); }
  void finish() override { check_.report_pending(); }
  void tick(std::int64_t now) override {
    std::lock_guard<std::mutex> lock(mutex_);
    held_.release(now, [this](const msg::QuantizedSignal& s, std::int64_t due) { act(s, due); });
  }
  std::int64_t next_tick(std::int64_t now) const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::min(held_.next_due(), Node::next_tick(now));
  }

 private:
  // Lockstep: k one past the last handled; real time: newer than the last, within the run.
  bool valid(const msg::QuantizedSignal& q) {
    return check_sample(check_, q, static_cast<std::size_t>(loop_.plant.order)).accept();
  }

  void on_sample(const msg::QuantizedSignal& q) {
    if (!valid(q)) return;
    std::lock_guard<std::mutex> lock(mutex_);
    held_.receive(
        q, q.header().intended_ns(), dds::monotonic_ns(),
        [this](const msg::QuantizedSignal& s, std::int64_t due) { act(s, due); }, [this] { ctx_.wake(); });
  }

  // Under mutex_: the control law on q now; due its intended delivery (0: none, lockstep or an
  // external uplink's sample).
  void act(const msg::QuantizedSignal& q, std::int64_t due) {
    if (stopped_) return;
    try {
      const auto t_start = dds::monotonic_ns();
      late_.add(due, t_start);
      const ControllerOutput o = unit_.step(q.header().k(), q.header().t(), dds::from_seq(q.value()));
      const std::int64_t computation_ns = dds::monotonic_ns() - t_start;  // the law's time, on the wire twice
      // The control law must not put a non-finite v or estimate on the wire: the run fails.
      if (!o.failure.empty()) {
        stopped_ = true;  // nothing more goes out; the run stops on the failure
        fail("controller: " + o.failure);
        return;
      }
      cmd_msg_.header() = q.header();
      // Real time: the command is intended at the sample's intended delivery plus the computation,
      // which is part of the emulated system (docs/TOPICS.md, "Timing").
      if (due > 0) cmd_msg_.header().intended_ns(due + computation_ns);
      cmd_msg_.v(o.v);
      cmd_->publish(cmd_msg_);

      tel_msg_.header() = cmd_msg_.header();
      dds::to_seq(o.theta_hat, tel_msg_.theta_hat());
      dds::to_seq(o.z, tel_msg_.z());
      tel_msg_.alpha_n(o.alpha_n);
      tel_msg_.v(o.v);
      tel_msg_.Vq(o.V);
      tel_msg_.step_ns(static_cast<double>(computation_ns));  // exactly what the command's intended time adds
      tel_->publish(tel_msg_);
      k_ = q.header().k();
    } catch (const std::exception& e) {
      fail(std::string("controller: ") + e.what());
    }
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  mutable std::mutex mutex_;  // unit_, held_, the messages, stopped_
  ControllerUnit unit_;
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::Command>* cmd_{nullptr};
  dds::Writer<msg::Telemetry>* tel_{nullptr};
  dds::Reader<msg::QuantizedSignal>* in_{nullptr};
  SampleCheck check_;                     // the measurement_q reader's callback only
  LatenessCount late_;                    // real time: samples acted on later than intended + tolerance
  HoldQueue<msg::QuantizedSignal> held_;  // samples that came before their intended delivery (the uplink's lead)
  bool stopped_{false};
  msg::Command cmd_msg_;
  msg::Telemetry tel_msg_;
  std::atomic<std::uint64_t> k_{0};
};

}  // namespace

std::unique_ptr<Node> make_controller_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<ControllerNode>(ctx, loop);
}

}  // namespace ncs
