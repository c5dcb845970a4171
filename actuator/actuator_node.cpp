#include "actuator/actuator_node.hpp"

#include <cmath>

#include "actuator/actuator_model.hpp"
#include "common/dds_loop.hpp"
#include "common/sample_check.hpp"

namespace ncs {
namespace {

// Applies what the downlink delivers to the plant (zero-order hold, saturation). In real
// time, when no command arrives within the timeout it applies the safe input and counts it.
class ActuatorNode : public Node {
 public:
  ActuatorNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx), loop_(loop), model_(loop.actuator), check_(sample_rules(ctx.scenario, loop, "command_q")) {
    auto& p = *ctx.participant;
    out_ = p.writer<msg::AppliedInput>(dds::topic_name(loop.name, "input"), dds::TopicClass::Sample);
    in_ = p.reader<msg::QuantizedSignal>(dds::topic_name(loop.name, "command_q"), dds::TopicClass::Sample,
                                         [this](const msg::QuantizedSignal& q) { on_command(q); });
    timeout_ns_ = static_cast<std::int64_t>(model_.timeout(ctx.scenario.clock.period) * 1e9);
    last_sample_ = static_cast<std::uint64_t>(std::llround(ctx.scenario.clock.duration / ctx.scenario.clock.period));
  }
  bool ready() const override {
    return dds::reader_ready(in_) && dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1));
  }
  void start() override { last_cmd_ns_ = dds::monotonic_ns(); }
  void tick(std::int64_t now) override {
    if (ctx_.scenario.clock.mode != ClockMode::Realtime) return;
    std::lock_guard<std::mutex> lock(mutex_);
    // The watchdog runs from the first command to the command of the last sample N: before the
    // loop starts and after it ended, silence is not a timeout.
    if (!have_cmd_ || last_k_ >= last_sample_) return;
    if (now - last_cmd_ns_ < timeout_ns_ || now - last_safe_ns_ < timeout_ns_) return;
    // Timed out: apply the safe input (once per timeout interval while it lasts).
    const ActuatorOutput o = model_.safe();
    timeouts_++;
    last_safe_ns_ = now;
    dds::fill_header(msg_.header(), loop_.name, last_k_, last_t_, 0);
    publish(o, o.u, msg::FLAG_TIMEOUT);
  }
  std::int64_t next_tick(std::int64_t now) const override {
    if (ctx_.scenario.clock.mode != ClockMode::Realtime) return Node::next_tick(now);
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_cmd_ || last_k_ >= last_sample_) return Node::next_tick(now);
    return std::max(last_cmd_ns_, last_safe_ns_) + timeout_ns_;  // the watchdog's next expiry
  }
  std::uint64_t last_k() const override { return last_k_; }
  std::uint64_t timeouts() const override { return timeouts_; }
  std::uint64_t deadline_misses() const override { return in_->status.deadline_misses; }
  std::string detail() const override { return rejection_detail({&check_}); }
  void finish() override { check_.report_pending(); }

 private:
  void on_command(const msg::QuantizedSignal& q) {
    // Checked before anything else: a rejected command neither feeds the watchdog nor the plant.
    if (!check_.begin(q.header().loop().c_str(), q.header().k())
             .finite(q.header().t(), "t")
             .finite_seq(q.value(), "value")
             .length(q.value().size(), 1, "value")
             .length(q.sign().size(), q.value().size(), "sign")
             .length(q.level().size(), q.value().size(), "level")
             .accept())
      return;
    try {
      std::lock_guard<std::mutex> lock(mutex_);
      last_cmd_ns_ = dds::monotonic_ns();
      last_safe_ns_ = 0;
      have_cmd_ = true;
      const double requested = q.value().empty() ? 0.0 : q.value()[0];
      const ActuatorOutput o = model_.apply(requested);
      msg_.header() = q.header();
      last_k_ = q.header().k();
      last_t_ = q.header().t();
      publish(o, requested, (q.flags() & msg::FLAG_HELD) | (o.saturated ? msg::FLAG_SATURATED : 0));
    } catch (const std::exception& e) {
      fail(std::string("actuator: ") + e.what());
    }
  }
  void publish(const ActuatorOutput& o, double requested, std::uint32_t flags) {
    msg_.u(o.u);
    msg_.u_requested(requested);
    msg_.flags(flags);
    out_->publish(msg_);
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  ActuatorModel model_;
  SampleCheck check_;  // the command_q reader's callback only
  std::unique_ptr<dds::Writer<msg::AppliedInput>> out_;
  std::unique_ptr<dds::Reader<msg::QuantizedSignal>> in_;
  mutable std::mutex mutex_;
  msg::AppliedInput msg_;
  std::int64_t timeout_ns_{0};
  std::uint64_t last_sample_{0};
  bool have_cmd_{false};
  std::int64_t last_cmd_ns_{0};
  std::int64_t last_safe_ns_{0};
  std::atomic<std::uint64_t> last_k_{0};
  double last_t_{0.0};
  std::atomic<std::uint64_t> timeouts_{0};
};

}  // namespace

std::unique_ptr<Node> make_actuator_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<ActuatorNode>(ctx, loop);
}

}  // namespace ncs
