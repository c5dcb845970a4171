#include "sensor/sensor_node.hpp"

#include <cmath>
#include <optional>

#include "common/dds_loop.hpp"
#include "common/lateness.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"
#include "sensor/sensor_unit.hpp"

namespace ncs {
namespace {

// The DDS adapter of the sensor unit (sensor_unit.hpp): state in, measurement out. Lockstep:
// measures every state sample on arrival. Real time, anchored: measures the state of each
// sampling instant of the plant's grid on its arrival (the middleware's thread), stamped with the
// instant; the main thread's timer takes the latest state for an instant whose state is a whole
// period late. Not anchored: samples the latest state on the unit's own timer every period and
// stamps the sampling time.
class SensorNode : public Node {
 public:
  SensorNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        realtime_(ctx.scenario.clock.mode == ClockMode::Realtime),
        unit_(loop.sensor, ctx.scenario.clock.period, ctx.scenario.clock.last_sample()),
        check_(sample_rules(ctx.scenario.clock, loop.name, topic::kState)),
        late_(ctx.scenario.clock) {
    if (realtime_ && ctx.scenario.clock.anchoring)
      unit_.anchor_to_plant(ctx.scenario.clock.state_rate_factor, ctx.scenario.clock.duration);
    auto& p = *ctx.participant;
    out_ = own(p.writer<msg::Measurement>(dds::topic_name(loop.name, topic::kMeasurement), dds::TopicClass::Sample));
    in_ = own(p.reader<msg::PlantState>(dds::topic_name(loop.name, topic::kState), dds::TopicClass::Sample,
                                        [this](const msg::PlantState& s) { on_state(s); }));
  }
  bool ready() const override {
    return dds::reader_ready(in_, ctx_, loop_, topic::kState) &&
           dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1), loop_, topic::kMeasurement);
  }
  void start() override { started_ = true; }
  void tick(std::int64_t now) override {
    if (!realtime_ || !started_) return;
    std::lock_guard<std::mutex> lock(mutex_);
    if (const auto d = unit_.due(now)) take(*d, now);
  }
  std::int64_t next_tick(std::int64_t now) const override {
    if (!realtime_ || !started_) return Node::next_tick(now);
    std::lock_guard<std::mutex> lock(mutex_);
    return std::min(unit_.next_tick(now), Node::next_tick(now));
  }
  std::uint64_t last_k() const override { return k_; }
  // Real time: samples taken later than their instant t0 + k T + clock.timing_tolerance; on the
  // plant's grid, instants whose state came a whole period late or never (the hop from the plant
  // is lateness the uplink absorbs, docs/TOPICS.md "Timing").
  std::uint64_t deadline_misses() const override {
    if (realtime_) {
      std::lock_guard<std::mutex> lock(mutex_);
      return unit_.on_plant_grid() ? unit_.misses() : late_.late();
    }
    return in_->status.deadline_misses;
  }
  std::string detail() const override { return rejection_detail({&check_, &heartbeats().check()}); }
  void finish() override { check_.report_pending(); }

 private:
  // Lockstep: state k must be the one after the last measured (the plant publishes k + 1 only
  // after input k); real time: newer than the last accepted state, within the run.
  bool valid(const msg::PlantState& s) {
    return check_sample(check_, s, static_cast<std::size_t>(loop_.plant.order)).accept();
  }
  void on_state(const msg::PlantState& s) {
    if (!valid(s)) return;
    if (!realtime_) {  // lockstep: only this callback uses the unit (the main thread never publishes)
      sample(s, s.header().k(), s.header().t(), dds::monotonic_ns());
      return;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    // A state means the plant has started (it may come before this node's start()).
    const auto k = unit_.state_arrived(s.header().k(), s.header().intended_ns());
    if (k) {
      const std::int64_t now = dds::monotonic_ns();
      // Instants before k whose states did not come, and the timer has not taken yet: from the
      // latest state before this one (no gap in the measurements).
      while (unit_.next() < *k) {
        const std::uint64_t missed = unit_.next();
        unit_.stale();
        take(unit_.at(missed), now);
        if (unit_.next() == missed) return;  // the measurement failed (the node has failed)
      }
      latest_ = s;
      ahead_.reset();
      take(unit_.at(*k), now);
      return;
    }
    if (!unit_.on_plant_grid()) {
      latest_ = s;
      unit_.state_known();
    } else if (unit_.before_next(s.header().k())) {
      latest_ = s;
    } else {
      ahead_ = s;  // later than the next instant: it stands for the instants after it only
    }
  }
  // Real time (under mutex_): sample d of the latest state. Anchored, the instant is the plant's
  // and the stamp too (the uplink's delay counts from it: the hop from the plant is absorbed).
  void take(const SampleDue& d, std::int64_t now) {
    late_.add(d.intended_ns, now);  // the sampling instant missed by more than the tolerance
    sample(latest_, d.k, d.t, unit_.on_plant_grid() ? d.intended_ns : now, d.intended_ns);
    if (ahead_ && unit_.before_next(ahead_->header().k())) {
      latest_ = *ahead_;
      ahead_.reset();
    }
  }
  // Real time: under mutex_ (from tick); lockstep: from the state callback alone.
  void sample(const msg::PlantState& s, std::uint64_t k, double t, std::int64_t stamp, std::int64_t intended = 0) {
    try {
      const Eigen::VectorXd y = unit_.measure(dds::from_seq(s.x()));
      dds::fill_header(m_.header(), loop_.name, k, t, stamp);
      m_.header().intended_ns(intended);  // real time: the sampling instant t0 + k T (lockstep: 0)
      dds::to_seq(y, m_.y());
      out_->publish(m_);
      unit_.taken(k);
      k_ = k + 1;
    } catch (const std::exception& e) {
      fail(e.what());
    }
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  bool realtime_;
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::Measurement>* out_{nullptr};
  dds::Reader<msg::PlantState>* in_{nullptr};
  mutable std::mutex mutex_;  // real time: unit_, latest_, m_
  SensorUnit unit_;
  SampleCheck check_;                     // used by the state reader's callback only
  LatenessCount late_;                    // real time: sampling instants missed by more than the tolerance
  msg::PlantState latest_;                // anchored: the latest state not after the next instant
  std::optional<msg::PlantState> ahead_;  // anchored: a state after the next instant, not yet usable
  msg::Measurement m_;
  std::atomic<bool> started_{false};
  std::atomic<std::uint64_t> k_{0};
};

}  // namespace

std::unique_ptr<Node> make_sensor_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<SensorNode>(ctx, loop);
}

}  // namespace ncs
