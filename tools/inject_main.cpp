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

#include <CLI/CLI.hpp>

#include "common/dds_loop.hpp"
#include "common/dds_participant.hpp"
#include "common/scenario.hpp"

namespace ncs {
namespace {

constexpr std::uint64_t kHugeK = 1000000000000000ULL;  // 1e15
const double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Progress {
  std::mutex mutex;
  std::uint64_t k{0};
  short state{-1};
};

std::map<std::string, std::map<std::string, int>> g_injected;  // topic -> kind -> count

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

template <typename W>
bool wait_matched(W& w, int expected, std::int64_t deadline_ns, const std::string& topic) {
  while (w->matched() < expected) {
    if (dds::monotonic_ns() > deadline_ns) {
      std::cerr << "ncs-inject: " << topic << ": " << w->matched() << " readers matched, expected " << expected << "\n";
      return false;
    }
    sleep_ms(5);
  }
  return true;
}

}  // namespace

int inject_main(int argc, char** argv) {
  std::string scenario_file, loop_name, other;
  int domain = -1, rounds = 3, gap_ms = 2, round_ms = 50;
  std::uint64_t after_k = 100;
  double timeout = 60.0;
  CLI::App app{"ncs-inject: publishes samples every node must reject on the topics of a running loop"};
  app.add_option("--scenario", scenario_file, "the run's resolved scenario")->required();
  app.add_option("--domain", domain, "the run's DDS domain")->required();
  app.add_option("--loop", loop_name, "loop whose topics receive the samples")->required();
  app.add_option("--as-loop", other, "loop name written into the wrong-loop samples")->required();
  app.add_option("--after-k", after_k, "inject once the plant reports a state k at least this");
  app.add_option("--rounds", rounds, "how many times every bad sample is published");
  app.add_option("--gap-ms", gap_ms, "pause between two samples [ms]");
  app.add_option("--round-ms", round_ms, "pause between two rounds [ms]");
  app.add_option("--timeout", timeout, "give up after this many seconds [s]");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    const Scenario s = load_scenario(scenario_file);
    const LoopConfig& loop = find_loop(s, loop_name);
    const auto n = static_cast<std::size_t>(loop.plant.order);
    const auto r = static_cast<std::size_t>(loop.controller.theta_hat0.size());
    const std::int64_t deadline = dds::monotonic_ns() + static_cast<std::int64_t>(timeout * 1e9);
    dds::Participant p(s, domain, "ncs-inject/" + loop_name);
    const auto t = [&](const char* sig) { return dds::topic_name(loop_name, sig); };
    using dds::TopicClass;
    auto w_state = p.writer<msg::PlantState>(t("state"), TopicClass::Sample);
    auto w_meas = p.writer<msg::Measurement>(t("measurement"), TopicClass::Sample);
    auto w_mq = p.writer<msg::QuantizedSignal>(t("measurement_q"), TopicClass::Sample);
    auto w_cmd = p.writer<msg::Command>(t("command"), TopicClass::Sample);
    auto w_cq = p.writer<msg::QuantizedSignal>(t("command_q"), TopicClass::Sample);
    auto w_in = p.writer<msg::AppliedInput>(t("input"), TopicClass::Sample);
    auto w_tel = p.writer<msg::Telemetry>(t("telemetry"), TopicClass::Sample);
    auto w_up = p.writer<msg::ChannelStats>(t("uplink_stats"), TopicClass::Status);
    auto w_down = p.writer<msg::ChannelStats>(t("downlink_stats"), TopicClass::Status);
    auto w_beat = p.writer<msg::Heartbeat>(t("heartbeat"), TopicClass::Status);
    Progress progress;
    auto r_beat = p.reader<msg::Heartbeat>(t("heartbeat"), TopicClass::Status, [&](const msg::Heartbeat& h) {
      const std::string role = h.role().to_string();
      if (h.loop().to_string() != loop_name || (role != "plant" && role != "bridge")) return;
      std::lock_guard<std::mutex> lock(progress.mutex);
      progress.k = h.k();
      progress.state = h.state();
    });

    // Every reader of the loop: the unit downstream and the recorder (of the samples only when it
    // observes them: not with local recording).
    const int rec = s.recording.enabled ? 1 : 0;
    const int srec = s.recording.enabled && !records_locally(s) ? 1 : 0;
    bool ok = wait_matched(w_state, 1 + srec, deadline, "state") && wait_matched(w_meas, 1 + srec, deadline, "measurement") &&
              wait_matched(w_mq, 1 + srec, deadline, "measurement_q") && wait_matched(w_cmd, 1 + srec, deadline, "command") &&
              wait_matched(w_cq, 1 + srec, deadline, "command_q") && wait_matched(w_in, 1 + srec, deadline, "input") &&
              wait_matched(w_tel, srec, deadline, "telemetry") && wait_matched(w_up, rec, deadline, "uplink_stats") &&
              wait_matched(w_down, rec, deadline, "downlink_stats") && wait_matched(w_beat, 1 + rec, deadline, "heartbeat");
    if (!ok) return 3;
    std::uint64_t k = 0;
    while (true) {
      {
        std::lock_guard<std::mutex> lock(progress.mutex);
        if (progress.state >= msg::STATE_DONE) {
          std::cerr << "ncs-inject: the loop ended (plant state " << progress.state << ") before k = " << after_k << "\n";
          return 3;
        }
        if (progress.state == msg::STATE_RUNNING && progress.k >= after_k) {
          k = progress.k;
          break;
        }
      }
      if (dds::monotonic_ns() > deadline) {
        std::cerr << "ncs-inject: the plant did not reach k = " << after_k << " within " << timeout << " s\n";
        return 3;
      }
      sleep_ms(2);
    }

    // (topic, kind) -> publishes one sample.
    const auto header = [&](msg::SampleHeader& h, const std::string& l, std::uint64_t kk) {
      dds::fill_header(h, l, kk, static_cast<double>(kk) * s.clock.period, dds::monotonic_ns());
    };
    struct Kind {
      const char* name;
      const char* loop;
      std::uint64_t k;
      bool nan, shorter;
    };
    const Kind kinds[] = {{"wrong_loop", other.c_str(), k, false, false},
                          {"future_k", loop_name.c_str(), kHugeK, false, false},
                          {"stale_k", loop_name.c_str(), 0, false, false},
                          {"non_finite", loop_name.c_str(), k + 1, true, false},
                          {"bad_length", loop_name.c_str(), k + 1, false, true}};
    const auto values = [&](std::size_t len, const Kind& kd) {
      Eigen::VectorXd v = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(kd.shorter ? len - 1 : len), 0.5);
      if (kd.nan && v.size() > 0) v(v.size() - 1) = kNaN;
      return v;
    };
    const auto signal = [&](msg::QuantizedSignal& q, std::size_t len, const Kind& kd) {
      header(q.header(), kd.loop, kd.k);
      dds::to_seq(values(len, kd), q.value());
      q.sign().assign(q.value().size(), 1);
      q.level().assign(q.value().size(), 1);
      q.flags(msg::FLAG_TRANSMITTED);
      q.source_k(kd.k);
      q.bits(8);
    };
    const auto count = [&](const char* topic, const char* kind) { g_injected[topic][kind]++; };
    for (int round = 0; round < rounds; ++round) {
      for (const Kind& kd : kinds) {
        {
          msg::PlantState m;
          header(m.header(), kd.loop, kd.k);
          dds::to_seq(values(n, kd), m.x());
          m.pose().assign(3, 0.0);
          m.u_applied(0.25);
          w_state->publish(m);
          count("state", kd.name);
          sleep_ms(gap_ms);
        }
        {
          msg::Measurement m;
          header(m.header(), kd.loop, kd.k);
          dds::to_seq(values(n, kd), m.y());
          w_meas->publish(m);
          count("measurement", kd.name);
          sleep_ms(gap_ms);
        }
        {
          msg::QuantizedSignal q;
          signal(q, n, kd);
          w_mq->publish(q);
          count("measurement_q", kd.name);
          sleep_ms(gap_ms);
        }
        {
          msg::QuantizedSignal q;
          signal(q, 1, kd);
          w_cq->publish(q);
          count("command_q", kd.name);
          sleep_ms(gap_ms);
        }
        {
          msg::Telemetry m;
          header(m.header(), kd.loop, kd.k);
          dds::to_seq(Eigen::VectorXd::Constant(static_cast<Eigen::Index>(r), 0.05), m.theta_hat());
          dds::to_seq(values(n, kd), m.z());
          m.alpha_n(0.1);
          m.v(kd.nan ? kNaN : 0.1);
          m.Vq(0.1);
          w_tel->publish(m);
          count("telemetry", kd.name);
          sleep_ms(gap_ms);
        }
        if (kd.shorter) continue;  // command and input carry no sequence
        {
          msg::Command m;
          header(m.header(), kd.loop, kd.k);
          m.v(kd.nan ? kNaN : 0.5);
          w_cmd->publish(m);
          count("command", kd.name);
          sleep_ms(gap_ms);
        }
        {
          msg::AppliedInput m;
          header(m.header(), kd.loop, kd.k);
          m.u(kd.nan ? kNaN : 0.5);
          m.u_requested(0.5);
          m.flags(0);
          w_in->publish(m);
          count("input", kd.name);
          sleep_ms(gap_ms);
        }
      }
      // Status topics: another loop's statistics (claiming the final report), statistics of
      // the wrong direction, another loop's heartbeat saying a peer failed.
      for (int i = 0; i < 2; ++i) {
        const bool up = i == 0;
        for (const bool wrong_loop : {true, false}) {
          msg::ChannelStats st;
          st.loop(wrong_loop ? other : loop_name);
          st.direction(wrong_loop == up ? "uplink" : "downlink");  // wrong loop: right direction; else the wrong one
          st.samples(kHugeK);
          st.transmissions(kHugeK);
          st.bits_sent(kHugeK);
          st.raw_bits(1);
          st.final_report(true);
          (up ? w_up : w_down)->publish(st);
          count(up ? "uplink_stats" : "downlink_stats", wrong_loop ? "wrong_loop" : "bad_field");
          sleep_ms(gap_ms);
        }
      }
      {
        msg::Heartbeat h;
        h.loop(other);
        h.role("sensor");
        h.pid(0);
        h.state(msg::STATE_FAILED);
        h.k(k);
        h.detail("injected by ncs-inject: another loop's heartbeat");
        w_beat->publish(h);
        count("heartbeat", "wrong_loop");
      }
      sleep_ms(round_ms);
    }
    // Reliable writers: wait until every reader acknowledged what was injected.
    w_state->flush(2.0);
    w_meas->flush(2.0);
    w_mq->flush(2.0);
    w_cmd->flush(2.0);
    w_cq->flush(2.0);
    w_in->flush(2.0);
    w_tel->flush(2.0);
    w_up->flush(2.0);
    w_down->flush(2.0);
    w_beat->flush(2.0);
    std::cout << "{\"after_k\": " << k << ", \"injected\": {";
    bool ft = true;
    for (const auto& [topic, kinds_of] : g_injected) {
      std::cout << (ft ? "" : ", ") << "\"" << topic << "\": {";
      bool fk = true;
      for (const auto& [kind, c] : kinds_of) {
        std::cout << (fk ? "" : ", ") << "\"" << kind << "\": " << c;
        fk = false;
      }
      std::cout << "}";
      ft = false;
    }
    std::cout << "}}" << std::endl;
    r_beat.reset();
  } catch (const std::exception& e) {
    std::cerr << "ncs-inject: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace ncs

int main(int argc, char** argv) { return ncs::inject_main(argc, argv); }
