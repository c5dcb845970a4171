#include "plant/plant_node.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <set>

#include <spdlog/spdlog.h>

#include "common/dds_loop.hpp"
#include "common/lateness.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"
#include "plant/plant_unit.hpp"

namespace ncs {
namespace {

// The plant of Fig. 1. Lockstep: it is the clock: publishes state k, waits (bounded) for
// input k, integrates one period with the input held, publishes k+1. Realtime: integrates
// at clock.realtime_step on the wall clock with the latest applied input.
class PlantNode : public Node {
 public:
  PlantNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        unit_(loop.plant, ctx.scenario.clock),
        input_check_(sample_rules(ctx.scenario.clock, loop.name, topic::kInput)),
        late_(ctx.scenario.clock) {
    auto& p = *ctx.participant;
    const ClockConfig& c = ctx.scenario.clock;
    steps_ = c.last_sample();
    out_ = own(p.writer<msg::PlantState>(dds::topic_name(loop.name, topic::kState), dds::TopicClass::Sample));
    in_ = own(p.reader<msg::AppliedInput>(dds::topic_name(loop.name, topic::kInput), dds::TopicClass::Sample,
                                          [this](const msg::AppliedInput& u) { on_input(u); }));
    // Lockstep with a recorder: state k is published only once the recorder acknowledged k - W
    // (every topic recorded up to it), so a slow recorder slows the run instead of losing rows.
    // (Local recording, recording.collect: local: the units write the files, nothing to wait for.)
    if (c.mode == ClockMode::Lockstep && ctx.scenario.recording.enabled && !records_locally(ctx.scenario))
      ack_ = own(p.reader<msg::RecordAck>(dds::topic_name(loop.name, topic::kRecordAck), dds::TopicClass::Sample,
                                          [this](const msg::RecordAck& a) { on_ack(a); }));
  }

  bool ready() const override {
    if (!dds::reader_ready(in_, ctx_, loop_, topic::kInput) ||
        !dds::writer_ready(out_, dds::expected_readers(ctx_.scenario, 1), loop_, topic::kState))
      return false;
    return !ack_ || dds::reader_ready(ack_, ctx_, loop_, topic::kRecordAck);
  }

  void start() override {
    std::lock_guard<std::mutex> lock(mutex_);
    t0_ns_ = dds::monotonic_ns();
    last_progress_ns_ = t0_ns_;
    publish_state(0);
  }

  void tick(std::int64_t now) override {
    if (ctx_.scenario.clock.mode == ClockMode::Lockstep) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (done_) return;
      if (now - last_progress_ns_ > static_cast<std::int64_t>(ctx_.scenario.clock.step_timeout * 1e9) && waiting_)
        fail("lockstep: the recorder fell behind: state k = " + std::to_string(k_ + 1) +
             " waits for the recorder to "
             "acknowledge k = " +
             std::to_string(k_ + 1 - kRecordWindow) + ", it acknowledged " +
             (acked_rows_ ? "k = " + std::to_string(acked_rows_ - 1) : std::string("nothing")) +
             " within clock.step_timeout = " + std::to_string(ctx_.scenario.clock.step_timeout) + " s");
      else if (now - last_progress_ns_ > static_cast<std::int64_t>(ctx_.scenario.clock.step_timeout * 1e9))
        fail("lockstep: no input for sample k = " + std::to_string(k_) + " within clock.step_timeout = " +
             std::to_string(ctx_.scenario.clock.step_timeout) + " s (peers not answering: " + stale_roles() + ")");
      return;
    }
    realtime_tick(now);
  }

  std::int64_t next_tick(std::int64_t now) const override {
    if (ctx_.scenario.clock.mode == ClockMode::Lockstep) return Node::next_tick(now);
    std::lock_guard<std::mutex> lock(mutex_);
    if (done_ || t0_ns_ == 0) return Node::next_tick(now);
    // Inputs are integrated up to their arrival by on_input, so the plant only has to wake
    // when the next state is due (and at the end of the run).
    return t0_ns_ + static_cast<std::int64_t>(std::ceil(unit_.publish_time(k_ + 1) * 1e9));
  }

  bool done() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return done_;
  }
  void finish() override {
    input_check_.report_pending();
    out_->flush(1.0);
  }
  std::string detail() const override { return rejection_detail({&input_check_, &heartbeats().check()}); }
  std::uint64_t last_k() const override { return k_; }
  // Real time: inputs that arrived later than intended + clock.timing_tolerance.
  std::uint64_t deadline_misses() const override {
    return ctx_.scenario.clock.mode == ClockMode::Realtime ? late_.late() : in_->status.deadline_misses.load();
  }

 private:
  void on_input(const msg::AppliedInput& u) {
    std::lock_guard<std::mutex> lock(mutex_);
    const bool lockstep = ctx_.scenario.clock.mode == ClockMode::Lockstep;
    // Lockstep: exactly input k for the state k just published (none before state 0 and after
    // the last input); a duplicate, old or future one is counted and dropped, the loop goes on.
    // Real time: not older than the last applied input, within the run.
    check_sample(input_check_, u);
    if (lockstep) {
      if (t0_ns_ == 0 || done_)
        input_check_.expect_none();
      else
        input_check_.expect(waiting_ ? k_.load() + 1 : k_.load());  // waiting for the recorder: input k_ is in
    }
    if (!input_check_.accept()) return;
    if (!lockstep) {
      // The previous input acted until the new one's intended time (anchoring: the hop from the
      // actuator is absorbed unless the integration already went past it) or its arrival:
      // integrate up to then, and switch.
      const std::int64_t now = dds::monotonic_ns();
      const std::int64_t intended = u.header().intended_ns();
      const std::int64_t at = ctx_.scenario.clock.anchoring && intended > 0 && intended < now ? intended : now;
      if (!done_ && t0_ns_ != 0) {
        // Late is what the plant applies late: the input acts from `at`, or from where the
        // integration already is when that is past it (the hop from the actuator is absorbed
        // otherwise, and counting its arrival would count a delay the loop never saw).
        const auto integrated = t0_ns_ + static_cast<std::int64_t>(std::llround(unit_.plant().t() * 1e9));
        late_.add(intended, std::max(at, integrated));
        catch_up(at, u.u());
      } else {
        late_.add(intended, now);
        unit_.hold(u.u());  // before the start (it acts from the start) or after the end
      }
      return;
    }
    if (k_ == steps_) {  // the last input closes the run
      done_ = true;
      const double secs = static_cast<double>(dds::monotonic_ns() - t0_ns_) * 1e-9;
      spdlog::info("loop {}: lockstep: {} steps in {:.3f} s ({:.1f} steps/s)", loop_.name, steps_, secs,
                   secs > 0 ? static_cast<double>(steps_) / secs : 0.0);
      ctx_.wake();
      return;
    }
    try {
      unit_.step(u.u());
      last_progress_ns_ = dds::monotonic_ns();
      if (recorder_allows(k_ + 1))
        publish_state(k_ + 1);
      else
        waiting_ = true;  // on_ack publishes it
    } catch (const std::exception& e) {
      fail(std::string("plant: ") + e.what());
    }
  }

  static constexpr std::uint64_t kRecordWindow = 32;  // well below the readers' 256-sample KEEP_ALL histories
  bool recorder_allows(std::uint64_t k) const { return !ack_ || k < kRecordWindow || acked_rows_ + kRecordWindow > k; }

  void on_ack(const msg::RecordAck& a) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (a.loop().to_string() != loop_.name) return;
    acked_rows_ = std::max<std::uint64_t>(acked_rows_, a.k() + 1);
    if (waiting_ && !done_ && recorder_allows(k_ + 1)) {
      waiting_ = false;
      last_progress_ns_ = dds::monotonic_ns();
      publish_state(k_ + 1);
    }
  }

  void realtime_tick(std::int64_t now) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (done_) return;
    // Integrates only when the next state is due: a wake-up for anything else (a heartbeat, a
    // poll, another reader) must not carry the integration past the intended time of an input
    // still on its way from the actuator (on_input applies it there).
    if (now < t0_ns_ + static_cast<std::int64_t>(std::ceil(unit_.publish_time(k_ + 1) * 1e9))) return;
    const double elapsed = static_cast<double>(now - t0_ns_) * 1e-9;
    if (!catch_up(now)) return;
    if (unit_.state_due(k_ + 1)) publish_state(k_ + 1);
    if (elapsed >= ctx_.scenario.clock.duration) done_ = true;
  }

  // Catches up with the wall clock (the unit's fixed steps, the latest input held), then
  // switches to a new input if one is given. False (and the node failed) when the integration failed.
  bool catch_up(std::int64_t now, std::optional<double> new_input = std::nullopt) {
    const double elapsed = static_cast<double>(now - t0_ns_) * 1e-9;
    try {
      if (new_input)
        unit_.input(*new_input, elapsed);
      else
        unit_.catch_up(elapsed);
    } catch (const std::exception& e) {
      fail(std::string("plant: ") + e.what());
      return false;
    }
    return true;
  }

  void publish_state(std::uint64_t k) {
    k_ = k;
    dds::fill_header(state_.header(), loop_.name, k, unit_.state_time(k), 0);
    // Real time: intended at its due time (next_tick), the integration's time of state k.
    state_.header().intended_ns(ctx_.scenario.clock.mode == ClockMode::Realtime
                                    ? t0_ns_ + static_cast<std::int64_t>(std::ceil(unit_.publish_time(k) * 1e9))
                                    : 0);
    dds::to_seq(unit_.plant().x(), state_.x());
    const Eigen::Vector3d pose = unit_.plant().pose();
    state_.pose().assign(pose.data(), pose.data() + 3);
    state_.u_applied(unit_.u());
    out_->publish(state_);
  }

  std::string stale_roles() const {
    const std::string s = heartbeats().peers_missing();
    // External units publish no heartbeat (docs/EXTERNAL.md): they are the suspects then.
    std::string ext;
    for (const auto& r : external_roles(loop_)) ext += (ext.empty() ? "" : ", ") + r;
    if (!ext.empty())
      return s.empty() ? "the emulator's units are alive; the external unit " + ext + " stopped answering" : s;
    return s.empty() ? "all peers alive; the chain lost a sample" : s;
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  PlantUnit unit_;
  std::uint64_t steps_{0};
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::PlantState>* out_{nullptr};
  dds::Reader<msg::AppliedInput>* in_{nullptr};
  dds::Reader<msg::RecordAck>* ack_{nullptr};
  SampleCheck input_check_;  // used under mutex_
  LatenessCount late_;       // real time: inputs later than intended + tolerance
  mutable std::mutex mutex_;
  msg::PlantState state_;
  std::atomic<std::uint64_t> k_{0};
  bool done_{false};
  bool waiting_{false};          // lockstep: state k_ + 1 integrated, waiting for the recorder's acknowledgment
  std::uint64_t acked_rows_{0};  // the recorder has every topic up to k = acked_rows_ - 1
  std::int64_t t0_ns_{0};
  std::int64_t last_progress_ns_{0};
};

}  // namespace

std::unique_ptr<Node> make_plant_node(ProcessContext& ctx, const LoopConfig& loop) {
  if (loop.plant_process != "plant") return nullptr;  // served by ncs-bridge
  return std::make_unique<PlantNode>(ctx, loop);
}

}  // namespace ncs
