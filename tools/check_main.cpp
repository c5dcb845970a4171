// ncs-check: validates a scenario (with overrides), writes the fully resolved copy and
// prints what the launcher needs to start the run, as JSON. Exit 2 on any error.
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>

#include "common/scenario.hpp"

int main(int argc, char** argv) {
  std::string file, resolved;
  std::vector<std::string> sets;
  CLI::App app{"ncs-check: validate a scenario and print its run plan"};
  app.add_option("scenario", file, "scenario YAML")->required();
  app.add_option("--set", sets, "override PATH=VALUE (repeatable)");
  app.add_option("--resolved", resolved, "write the resolved scenario here");
  CLI11_PARSE(app, argc, argv);
  try {
    const ncs::Scenario s = ncs::load_scenario(file, sets);
    if (!resolved.empty()) {
      std::ofstream f(resolved);
      if (!f) throw ncs::ScenarioError("cannot write " + resolved);
      f << ncs::to_yaml(s);
      f.close();
      ncs::load_scenario(resolved);  // the resolved copy must load to the same run
    }
    std::cout << "{\"name\": \"" << s.name << "\", \"mode\": \"" << ncs::to_string(s.clock.mode)
              << "\", \"period\": " << s.clock.period << ", \"duration\": " << s.clock.duration
              << ", \"state_rate_factor\": " << s.clock.state_rate_factor
              << ", \"domain\": " << s.dds.domain << ", \"transport\": \"" << ncs::to_string(s.dds.transport)
              << "\", \"discovery_server\": \"" << s.dds.discovery_server << "\", \"layout\": \"" << s.dds.layout << "\", \"recording\": " << (s.recording.enabled ? "true" : "false")
              << ", \"variants\": [";
    for (std::size_t i = 0; i < s.variants.size(); ++i) {
      std::cout << (i ? ", " : "") << "{\"name\": \"" << s.variants[i].name << "\", \"set\": [";
      for (std::size_t j = 0; j < s.variants[i].sets.size(); ++j)
        std::cout << (j ? ", " : "") << "\"" << s.variants[i].sets[j] << "\"";
      std::cout << "]}";
    }
    std::cout << "], \"loops\": [";
    for (std::size_t i = 0; i < s.loops.size(); ++i) {
      const auto& l = s.loops[i];
      std::cout << (i ? ", " : "") << "{\"name\": \"" << l.name << "\", \"plant_process\": \"" << l.plant_process
                << "\", \"bridge_device\": \"" << l.bridge.device << "\", \"setpoint\": " << l.controller.setpoint << "}";
    }
    std::cout << "]}\n";
  } catch (const std::exception& e) {
    std::cerr << "ncs-check: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
