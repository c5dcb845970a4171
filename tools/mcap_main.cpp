// ncs-mcap: the MCAP file of a run folder (docs/RECORDING.md).
//   ncs-mcap export OUT   OUT/run.mcap from the CSV files of the run (any run, also one recorded with
//                         recording.format: csv): each row becomes its sample again (common/dds_mcap.hpp)
//                         and is serialized as the middleware would (CDR).
//   ncs-mcap merge OUT    OUT/run.mcap from the processes' fragments OUT/mcap/*.mcap (what ncs-record does at
//                         the end of a run and ncs-summarize after a crash).
#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/cli_args.hpp"
#include "common/dds_mcap.hpp"
#include "common/dds_participant.hpp"
#include "common/mcap.hpp"

namespace {

namespace fs = std::filesystem;

// The cells of one CSV row, parsed as the writer printed them (%.17g doubles, exact integers).
struct Row {
  std::vector<std::string> cells;
  std::size_t i{0};
  double d() { return std::strtod(cells.at(i++).c_str(), nullptr); }
  std::int64_t ll() { return std::strtoll(cells.at(i++).c_str(), nullptr, 10); }
  std::uint64_t ull() { return std::strtoull(cells.at(i++).c_str(), nullptr, 10); }
  Eigen::VectorXd vec(Eigen::Index n) {
    Eigen::VectorXd v(n);
    for (Eigen::Index j = 0; j < n; ++j) v(j) = d();
    return v;
  }
  ncs::Stamp stamp() {
    ncs::Stamp s;
    s.k = ull();
    s.t = d();
    s.sensor_ns = ll();
    s.send_ns = ll();
    s.recv_ns = ll();
    s.intended_ns = ll();
    return s;
  }
};

// Calls f(row) for every complete row of path (a last line without its newline, from a killed run, is left
// out); throws on a row with another number of cells than the header.
template <typename F>
std::uint64_t each_row(const fs::path& path, F&& f) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return 0;
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t at = text.find('\n');
  if (at == std::string::npos) return 0;
  const auto columns =
      static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<long>(at), ',')) + 1;
  std::uint64_t n = 0, line = 1;
  for (++at; at < text.size();) {
    const std::size_t end = text.find('\n', at);
    if (end == std::string::npos) break;
    ++line;
    Row r;
    for (std::size_t p = at; p <= end;) {
      const std::size_t c = std::min(text.find(',', p), end);
      r.cells.emplace_back(text, p, c - p);
      p = c + 1;
    }
    if (r.cells.size() != columns)
      throw std::runtime_error(path.string() + ":" + std::to_string(line) + ": expected " + std::to_string(columns) +
                               " cells, got " + std::to_string(r.cells.size()));
    f(r);
    ++n;
    at = end + 1;
  }
  return n;
}

// The CSV rows of one loop into the sink; returns how many.
std::uint64_t export_loop(ncs::dds::McapSink& sink, const ncs::LoopConfig& loop, const std::string& out) {
  std::uint64_t rows = 0;
  const auto n = static_cast<Eigen::Index>(loop.plant.order);
  const auto r = static_cast<Eigen::Index>(loop.controller.theta_hat0.size());
  const fs::path dir = fs::path(out) / loop.name;
  const auto topic = [&](const char* signal) { return ncs::dds::topic_name(loop.name, signal); };
  rows += each_row(dir / "state.csv", [&](Row& c) {
    ncs::StateRecord rec{c.stamp(), c.vec(n), {}, 0, {}};
    rec.pose = c.vec(3);
    rec.u_applied = c.d();
    sink.add(topic("state"), loop.name, rec);
  });
  rows += each_row(dir / "measurement.csv", [&](Row& c) {
    ncs::MeasurementRecord rec{c.stamp(), {}};
    rec.y = c.vec(n);
    sink.add(topic("measurement"), loop.name, rec);
  });
  const auto signal = [&](const char* name, Eigen::Index m) {
    rows += each_row(dir / (std::string(name) + ".csv"), [&](Row& c) {
      ncs::SignalRecord rec;
      rec.s = c.stamp();
      rec.value = c.vec(m);
      for (Eigen::Index j = 0; j < m; ++j) rec.sign.push_back(static_cast<int>(c.ll()));
      for (Eigen::Index j = 0; j < m; ++j) rec.level.push_back(static_cast<long>(c.ll()));
      rec.flags = static_cast<std::uint32_t>(c.ull());
      rec.source_k = c.ull();
      rec.bits = static_cast<std::uint32_t>(c.ull());
      sink.add(topic(name), loop.name, rec);
    });
  };
  signal("measurement_q", n);
  rows += each_row(dir / "command.csv", [&](Row& c) {
    ncs::CommandRecord rec{c.stamp(), 0};
    rec.v = c.d();
    sink.add(topic("command"), loop.name, rec);
  });
  signal("command_q", 1);
  rows += each_row(dir / "input.csv", [&](Row& c) {
    ncs::InputRecord rec{c.stamp(), 0, 0, 0};
    rec.u = c.d();
    rec.u_requested = c.d();
    rec.flags = static_cast<std::uint32_t>(c.ull());
    sink.add(topic("input"), loop.name, rec);
  });
  rows += each_row(dir / "telemetry.csv", [&](Row& c) {
    ncs::TelemetryRecord rec;
    rec.s = c.stamp();
    rec.theta_hat = c.vec(r);
    rec.z = c.vec(n);
    rec.alpha_n = c.d();
    rec.v = c.d();
    rec.V = c.d();
    rec.step_ns = c.d();
    sink.add(topic("telemetry"), loop.name, rec);
  });
  return rows;
}

int export_run(const std::string& out) {
  const ncs::Scenario s = ncs::load_scenario((fs::path(out) / "scenario.resolved.yaml").string());
  const std::string tmp = (fs::path(out) / "run.mcap.export").string();
  std::uint64_t rows = 0;
  {
    ncs::dds::McapSink sink(tmp);
    for (const auto& loop : s.loops) {
      rows += export_loop(sink, loop, out);
      sink.flush();
    }
    sink.close();
  }
  if (rows == 0) {
    fs::remove(tmp);
    std::cerr << "ncs-mcap: " << out << ": no CSV rows to export (recording.format: mcap writes none)\n";
    return 1;
  }
  // Sorted by log time with the run's attachments: the merge of this one fragment.
  const auto read = [](const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  };
  ncs::mcap::MergeInput in;
  in.fragments = {tmp};
  for (const char* name : {"scenario.resolved.yaml", "summary.json"})
    if (fs::exists(fs::path(out) / name))
      in.attachments.push_back({0, 0, name,
                                fs::path(name).extension() == ".json" ? "application/json" : "application/yaml",
                                read(fs::path(out) / name)});
  in.metadata.push_back({"ncs", {{"source", "exported from the CSV files (ncs-mcap export)"}}});
  const auto n = ncs::mcap::merge(in, (fs::path(out) / "run.mcap").string());
  fs::remove(tmp);
  std::cerr << "ncs-mcap: " << (fs::path(out) / "run.mcap").string() << ": " << n << " messages from " << rows
            << " CSV rows\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string command, out;
  CLI::App app{"ncs-mcap: the MCAP file of a run folder (docs/RECORDING.md)"};
  app.add_option("command", command, "export (from the CSV files) or merge (the processes' fragments)")
      ->required()
      ->check(CLI::IsMember({"export", "merge"}));
  app.add_option("out", out, "run folder (holds scenario.resolved.yaml)")->required();
  if (const int code = ncs::parse_args(app, argc, argv); code >= 0) return code;
  try {
    if (!fs::is_directory(out)) throw std::runtime_error(out + ": no such run folder");
    if (command == "export") return export_run(out);
    const std::string merged = ncs::mcap::merge_run(out);
    std::cerr << "ncs-mcap: " << (merged.empty() ? out + ": no MCAP fragments to merge" : merged) << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ncs-mcap: error: " << e.what() << "\n";
    return 2;
  }
}
