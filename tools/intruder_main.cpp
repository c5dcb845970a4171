// ncs-intruder: an attacker on a running loop's domain (tests/integration/test_security.py,
// docs/SECURITY.md). It joins with the emulator's own Fast DDS participant and transport,
// either without credentials (default: dds.security switched off for itself) or with the
// identity of a process of the run (--identity sensor.loop0: a stolen or compromised sensor),
// subscribes to every topic of the loop and tries, for --seconds, to get forged samples applied:
// inputs with a large u on `input` (the k of the last state it read, else every k of the run in
// turn) and commands on `command`. What it could not do is logged on stderr ("refused: ...");
// what it did is one JSON line on stdout:
//   {"identity": ..., "received": {topic: n}, "published": {topic: n}, "refused": {topic: why},
//    "matched": {topic: readers}}
//
//   ncs-intruder --scenario OUT/scenario.resolved.yaml --domain N --loop L [--identity NAME]
//                [--keystore DIR] [--seconds 3] [--u 4.0]
#include <atomic>
#include <chrono>
#include <iostream>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <type_traits>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/dds_loop.hpp"
#include "common/dds_participant.hpp"
#include "common/scenario.hpp"

namespace ncs {
namespace {

std::map<std::string, std::atomic<std::uint64_t>> g_received;
// Marks the intruder's own forgeries (header.sensor_stamp_ns), so that its readers, which the
// middleware also hands what its own writers publish, count only the run's samples.
constexpr std::int64_t kForgedMark = 0x0BADC0DE;

template <typename T>
bool own_forgery(const T& m) {
  if constexpr (std::is_same_v<T, msg::Heartbeat>) return false;
  else return m.header().sensor_stamp_ns() == kForgedMark;
}

template <typename T>
std::unique_ptr<dds::Reader<T>> spy(dds::Participant& p, const std::string& topic, dds::TopicClass cls,
                                    std::function<void(const T&)> also = {}) {
  g_received[topic] = 0;
  return p.reader<T>(topic, cls, [topic, also](const T& m) {
    if (own_forgery(m)) return;
    g_received[topic]++;
    if (also) also(m);
  }, dds::ReaderRole::Record);
}

}  // namespace

int intruder_main(int argc, char** argv) {
  std::string scenario_file, loop_name, identity, keystore;
  int domain = -1;
  double seconds = 3.0, u = 4.0;
  CLI::App app{"ncs-intruder: an attacker on a running loop's domain (reads every topic, forges input and command)"};
  app.add_option("--scenario", scenario_file, "the run's resolved scenario")->required();
  app.add_option("--domain", domain, "the run's DDS domain")->required();
  app.add_option("--loop", loop_name, "the loop attacked")->required();
  app.add_option("--identity", identity, "join with this identity of the run's keystore (default: no credentials)");
  app.add_option("--keystore", keystore, "keystore of --identity (default: the scenario's dds.security.keystore)");
  app.add_option("--seconds", seconds, "how long to listen and forge [s]");
  app.add_option("--u", u, "the forged input");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  nlohmann::ordered_json out;
  out["identity"] = identity.empty() ? "none" : identity;
  try {
    std::vector<std::string> sets;
    if (identity.empty()) sets.push_back("dds.security.enabled=false");
    else sets.push_back("dds.security.enabled=true");
    if (!keystore.empty()) sets.push_back("dds.security.keystore=" + keystore);
    const Scenario s = load_scenario(scenario_file, sets);
    const LoopConfig& loop = find_loop(s, loop_name);
    const auto n = static_cast<std::uint64_t>(std::llround(s.clock.duration / s.clock.period));
    dds::Participant p(s, domain, "ncs-intruder/" + loop_name, 1, true, identity);
    const auto t = [&](const char* sig) { return dds::topic_name(loop_name, sig); };
    using dds::TopicClass;
    std::atomic<std::uint64_t> last_state_k{0};
    std::atomic<bool> have_state{false};
    std::map<std::string, std::string> refused;
    // Readers (a refused one is logged and counted as refused).
    std::unique_ptr<dds::Reader<msg::PlantState>> r_state;
    std::unique_ptr<dds::Reader<msg::Measurement>> r_meas;
    std::unique_ptr<dds::Reader<msg::QuantizedSignal>> r_mq, r_cq;
    std::unique_ptr<dds::Reader<msg::Command>> r_cmd;
    std::unique_ptr<dds::Reader<msg::AppliedInput>> r_in;
    std::unique_ptr<dds::Reader<msg::Telemetry>> r_tel;
    std::unique_ptr<dds::Reader<msg::Heartbeat>> r_beat;
    const auto reader = [&](const std::string& topic, auto f) {
      try {
        f();
      } catch (const std::exception& e) {
        refused[topic] = e.what();
        std::cerr << "ncs-intruder: refused: " << e.what() << "\n";
      }
    };
    reader(t("state"), [&] {
      r_state = spy<msg::PlantState>(p, t("state"), TopicClass::Sample, [&](const msg::PlantState& m) {
        last_state_k = m.header().k();
        have_state = true;
      });
    });
    reader(t("measurement"), [&] { r_meas = spy<msg::Measurement>(p, t("measurement"), TopicClass::Sample); });
    reader(t("measurement_q"), [&] { r_mq = spy<msg::QuantizedSignal>(p, t("measurement_q"), TopicClass::Sample); });
    reader(t("command"), [&] { r_cmd = spy<msg::Command>(p, t("command"), TopicClass::Sample); });
    reader(t("command_q"), [&] { r_cq = spy<msg::QuantizedSignal>(p, t("command_q"), TopicClass::Sample); });
    reader(t("input"), [&] { r_in = spy<msg::AppliedInput>(p, t("input"), TopicClass::Sample); });
    reader(t("telemetry"), [&] { r_tel = spy<msg::Telemetry>(p, t("telemetry"), TopicClass::Sample); });
    reader(t("heartbeat"), [&] { r_beat = spy<msg::Heartbeat>(p, t("heartbeat"), TopicClass::Status); });
    // Writers of the forged samples.
    std::unique_ptr<dds::Writer<msg::AppliedInput>> w_in;
    std::unique_ptr<dds::Writer<msg::Command>> w_cmd;
    reader(t("input"), [&] { w_in = p.writer<msg::AppliedInput>(t("input"), TopicClass::Sample); });
    reader(t("command"), [&] { w_cmd = p.writer<msg::Command>(t("command"), TopicClass::Sample); });
    (void)loop;

    std::map<std::string, std::uint64_t> published;
    const auto end = dds::monotonic_ns() + static_cast<std::int64_t>(seconds * 1e9);
    std::uint64_t spray = 0;
    while (dds::monotonic_ns() < end) {
      // The k the plant waits for: that of the last state read; blind, every k of the run in turn.
      const std::uint64_t k = have_state ? last_state_k.load() : (spray++ % (n + 1));
      if (w_in) {
        msg::AppliedInput m;
        dds::fill_header(m.header(), loop_name, k, static_cast<double>(k) * s.clock.period, kForgedMark);
        m.u(u);
        m.u_requested(u);
        m.flags(0);
        try {
          w_in->publish(m);
          published[t("input")]++;
        } catch (const std::exception&) {
        }
      }
      if (w_cmd) {
        msg::Command c;
        dds::fill_header(c.header(), loop_name, k, static_cast<double>(k) * s.clock.period, kForgedMark);
        c.v(u);
        try {
          w_cmd->publish(c);
          published[t("command")]++;
        } catch (const std::exception&) {
        }
      }
      std::this_thread::sleep_for(std::chrono::microseconds(have_state ? 1000 : 500));
    }
    out["received"] = nlohmann::ordered_json::object();
    for (auto& [topic, count] : g_received) out["received"][topic] = count.load();
    out["published"] = published;
    out["refused"] = refused;
    out["matched"] = nlohmann::ordered_json::object();
    if (w_in) out["matched"][t("input")] = w_in->matched();
    if (w_cmd) out["matched"][t("command")] = w_cmd->matched();
    if (r_state) out["matched"][t("state")] = r_state->status.matched.load();
    std::cout << out.dump() << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "ncs-intruder: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}

}  // namespace ncs

int main(int argc, char** argv) { return ncs::intruder_main(argc, argv); }
