// ncs-sim: the in-process reference run. Every loop of a scenario runs in one process with
// the same sampling, quantizers, channel model, hold and integrator as the emulator, and
// writes the same records. It is the oracle for lockstep runs and the fast path for sweeps.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <unistd.h>

#include "common/cli_args.hpp"

#include "sim/reference_run.hpp"

int main(int argc, char** argv) {
  ncs::ScenarioArgs sa;
  std::string out;
  bool quiet = false;
  CLI::App app{"ncs-sim: run a scenario in one process (reference run)"};
  sa.add_to(app);
  app.add_option("--out", out, "output folder (CSV per signal, summary.json)");
  app.add_flag("--quiet", quiet, "no summary table");
  if (const int code = ncs::parse_args(app, argc, argv); code >= 0) return code;
  try {
    const ncs::Scenario s = ncs::load_scenario(sa.file, sa.sets);
    const auto t0 = std::chrono::steady_clock::now();
    ncs::RunRecord run = ncs::reference_run(s);
    run.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // The summary is computed from the files, as for every run (common/records.hpp); without
    // --out the files go to a temporary folder that is removed.
    const bool keep = !out.empty();
    if (!keep) {
      if (quiet) return 0;
      out = (std::filesystem::temp_directory_path() / ("ncs-sim-" + std::to_string(getpid()))).string();
    }
    std::filesystem::create_directories(out);
    ncs::write_csv(run, out);
    const nlohmann::json summary = ncs::summarize_records(s, out, ncs::meta_of(run));
    if (keep) {
      ncs::write_file_atomic((std::filesystem::path(out) / "summary.json").string(), summary.dump(2) + "\n");
      std::ofstream(std::filesystem::path(out) / "scenario.resolved.yaml") << ncs::to_yaml(s);
    } else {
      std::filesystem::remove_all(out);
    }
    if (!quiet) std::cout << ncs::summary_table(summary);
  } catch (const std::exception& e) {
    std::cerr << "ncs-sim: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
