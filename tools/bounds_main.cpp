// ncs-bounds: Theorem 1 for every loop of a scenario: Lemma 1-2 constants, condition (49),
// the chosen epsilon and r_1..r_5, and the ultimate bound sqrt(M/epsilon) (53).
// --solve delta | c: the certified design (theorem1_solve_delta / theorem1_solve_gain_scale, controller/theorem1.hpp).
#include <fstream>
#include <iostream>

#include "common/cli_args.hpp"
#include <nlohmann/json.hpp>

#include "common/records.hpp"

int main(int argc, char** argv) {
  ncs::ScenarioArgs sa;
  std::string json, solve;
  CLI::App app{"ncs-bounds: Theorem 1 calculator"};
  sa.add_to(app);
  app.add_option("--json", json, "write the results as JSON here");
  app.add_option("--solve", solve,
                 "delta: the largest delta1 = delta2 for which (49) holds; c: the smallest common gain scale")
      ->check(CLI::IsMember({"delta", "c"}));
  CLI11_PARSE(app, argc, argv);
  try {
    const ncs::Scenario s = ncs::load_scenario(sa.file, sa.sets);
    nlohmann::ordered_json out;
    out["scenario"] = s.name;
    out["loops"] = nlohmann::ordered_json::object();
    for (const auto& loop : s.loops) {
      const auto r = ncs::theorem1_for_loop(s, loop);
      std::cout << "== loop " << loop.name << "\n" << r.table() << "\n";
      out["loops"][loop.name] = nlohmann::ordered_json::parse(r.json());  // re-read: checked, escaped once
      if (solve.empty()) continue;
      const ncs::Theorem1Solution sol =
          solve == "delta" ? ncs::theorem1_solve_delta(r.in) : ncs::theorem1_solve_gain_scale(r.in);
      std::cout << sol.table() << "\n";
      out["loops"][loop.name]["solve"] = nlohmann::ordered_json::parse(sol.json());
    }
    if (!json.empty()) std::ofstream(json) << out.dump(1) << "\n";
  } catch (const std::exception& e) {
    std::cerr << "ncs-bounds: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
