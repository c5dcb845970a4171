#include "sensor/sensor_node.hpp"

#include <cmath>

#include "common/dds_loop.hpp"
#include "common/sample_check.hpp"
#include "sensor/sensor_model.hpp"

namespace ncs {
namespace {

// Lockstep: measures every state sample on arrival. Realtime: samples the latest
// state on its own timer every period and stamps the sampling time.
class SensorNode : public Node {
 public:
  SensorNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx), loop_(loop), model_(loop.sensor), check_(sample_rules(ctx.scenario, loop, "state")) {
    auto& p = *ctx.participant;
    out_ = p.writer<msg::Measurement>(dds::topic_name(loop.name, "measurement"), dds::TopicClass::Sample);
    in_ = p.reader<msg::PlantState>(dds::topic_name(loop.name, "state"), dds::TopicClass::Sample,
                                    [this](const msg::PlantState& s) { on_state(s); });
  }
  bool ready() const override {
    return dds::reader_ready(in_) && dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1));
  }
  void start() override { started_ = true; }
  void tick(std::int64_t now) override {
    if (ctx_.scenario.clock.mode != ClockMode::Realtime || !started_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_state_) return;
    // Samples k = 0..N of the run (N = duration / period), as in lockstep; none after the end.
    const auto last = static_cast<std::uint64_t>(std::llround(ctx_.scenario.clock.duration / ctx_.scenario.clock.period));
    if (k_ > last) return;
    const auto period_ns = static_cast<std::int64_t>(ctx_.scenario.clock.period * 1e9);
    if (t0_ns_ == 0) t0_ns_ = now;
    const std::int64_t due = t0_ns_ + static_cast<std::int64_t>(k_) * period_ns;
    if (now < due) return;
    if (now - due > period_ns) misses_++;  // a whole period late: the sampling deadline was missed
    sample(latest_, k_, static_cast<double>(now - t0_ns_) * 1e-9, now);  // sample() advances k_
  }
  std::int64_t next_tick(std::int64_t now) const override {
    if (ctx_.scenario.clock.mode != ClockMode::Realtime || !started_) return Node::next_tick(now);
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_state_) return now + 1000000LL;  // waiting for the plant's first state
    if (t0_ns_ == 0) return now;
    return t0_ns_ + static_cast<std::int64_t>(k_) * static_cast<std::int64_t>(ctx_.scenario.clock.period * 1e9);
  }
  std::uint64_t last_k() const override { return k_; }
  std::uint64_t deadline_misses() const override { return misses_ + in_->status.deadline_misses; }
  std::string detail() const override { return rejection_detail({&check_}); }
  void finish() override { check_.report_pending(); }

 private:
  // Lockstep: state k must be the one after the last measured (the plant publishes k + 1 only
  // after input k); real time: newer than the last accepted state, within the run.
  bool valid(const msg::PlantState& s) {
    const auto n = static_cast<std::size_t>(loop_.plant.order);
    return check_.begin(s.header().loop().c_str(), s.header().k())
        .finite(s.header().t(), "t")
        .finite_seq(s.x(), "x")
        .length(s.x().size(), n, "x")
        .finite_seq(s.pose(), "pose")
        .length_either(s.pose().size(), 0, 3, "pose")
        .finite(s.u_applied(), "u_applied")
        .accept();
  }
  void on_state(const msg::PlantState& s) {
    if (!valid(s)) return;
    if (ctx_.scenario.clock.mode == ClockMode::Lockstep) {
      sample(s, s.header().k(), s.header().t(), dds::monotonic_ns());
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    latest_ = s;
    have_state_ = true;
  }
  void sample(const msg::PlantState& s, std::uint64_t k, double t, std::int64_t stamp) {
    try {
      const Eigen::VectorXd y = model_.measure(dds::from_seq(s.x()));
      dds::fill_header(m_.header(), loop_.name, k, t, stamp);
      dds::to_seq(y, m_.y());
      out_->publish(m_);
      k_ = k + 1;
    } catch (const std::exception& e) {
      fail(e.what());
    }
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  SensorModel model_;
  SampleCheck check_;  // used by the state reader's callback only
  std::unique_ptr<dds::Writer<msg::Measurement>> out_;
  std::unique_ptr<dds::Reader<msg::PlantState>> in_;
  mutable std::mutex mutex_;
  msg::PlantState latest_;
  msg::Measurement m_;
  bool have_state_{false};
  bool started_{false};
  std::int64_t t0_ns_{0};
  std::atomic<std::uint64_t> k_{0};
  std::atomic<std::uint64_t> misses_{0};
};

}  // namespace

std::unique_ptr<Node> make_sensor_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<SensorNode>(ctx, loop);
}

}  // namespace ncs
