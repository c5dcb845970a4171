// What a run records, independent of DDS: one row per sample per signal of a loop.
// ncs-record (from the DDS topics) and ncs-sim (in-process) fill the same structures
// and write the same files: <out>/<loop>/<signal>.csv and <out>/summary.json.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "channel/network.hpp"
#include "common/scenario.hpp"
#include "controller/theorem1.hpp"

namespace ncs {

// Sample flags, equal to the FLAG_* constants of idl/ncs.idl.
constexpr std::uint32_t kFlagTransmitted = 1, kFlagDropped = 2, kFlagHeld = 4, kFlagSaturated = 8, kFlagTimeout = 16;
inline std::uint32_t flags_of(const Delivery& d) {
  return (d.transmitted ? kFlagTransmitted : 0u) | (d.dropped ? kFlagDropped : 0u) | (d.held ? kFlagHeld : 0u) |
         (d.saturated ? kFlagSaturated : 0u);
}

struct Stamp {
  std::uint64_t k{0};
  double t{0.0};
  std::int64_t sensor_ns{0};   // CLOCK_MONOTONIC at sampling (0 in ncs-sim)
  std::int64_t send_ns{0};     // when published
  std::int64_t recv_ns{0};     // when the recorder received it
};

struct StateRecord { Stamp s; Eigen::VectorXd x; Eigen::Vector3d pose{0, 0, 0}; double u_applied{0}; };
struct MeasurementRecord { Stamp s; Eigen::VectorXd y; };
struct SignalRecord {
  Stamp s;
  Eigen::VectorXd value;
  std::vector<int> sign;
  std::vector<long> level;
  std::uint32_t flags{0};
  std::uint64_t source_k{0};
  std::uint32_t bits{0};
};
struct CommandRecord { Stamp s; double v{0}; };
struct InputRecord { Stamp s; double u{0}; double u_requested{0}; std::uint32_t flags{0}; };
struct TelemetryRecord { Stamp s; Eigen::VectorXd theta_hat; Eigen::VectorXd z; double alpha_n{0}, v{0}, V{0}, step_ns{0}; };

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

struct RunRecord {
  std::string mode;              // "lockstep", "realtime" or "sim"
  std::vector<LoopRecord> loops;
  double wall_seconds{0};
};

// Writes <dir>/<loop>/{state,measurement,measurement_q,command,command_q,input,telemetry}.csv
// (numbers with 17 significant digits, so files compare exactly).
void write_csv(const RunRecord& run, const std::string& dir);

// Theorem 1 for a loop of the scenario: sector constants from the quantizers, Lipschitz
// constants from recording.L_psi/L_phi or estimated on the box |x_i - x_s,i| <= lipschitz_region.
Theorem1Result theorem1_for_loop(const Scenario& s, const LoopConfig& loop);

// p-th percentile (0..100) by linear interpolation between closest ranks; NaN when empty.
double percentile(std::vector<double> v, double p);

// Per loop: final error, max ||z|| after the transient against the Theorem 1 bound, overshoot,
// channel cost, deadline misses, timeouts, sensor-to-actuator latency percentiles. JSON text.
std::string summary_json(const Scenario& s, const RunRecord& run);
// A short fixed-width table of the same figures for the terminal.
std::string summary_table(const Scenario& s, const RunRecord& run);

}  // namespace ncs
