// ncs-check: validates a scenario (with overrides) and every variant it lists, writes the fully
// resolved copy and prints what the launcher needs to start the run, as JSON. Exit 2 on any error.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/dds_contract.hpp"
#include "common/dds_process.hpp"
#include "common/dds_security.hpp"
#include "common/realtime_setup.hpp"
#include "common/scenario.hpp"
#include "common/scenario_fields.hpp"

namespace {

using Json = nlohmann::ordered_json;

// Each variant (what `ncs compare` runs) must be valid too, before anything starts; the resolved
// copy must load to the same run.
void check_variants_and_write(const ncs::Scenario& s, const std::string& file, const std::vector<std::string>& sets,
                              const std::string& resolved) {
  for (const auto& v : s.variants) {
    std::vector<std::string> with = sets;
    with.insert(with.end(), v.sets.begin(), v.sets.end());
    try {
      ncs::load_scenario(file, with);
    } catch (const std::exception& e) {
      throw ncs::ScenarioError("variant '" + v.name + "': " + e.what());
    }
  }
  if (resolved.empty()) return;
  std::ofstream f(resolved);
  if (!f) throw ncs::ScenarioError("cannot write " + resolved);
  f << ncs::to_yaml(s);
  f.close();
  ncs::load_scenario(resolved);
}

// The whole process plan (docs/ARCHITECTURE.md, "The run plan"): every process of the run in the
// order the launcher starts it, with its program and arguments and the peer roles it waits for. The
// launcher fills in what only the run knows: "@bin:NAME" is the program NAME of the build,
// "@program:NAME" one on PATH, "@common" stands for --scenario RESOLVED --domain D --out OUT, and
// "{domain}" and "{out}" in an argument are replaced. kind: sim (a stand-in the loop's units do not
// see: a simulated base, the discovery server), recorder, middle, plant (the loop's clock).
std::string shortest(double v) {  // printf's %g
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

struct PlanBuilder {
  const ncs::Scenario& s;
  Json out = Json::array();
  int fifo{0};  // the loop's SCHED_FIFO priority, when permitted

  void add(const std::string& name, const std::string& kind, std::vector<std::string> argv,
           std::vector<std::string> loops, std::vector<std::string> waits_for = {}) {
    out.push_back({{"name", name}, {"kind", kind}, {"argv", argv}, {"loops", loops}, {"waits_for", waits_for}});
  }
  static std::string kobuki_link(const ncs::LoopConfig& l) { return "/tmp/ncs-kobuki-{domain}-" + l.name; }
  static bool simulated_base(const ncs::LoopConfig& l) {
    return l.plant_process == "bridge" && l.bridge.device == "sim";
  }

  // The simulated Kobuki base of each loop whose bridge drives `sim`, on a pseudo-terminal whose link
  // the launcher waits for. --linger: it outlives the launcher's death like a real base, so the
  // last commands of the bridge and its guard are received and logged. It stands in for the robot's
  // own microcontroller, which no load on this computer slows down: SCHED_FIFO above the loop.
  void kobuki_sims() {
    for (const auto& l : s.loops) {
      if (!simulated_base(l)) continue;
      add("kobuki-sim/" + l.name, "sim",
          {"@bin:ncs-kobuki-sim", "--link", kobuki_link(l), "--linger", "3", "--log",
           "{out}/" + l.name + "_kobuki_commands.csv"},
          {l.name});
      out.back()["fifo"] = fifo > 0 ? std::min(97, fifo + 10) : 0;
      out.back()["wait_for_path"] = kobuki_link(l);
    }
  }
  // The run's own discovery server (Debian's fastdds-tools): the server binary itself, not the
  // `fastdds discovery` wrapper, whose child survived the wrapper's SIGTERM. A variable names
  // one of the user's instead.
  void discovery_server() {
    if (s.dds.transport != ncs::Transport::DiscoveryServer) return;
    const auto colon = s.dds.discovery_server.rfind(':');
    const std::vector<std::string> where = {
        "-i", "0", "-l", s.dds.discovery_server.substr(0, colon), "-p", s.dds.discovery_server.substr(colon + 1)};
    std::vector<std::string> argv = {"@program:fast-discovery-server"}, fallback = {"@program:fastdds", "discovery"};
    argv.insert(argv.end(), where.begin(), where.end());
    fallback.insert(fallback.end(), where.begin(), where.end());
    add("discovery-server", "sim", argv, {});
    out.back()["fallback_argv"] = fallback;
    out.back()["replaced_by_env"] = "NCS_EXTERNAL_DISCOVERY_SERVER";
    out.back()["settle_s"] = 0.5;  // a UDP server: nothing to wait on
  }
  // The middle roles (loop_peer_roles, defined once; the recorder is started once for every loop):
  // one process per loop and role, or with layout per-role one per role for every loop. A unit
  // external in a loop is the user's own program (docs/EXTERNAL.md): not started for it.
  void middle() {
    std::vector<std::string> all, roles;
    for (const auto& l : s.loops) all.push_back(l.name);
    for (const auto& role : ncs::loop_peer_roles(s))
      if (role != "recorder") roles.push_back(role);
    const auto argv = [](const std::string& role, std::vector<std::string> which) {
      const bool channel = role == "uplink" || role == "downlink";
      std::vector<std::string> a = {channel ? "@bin:ncs-channel" : "@bin:ncs-" + role, "@common"};
      a.insert(a.end(), which.begin(), which.end());
      if (channel) a.insert(a.end(), {"--role", role});
      return a;
    };
    if (s.dds.layout == "per-role") {
      for (const auto& role : roles)
        if (std::any_of(s.loops.begin(), s.loops.end(), [&](const auto& l) { return !ncs::unit_external(l, role); }))
          add(role, "middle", argv(role, {"--all-loops"}), all);
    } else {
      for (const auto& l : s.loops)
        for (const auto& role : roles)
          if (!ncs::unit_external(l, role))
            add(role + "/" + l.name, "middle", argv(role, {"--loop", l.name}), {l.name});
    }
    // One ncs-medium per shared medium in use, between the channels of every loop on it (docs/NETWORKS.md).
    for (const auto& m : s.networks) {
      const auto on = ncs::medium_loops(s, m.name);
      if (!on.empty()) add("medium/" + m.name, "middle", {"@bin:ncs-medium", "@common", "--medium", m.name}, on);
    }
  }
  // The loops' clocks: ncs-plant, or ncs-bridge under ncs-bridge-guard, which holds the device for
  // the whole run and stops the base whatever happens to the bridge (bridge/README.md), above the
  // loop (and the bridge's serial thread) when the loop is SCHED_FIFO.
  void clocks() {
    std::vector<std::string> plants;
    for (const auto& l : s.loops) {
      if (l.plant_process == "plant") {
        if (s.dds.layout != "per-role")
          add("plant/" + l.name, "plant", {"@bin:ncs-plant", "@common", "--loop", l.name}, {l.name},
              ncs::loop_peer_roles(s, &l));
        plants.push_back(l.name);
        continue;
      }
      const std::string device = simulated_base(l) ? kobuki_link(l) : l.bridge.device;
      std::vector<std::string> argv = {"@bin:ncs-bridge-guard", "--device", device, "--hang-timeout",
                                       shortest(std::min(0.15, l.bridge.watchdog))};
      // With the loop SCHED_FIFO: the kernel's tty workers at nice -20 too (bridge/guard_main.cpp, TtyWorkers).
      if (fifo > 0)
        argv.insert(argv.end(), {"--priority", std::to_string(std::min(98, fifo + 20)), "--tty-workers", "-20"});
      argv.insert(argv.end(), {"--", "@bin:ncs-bridge", "@common", "--loop", l.name});
      if (simulated_base(l)) argv.insert(argv.end(), {"--set", "loops." + l.name + ".bridge.device=" + device});
      add("bridge/" + l.name, "plant", argv, {l.name}, ncs::loop_peer_roles(s, &l));
    }
    if (s.dds.layout == "per-role" && !plants.empty()) {
      std::vector<std::string> argv = {"@bin:ncs-plant", "@common"};
      for (const auto& n : plants) argv.insert(argv.end(), {"--loop", n});
      add("plant", "plant", argv, plants, ncs::loop_peer_roles(s));
    }
  }
};

Json processes_json(const ncs::Scenario& s) {
  PlanBuilder b{s};
  const int prio = s.clock.realtime_priority;
  b.fifo = prio > 0 && ncs::fifo_permitted(prio) ? prio : 0;
  b.kobuki_sims();
  b.discovery_server();
  if (s.recording.enabled) b.add("recorder", "recorder", {"@bin:ncs-record", "@common", "--all-loops"}, {});
  b.middle();
  b.clocks();
  return b.out;
}

// Per loop: what the launcher needs, and the external units (docs/EXTERNAL.md): not started; what
// they must publish and subscribe.
Json loops_json(const ncs::Scenario& s) {
  Json loops = Json::array();
  for (const auto& l : s.loops) {
    Json ext = Json::array();
    for (const auto& role : ncs::external_roles(l)) {
      Json eps = Json::array();
      for (const auto& e : ncs::dds::external_contract(s, l, role))
        eps.push_back({{"direction", e.direction},
                       {"topic", e.topic},
                       {"type", e.type},
                       {"qos", e.qos},
                       {"required", e.required}});
      ext.push_back({{"role", role}, {"endpoints", eps}});
    }
    loops.push_back(
        {{"name", l.name}, {"plant_process", l.plant_process}, {"setpoint", l.controller.setpoint}, {"external", ext}});
  }
  return loops;
}

// The run plan the launcher reads (tools/ncslib/plan.py).
Json plan_json(const ncs::Scenario& s) {
  Json j;
  j["name"] = s.name;
  j["mode"] = ncs::to_string(s.clock.mode);
  j["period"] = s.clock.period;
  j["duration"] = s.clock.duration;
  j["state_rate_factor"] = s.clock.state_rate_factor;
  j["step_timeout"] = s.clock.step_timeout;
  j["startup_timeout"] = s.clock.startup_timeout;
  j["realtime"] = {{"priority", s.clock.realtime_priority},
                   {"lock_memory", s.clock.lock_memory},
                   {"cpus", s.clock.cpus},
                   {"anchoring", s.clock.anchoring},
                   {"timing_tolerance", s.clock.timing_tolerance},
                   {"fifo_permitted", s.clock.realtime_priority <= 0 || ncs::fifo_permitted(s.clock.realtime_priority)},
                   {"lock_permitted", !s.clock.lock_memory || ncs::memory_lock_permitted()}};
  j["domain"] = s.dds.domain;
  j["transport"] = ncs::to_string(s.dds.transport);
  j["discovery_server"] = s.dds.discovery_server;
  j["layout"] = s.dds.layout;
  j["recording"] = s.recording.enabled;
  j["security"] = {{"enabled", s.dds.security.enabled.value_or(false)},
                   {"keystore", s.dds.security.keystore},
                   {"protection", s.dds.security.protection},
                   {"by_default", s.dds.security.default_reason}};
  // Every process of the run with its identity and the topics it publishes and subscribes
  // (role_endpoints, defined once): `tools/ncs keys` grants exactly these.
  j["identities"] = Json::array();
  for (const auto& id : ncs::dds::run_identities(s))
    j["identities"].push_back({{"name", id.name},
                               {"role", id.role},
                               {"loops", id.loops},
                               {"publish", id.publish},
                               {"subscribe", id.subscribe}});
  j["variants"] = Json::array();
  for (const auto& v : s.variants) j["variants"].push_back({{"name", v.name}, {"set", v.sets}});
  j["processes"] = processes_json(s);
  j["loops"] = loops_json(s);
  j["networks"] = Json::array();  // shared media (docs/NETWORKS.md) and the channels attached to each
  for (const auto& m : s.networks) {
    Json ch = Json::array();
    for (const auto& c : ncs::medium_channels(s, m.name)) ch.push_back(c.name);
    j["networks"].push_back({{"name", m.name}, {"mac", ncs::to_string(m.config.mac)}, {"channels", ch}});
  }
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  std::string file, resolved;
  std::vector<std::string> sets;
  CLI::App app{"ncs-check: validate a scenario and print its run plan"};
  bool fields = false;
  app.add_option("scenario", file, "scenario YAML");
  app.add_flag("--fields", fields, "print every scenario field with its default and documentation, and exit");
  app.add_option("--set", sets, "override PATH=VALUE (repeatable)");
  app.add_option("--resolved", resolved, "write the resolved scenario here");
  CLI11_PARSE(app, argc, argv);
  if (fields) {
    for (const auto& f : ncs::scenario_fields())
      std::cout << f.path << (f.default_yaml.empty() ? "" : " = " + f.default_yaml) << "  # " << f.doc << "\n";
    return 0;
  }
  if (file.empty()) {
    std::cerr << "ncs-check: error: a scenario file is required\n";
    return 2;
  }
  try {
    const ncs::Scenario s = ncs::load_scenario(file, sets);
    check_variants_and_write(s, file, sets, resolved);
    // Invalid UTF-8 in a string (e.g. a description cut in the middle of a character) is replaced, not fatal.
    std::cout << plan_json(s).dump(-1, ' ', false, Json::error_handler_t::replace) << "\n";
  } catch (const std::exception& e) {
    std::cerr << "ncs-check: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
