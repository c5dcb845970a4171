// ncs-inject: a test publisher of bad samples. Joins a running loop's domain with the emulator's
// own loopback participant and QoS, waits until the loop's plant reports progress, then publishes
// on EVERY input topic of the loop samples that each node must reject (common/sample_check.hpp):
// another loop's name, a huge k, a stale k = 0, NaN values, short sequences (and channel
// statistics of the wrong direction). Prints what it injected as one JSON line on stdout.
//
//   ncs-inject --scenario OUT/scenario.resolved.yaml --domain N --loop qbot --as-loop other
//              [--after-k 100] [--rounds 3] [--gap-ms 2] [--round-ms 50]
#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>
#include <map>
#include <mutex>
#include <string>
#include <thread>

#include "common/cli_args.hpp"

#include "common/dds_loop.hpp"
#include "common/dds_participant.hpp"
#include "common/scenario.hpp"

namespace ncs {
namespace {

constexpr std::uint64_t kHugeK = 1000000000000000ULL;  // 1e15
const double kNaN = std::numeric_limits<double>::quiet_NaN();

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

struct Options {
  std::string scenario_file, loop_name, other;
  int domain{-1}, rounds{3}, gap_ms{2}, round_ms{50};
  std::uint64_t after_k{100};
  double timeout{60.0};
};

// One bad sample: which rule it breaks, the loop name and k it carries, NaN or short values.
struct Kind {
  const char* name;
  const char* loop;
  std::uint64_t k;
  bool nan, shorter;
};

// A writer on every topic of the loop, the plant's progress from its heartbeats, and what was
// injected (topic -> kind -> count).
class Injector {
 public:
  Injector(const Scenario& s, const Options& o)
      : s_(s),
        o_(o),
        loop_(find_loop(s, o.loop_name)),
        n_(static_cast<std::size_t>(loop_.plant.order)),
        r_(static_cast<std::size_t>(loop_.controller.theta_hat0.size())),
        deadline_(dds::monotonic_ns() + static_cast<std::int64_t>(o.timeout * 1e9)),
        p_(s, o.domain, "ncs-inject/" + o.loop_name) {
    using dds::TopicClass;
    w_state_ = p_.writer<msg::PlantState>(t("state"), TopicClass::Sample);
    w_meas_ = p_.writer<msg::Measurement>(t("measurement"), TopicClass::Sample);
    w_mq_ = p_.writer<msg::QuantizedSignal>(t("measurement_q"), TopicClass::Sample);
    w_cmd_ = p_.writer<msg::Command>(t("command"), TopicClass::Sample);
    w_cq_ = p_.writer<msg::QuantizedSignal>(t("command_q"), TopicClass::Sample);
    w_in_ = p_.writer<msg::AppliedInput>(t("input"), TopicClass::Sample);
    w_tel_ = p_.writer<msg::Telemetry>(t("telemetry"), TopicClass::Sample);
    w_up_ = p_.writer<msg::ChannelStats>(t("uplink_stats"), TopicClass::Status);
    w_down_ = p_.writer<msg::ChannelStats>(t("downlink_stats"), TopicClass::Status);
    w_beat_ = p_.writer<msg::Heartbeat>(t("heartbeat"), TopicClass::Status);
    r_beat_ = p_.reader<msg::Heartbeat>(t("heartbeat"), TopicClass::Status, [this](const msg::Heartbeat& h) {
      const std::string role = h.role().to_string();
      if (h.loop().to_string() != o_.loop_name || (role != "plant" && role != "bridge")) return;
      std::lock_guard<std::mutex> lock(mutex_);
      plant_k_ = h.k();
      plant_state_ = h.state();
    });
  }
  ~Injector() { r_beat_.reset(); }

  // Every reader of the loop: the unit downstream and the recorder (of the samples only when it
  // observes them: not with local recording).
  bool wait_all_matched() {
    const int rec = s_.recording.enabled ? 1 : 0;
    const int srec = s_.recording.enabled && !records_locally(s_) ? 1 : 0;
    return wait_matched(w_state_, 1 + srec, "state") && wait_matched(w_meas_, 1 + srec, "measurement") &&
           wait_matched(w_mq_, 1 + srec, "measurement_q") && wait_matched(w_cmd_, 1 + srec, "command") &&
           wait_matched(w_cq_, 1 + srec, "command_q") && wait_matched(w_in_, 1 + srec, "input") &&
           wait_matched(w_tel_, srec, "telemetry") && wait_matched(w_up_, rec, "uplink_stats") &&
           wait_matched(w_down_, rec, "downlink_stats") && wait_matched(w_beat_, 1 + rec, "heartbeat");
  }

  // Waits until the plant runs at k >= --after-k; false (said why) if the loop ends first or the timeout passes.
  bool wait_for_progress() {
    while (true) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (plant_state_ >= msg::STATE_DONE) {
          std::cerr << "ncs-inject: the loop ended (plant state " << plant_state_ << ") before k = " << o_.after_k
                    << "\n";
          return false;
        }
        if (plant_state_ == msg::STATE_RUNNING && plant_k_ >= o_.after_k) {
          k_ = plant_k_;
          return true;
        }
      }
      if (dds::monotonic_ns() > deadline_) {
        std::cerr << "ncs-inject: the plant did not reach k = " << o_.after_k << " within " << o_.timeout << " s\n";
        return false;
      }
      sleep_ms(2);
    }
  }

  void inject() {
    const Kind kinds[] = {{"wrong_loop", o_.other.c_str(), k_, false, false},
                          {"future_k", o_.loop_name.c_str(), kHugeK, false, false},
                          {"stale_k", o_.loop_name.c_str(), 0, false, false},
                          {"non_finite", o_.loop_name.c_str(), k_ + 1, true, false},
                          {"bad_length", o_.loop_name.c_str(), k_ + 1, false, true}};
    for (int round = 0; round < o_.rounds; ++round) {
      for (const Kind& kd : kinds) publish_samples(kd);
      publish_status();
      sleep_ms(o_.round_ms);
    }
    // Reliable writers: wait until every reader acknowledged what was injected.
    w_state_->flush(2.0);
    w_meas_->flush(2.0);
    w_mq_->flush(2.0);
    w_cmd_->flush(2.0);
    w_cq_->flush(2.0);
    w_in_->flush(2.0);
    w_tel_->flush(2.0);
    w_up_->flush(2.0);
    w_down_->flush(2.0);
    w_beat_->flush(2.0);
  }

  // {"after_k": K, "injected": {topic: {kind: count}}}
  void print_json() const {
    std::cout << "{\"after_k\": " << k_ << ", \"injected\": {";
    const char* sep = "";
    for (const auto& [topic, kinds_of] : injected_) {
      std::cout << sep << "\"" << topic << "\": {";
      const char* ksep = "";
      for (const auto& [kind, c] : kinds_of) {
        std::cout << ksep << "\"" << kind << "\": " << c;
        ksep = ", ";
      }
      std::cout << "}";
      sep = ", ";
    }
    std::cout << "}}" << std::endl;
  }

 private:
  std::string t(const char* signal) const { return dds::topic_name(o_.loop_name, signal); }

  template <typename W>
  bool wait_matched(W& w, int expected, const std::string& topic) {
    while (w->matched() < expected) {
      if (dds::monotonic_ns() > deadline_) {
        std::cerr << "ncs-inject: " << topic << ": " << w->matched() << " readers matched, expected " << expected
                  << "\n";
        return false;
      }
      sleep_ms(5);
    }
    return true;
  }

  template <typename W, typename M>
  void send(W& w, M m, const char* topic, const char* kind) {
    w->publish(m);
    injected_[topic][kind]++;
    sleep_ms(o_.gap_ms);
  }

  void header(msg::SampleHeader& h, const Kind& kd) const {
    dds::fill_header(h, kd.loop, kd.k, static_cast<double>(kd.k) * s_.clock.period, dds::monotonic_ns());
  }
  static Eigen::VectorXd values(std::size_t len, const Kind& kd) {
    Eigen::VectorXd v = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(kd.shorter ? len - 1 : len), 0.5);
    if (kd.nan && v.size() > 0) v(v.size() - 1) = kNaN;
    return v;
  }
  msg::QuantizedSignal signal(std::size_t len, const Kind& kd) const {
    msg::QuantizedSignal q;
    header(q.header(), kd);
    dds::to_seq(values(len, kd), q.value());
    q.sign().assign(q.value().size(), 1);
    q.level().assign(q.value().size(), 1);
    q.flags(msg::FLAG_TRANSMITTED);
    q.source_k(kd.k);
    q.bits(8);
    return q;
  }

  // One bad sample of the kind on every sample topic (command and input carry no sequence: no short one).
  void publish_samples(const Kind& kd) {
    msg::PlantState st;
    header(st.header(), kd);
    dds::to_seq(values(n_, kd), st.x());
    st.pose().assign(3, 0.0);
    st.u_applied(0.25);
    send(w_state_, st, "state", kd.name);
    msg::Measurement me;
    header(me.header(), kd);
    dds::to_seq(values(n_, kd), me.y());
    send(w_meas_, me, "measurement", kd.name);
    send(w_mq_, signal(n_, kd), "measurement_q", kd.name);
    send(w_cq_, signal(1, kd), "command_q", kd.name);
    msg::Telemetry m;
    header(m.header(), kd);
    dds::to_seq(Eigen::VectorXd::Constant(static_cast<Eigen::Index>(r_), 0.05), m.theta_hat());
    dds::to_seq(values(n_, kd), m.z());
    m.alpha_n(0.1);
    m.v(kd.nan ? kNaN : 0.1);
    m.Vq(0.1);
    send(w_tel_, m, "telemetry", kd.name);
    if (kd.shorter) return;
    msg::Command c;
    header(c.header(), kd);
    c.v(kd.nan ? kNaN : 0.5);
    send(w_cmd_, c, "command", kd.name);
    msg::AppliedInput u;
    header(u.header(), kd);
    u.u(kd.nan ? kNaN : 0.5);
    u.u_requested(0.5);
    u.flags(0);
    send(w_in_, u, "input", kd.name);
  }

  // Status topics: another loop's statistics (claiming the final report), statistics of the wrong
  // direction, another loop's heartbeat saying a peer failed.
  void publish_status() {
    for (const bool up : {true, false})
      for (const bool wrong_loop : {true, false}) {
        msg::ChannelStats st;
        st.loop(wrong_loop ? o_.other : o_.loop_name);
        st.direction(wrong_loop == up ? "uplink" : "downlink");  // wrong loop: right direction; else the wrong one
        st.samples(kHugeK);
        st.transmissions(kHugeK);
        st.bits_sent(kHugeK);
        st.raw_bits(1);
        st.final_report(true);
        send(up ? w_up_ : w_down_, st, up ? "uplink_stats" : "downlink_stats", wrong_loop ? "wrong_loop" : "bad_field");
      }
    msg::Heartbeat h;
    h.loop(o_.other);
    h.role("sensor");
    h.pid(0);
    h.state(msg::STATE_FAILED);
    h.k(k_);
    h.detail("injected by ncs-inject: another loop's heartbeat");
    w_beat_->publish(h);
    injected_["heartbeat"]["wrong_loop"]++;
  }

  const Scenario& s_;
  const Options& o_;
  const LoopConfig& loop_;
  std::size_t n_, r_;
  std::int64_t deadline_;
  std::mutex mutex_;
  std::uint64_t plant_k_{0};
  short plant_state_{-1};
  std::uint64_t k_{0};  // the plant's k when the injection began
  std::map<std::string, std::map<std::string, int>> injected_;
  dds::Participant p_;
  std::unique_ptr<dds::Writer<msg::PlantState>> w_state_;
  std::unique_ptr<dds::Writer<msg::Measurement>> w_meas_;
  std::unique_ptr<dds::Writer<msg::QuantizedSignal>> w_mq_, w_cq_;
  std::unique_ptr<dds::Writer<msg::Command>> w_cmd_;
  std::unique_ptr<dds::Writer<msg::AppliedInput>> w_in_;
  std::unique_ptr<dds::Writer<msg::Telemetry>> w_tel_;
  std::unique_ptr<dds::Writer<msg::ChannelStats>> w_up_, w_down_;
  std::unique_ptr<dds::Writer<msg::Heartbeat>> w_beat_;
  std::unique_ptr<dds::Reader<msg::Heartbeat>> r_beat_;
};

}  // namespace

int inject_main(int argc, char** argv) {
  Options o;
  CLI::App app{"ncs-inject: publishes samples every node must reject on the topics of a running loop"};
  app.add_option("--scenario", o.scenario_file, "the run's resolved scenario")->required();
  app.add_option("--domain", o.domain, "the run's DDS domain")->required();
  app.add_option("--loop", o.loop_name, "loop whose topics receive the samples")->required();
  app.add_option("--as-loop", o.other, "loop name written into the wrong-loop samples")->required();
  app.add_option("--after-k", o.after_k, "inject once the plant reports a state k at least this");
  app.add_option("--rounds", o.rounds, "how many times every bad sample is published");
  app.add_option("--gap-ms", o.gap_ms, "pause between two samples [ms]");
  app.add_option("--round-ms", o.round_ms, "pause between two rounds [ms]");
  app.add_option("--timeout", o.timeout, "give up after this many seconds [s]");
  if (const int code = parse_args(app, argc, argv); code >= 0) return code;
  try {
    const Scenario s = load_scenario(o.scenario_file);
    Injector injector(s, o);
    if (!injector.wait_all_matched() || !injector.wait_for_progress()) return 3;
    injector.inject();
    injector.print_json();
  } catch (const std::exception& e) {
    std::cerr << "ncs-inject: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace ncs

int main(int argc, char** argv) { return ncs::inject_main(argc, argv); }
