#include "controller/controller_node.hpp"

#include "common/dds_loop.hpp"
#include "common/sample_check.hpp"
#include "controller/backstepping.hpp"

namespace ncs {
namespace {

// Runs the quantized adaptive backstepping law (23)-(25) on what the uplink delivers.
// The estimate theta_hat is the node's only state; the step is the library's pure function.
class ControllerNode : public Node {
 public:
  ControllerNode(ProcessContext& ctx, const LoopConfig& loop)
      : ctx_(ctx),
        loop_(loop),
        law_(loop.controller, controller_model(loop)),
        theta_hat_(loop.controller.theta_hat0),
        check_(sample_rules(ctx.scenario, loop, "measurement_q")) {
    auto& p = *ctx.participant;
    cmd_ = p.writer<msg::Command>(dds::topic_name(loop.name, "command"), dds::TopicClass::Sample);
    tel_ = p.writer<msg::Telemetry>(dds::topic_name(loop.name, "telemetry"), dds::TopicClass::Sample);
    in_ = p.reader<msg::QuantizedSignal>(dds::topic_name(loop.name, "measurement_q"), dds::TopicClass::Sample,
                                         [this](const msg::QuantizedSignal& q) { on_sample(q); });
  }
  bool ready() const override {
    return dds::reader_ready(in_) && dds::writer_ready(cmd_, dds::expected_readers(ctx_.scenario, 1)) &&
           dds::writer_ready(tel_, dds::expected_readers(ctx_.scenario, 0));
  }
  std::uint64_t last_k() const override { return k_; }
  std::uint64_t deadline_misses() const override { return in_->status.deadline_misses; }
  std::string detail() const override { return rejection_detail({&check_}); }
  void finish() override { check_.report_pending(); }

 private:
  // Lockstep: k one past the last handled; real time: newer than the last, within the run.
  bool valid(const msg::QuantizedSignal& q) {
    const auto n = static_cast<std::size_t>(loop_.plant.order);
    return check_.begin(q.header().loop().c_str(), q.header().k())
        .finite(q.header().t(), "t")
        .finite_seq(q.value(), "value")
        .length(q.value().size(), n, "value")
        .length(q.sign().size(), q.value().size(), "sign")
        .length(q.level().size(), q.value().size(), "level")
        .accept();
  }

  // The control law must not put a non-finite v or estimate on the wire: the run fails instead,
  // naming the quantity, the model's expressions, the state and k.
  std::string non_finite(const ControlStep& s, const Eigen::VectorXd& xq, const msg::QuantizedSignal& q) const {
    const std::string what = first_non_finite({{"v", &s.v, 1},
                                               {"theta_hat_next", s.theta_hat_next.data(),
                                                static_cast<std::size_t>(s.theta_hat_next.size())},
                                               {"alpha_n", &s.alpha_n, 1},
                                               {"z", s.z.data(), static_cast<std::size_t>(s.z.size())},
                                               {"V", &s.V, 1}});
    if (what.empty()) return {};
    const ModelFunctions& m = law_.model();
    std::string phi;
    for (const auto& e : m.phi_text) phi += (phi.empty() ? "'" : ", '") + e + "'";
    return "control law gave a non-finite value at k = " + std::to_string(q.header().k()) + ": " + what +
           " (x^q = " + format_values(xq.data(), static_cast<std::size_t>(xq.size())) +
           ", theta_hat = " + format_values(theta_hat_.data(), static_cast<std::size_t>(theta_hat_.size())) +
           "; model psi = '" + m.psi_text + "', phi = [" + phi + "])";
  }

  void on_sample(const msg::QuantizedSignal& q) {
    if (!valid(q) || stopped_) return;
    try {
      const auto t_start = dds::monotonic_ns();
      const double T = ctx_.scenario.clock.period;
      // Lockstep: dt = T exactly. Realtime: the sensor's sampling interval (bounded to [0, 10 T]).
      double dt = T;
      if (ctx_.scenario.clock.mode == ClockMode::Realtime && have_prev_)
        dt = std::clamp(q.header().t() - prev_t_, 0.0, 10.0 * T);
      have_prev_ = true;
      prev_t_ = q.header().t();
      const Eigen::VectorXd xq = dds::from_seq(q.value());
      const ControlStep s = law_.step(xq, theta_hat_, dt);
      if (const std::string bad = non_finite(s, xq, q); !bad.empty()) {
        stopped_ = true;  // nothing more goes out; the run stops on the failure
        fail("controller: " + bad);
        return;
      }

      cmd_msg_.header() = q.header();
      cmd_msg_.v(s.v);
      cmd_->publish(cmd_msg_);

      tel_msg_.header() = q.header();
      dds::to_seq(theta_hat_, tel_msg_.theta_hat());
      dds::to_seq(s.z, tel_msg_.z());
      tel_msg_.alpha_n(s.alpha_n);
      tel_msg_.v(s.v);
      tel_msg_.V(s.V);
      tel_msg_.step_ns(static_cast<double>(dds::monotonic_ns() - t_start));
      tel_->publish(tel_msg_);

      theta_hat_ = s.theta_hat_next;
      k_ = q.header().k();
    } catch (const std::exception& e) {
      fail(std::string("controller: ") + e.what());
    }
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  BacksteppingController law_;
  Eigen::VectorXd theta_hat_;
  SampleCheck check_;  // the measurement_q reader's callback only
  bool stopped_{false};
  bool have_prev_{false};
  double prev_t_{0.0};
  std::unique_ptr<dds::Writer<msg::Command>> cmd_;
  std::unique_ptr<dds::Writer<msg::Telemetry>> tel_;
  std::unique_ptr<dds::Reader<msg::QuantizedSignal>> in_;
  msg::Command cmd_msg_;
  msg::Telemetry tel_msg_;
  std::atomic<std::uint64_t> k_{0};
};

}  // namespace

std::unique_ptr<Node> make_controller_node(ProcessContext& ctx, const LoopConfig& loop) {
  return std::make_unique<ControllerNode>(ctx, loop);
}

}  // namespace ncs
