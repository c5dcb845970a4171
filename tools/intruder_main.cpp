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

#include "common/cli_args.hpp"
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
  if constexpr (std::is_same_v<T, msg::Heartbeat>)
    return false;
  else
    return m.header().sensor_stamp_ns() == kForgedMark;
}

template <typename T>
std::unique_ptr<dds::Reader<T>> spy(dds::Participant& p, const std::string& topic, dds::TopicClass cls,
                                    std::function<void(const T&)> also = {}) {
  g_received[topic] = 0;
  return p.reader<T>(
      topic, cls,
      [topic, also](const T& m) {
        if (own_forgery(m)) return;
        g_received[topic]++;
        if (also) also(m);
      },
      dds::ReaderRole::Record);
}

struct Options {
  std::string scenario_file, loop_name, identity, keystore;
  int domain{-1};
  double seconds{3.0}, u{4.0};
};

// The attacker's participant: a reader of every topic of the loop and writers of forged inputs and
// commands, each attempt that the middleware refuses recorded (topic -> why).
class Intruder {
 public:
  Intruder(const Scenario& s, const Options& o)
      : s_(s), o_(o), p_(s, o.domain, "ncs-intruder/" + o.loop_name, 1, true, o.identity) {
    using dds::TopicClass;
    attempt(t("state"), [&] {
      r_state_ = spy<msg::PlantState>(p_, t("state"), TopicClass::Sample, [this](const msg::PlantState& m) {
        last_state_k_ = m.header().k();
        have_state_ = true;
      });
    });
    attempt(t("measurement"), [&] { r_meas_ = spy<msg::Measurement>(p_, t("measurement"), TopicClass::Sample); });
    attempt(t("measurement_q"), [&] { r_mq_ = spy<msg::QuantizedSignal>(p_, t("measurement_q"), TopicClass::Sample); });
    attempt(t("command"), [&] { r_cmd_ = spy<msg::Command>(p_, t("command"), TopicClass::Sample); });
    attempt(t("command_q"), [&] { r_cq_ = spy<msg::QuantizedSignal>(p_, t("command_q"), TopicClass::Sample); });
    attempt(t("input"), [&] { r_in_ = spy<msg::AppliedInput>(p_, t("input"), TopicClass::Sample); });
    attempt(t("telemetry"), [&] { r_tel_ = spy<msg::Telemetry>(p_, t("telemetry"), TopicClass::Sample); });
    attempt(t("heartbeat"), [&] { r_beat_ = spy<msg::Heartbeat>(p_, t("heartbeat"), TopicClass::Status); });
    attempt(t("input"), [&] { w_in_ = p_.writer<msg::AppliedInput>(t("input"), TopicClass::Sample); });
    attempt(t("command"), [&] { w_cmd_ = p_.writer<msg::Command>(t("command"), TopicClass::Sample); });
  }

  // For --seconds: forged samples at the k the plant waits for (that of the last state read;
  // blind, every k of the run in turn).
  void forge() {
    const auto n = s_.clock.last_sample();
    const auto end = dds::monotonic_ns() + static_cast<std::int64_t>(o_.seconds * 1e9);
    std::uint64_t spray = 0;
    while (dds::monotonic_ns() < end) {
      const std::uint64_t k = have_state_ ? last_state_k_.load() : (spray++ % (n + 1));
      const double t_k = static_cast<double>(k) * s_.clock.period;
      if (w_in_) {
        msg::AppliedInput m;
        dds::fill_header(m.header(), o_.loop_name, k, t_k, kForgedMark);
        m.u(o_.u);
        m.u_requested(o_.u);
        m.flags(0);
        send(w_in_, m, "input");
      }
      if (w_cmd_) {
        msg::Command c;
        dds::fill_header(c.header(), o_.loop_name, k, t_k, kForgedMark);
        c.v(o_.u);
        send(w_cmd_, c, "command");
      }
      std::this_thread::sleep_for(std::chrono::microseconds(have_state_ ? 1000 : 500));
    }
  }

  // {"identity", "received", "published", "refused", "matched"}
  nlohmann::ordered_json report() const {
    nlohmann::ordered_json out;
    out["identity"] = o_.identity.empty() ? "none" : o_.identity;
    out["received"] = nlohmann::ordered_json::object();
    for (auto& [topic, count] : g_received) out["received"][topic] = count.load();
    out["published"] = published_;
    out["refused"] = refused_;
    out["matched"] = nlohmann::ordered_json::object();
    if (w_in_) out["matched"][t("input")] = w_in_->matched();
    if (w_cmd_) out["matched"][t("command")] = w_cmd_->matched();
    if (r_state_) out["matched"][t("state")] = r_state_->status.matched.load();
    return out;
  }

 private:
  std::string t(const char* signal) const { return dds::topic_name(o_.loop_name, signal); }
  // An endpoint the middleware may refuse (permissions): logged and counted as refused.
  template <typename F>
  void attempt(const std::string& topic, F f) {
    try {
      f();
    } catch (const std::exception& e) {
      refused_[topic] = e.what();
      std::cerr << "ncs-intruder: refused: " << e.what() << "\n";
    }
  }
  template <typename W, typename M>
  void send(W& w, M& m, const char* signal) {
    try {
      w->publish(m);
      published_[t(signal)]++;
    } catch (const std::exception&) {
    }
  }

  const Scenario& s_;
  const Options& o_;
  std::atomic<std::uint64_t> last_state_k_{0};
  std::atomic<bool> have_state_{false};
  std::map<std::string, std::string> refused_;
  std::map<std::string, std::uint64_t> published_;
  dds::Participant p_;
  std::unique_ptr<dds::Reader<msg::PlantState>> r_state_;
  std::unique_ptr<dds::Reader<msg::Measurement>> r_meas_;
  std::unique_ptr<dds::Reader<msg::QuantizedSignal>> r_mq_, r_cq_;
  std::unique_ptr<dds::Reader<msg::Command>> r_cmd_;
  std::unique_ptr<dds::Reader<msg::AppliedInput>> r_in_;
  std::unique_ptr<dds::Reader<msg::Telemetry>> r_tel_;
  std::unique_ptr<dds::Reader<msg::Heartbeat>> r_beat_;
  std::unique_ptr<dds::Writer<msg::AppliedInput>> w_in_;
  std::unique_ptr<dds::Writer<msg::Command>> w_cmd_;
};

}  // namespace

int intruder_main(int argc, char** argv) {
  Options o;
  CLI::App app{"ncs-intruder: an attacker on a running loop's domain (reads every topic, forges input and command)"};
  app.add_option("--scenario", o.scenario_file, "the run's resolved scenario")->required();
  app.add_option("--domain", o.domain, "the run's DDS domain")->required();
  app.add_option("--loop", o.loop_name, "the loop attacked")->required();
  app.add_option("--identity", o.identity, "join with this identity of the run's keystore (default: no credentials)");
  app.add_option("--keystore", o.keystore, "keystore of --identity (default: the scenario's dds.security.keystore)");
  app.add_option("--seconds", o.seconds, "how long to listen and forge [s]");
  app.add_option("--u", o.u, "the forged input");
  if (const int code = parse_args(app, argc, argv); code >= 0) return code;
  try {
    std::vector<std::string> sets{o.identity.empty() ? "dds.security.enabled=false" : "dds.security.enabled=true"};
    if (!o.keystore.empty()) sets.push_back("dds.security.keystore=" + o.keystore);
    const Scenario s = load_scenario(o.scenario_file, sets);
    find_loop(s, o.loop_name);  // throws on an unknown loop
    Intruder intruder(s, o);
    intruder.forge();
    std::cout << intruder.report().dump() << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "ncs-intruder: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}

}  // namespace ncs

int main(int argc, char** argv) { return ncs::intruder_main(argc, argv); }
