// ncs-summarize: (re)writes OUT/summary.json from the CSV files of a run folder, its resolved
// scenario (OUT/scenario.resolved.yaml) and the run's metadata the recorder keeps in
// OUT/progress.json (channel counters, process reports, losses). The same code computes the
// recorder's own end-of-run summary (common/records.hpp, summarize_records), so a run
// interrupted by a crash gets the summary it would have had, from the rows on disk; and its MCAP
// fragments are merged into OUT/run.mcap (recording.format mcap or both, docs/RECORDING.md).
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/cli_args.hpp"

#include "common/dds_mcap.hpp"
#include "common/mcap.hpp"
#include "common/records.hpp"

int main(int argc, char** argv) {
  std::string out, status, reason, mode;
  bool print = false;
  CLI::App app{"ncs-summarize: summary.json of a run folder from its CSV files"};
  app.add_option("out", out, "run folder (holds scenario.resolved.yaml and <loop>/<signal>.csv)")->required();
  app.add_option("--status", status, "ok or failed (default: the status of the existing summary.json, else failed)");
  app.add_option("--reason", reason, "why the run failed");
  app.add_option("--mode", mode, "lockstep or realtime (default: from progress.json, else the scenario)");
  app.add_flag("--print", print, "print the summary table");
  if (const int code = ncs::parse_args(app, argc, argv); code >= 0) return code;
  namespace fs = std::filesystem;
  try {
    const ncs::Scenario s = ncs::load_scenario((fs::path(out) / "scenario.resolved.yaml").string());
    ncs::RunMeta meta;
    meta.mode = ncs::to_string(s.clock.mode);
    meta.status = "failed";
    meta.reason = "interrupted run (summary rebuilt from its files by ncs-summarize)";
    const auto read_json = [](const fs::path& p) {
      std::ifstream f(p);
      return f ? nlohmann::json::parse(f, nullptr, false) : nlohmann::json();
    };
    const nlohmann::json progress = read_json(fs::path(out) / "progress.json");
    if (progress.is_object() && progress.contains("meta")) meta = ncs::meta_from_json(progress["meta"]);
    if (progress.is_object() && !progress.contains("final")) {
      meta.status = "failed";  // the recorder never finished: a crash or a kill
      meta.reason = "interrupted run (summary rebuilt from its files by ncs-summarize)";
    }
    const nlohmann::json old = read_json(fs::path(out) / "summary.json");
    if (old.is_object() && old.contains("status")) {
      meta.status = old.value("status", meta.status);
      meta.reason = old.value("reason", meta.reason);
    }
    if (!status.empty()) meta.status = status;
    if (!reason.empty()) meta.reason = reason;
    if (!mode.empty()) meta.mode = mode;
    if (meta.status != "ok" && meta.status != "failed") throw std::runtime_error("--status: expected ok or failed");
    // An explicit verdict (the launcher's, after a failed run) is kept in progress.json too, so
    // that a later rebuild of the summary says the same.
    if ((!status.empty() || !reason.empty()) && progress.is_object()) {
      nlohmann::json p = progress;
      p["meta"] = ncs::meta_to_json(meta);
      ncs::write_file_atomic((fs::path(out) / "progress.json").string(), p.dump() + "\n");
    }
    const nlohmann::json summary = ncs::dds::summarize_run(s, out, meta);
    ncs::write_file_atomic((fs::path(out) / "summary.json").string(), summary.dump(2) + "\n");
    // A run cut short leaves MCAP fragments (<out>/mcap/): merged here, every complete chunk kept.
    if (ncs::records_mcap(s)) {
      const std::string merged = ncs::mcap::merge_run(out);
      if (!merged.empty()) std::cerr << "ncs-summarize: " << merged << "\n";
    }
    if (print) std::cout << ncs::summary_table(summary);
    std::cerr << "ncs-summarize: " << (fs::path(out) / "summary.json").string() << ": status "
              << summary["status"].get<std::string>()
              << (summary["reason"].get<std::string>().empty() ? "" : " (" + summary["reason"].get<std::string>() + ")")
              << "\n";
  } catch (const std::exception& e) {
    std::cerr << "ncs-summarize: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
