// ncs-record: subscribes to every topic of the run's loops and streams <out>/<loop>/<signal>.csv
// while the run goes (recorder/recorder_node.cpp); at the end (or on SIGINT/SIGTERM) it writes
// <out>/summary.json from the files (the code of ncs-summarize: common/records.hpp), then, with
// recording.format mcap or both, <out>/run.mcap from the processes' fragments (common/mcap.hpp).
// Exit status: the process's, or 3 when the records are incomplete (lockstep: a missing row;
// real time: a lost sample unless recording.allow_loss).
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <iostream>
#include <vector>

#include "recorder/recorder_node.hpp"

namespace {
std::string out_dir_of(int argc, char** argv) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--out") return argv[i + 1];
  return "ncs-record-out";
}
std::string scenario_of(int argc, char** argv) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--scenario") return argv[i + 1];
  return {};
}
// The merge of the MCAP fragments in a process of its own (ncs-mcap merge, beside this executable): it reads
// the fragments whole, and that memory is not the recorder's, whose RSS stays the middleware's whatever the
// run's length (tests/integration/test_recording.py). In this process when ncs-mcap is not there.
void merge_mcap(const std::string& out) {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec).parent_path() / "ncs-mcap";
  if (ec || !std::filesystem::exists(exe)) {
    const std::string merged = ncs::mcap::merge_run(out);
    if (!merged.empty()) std::cerr << "ncs-record: " << merged << "\n";
    return;
  }
  const std::string path = exe.string();
  std::vector<std::string> args = {path, "merge", out};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawn(&pid, path.c_str(), nullptr, nullptr, argv.data(), environ) != 0)
    throw std::runtime_error("cannot start " + path);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw std::runtime_error(path + " merge " + out + " failed");
}
}  // namespace

// The recorder's run and its files; everything of it (the collector, its streams) is closed when it returns.
static int record(int argc, char** argv) {
  const std::string out = out_dir_of(argc, argv);
  std::filesystem::create_directories(out);
  std::unique_ptr<ncs::RunCollector> collector;
  const auto t0 = std::chrono::steady_clock::now();
  std::string mode;
  ncs::ProcessTraits observer;
  observer.observer = true;
  const int code = ncs::run_process(
      "recorder", argc, argv,
      [&](ncs::ProcessContext& ctx, const ncs::LoopConfig& loop) {
        if (!collector) {
          collector = std::make_unique<ncs::RunCollector>(out, ctx.scenario.clock.duration);
          mode = ncs::to_string(ctx.scenario.clock.mode);
          collector->set_mode(mode);
          if (ncs::records_mcap(ctx.scenario))
            collector->mcap =
                std::make_unique<ncs::dds::McapSink>((std::filesystem::path(out) / "mcap" / "recorder.mcap").string());
        }
        return ncs::make_recorder_node(ctx, loop, *collector);
      },
      observer);
  if (mode.empty() || !collector) return code;  // never started (bad arguments or scenario)
  try {
    if (collector->mcap) collector->mcap->close();  // its fragment complete before any merge
    const ncs::Scenario s = ncs::load_scenario(scenario_of(argc, argv));
    ncs::RunMeta meta = collector->finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (code != 0) {
      meta.status = "failed";
      meta.reason = "ncs-record ended with exit code " + std::to_string(code) + " before the run finished";
    }
    const nlohmann::json summary = ncs::dds::summarize_run(s, out, meta, [&] { merge_mcap(out); });
    ncs::write_file_atomic((std::filesystem::path(out) / "summary.json").string(), summary.dump(2) + "\n");
    // The run's single MCAP file from every process's fragment, the summary attached (docs/RECORDING.md).
    if (collector->mcap) merge_mcap(out);
    if (code == 0 && summary["status"] != "ok") {
      std::cerr << "ncs-record: " << summary["reason"].get<std::string>() << "\n";
      return 3;
    }
  } catch (const std::exception& e) {
    std::cerr << "ncs-record: error writing records: " << e.what() << "\n";
    return 1;
  }
  return code;
}

int main(int argc, char** argv) { ncs::end_process(record(argc, argv)); }
