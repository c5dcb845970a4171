#include "recorder/recorder_node.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <spdlog/spdlog.h>

#include "common/dds_loop.hpp"
#include "common/sample_fields.hpp"
#include "common/topics.hpp"

namespace ncs {

void RunCollector::set_mode(const std::string& mode) {
  std::lock_guard<std::mutex> lock(mutex_);
  meta_.mode = mode;
}

void RunCollector::update(const LoopMeta& meta, double t, bool force) {
  std::lock_guard<std::mutex> lock(mutex_);
  bool found = false;
  for (auto& l : meta_.loops)
    if (l.name == meta.name) {
      l = meta;
      found = true;
    }
  if (!found) meta_.loops.push_back(meta);
  progress_[meta.name] = t;
  const auto now = dds::monotonic_ns();
  if (!force && now - last_write_ns_ < 250000000LL) return;
  last_write_ns_ = now;
  write_locked(false);
}

void RunCollector::write_locked(bool final) {
  if (out_dir_.empty()) return;
  nlohmann::json j = {{"duration", duration_}, {"loops", progress_}, {"meta", meta_to_json(meta_)}};
  if (final) j["final"] = true;
  try {
    write_file_atomic((std::filesystem::path(out_dir_) / "progress.json").string(), j.dump() + "\n");
  } catch (const std::exception& e) {
    spdlog::warn("ncs-record: {}", e.what());
  }
}

RunMeta RunCollector::finish(double wall_seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  meta_.wall_seconds = wall_seconds;
  write_locked(true);
  return meta_;
}

namespace {

// The row of a received sample, stamped with the middleware's reception time.
template <typename M>
auto received(const M& m, const dds::Received& rx) {
  return dds::record_of(m, rx.reception_ns);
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
  c.late = s.late();
  return c;
}

// Subscribes to every topic of one loop and streams every sample, with its receive time, to
// <out>/<loop>/<signal>.csv: a callback formats the row and queues it (CsvStream), the main
// thread writes the queued rows every 100 ms. Nothing of the run stays in memory. In lockstep
// it acknowledges on ncs/<loop>/record_ack the last k recorded on every topic; the plant waits
// for it (plant/plant_node.cpp), so the readers' histories never overflow.
enum Topic { kState, kMeas, kMq, kCmd, kCq, kIn, kTel, kTopics };
class RecorderNode : public Node {
 public:
  RecorderNode(ProcessContext& ctx, const LoopConfig& loop, RunCollector& collector)
      : ctx_(ctx),
        loop_(loop),
        lockstep_(ctx.scenario.clock.mode == ClockMode::Lockstep),
        local_(records_locally(ctx.scenario)),
        collector_(collector),
        n_(static_cast<std::size_t>(loop.plant.order)),
        r_(static_cast<std::size_t>(loop.controller.theta_hat0.size())),
        true_errors_(loop),
        c_state_(sample_rules(ctx.scenario.clock, loop.name, topic::kState)),
        c_meas_(sample_rules(ctx.scenario.clock, loop.name, topic::kMeasurement)),
        c_mq_(sample_rules(ctx.scenario.clock, loop.name, topic::kMeasurementQ)),
        c_cmd_(sample_rules(ctx.scenario.clock, loop.name, topic::kCommand)),
        c_cq_(sample_rules(ctx.scenario.clock, loop.name, topic::kCommandQ)),
        c_in_(sample_rules(ctx.scenario.clock, loop.name, topic::kInput)),
        c_tel_(sample_rules(ctx.scenario.clock, loop.name, topic::kTelemetry)),
        c_up_(sample_rules(ctx.scenario.clock, loop.name, topic::kUplinkStats)),
        c_down_(sample_rules(ctx.scenario.clock, loop.name, topic::kDownlinkStats)),
        c_beat_(sample_rules(ctx.scenario.clock, loop.name, topic::kHeartbeat)) {
    meta_.name = loop.name;
    roles_ = loop_peer_roles(ctx.scenario, &loop);
    // An external channel (docs/EXTERNAL.md) need not publish statistics: no final report to wait for.
    final_up_ = unit_external(loop, "uplink");
    final_down_ = unit_external(loop, "downlink");
    roles_.push_back(loop.plant_process);
    // Which topics this recorder observes: every one, or with local recording (the units write
    // the signal files, common/dds_record_tap.hpp) only those of the loop's external units
    // (docs/EXTERNAL.md), which write no files: recording.collect per topic.
    for (auto& o : observe_) o = !local_;
    if (local_) {
      const std::pair<const char*, std::vector<Topic>> published[] = {{"sensor", {kMeas}},
                                                                      {"uplink", {kMq}},
                                                                      {"controller", {kCmd, kTel}},
                                                                      {"downlink", {kCq}},
                                                                      {"actuator", {kIn}}};
      for (const auto& [role, topics] : published)
        if (unit_external(loop, role))
          for (auto i : topics) observe_[i] = true;
      // An external controller need not publish telemetry (its control law may have no theta_hat,
      // z or alpha_n): the run starts without it, and the rows are awaited only if it offers them.
      optional_[kTel] = unit_external(loop, "controller");
    }
    observes_any_ = std::find(std::begin(observe_), std::end(observe_), true) != std::end(observe_);
    for (int i = 0; i < kTopics; ++i) topics_[i] = dds::topic_name(loop.name, kSignals[i]);
    if (observes_any_ && records_csv(ctx.scenario)) {
      const auto dir = std::filesystem::path(collector.out_dir()) / loop.name;
      std::filesystem::create_directories(dir);
      const auto f = [&](const char* sig) { return (dir / (std::string(sig) + ".csv")).string(); };
      const auto n = static_cast<Eigen::Index>(n_), r = static_cast<Eigen::Index>(r_);
      if (observe_[kState]) sinks_[kState] = std::make_unique<CsvStream>(f(topic::kState), state_header(n));
      if (observe_[kMeas]) sinks_[kMeas] = std::make_unique<CsvStream>(f(topic::kMeasurement), measurement_header(n));
      if (observe_[kMq]) sinks_[kMq] = std::make_unique<CsvStream>(f(topic::kMeasurementQ), signal_header(n, "x"));
      if (observe_[kCmd]) sinks_[kCmd] = std::make_unique<CsvStream>(f(topic::kCommand), command_header());
      if (observe_[kCq]) sinks_[kCq] = std::make_unique<CsvStream>(f(topic::kCommandQ), signal_header(1, "v"));
      if (observe_[kIn]) sinks_[kIn] = std::make_unique<CsvStream>(f(topic::kInput), input_header());
      if (observe_[kTel]) sinks_[kTel] = std::make_unique<CsvStream>(f(topic::kTelemetry), telemetry_header(r, n));
    }
    {
      const ClockConfig& c = ctx.scenario.clock;
      const double per_period = c.mode == ClockMode::Lockstep ? 1.0 : c.state_rate_factor;
      const auto n = c.last_sample(per_period);
      last_state_k_ = c.mode == ClockMode::Lockstep ? n : std::max<std::uint64_t>(n, 1) - 1;  // realtime: N or N-1
    }
    auto& p = *ctx.participant;
    const auto t = [&](const char* s) { return dds::topic_name(loop.name, s); };
    using dds::TopicClass;
    // Sample QoS (lockstep: reliable KEEP_ALL, 20 ms writer heartbeats), as the chain: with the
    // Status QoS (KEEP_LAST 1, default heartbeats) a write could wait for the previous one to be
    // acknowledged.
    if (lockstep_ && !local_) ack_ = own(p.writer<msg::RecordAck>(t(topic::kRecordAck), TopicClass::Sample));
    if (observes_any_) sample_readers(loop);
    status_readers(loop);
  }

 private:
  // Every sample is checked (common/sample_fields.hpp) before it is recorded: lockstep k = one
  // past the last recorded of the topic, real time newer than it and within the run.
  void sample_readers(const LoopConfig& loop) {
    const std::size_t n = n_, r = r_;
    state_ = own(record<msg::PlantState>(loop, kState,
                                         [this, n](const auto& m) { return check_sample(c_state_, m, n).accept(); }));
    meas_ = own(record<msg::Measurement>(loop, kMeas,
                                         [this, n](const auto& m) { return check_sample(c_meas_, m, n).accept(); }));
    mq_ = own(record<msg::QuantizedSignal>(loop, kMq,
                                           [this, n](const auto& m) { return check_sample(c_mq_, m, n).accept(); }));
    cmd_ = own(record<msg::Command>(loop, kCmd, [this](const auto& m) { return check_sample(c_cmd_, m).accept(); }));
    cq_ = own(
        record<msg::QuantizedSignal>(loop, kCq, [this](const auto& m) { return check_sample(c_cq_, m, 1).accept(); }));
    in_ = own(record<msg::AppliedInput>(loop, kIn, [this](const auto& m) { return check_sample(c_in_, m).accept(); }));
    tel_ = own(record<msg::Telemetry>(loop, kTel,
                                      [this, n, r](const auto& m) { return check_sample(c_tel_, m, n, r).accept(); }));
  }

  // A reader of topic i that records every sample the check accepts, with its reception time.
  template <typename M, typename Check>
  std::unique_ptr<dds::Reader<M>> record(const LoopConfig& loop, int i, Check check) {
    if (!observe_[i]) return nullptr;  // written by the unit that publishes it (local recording)
    return ctx_.participant->reader_rx<M>(
        dds::topic_name(loop.name, kSignals[i]), dds::TopicClass::Sample,
        [this, i, check](const M& m, const dds::Received& rx) {
          std::lock_guard<std::mutex> lock(mutex_);
          if (!check(m)) return;
          auto row = received(m, rx);
          complete(row);
          if (sinks_[i]) sinks_[i]->append(row);
          if (collector_.mcap) collector_.mcap->add(topics_[i], loop_.name, row);
          recorded(i);
          after_record(m);
        },
        dds::ReaderRole::Record);
  }
  template <typename R>
  void complete(R&) const {}
  void complete(StateRecord& r) const { r.z = true_errors_(r.x); }
  template <typename M>
  void after_record(const M&) {}
  // The last state of the run also says the plant finished, should its DONE heartbeat be lost
  // (seen on a loaded host with many participants: a heartbeat stream stalls).
  void after_record(const msg::PlantState& m) {
    last_t_ = m.header().t();
    if (m.header().k() >= last_state_k_) {
      got_last_state_ = true;
      if (plant_done_ns_ == 0) plant_done_ns_ = dds::monotonic_ns();
    }
  }

  void status_readers(const LoopConfig& loop) {
    auto& p = *ctx_.participant;
    const auto t = [&](const char* s) { return dds::topic_name(loop.name, s); };
    using dds::TopicClass;
    for (const char* dir : {"uplink", "downlink"}) {
      const bool up = std::string(dir) == "uplink";
      stats_.push_back(own(
          p.reader<msg::ChannelStats>(t(topic::stats(up)), TopicClass::Status, [this, up](const msg::ChannelStats& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            if (!(up ? c_up_ : c_down_)
                     .begin(m.loop().c_str())
                     .field(std::string_view(m.direction().c_str()) == (up ? "uplink" : "downlink"), "direction")
                     .accept())
              return;
            (up ? meta_.uplink : meta_.downlink) = counters(m);
            if (m.final_report()) (up ? final_up_ : final_down_) = true;
          })));
    }
    beats_ = own(p.reader<msg::Heartbeat>(t(topic::kHeartbeat), TopicClass::Status, [this](const msg::Heartbeat& h) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!c_beat_.begin(h.loop().c_str()).accept()) return;
      const std::string role = h.role().to_string();
      if (role == "recorder") return;
      meta_.processes[role] =
          ProcessReport{role, h.pid(), h.state(), h.k(), h.deadline_misses(), h.timeouts(), h.detail().to_string()};
      if ((role == "plant" || role == "bridge") && h.state() >= msg::STATE_DONE && plant_done_ns_ == 0)
        plant_done_ns_ = dds::monotonic_ns();
      if (local_ && (role == "plant" || role == "bridge"))
        last_t_ = static_cast<double>(h.k()) * ctx_.scenario.clock.period;
    }));
  }

 public:
  // Every observed topic's reader matched its writer (none observed: local recording).
  bool ready() const override {
    const auto ready = [this](const auto& r, const char* signal) { return dds::reader_ready(r, ctx_, loop_, signal); };
    return (!observe_[kState] || ready(state_, topic::kState)) &&
           (!observe_[kMeas] || ready(meas_, topic::kMeasurement)) &&
           (!observe_[kMq] || ready(mq_, topic::kMeasurementQ)) && (!observe_[kCmd] || ready(cmd_, topic::kCommand)) &&
           (!observe_[kCq] || ready(cq_, topic::kCommandQ)) && (!observe_[kIn] || ready(in_, topic::kInput)) &&
           (!observe_[kTel] || optional_[kTel] || ready(tel_, topic::kTelemetry)) &&
           // The channels' reports too (their final one ends the run): a report writer never
           // matched left a lockstep run's summary without the channel's counters (CI, once).
           (unit_external(loop_, "uplink") || ready(stats_[0], topic::kUplinkStats)) &&
           (unit_external(loop_, "downlink") || ready(stats_[1], topic::kDownlinkStats));
  }
  // Done once the plant finished, both channels sent their final report and every unit of
  // the loop said DONE (or FAILED), or 5 s after the plant finished.
  bool done() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (plant_done_ns_ == 0) return false;
    const auto since = dds::monotonic_ns() - plant_done_ns_;
    // The heartbeats travel apart from the samples: DONE may arrive while the last samples are
    // still on their way, so the last state must be in as well.
    bool all_done = final_up_ && final_down_ && (local_ || got_last_state_);
    // Local recording with external units: their topics come through this recorder, on a path
    // of their own; wait for the last row of each (lockstep: k = 0..N).
    // An optional topic is awaited once its writer showed up (matched or a row arrived).
    if (local_ && lockstep_)
      for (int i = 0; i < kTopics; ++i)
        all_done = all_done && (!observe_[i] || (optional_[i] && !offered(i)) || rows_[i] > last_state_k_);
    for (const auto& [role, p] : meta_.processes) all_done = all_done && p.state >= msg::STATE_DONE;
    // Local recording: every unit writes its files before it reports DONE, so all must have.
    if (local_)
      for (const auto& role : roles_)
        if (role != "recorder") all_done = all_done && meta_.processes.count(role);
    return (all_done && since > 20000000LL) || since > 5000000000LL;
  }
  // The main thread writes the queued rows every 100 ms and the metadata every 250 ms.
  void tick(std::int64_t now) override {
    if (ack_ && ack_due_.exchange(false)) {
      std::lock_guard<std::mutex> lock(mutex_);
      publish_ack(false);
    }
    if (now >= next_flush_ns_) {
      next_flush_ns_ = now + kFlushNs;
      flush();
      collector_.update(meta(), t_now());
    }
  }
  std::int64_t next_tick(std::int64_t now) const override {
    return std::min(Node::next_tick(now), std::max(now, next_flush_ns_));
  }
  void finish() override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (auto* c : checks()) c->report_pending();
    }
    flush();
    if (ack_) publish_ack(true);
    collector_.update(meta(), t_now(), true);
  }
  std::string detail() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    return rejection_detail(
        {&c_state_, &c_meas_, &c_mq_, &c_cmd_, &c_cq_, &c_in_, &c_tel_, &c_up_, &c_down_, &c_beat_});
  }

 private:
  std::vector<SampleCheck*> checks() {
    return {&c_state_, &c_meas_, &c_mq_, &c_cmd_, &c_cq_, &c_in_, &c_tel_, &c_up_, &c_down_, &c_beat_};
  }
  static constexpr std::int64_t kFlushNs = 100000000LL;  // 100 ms
  static constexpr std::uint64_t kAckEvery = 4;          // lockstep: acknowledge every 4 steps (window 32)

  void flush() {
    for (auto& s : sinks_) {
      if (!s) continue;
      try {
        s->flush();
      } catch (const std::exception& e) {
        fail(std::string("ncs-record: ") + e.what());
      }
    }
    if (collector_.mcap) {
      try {
        collector_.mcap->flush();
      } catch (const std::exception& e) {
        fail(std::string("ncs-record: ") + e.what());
      }
    }
  }
  double t_now() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return last_t_;
  }
  LoopMeta meta() const {
    std::lock_guard<std::mutex> lock(mutex_);
    LoopMeta m = meta_;
    m.recorder_rejected.clear();
    for (auto* c : const_cast<RecorderNode*>(this)->checks()) add_counts(*c, m.recorder_rejected);
    if (!observes_any_) return m;  // nothing observed, nothing lost
    const auto lost = [](const auto& r) { return r ? r->status.lost() : 0; };
    const std::uint64_t losts[kTopics] = {lost(state_), lost(meas_), lost(mq_), lost(cmd_),
                                          lost(cq_),    lost(in_),   lost(tel_)};
    for (int i = 0; i < kTopics; ++i)
      if (observe_[i]) m.lost_middleware[kSignals[i]] = losts[i];
    return m;
  }
  // Under mutex_: one more row of topic i. Lockstep rows are 0, 1, ... per topic (the checks
  // drop anything else), so every topic is recorded up to min(rows) - 1.
  // The acknowledgment is published by the main thread (tick), never from a middleware
  // callback: a recorder publishing from its listener threads while the plants publish from
  // theirs deadlocked 4-loop runs (the shared-memory transport's interprocess mutex timed out).
  void recorded(int i) {
    rows_[i]++;
    if (!lockstep_) return;
    std::uint64_t low = rows_[0];
    for (int j = 1; j < kTopics; ++j) low = std::min(low, rows_[j]);
    if (low >= acked_rows_ + kAckEvery && !ack_due_.exchange(true)) ctx_.wake();
  }
  // An optional topic's writer showed up: it matched this recorder's reader, or a row came.
  bool offered(int i) const { return rows_[i] > 0 || (i == kTel && tel_ && tel_->status.matched.load() >= 1); }
  void publish_ack(bool force) {
    std::uint64_t low = rows_[0];
    for (int i = 1; i < kTopics; ++i) low = std::min(low, rows_[i]);
    if (low == 0 || low <= acked_rows_ || (!force && low < acked_rows_ + kAckEvery)) return;
    acked_rows_ = low;
    ack_msg_.loop(meta_.name);
    ack_msg_.k(low - 1);
    ack_->publish(ack_msg_);
  }

  ProcessContext& ctx_;
  const LoopConfig& loop_;
  bool lockstep_;
  bool local_;                // recording.collect: local (the units write the signal files)
  bool observe_[kTopics]{};   // topics this recorder subscribes to and writes
  bool optional_[kTopics]{};  // observed topics an external unit may leave out (telemetry)
  // Endpoints, owned by the Node base (own(): closed by the runtime before the node is destroyed).
  dds::Writer<msg::RecordAck>* ack_{nullptr};
  dds::Reader<msg::PlantState>* state_{nullptr};
  dds::Reader<msg::Measurement>* meas_{nullptr};
  dds::Reader<msg::QuantizedSignal>* mq_{nullptr};
  dds::Reader<msg::QuantizedSignal>* cq_{nullptr};
  dds::Reader<msg::Command>* cmd_{nullptr};
  dds::Reader<msg::AppliedInput>* in_{nullptr};
  dds::Reader<msg::Telemetry>* tel_{nullptr};
  dds::Reader<msg::Heartbeat>* beats_{nullptr};
  std::vector<dds::Reader<msg::ChannelStats>*> stats_;
  bool observes_any_{false};
  std::vector<std::string> roles_;  // every role of the loop
  RunCollector& collector_;
  std::size_t n_, r_;       // plant order, parameter dimension
  TrueErrors true_errors_;  // the z columns of state.csv
  SampleCheck c_state_, c_meas_, c_mq_, c_cmd_, c_cq_, c_in_, c_tel_, c_up_, c_down_, c_beat_;
  mutable std::mutex mutex_;
  LoopMeta meta_;
  double last_t_{0};
  std::uint64_t rows_[kTopics]{};
  std::uint64_t acked_rows_{0};
  std::atomic<bool> ack_due_{false};
  msg::RecordAck ack_msg_;
  std::int64_t next_flush_ns_{0};
  std::unique_ptr<CsvStream> sinks_[kTopics];
  std::string topics_[kTopics];
  bool final_up_{false}, final_down_{false};
  std::int64_t plant_done_ns_{0};
  bool got_last_state_{false};
  std::uint64_t last_state_k_{0};
};

}  // namespace

std::unique_ptr<Node> make_recorder_node(ProcessContext& ctx, const LoopConfig& loop, RunCollector& collector) {
  return std::make_unique<RecorderNode>(ctx, loop, collector);
}

}  // namespace ncs
