// What a run records, independent of DDS: one row per sample per signal of a loop.
// ncs-record (from the DDS topics) and ncs-sim (in-process) fill the same structures
// and write the same files: <out>/<loop>/<signal>.csv and <out>/summary.json.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>

#include "channel/medium.hpp"
#include "channel/network.hpp"
#include "common/sample_flags.hpp"
#include "common/scenario.hpp"
#include "controller/theorem1.hpp"

namespace ncs {

class BacksteppingController;

// z of the true state as the loop's controller law defines it ((8)-(9) with z_1 = x_1 - x_s):
// every writer of state.csv (ncs-sim, the recorder, the plant's own records) adds these columns,
// so the summary and the figures read ||z|| instead of recomputing the gains.
class TrueErrors {
 public:
  explicit TrueErrors(const LoopConfig& loop);
  Eigen::VectorXd operator()(const Eigen::VectorXd& x) const;

 private:
  std::shared_ptr<const BacksteppingController> law_;
};

// The flags of a delivery (common/sample_flags.hpp).
inline std::uint32_t flags_of(const Delivery& d) {
  return (d.transmitted ? kFlagTransmitted : 0u) | (d.dropped ? kFlagDropped : 0u) | (d.held ? kFlagHeld : 0u) |
         (d.saturated ? kFlagSaturated : 0u);
}

struct Stamp {
  std::uint64_t k{0};
  double t{0.0};
  std::int64_t sensor_ns{0};    // CLOCK_MONOTONIC at sampling (0 in ncs-sim)
  std::int64_t send_ns{0};      // when published
  std::int64_t recv_ns{0};      // when the recorder received it
  std::int64_t intended_ns{0};  // real time: when the emulated system means it to be published (0: lockstep)
};

// z: the backstepping errors of the true state x ((8)-(9), z_1 = x_1 - x_s), see TrueErrors.
struct StateRecord {
  Stamp s;
  Eigen::VectorXd x;
  Eigen::Vector3d pose{0, 0, 0};
  double u_applied{0};
  Eigen::VectorXd z;
};
struct MeasurementRecord {
  Stamp s;
  Eigen::VectorXd y;
};
struct SignalRecord {
  Stamp s;
  Eigen::VectorXd value;
  std::vector<int> sign;
  std::vector<long> level;
  std::uint32_t flags{0};
  std::uint64_t source_k{0};
  std::uint32_t bits{0};
};
struct CommandRecord {
  Stamp s;
  double v{0};
};
struct InputRecord {
  Stamp s;
  double u{0};
  double u_requested{0};
  std::uint32_t flags{0};
};
struct TelemetryRecord {
  Stamp s;
  Eigen::VectorXd theta_hat;
  Eigen::VectorXd z;
  double alpha_n{0}, v{0}, V{0}, step_ns{0};
};

struct ProcessReport {
  std::string role;
  int pid{0};
  short state{0};
  std::uint64_t k{0};
  std::uint64_t deadline_misses{0};
  std::uint64_t timeouts{0};
  std::string detail;
};

struct LoopRecord {
  std::string name;
  std::vector<StateRecord> state;
  std::vector<MeasurementRecord> measurement;
  std::vector<SignalRecord> measurement_q;
  std::vector<CommandRecord> command;
  std::vector<SignalRecord> command_q;
  std::vector<InputRecord> input;
  std::vector<TelemetryRecord> telemetry;
  ChannelCounters uplink, downlink;
  std::map<std::string, ProcessReport> processes;  // by role
  // Samples ncs-record rejected (common/sample_check.hpp), "topic.reason" -> count; the other
  // roles report theirs in their heartbeat detail ("rejected topic.reason=n ...").
  std::map<std::string, std::uint64_t> recorder_rejected;
};

// The frames of one shared medium (docs/NETWORKS.md): every decided frame in decision order, then
// the frames still waiting at the end of the run. Written as <out>/media/<name>.csv.
struct MediumRecord {
  std::string name;
  std::vector<std::string> channels;  // by index, "LOOP.uplink"
  std::vector<FrameOutcome> frames;
};

struct RunRecord {
  std::string mode;  // "lockstep", "realtime" or "sim"
  std::vector<LoopRecord> loops;
  std::vector<MediumRecord> media;
  double wall_seconds{0};
};

// The seven signal files of a loop, in this order.
extern const char* const kSignals[7];

// Writes <dir>/<loop>/{state,measurement,measurement_q,command,command_q,input,telemetry}.csv
// (numbers with 17 significant digits, so files compare exactly).
void write_csv(const RunRecord& run, const std::string& dir);

// CSV headers (with newline) and rows (appended, with newline) of each signal: the one format
// of write_csv (ncs-sim) and of the streaming recorder. n: plant order, r: parameter dimension.
std::string state_header(Eigen::Index n);
std::string measurement_header(Eigen::Index n);
std::string signal_header(Eigen::Index n, const std::string& name);  // "x" (measurement_q) or "v" (command_q)
std::string command_header();
std::string input_header();
std::string telemetry_header(Eigen::Index r, Eigen::Index n);
void append_row(std::string& o, const StateRecord& r);
void append_row(std::string& o, const MeasurementRecord& r);
void append_row(std::string& o, const SignalRecord& r);
void append_row(std::string& o, const CommandRecord& r);
void append_row(std::string& o, const InputRecord& r);
void append_row(std::string& o, const TelemetryRecord& r);

// The frame file of a medium: header and one row per frame (channel by name).
std::string medium_header();
void append_frame_row(std::string& o, const std::string& channel, const FrameOutcome& f);

// One CSV file written as rows arrive: append() (any thread, cheap: a string append under a
// mutex) queues whole rows, flush() writes what is queued with write(2) (whole rows only, so
// a killed process leaves valid CSV up to its last flush). The header is written at open.
class CsvStream {
 public:
  CsvStream(const std::string& path, const std::string& header);
  ~CsvStream();
  CsvStream(const CsvStream&) = delete;
  CsvStream& operator=(const CsvStream&) = delete;
  template <typename R>
  void append(const R& row) {
    bool full;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      append_row(pending_, row);
      full = pending_.size() >= kFlushAt;
    }
    if (full) flush();  // the periodic flush is late (a starved main thread): memory stays bounded
  }
  void append_rows(const std::string& rows) {  // whole rows, formatted
    bool full;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_ += rows;
      full = pending_.size() >= kFlushAt;
    }
    if (full) flush();
  }
  void flush();
  static constexpr std::size_t kFlushAt = 1u << 18;  // 256 KiB of queued rows

 private:
  int fd_{-1};
  std::string path_;
  std::mutex mutex_;        // pending_
  std::mutex write_mutex_;  // one flush at a time
  std::string pending_, writing_;
};

// Writes text to path atomically (path.tmp, then rename).
void write_file_atomic(const std::string& path, const std::string& text);

// What a run knows besides its CSV files: channel counters, process reports, rejections,
// samples the middleware reported lost. The recorder keeps it in <out>/progress.json ("meta")
// so that ncs-summarize can rebuild summary.json of an interrupted run.
struct LoopMeta {
  std::string name;
  ChannelCounters uplink, downlink;
  std::map<std::string, ProcessReport> processes;
  std::map<std::string, std::uint64_t> recorder_rejected;
  std::map<std::string, std::uint64_t> lost_middleware;  // topic -> samples the middleware reported lost
};
struct RunMeta {
  std::string mode;
  double wall_seconds{0};
  std::string status{"ok"};  // "ok" or "failed"
  std::string reason;
  std::vector<LoopMeta> loops;
};
nlohmann::json meta_to_json(const RunMeta& m);
RunMeta meta_from_json(const nlohmann::json& j);
RunMeta meta_of(const RunRecord& run);  // ncs-sim: everything is in the run

// Theorem 1 for a loop of the scenario: sector constants from the quantizers, Lipschitz
// constants from recording.L_psi/L_phi or estimated on the box |x_i - x_s,i| <= lipschitz_region.
Theorem1Result theorem1_for_loop(const Scenario& s, const LoopConfig& loop);

// p-th percentile (0..100) by linear interpolation between closest ranks; NaN when empty.
double percentile(std::vector<double> v, double p);

// The summary of a run, computed from its CSV files in dir (read row by row, nothing of the run
// kept in memory; a final partial line of a killed run is ignored) and meta. Per loop: final
// error, max ||z|| after the transient against the Theorem 1 bound, overshoot, channel cost,
// deadline misses, timeouts, latency percentiles (a bounded histogram), and the records'
// extent per file ("records": rows, first_k, last_k, missing, lost). Status: meta's; an "ok" run
// becomes "failed" when a lockstep record is incomplete, or when a real-time run lost records
// and recording.allow_loss is false.
nlohmann::json summarize_records(const Scenario& s, const std::string& dir, const RunMeta& meta);
// A short fixed-width table of the same figures for the terminal.
std::string summary_table(const nlohmann::json& summary);

}  // namespace ncs
