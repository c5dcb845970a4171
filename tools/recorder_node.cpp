#include "tools/recorder_node.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "common/dds_loop.hpp"
#include "common/sample_check.hpp"

namespace ncs {

void RunCollector::add(LoopRecord rec) {
  std::lock_guard<std::mutex> lock(mutex_);
  run_.loops.push_back(std::move(rec));
}

void RunCollector::progress(const std::string& loop, double t, double duration) {
  std::lock_guard<std::mutex> lock(mutex_);
  progress_[loop] = t;
  const auto now = dds::monotonic_ns();
  if (now - last_write_ns_ < 250000000LL || out_dir_.empty()) return;
  last_write_ns_ = now;
  const auto path = std::filesystem::path(out_dir_) / "progress.json";
  {
    std::ofstream f(path.string() + ".tmp");
    f << "{\"duration\": " << duration << ", \"loops\": {";
    bool first = true;
    for (const auto& [name, tt] : progress_) {
      f << (first ? "" : ", ") << "\"" << name << "\": " << tt;
      first = false;
    }
    f << "}}\n";
  }
  std::filesystem::rename(path.string() + ".tmp", path);
}

RunRecord RunCollector::take() {
  std::lock_guard<std::mutex> lock(mutex_);
  return std::move(run_);
}

namespace {

Stamp stamp(const msg::SampleHeader& h) {
  return Stamp{h.k(), h.t(), h.sensor_stamp_ns(), h.send_stamp_ns(), dds::reception_ns()};
}
SignalRecord signal(const msg::QuantizedSignal& q) {
  return SignalRecord{stamp(q.header()), dds::from_seq(q.value()), std::vector<int>(q.sign().begin(), q.sign().end()),
                      std::vector<long>(q.level().begin(), q.level().end()), q.flags(), q.source_k(), q.bits()};
}
ChannelCounters counters(const msg::ChannelStats& s) {
  ChannelCounters c;
  c.samples = s.samples();
  c.transmissions = s.transmissions();
  c.bits_sent = s.bits_sent();
  c.raw_bits = s.raw_bits();
  c.drops = s.drops();
  c.holds = s.holds();
  c.saturations = s.saturations();
  return c;
}

// Subscribes to every topic of one loop and keeps every sample with its receive time.
class RecorderNode : public Node {
 public:
  RecorderNode(ProcessContext& ctx, const LoopConfig& loop, RunCollector& collector)
      : ctx_(ctx),
        collector_(collector),
        n_(static_cast<std::size_t>(loop.plant.order)),
        r_(static_cast<std::size_t>(loop.controller.theta_hat0.size())),
        c_state_(sample_rules(ctx.scenario, loop, "state")),
        c_meas_(sample_rules(ctx.scenario, loop, "measurement")),
        c_mq_(sample_rules(ctx.scenario, loop, "measurement_q")),
        c_cmd_(sample_rules(ctx.scenario, loop, "command")),
        c_cq_(sample_rules(ctx.scenario, loop, "command_q")),
        c_in_(sample_rules(ctx.scenario, loop, "input")),
        c_tel_(sample_rules(ctx.scenario, loop, "telemetry")),
        c_up_(sample_rules(ctx.scenario, loop, "uplink_stats")),
        c_down_(sample_rules(ctx.scenario, loop, "downlink_stats")),
        c_beat_(sample_rules(ctx.scenario, loop, "heartbeat")) {
    rec_.name = loop.name;
    {
      const ClockConfig& c = ctx.scenario.clock;
      const double per_period = c.mode == ClockMode::Lockstep ? 1.0 : c.state_rate_factor;
      const auto n = static_cast<std::uint64_t>(std::llround(c.duration / c.period * per_period));
      last_state_k_ = c.mode == ClockMode::Lockstep ? n : std::max<std::uint64_t>(n, 1) - 1;  // realtime: N or N-1
    }
    auto& p = *ctx.participant;
    const auto t = [&](const char* s) { return dds::topic_name(loop.name, s); };
    using dds::TopicClass;
    // Every sample is checked (common/sample_check.hpp) before it is recorded: lockstep k = one
    // past the last recorded of the topic, real time newer than it and within the run.
    state_ = p.reader<msg::PlantState>(t("state"), TopicClass::Sample, [this](const msg::PlantState& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_state_.begin(m.header().loop().c_str(), m.header().k())
               .finite(m.header().t(), "t")
               .finite_seq(m.x(), "x")
               .length(m.x().size(), n_, "x")
               .finite_seq(m.pose(), "pose")
               .length_either(m.pose().size(), 0, 3, "pose")
               .finite(m.u_applied(), "u_applied")
               .accept())
        return;
      StateRecord r{stamp(m.header()), dds::from_seq(m.x()), Eigen::Vector3d::Zero(), m.u_applied()};
      if (m.pose().size() == 3) r.pose = Eigen::Vector3d(m.pose()[0], m.pose()[1], m.pose()[2]);
      rec_.state.push_back(std::move(r));
      collector_.progress(rec_.name, m.header().t(), ctx_.scenario.clock.duration);
      // The last state of the run also says the plant finished, should its DONE heartbeat be
      // lost (seen on a loaded host with many participants: a heartbeat stream stalls).
      if (m.header().k() >= last_state_k_) {
        got_last_state_ = true;
        if (plant_done_ns_ == 0) plant_done_ns_ = dds::monotonic_ns();
      }
    }, dds::ReaderRole::Record);
    meas_ = p.reader<msg::Measurement>(t("measurement"), TopicClass::Sample, [this](const msg::Measurement& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_meas_.begin(m.header().loop().c_str(), m.header().k())
               .finite(m.header().t(), "t")
               .finite_seq(m.y(), "y")
               .length(m.y().size(), n_, "y")
               .accept())
        return;
      rec_.measurement.push_back({stamp(m.header()), dds::from_seq(m.y())});
    }, dds::ReaderRole::Record);
    mq_ = p.reader<msg::QuantizedSignal>(t("measurement_q"), TopicClass::Sample, [this](const msg::QuantizedSignal& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!valid_signal(c_mq_, m, n_)) return;
      rec_.measurement_q.push_back(signal(m));
    }, dds::ReaderRole::Record);
    cmd_ = p.reader<msg::Command>(t("command"), TopicClass::Sample, [this](const msg::Command& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_cmd_.begin(m.header().loop().c_str(), m.header().k()).finite(m.header().t(), "t").finite(m.v(), "v").accept())
        return;
      rec_.command.push_back({stamp(m.header()), m.v()});
    }, dds::ReaderRole::Record);
    cq_ = p.reader<msg::QuantizedSignal>(t("command_q"), TopicClass::Sample, [this](const msg::QuantizedSignal& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!valid_signal(c_cq_, m, 1)) return;
      rec_.command_q.push_back(signal(m));
    }, dds::ReaderRole::Record);
    in_ = p.reader<msg::AppliedInput>(t("input"), TopicClass::Sample, [this](const msg::AppliedInput& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_in_.begin(m.header().loop().c_str(), m.header().k())
               .finite(m.header().t(), "t")
               .finite(m.u(), "u")
               .finite(m.u_requested(), "u_requested")
               .accept())
        return;
      rec_.input.push_back({stamp(m.header()), m.u(), m.u_requested(), m.flags()});
    }, dds::ReaderRole::Record);
    tel_ = p.reader<msg::Telemetry>(t("telemetry"), TopicClass::Sample, [this](const msg::Telemetry& m) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_tel_.begin(m.header().loop().c_str(), m.header().k())
               .finite(m.header().t(), "t")
               .finite_seq(m.theta_hat(), "theta_hat")
               .length(m.theta_hat().size(), r_, "theta_hat")
               .finite_seq(m.z(), "z")
               .length(m.z().size(), n_, "z")
               .finite(m.alpha_n(), "alpha_n")
               .finite(m.v(), "v")
               .finite(m.V(), "V")
               .finite(m.step_ns(), "step_ns")
               .accept())
        return;
      rec_.telemetry.push_back({stamp(m.header()), dds::from_seq(m.theta_hat()), dds::from_seq(m.z()), m.alpha_n(), m.v(),
                                m.V(), m.step_ns()});
    }, dds::ReaderRole::Record);
    for (const char* dir : {"uplink", "downlink"}) {
      const bool up = std::string(dir) == "uplink";
      stats_.push_back(p.reader<msg::ChannelStats>(t(up ? "uplink_stats" : "downlink_stats"), TopicClass::Status,
                                                   [this, up](const msg::ChannelStats& m) {
                                                     std::lock_guard<std::mutex> lock(mutex_);
                                                     if (!(up ? c_up_ : c_down_)
                                                              .begin(m.loop().c_str())
                                                              .field(std::string_view(m.direction().c_str()) == (up ? "uplink" : "downlink"),
                                                                     "direction")
                                                              .accept())
                                                       return;
                                                     (up ? rec_.uplink : rec_.downlink) = counters(m);
                                                     if (m.final_report()) (up ? final_up_ : final_down_) = true;
                                                   }));
    }
    beats_ = p.reader<msg::Heartbeat>(t("heartbeat"), TopicClass::Status, [this](const msg::Heartbeat& h) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_beat_.begin(h.loop().c_str()).accept()) return;
      const std::string role = h.role().to_string();
      if (role == "recorder") return;
      rec_.processes[role] = ProcessReport{role, h.pid(), h.state(), h.k(), h.deadline_misses(), h.timeouts(),
                                           h.detail().to_string()};
      if ((role == "plant" || role == "bridge") && h.state() >= msg::STATE_DONE && plant_done_ns_ == 0)
        plant_done_ns_ = dds::monotonic_ns();
    });
  }

  bool ready() const override {
    return dds::reader_ready(state_) && dds::reader_ready(meas_) && dds::reader_ready(mq_) && dds::reader_ready(cmd_) &&
           dds::reader_ready(cq_) && dds::reader_ready(in_) && dds::reader_ready(tel_);
  }
  // Done once the plant finished, both channels sent their final report and every unit of
  // the loop said DONE (or FAILED), or 5 s after the plant finished.
  bool done() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (plant_done_ns_ == 0) return false;
    const auto since = dds::monotonic_ns() - plant_done_ns_;
    // The heartbeats travel apart from the samples: DONE may arrive while the last samples are
    // still on their way, so the last state must be in as well.
    bool all_done = final_up_ && final_down_ && got_last_state_;
    for (const auto& [role, p] : rec_.processes) all_done = all_done && p.state >= msg::STATE_DONE;
    return (all_done && since > 20000000LL) || since > 5000000000LL;
  }
  void finish() override {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto* c : checks()) {
      c->report_pending();
      add_counts(*c, rec_.recorder_rejected);
    }
    collector_.add(std::move(rec_));
  }
  std::string detail() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return rejection_detail({&c_state_, &c_meas_, &c_mq_, &c_cmd_, &c_cq_, &c_in_, &c_tel_, &c_up_, &c_down_, &c_beat_});
  }

 private:
  std::vector<SampleCheck*> checks() {
    return {&c_state_, &c_meas_, &c_mq_, &c_cmd_, &c_cq_, &c_in_, &c_tel_, &c_up_, &c_down_, &c_beat_};
  }
  static bool valid_signal(SampleCheck& c, const msg::QuantizedSignal& m, std::size_t n) {
    return c.begin(m.header().loop().c_str(), m.header().k())
        .finite(m.header().t(), "t")
        .finite_seq(m.value(), "value")
        .length(m.value().size(), n, "value")
        .length(m.sign().size(), m.value().size(), "sign")
        .length(m.level().size(), m.value().size(), "level")
        .accept();
  }

  ProcessContext& ctx_;
  RunCollector& collector_;
  std::size_t n_, r_;  // plant order, parameter dimension
  SampleCheck c_state_, c_meas_, c_mq_, c_cmd_, c_cq_, c_in_, c_tel_, c_up_, c_down_, c_beat_;
  mutable std::mutex mutex_;
  LoopRecord rec_;
  bool final_up_{false}, final_down_{false};
  std::int64_t plant_done_ns_{0};
  bool got_last_state_{false};
  std::uint64_t last_state_k_{0};
  std::unique_ptr<dds::Reader<msg::PlantState>> state_;
  std::unique_ptr<dds::Reader<msg::Measurement>> meas_;
  std::unique_ptr<dds::Reader<msg::QuantizedSignal>> mq_, cq_;
  std::unique_ptr<dds::Reader<msg::Command>> cmd_;
  std::unique_ptr<dds::Reader<msg::AppliedInput>> in_;
  std::unique_ptr<dds::Reader<msg::Telemetry>> tel_;
  std::vector<std::unique_ptr<dds::Reader<msg::ChannelStats>>> stats_;
  std::unique_ptr<dds::Reader<msg::Heartbeat>> beats_;
};

}  // namespace

std::unique_ptr<Node> make_recorder_node(ProcessContext& ctx, const LoopConfig& loop, RunCollector& collector) {
  return std::make_unique<RecorderNode>(ctx, loop, collector);
}

}  // namespace ncs
