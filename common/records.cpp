#include "common/records.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "common/sample_check.hpp"
#include "controller/backstepping.hpp"

namespace ncs {
namespace {

std::string num(double d) {
  if (std::isnan(d) || std::isinf(d)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", d);
  return buf;
}
std::string json_escape(const std::string& in) {
  std::string out;
  for (char c : in) {
    if (c == '"' || c == '\\') out += '\\';
    if (static_cast<unsigned char>(c) < 0x20) continue;
    out += c;
  }
  return out;
}
std::string csvnum(double d) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", d);
  return buf;
}

void stamp_header(std::ostream& o) { o << "k,t,sensor_ns,send_ns,recv_ns"; }
void stamp_row(std::ostream& o, const Stamp& s) {
  o << s.k << ',' << csvnum(s.t) << ',' << s.sensor_ns << ',' << s.send_ns << ',' << s.recv_ns;
}
void vec_header(std::ostream& o, const std::string& name, Eigen::Index n) {
  for (Eigen::Index i = 0; i < n; ++i) o << ',' << name << i + 1;
}
void vec_row(std::ostream& o, const Eigen::VectorXd& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i) o << ',' << csvnum(v(i));
}

std::ofstream open(const std::filesystem::path& p) {
  std::ofstream f(p);
  if (!f) throw std::runtime_error("cannot write " + p.string());
  return f;
}

void write_signal(const std::filesystem::path& p, const std::vector<SignalRecord>& rows, const std::string& name) {
  auto f = open(p);
  const Eigen::Index n = rows.empty() ? 0 : rows.front().value.size();
  stamp_header(f);
  vec_header(f, name + "q", n);
  vec_header(f, "sign", n);
  vec_header(f, "level", n);
  f << ",flags,source_k,bits\n";
  for (const auto& r : rows) {
    stamp_row(f, r.s);
    vec_row(f, r.value);
    for (int s : r.sign) f << ',' << s;
    for (long l : r.level) f << ',' << l;
    f << ',' << r.flags << ',' << r.source_k << ',' << r.bits << '\n';
  }
}

}  // namespace

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double idx = p / 100.0 * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(idx));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (idx - static_cast<double>(lo));
}

namespace {

constexpr double kBoundTolerance = 1e-3;

struct LoopSummary {
  std::string name;
  std::size_t samples{0};
  double final_time{0}, final_x1{0}, final_error{0}, overshoot{0}, max_z_after{0}, final_theta_hat{0};
  Theorem1Result bound;
  bool bound_held{false};
  std::uint64_t deadline_misses{0}, timeouts{0};
  std::vector<double> latency_us;  // sensor sample -> actuator apply
  std::size_t saturated_inputs{0};
};

LoopSummary summarize(const Scenario& s, const LoopRecord& rec) {
  LoopSummary out;
  out.name = rec.name;
  const LoopConfig& loop = find_loop(s, rec.name);
  out.samples = rec.state.size();
  const BacksteppingController law(loop.controller, controller_model(loop));
  const double xs = loop.controller.setpoint;
  if (!rec.state.empty()) {
    const auto& last = rec.state.back();
    out.final_time = last.s.t;
    out.final_x1 = last.x(0);
    out.final_error = std::abs(last.x(0) - xs);
    const double x10 = rec.state.front().x(0);
    double worst = 0;
    for (const auto& r : rec.state) {
      worst = std::max(worst, (xs >= x10) ? r.x(0) - xs : xs - r.x(0));
      if (r.s.t >= s.recording.transient) out.max_z_after = std::max(out.max_z_after, law.errors(r.x).norm());
    }
    out.overshoot = std::abs(xs - x10) > 1e-12 ? worst / std::abs(xs - x10) : worst;
  }
  if (!rec.telemetry.empty() && rec.telemetry.back().theta_hat.size() > 0)
    out.final_theta_hat = rec.telemetry.back().theta_hat(0);
  out.bound = theorem1_for_loop(s, loop);
  // A bound of 0 (no quantization: M = 0) is asymptotic; allow what a finite run leaves.
  out.bound_held = out.bound.condition_holds && out.max_z_after <= out.bound.bound + kBoundTolerance;
  for (const auto& [role, p] : rec.processes) {
    out.deadline_misses += p.deadline_misses;
    out.timeouts += p.timeouts;
  }
  for (const auto& u : rec.input) {
    if (u.s.sensor_ns > 0 && u.s.send_ns > u.s.sensor_ns) out.latency_us.push_back(static_cast<double>(u.s.send_ns - u.s.sensor_ns) * 1e-3);
    if (u.flags & 8u) out.saturated_inputs++;
  }
  return out;
}

void channel_json(std::ostream& o, const ChannelCounters& c) {
  o << "{\"samples\": " << c.samples << ", \"transmissions\": " << c.transmissions << ", \"bits_sent\": " << c.bits_sent
    << ", \"raw_bits\": " << c.raw_bits << ", \"bits_ratio\": "
    << num(c.raw_bits ? static_cast<double>(c.bits_sent) / static_cast<double>(c.raw_bits) : std::nan(""))
    << ", \"drops\": " << c.drops << ", \"holds\": " << c.holds << ", \"saturations\": " << c.saturations << "}";
}

}  // namespace

void write_csv(const RunRecord& run, const std::string& dir) {
  namespace fs = std::filesystem;
  for (const auto& l : run.loops) {
    const fs::path d = fs::path(dir) / l.name;
    fs::create_directories(d);
    {
      auto f = open(d / "state.csv");
      const Eigen::Index n = l.state.empty() ? 0 : l.state.front().x.size();
      stamp_header(f);
      vec_header(f, "x", n);
      f << ",pose_x,pose_y,pose_heading,u_applied\n";
      for (const auto& r : l.state) {
        stamp_row(f, r.s);
        vec_row(f, r.x);
        vec_row(f, r.pose);
        f << ',' << csvnum(r.u_applied) << '\n';
      }
    }
    {
      auto f = open(d / "measurement.csv");
      const Eigen::Index n = l.measurement.empty() ? 0 : l.measurement.front().y.size();
      stamp_header(f);
      vec_header(f, "y", n);
      f << '\n';
      for (const auto& r : l.measurement) {
        stamp_row(f, r.s);
        vec_row(f, r.y);
        f << '\n';
      }
    }
    write_signal(d / "measurement_q.csv", l.measurement_q, "x");
    {
      auto f = open(d / "command.csv");
      stamp_header(f);
      f << ",v\n";
      for (const auto& r : l.command) {
        stamp_row(f, r.s);
        f << ',' << csvnum(r.v) << '\n';
      }
    }
    write_signal(d / "command_q.csv", l.command_q, "v");
    {
      auto f = open(d / "input.csv");
      stamp_header(f);
      f << ",u,u_requested,flags\n";
      for (const auto& r : l.input) {
        stamp_row(f, r.s);
        f << ',' << csvnum(r.u) << ',' << csvnum(r.u_requested) << ',' << r.flags << '\n';
      }
    }
    {
      auto f = open(d / "telemetry.csv");
      const Eigen::Index r_dim = l.telemetry.empty() ? 0 : l.telemetry.front().theta_hat.size();
      const Eigen::Index n = l.telemetry.empty() ? 0 : l.telemetry.front().z.size();
      stamp_header(f);
      vec_header(f, "theta_hat", r_dim);
      vec_header(f, "zq", n);
      f << ",alpha_n,v,Vq,step_ns\n";
      for (const auto& r : l.telemetry) {
        stamp_row(f, r.s);
        vec_row(f, r.theta_hat);
        vec_row(f, r.z);
        f << ',' << csvnum(r.alpha_n) << ',' << csvnum(r.v) << ',' << csvnum(r.V) << ',' << csvnum(r.step_ns) << '\n';
      }
    }
  }
}

Theorem1Result theorem1_for_loop(const Scenario& s, const LoopConfig& loop) {
  Theorem1Input in;
  in.c = loop.controller.c;
  in.setpoint = loop.controller.setpoint;
  const Quantizer q1(loop.uplink.quantizer), q2(loop.downlink.quantizer);
  in.delta1 = q1.sector_delta();
  in.Delta1 = q1.sector_Delta();
  in.delta2 = q2.sector_delta();
  in.Delta2 = q2.sector_Delta();
  in.L_theta = loop.controller.L_theta;
  const ModelFunctions model = controller_model(loop);
  const int n = model.n;
  Eigen::VectorXd centre = Eigen::VectorXd::Zero(n);
  centre(0) = loop.controller.setpoint;
  const Eigen::VectorXd lo = centre.array() - s.recording.lipschitz_region;
  const Eigen::VectorXd hi = centre.array() + s.recording.lipschitz_region;
  std::string how;
  if (s.recording.L_psi) {
    in.L_psi = *s.recording.L_psi;
  } else {
    const auto e = estimate_lipschitz_detailed([&](const Eigen::VectorXd& x) { return Eigen::VectorXd::Constant(1, model.psi(x)); },
                                               lo, hi, 4000, 1);
    in.L_psi = e.value;
    how = "L_psi " + e.how;
  }
  if (s.recording.L_phi) {
    in.L_phi = *s.recording.L_phi;
  } else {
    const auto e = estimate_lipschitz_detailed(model.phi, lo, hi, 4000, 2);
    in.L_phi = e.value;
    how += (how.empty() ? "" : "; ") + std::string("L_phi ") + e.how;
  }
  in.lipschitz_source = how.empty() ? "scenario (recording.L_psi, recording.L_phi)" : how;
  return theorem1(in);
}

namespace {
// {"<role>": {"<topic>": {"<reason>": n}}}: the samples each role rejected (common/sample_check.hpp).
void rejections_json(std::ostream& o, const std::map<std::string, RejectTable>& by_role) {
  o << "{";
  bool fr = true;
  for (const auto& [role, table] : by_role) {
    std::map<std::string, std::map<std::string, std::uint64_t>> by_topic;
    for (const auto& [key, n] : table) {
      const auto dot = key.rfind('.');
      by_topic[key.substr(0, dot)][dot == std::string::npos ? "?" : key.substr(dot + 1)] += n;
    }
    o << (fr ? "" : ", ") << "\"" << json_escape(role) << "\": {";
    bool ft = true;
    for (const auto& [topic, reasons] : by_topic) {
      o << (ft ? "" : ", ") << "\"" << json_escape(topic) << "\": {";
      bool fn = true;
      for (const auto& [reason, n] : reasons) {
        o << (fn ? "" : ", ") << "\"" << json_escape(reason) << "\": " << n;
        fn = false;
      }
      o << "}";
      ft = false;
    }
    o << "}";
    fr = false;
  }
  o << "}";
}
}  // namespace

std::string summary_json(const Scenario& s, const RunRecord& run) {
  std::ostringstream o;
  o << "{\n  \"scenario\": \"" << s.name << "\",\n  \"mode\": \"" << run.mode << "\",\n  \"period\": " << num(s.clock.period)
    << ",\n  \"duration\": " << num(s.clock.duration) << ",\n  \"transient\": " << num(s.recording.transient)
    << ",\n  \"wall_seconds\": " << num(run.wall_seconds) << ",\n  \"loops\": [";
  bool first = true;
  for (const auto& rec : run.loops) {
    const LoopSummary L = summarize(s, rec);
    o << (first ? "\n" : ",\n") << "    {\"name\": \"" << L.name << "\", \"samples\": " << L.samples
      << ", \"final_time\": " << num(L.final_time) << ", \"final_x1\": " << num(L.final_x1)
      << ", \"final_error\": " << num(L.final_error) << ", \"overshoot\": " << num(L.overshoot)
      << ", \"final_theta_hat\": " << num(L.final_theta_hat) << ",\n     \"max_z_after_transient\": " << num(L.max_z_after)
      << ", \"theorem1\": {\"condition_49_holds\": " << (L.bound.condition_holds ? "true" : "false")
      << ", \"bound\": " << num(L.bound.bound) << ", \"held\": "
      << (!L.bound.condition_holds || L.bound.bound == 0.0 ? "null" : (L.bound_held ? "true" : "false"))
      << ", \"margin\": " << num(L.bound.margin) << ", \"lipschitz\": \"" << json_escape(L.bound.in.lipschitz_source) << "\"}"
      << ",\n     \"uplink\": ";
    channel_json(o, rec.uplink);
    o << ",\n     \"downlink\": ";
    channel_json(o, rec.downlink);
    o << ",\n     \"deadline_misses\": " << L.deadline_misses << ", \"actuator_timeouts\": " << L.timeouts
      << ", \"saturated_inputs\": " << L.saturated_inputs << ",\n     \"latency_us\": {\"count\": " << L.latency_us.size()
      << ", \"p50\": " << num(percentile(L.latency_us, 50)) << ", \"p90\": " << num(percentile(L.latency_us, 90))
      << ", \"p99\": " << num(percentile(L.latency_us, 99)) << ", \"p999\": " << num(percentile(L.latency_us, 99.9))
      << ", \"max\": " << num(L.latency_us.empty() ? std::nan("") : *std::max_element(L.latency_us.begin(), L.latency_us.end()))
      << "},\n     \"processes\": {";
    bool pf = true;
    std::map<std::string, RejectTable> rejected;  // role -> "topic.reason" -> count
    for (const auto& [role, p] : rec.processes) {
      RejectTable t = parse_rejections(p.detail);
      std::uint64_t total = 0;
      for (const auto& [key, n] : t) total += n;
      o << (pf ? "" : ", ") << "\"" << role << "\": {\"pid\": " << p.pid << ", \"state\": " << p.state << ", \"k\": " << p.k
        << ", \"deadline_misses\": " << p.deadline_misses << ", \"timeouts\": " << p.timeouts
        << ", \"rejected\": " << total << ", \"detail\": \"" << json_escape(p.detail) << "\"}";
      pf = false;
      if (total) rejected[role] = std::move(t);
    }
    if (!rec.recorder_rejected.empty()) rejected["recorder"] = rec.recorder_rejected;
    o << "},\n     \"rejected\": ";
    rejections_json(o, rejected);
    o << "}";
    first = false;
  }
  o << "\n  ]\n}\n";
  return o.str();
}

std::string summary_table(const Scenario& s, const RunRecord& run) {
  std::ostringstream o;
  o << std::left << std::setw(14) << "loop" << std::right << std::setw(9) << "samples" << std::setw(11) << "final x1"
    << std::setw(11) << "|e(T)|" << std::setw(10) << "oversh." << std::setw(12) << "max||z||" << std::setw(11) << "Thm1 bnd"
    << std::setw(7) << "held" << std::setw(10) << "up bits%" << std::setw(10) << "dn bits%" << std::setw(9) << "misses"
    << std::setw(11) << "p99 [us]" << "\n";
  for (const auto& rec : run.loops) {
    const LoopSummary L = summarize(s, rec);
    auto pct = [](const ChannelCounters& c) {
      return c.raw_bits ? 100.0 * static_cast<double>(c.bits_sent) / static_cast<double>(c.raw_bits) : 0.0;
    };
    o << std::left << std::setw(14) << L.name << std::right << std::setw(9) << L.samples << std::fixed << std::setprecision(4)
      << std::setw(11) << L.final_x1 << std::setw(11) << L.final_error << std::setw(10) << L.overshoot << std::setw(12)
      << L.max_z_after << std::setw(11) << (L.bound.condition_holds ? L.bound.bound : std::nan("")) << std::setw(7)
      << (L.bound.condition_holds && L.bound.bound > 0 ? (L.bound_held ? "yes" : "NO") : "n/a") << std::setprecision(1) << std::setw(10)
      << pct(rec.uplink) << std::setw(10) << pct(rec.downlink) << std::setw(9) << L.deadline_misses << std::setw(11)
      << percentile(L.latency_us, 99) << "\n";
  }
  return o.str();
}

}  // namespace ncs
