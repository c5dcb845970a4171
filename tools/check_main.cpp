// ncs-check: validates a scenario (with overrides) and every variant it lists, writes the fully
// resolved copy and prints what the launcher needs to start the run, as JSON. Exit 2 on any error.
#include <algorithm>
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

// The middle processes of a loop: the roles its plant waits for (loop_peer_roles, defined once),
// but the recorder, started once for every loop. One process per role (layout per-role, with
// --all-loops) or one per loop and role (per-loop, with --loop NAME); channels take --role.
Json roles_json(const ncs::Scenario& s) {
  Json roles = Json::array();
  for (const auto& role : ncs::loop_peer_roles(s)) {
    if (role == "recorder") continue;
    // A role external in every loop has no process at all; otherwise the launcher leaves out the
    // loops where it is external (per-loop layout) or the process skips them (per-role).
    if (std::all_of(s.loops.begin(), s.loops.end(), [&](const auto& l) { return ncs::unit_external(l, role); }))
      continue;
    const bool channel = role == "uplink" || role == "downlink";
    roles.push_back({{"role", role},
                     {"exe", channel ? std::string("ncs-channel") : "ncs-" + role},
                     {"args", channel ? std::vector<std::string>{"--role", role} : std::vector<std::string>{}}});
  }
  return roles;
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
    loops.push_back({{"name", l.name},
                     {"plant_process", l.plant_process},
                     {"bridge_device", l.bridge.device},
                     {"setpoint", l.controller.setpoint},
                     {"bridge_watchdog", l.bridge.watchdog},
                     {"external", ext}});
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
  j["roles"] = roles_json(s);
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
