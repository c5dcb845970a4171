#include "common/records.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <tuple>

#include "common/sample_check.hpp"
#include "controller/backstepping.hpp"

namespace ncs {

const char* const kSignals[7] = {"state", "measurement", "measurement_q", "command", "command_q", "input", "telemetry"};

namespace {

// std::to_chars with chars_format::general and precision 17 is printf's %.17g in the C locale,
// character for character, without stdio's machinery (the rows of a run are millions of cells).
void num(std::string& o, double d) {
  char buf[40];
  const auto r = std::to_chars(buf, buf + sizeof buf, d, std::chars_format::general, 17);
  o.append(buf, static_cast<std::size_t>(r.ptr - buf));
}
template <typename I>
void integer(std::string& o, I v) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  o.append(buf, static_cast<std::size_t>(r.ptr - buf));
}
// Cells after the first of a row: each preceded by a comma (numbers as %.17g, integers exact,
// vectors one cell per element).
void cell(std::string& o, double d) {
  o += ',';
  num(o, d);
}
template <typename I, typename = std::enable_if_t<std::is_integral_v<I>>>
void cell(std::string& o, I v) {
  o += ',';
  integer(o, v);
}
template <typename D>
void cell(std::string& o, const Eigen::MatrixBase<D>& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i) cell(o, static_cast<double>(v(i)));
}
template <typename I>
void cell(std::string& o, const std::vector<I>& v) {
  for (const I x : v) cell(o, x);
}
// One row: the stamp, then the cells, then the end of the line.
template <typename... C>
void row(std::string& o, const Stamp& s, const C&... cells) {
  integer(o, s.k);
  cell(o, s.t);
  cell(o, s.sensor_ns);
  cell(o, s.send_ns);
  cell(o, s.recv_ns);
  cell(o, s.intended_ns);
  (cell(o, cells), ...);
  o += '\n';
}
std::string vec_header(const std::string& name, Eigen::Index n) {
  std::string o;
  for (Eigen::Index i = 0; i < n; ++i) o += ',' + name + std::to_string(i + 1);
  return o;
}
const std::string kStampHeader = "k,t,sensor_ns,send_ns,recv_ns,intended_ns";

}  // namespace

TrueErrors::TrueErrors(const LoopConfig& loop)
    : law_(std::make_shared<const BacksteppingController>(loop.controller, controller_model(loop))) {}

Eigen::VectorXd TrueErrors::operator()(const Eigen::VectorXd& x) const { return law_->errors(x); }

std::string state_header(Eigen::Index n) {
  return kStampHeader + vec_header("x", n) + ",pose_x,pose_y,pose_heading,u_applied" + vec_header("z", n) + "\n";
}
std::string measurement_header(Eigen::Index n) { return kStampHeader + vec_header("y", n) + "\n"; }
std::string signal_header(Eigen::Index n, const std::string& name) {
  return kStampHeader + vec_header(name + "q", n) + vec_header("sign", n) + vec_header("level", n) +
         ",flags,source_k,bits\n";
}
std::string command_header() { return kStampHeader + ",v\n"; }
std::string input_header() { return kStampHeader + ",u,u_requested,flags\n"; }
std::string telemetry_header(Eigen::Index r, Eigen::Index n) {
  return kStampHeader + vec_header("theta_hat", r) + vec_header("zq", n) + ",alpha_n,v,Vq,step_ns\n";
}

void append_row(std::string& o, const StateRecord& r) { row(o, r.s, r.x, r.pose, r.u_applied, r.z); }
void append_row(std::string& o, const MeasurementRecord& r) { row(o, r.s, r.y); }
void append_row(std::string& o, const SignalRecord& r) {
  row(o, r.s, r.value, r.sign, r.level, r.flags, r.source_k, r.bits);
}
void append_row(std::string& o, const CommandRecord& r) { row(o, r.s, r.v); }
void append_row(std::string& o, const InputRecord& r) { row(o, r.s, r.u, r.u_requested, r.flags); }
void append_row(std::string& o, const TelemetryRecord& r) {
  row(o, r.s, r.theta_hat, r.z, r.alpha_n, r.v, r.V, r.step_ns);
}

// ---------------------------------------------------------------- streaming files
namespace {
void write_all(int fd, const std::string& text, const std::string& path) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
    }
    done += static_cast<std::size_t>(n);
  }
}
}  // namespace

CsvStream::CsvStream(const std::string& path, const std::string& header) : path_(path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  write_all(fd_, header, path_);
  pending_.reserve(1 << 16);
  writing_.reserve(1 << 16);
}

CsvStream::~CsvStream() {
  try {
    flush();
  } catch (...) {
  }
  if (fd_ >= 0) ::close(fd_);
}

void CsvStream::flush() {
  std::lock_guard<std::mutex> w(write_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (pending_.empty()) return;
    pending_.swap(writing_);  // both keep their capacity: no allocation in the steady state
  }
  write_all(fd_, writing_, path_);
  writing_.clear();
  if (writing_.capacity() > (1u << 20)) writing_.shrink_to_fit();  // after a burst, give the memory back
}

void write_file_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot write " + tmp + ": " + std::strerror(errno));
  try {
    write_all(fd, text, tmp);
  } catch (...) {
    ::close(fd);
    throw;
  }
  ::close(fd);
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + std::strerror(errno));
}

std::string medium_header() { return "k,channel,offer,start,finish,payload_bits,frame_bits,fate,collisions\n"; }

void append_frame_row(std::string& o, const std::string& channel, const FrameOutcome& f) {
  integer(o, f.k);
  o += ',';
  o += channel;
  cell(o, f.offer);
  cell(o, f.start);
  cell(o, f.finish);
  cell(o, f.payload_bits);
  cell(o, f.frame_bits);
  o += ',';
  o += to_string(f.fate);
  cell(o, f.collisions);
  o += '\n';
}

void write_csv(const RunRecord& run, const std::string& dir) {
  namespace fs = std::filesystem;
  for (const auto& m : run.media) {
    fs::create_directories(fs::path(dir) / "media");
    std::string rows = medium_header();
    for (const auto& f : m.frames) append_frame_row(rows, m.channels.at(static_cast<std::size_t>(f.channel)), f);
    write_file_atomic((fs::path(dir) / "media" / (m.name + ".csv")).string(), rows);
  }
  for (const auto& l : run.loops) {
    const fs::path d = fs::path(dir) / l.name;
    fs::create_directories(d);
    const auto write = [&](const char* name, const std::string& header, const auto& rows) {
      CsvStream f((d / (std::string(name) + ".csv")).string(), header);
      for (const auto& r : rows) f.append(r);
    };
    write("state", state_header(l.state.empty() ? 0 : l.state.front().x.size()), l.state);
    write("measurement", measurement_header(l.measurement.empty() ? 0 : l.measurement.front().y.size()), l.measurement);
    write("measurement_q", signal_header(l.measurement_q.empty() ? 0 : l.measurement_q.front().value.size(), "x"),
          l.measurement_q);
    write("command", command_header(), l.command);
    write("command_q", signal_header(l.command_q.empty() ? 0 : l.command_q.front().value.size(), "v"), l.command_q);
    write("input", input_header(), l.input);
    write("telemetry",
          telemetry_header(l.telemetry.empty() ? 0 : l.telemetry.front().theta_hat.size(),
                           l.telemetry.empty() ? 0 : l.telemetry.front().z.size()),
          l.telemetry);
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
    const auto e = estimate_lipschitz_detailed(
        [&](const Eigen::VectorXd& x) { return Eigen::VectorXd::Constant(1, model.psi(x)); }, lo, hi, 4000, 1);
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

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double idx = p / 100.0 * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(idx));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (idx - static_cast<double>(lo));
}

// ---------------------------------------------------------------- run metadata
namespace {
nlohmann::json counters_json(const ChannelCounters& c) {
  return {{"samples", c.samples},
          {"transmissions", c.transmissions},
          {"bits_sent", c.bits_sent},
          {"raw_bits", c.raw_bits},
          {"drops", c.drops},
          {"holds", c.holds},
          {"saturations", c.saturations},
          {"late", c.late}};
}
ChannelCounters counters_of(const nlohmann::json& j) {
  ChannelCounters c;
  c.samples = j.value("samples", std::uint64_t{0});
  c.transmissions = j.value("transmissions", std::uint64_t{0});
  c.bits_sent = j.value("bits_sent", std::uint64_t{0});
  c.raw_bits = j.value("raw_bits", std::uint64_t{0});
  c.drops = j.value("drops", std::uint64_t{0});
  c.holds = j.value("holds", std::uint64_t{0});
  c.late = j.value("late", std::uint64_t{0});
  c.saturations = j.value("saturations", std::uint64_t{0});
  return c;
}
}  // namespace

nlohmann::json meta_to_json(const RunMeta& m) {
  nlohmann::json loops = nlohmann::json::array();
  for (const auto& l : m.loops) {
    nlohmann::json procs = nlohmann::json::object();
    for (const auto& [role, p] : l.processes)
      procs[role] = {{"pid", p.pid},           {"state", p.state},  {"k", p.k}, {"deadline_misses", p.deadline_misses},
                     {"timeouts", p.timeouts}, {"detail", p.detail}};
    loops.push_back({{"name", l.name},
                     {"uplink", counters_json(l.uplink)},
                     {"downlink", counters_json(l.downlink)},
                     {"processes", procs},
                     {"recorder_rejected", l.recorder_rejected},
                     {"lost_middleware", l.lost_middleware}});
  }
  return {
      {"mode", m.mode}, {"wall_seconds", m.wall_seconds}, {"status", m.status}, {"reason", m.reason}, {"loops", loops}};
}

RunMeta meta_from_json(const nlohmann::json& j) {
  RunMeta m;
  m.mode = j.value("mode", std::string{});
  m.wall_seconds = j.value("wall_seconds", 0.0);
  m.status = j.value("status", std::string{"ok"});
  m.reason = j.value("reason", std::string{});
  const nlohmann::json loops = j.value("loops", nlohmann::json::array());
  for (const auto& jl : loops) {
    LoopMeta l;
    l.name = jl.value("name", std::string{});
    l.uplink = counters_of(jl.value("uplink", nlohmann::json::object()));
    l.downlink = counters_of(jl.value("downlink", nlohmann::json::object()));
    const nlohmann::json procs = jl.value("processes", nlohmann::json::object());
    for (const auto& [role, p] : procs.items())
      l.processes[role] = ProcessReport{role,
                                        p.value("pid", 0),
                                        p.value("state", short{0}),
                                        p.value("k", std::uint64_t{0}),
                                        p.value("deadline_misses", std::uint64_t{0}),
                                        p.value("timeouts", std::uint64_t{0}),
                                        p.value("detail", std::string{})};
    l.recorder_rejected = jl.value("recorder_rejected", std::map<std::string, std::uint64_t>{});
    l.lost_middleware = jl.value("lost_middleware", std::map<std::string, std::uint64_t>{});
    m.loops.push_back(std::move(l));
  }
  return m;
}

RunMeta meta_of(const RunRecord& run) {
  RunMeta m;
  m.mode = run.mode;
  m.wall_seconds = run.wall_seconds;
  for (const auto& l : run.loops)
    m.loops.push_back(LoopMeta{l.name, l.uplink, l.downlink, l.processes, l.recorder_rejected, {}});
  return m;
}

// ---------------------------------------------------------------- summary from the files
namespace {

constexpr double kBoundTolerance = 1e-3;

// Reads a records CSV row by row; a last line without its newline (a killed writer) is ignored.
class CsvReader {
 public:
  explicit CsvReader(const std::string& path) : f_(path) {
    std::string line;
    if (!f_ || !std::getline(f_, line) || f_.eof()) return;
    std::size_t a = 0;
    while (a <= line.size()) {
      const auto b = std::min(line.find(',', a), line.size());
      header_.push_back(line.substr(a, b - a));
      a = b + 1;
    }
    ok_ = true;
  }
  bool ok() const { return ok_; }
  int col(const std::string& name) const {
    const auto it = std::find(header_.begin(), header_.end(), name);
    return it == header_.end() ? -1 : static_cast<int>(it - header_.begin());
  }
  // Next complete row with as many fields as the header; false at the end.
  bool next() {
    while (ok_ && std::getline(f_, line_)) {
      if (f_.eof()) return false;  // partial last line
      fields_.clear();
      std::size_t a = 0;
      while (a <= line_.size()) {
        const auto b = std::min(line_.find(',', a), line_.size());
        fields_.emplace_back(a, b);
        a = b + 1;
      }
      if (fields_.size() == header_.size()) return true;
      bad_++;
    }
    return false;
  }
  double num(int i) const { return i < 0 ? std::nan("") : std::strtod(line_.c_str() + fields_[i].first, nullptr); }
  std::int64_t integer(int i) const { return i < 0 ? 0 : std::strtoll(line_.c_str() + fields_[i].first, nullptr, 10); }
  std::uint64_t k() const { return std::strtoull(line_.c_str() + fields_[0].first, nullptr, 10); }
  std::string text(int i) const {
    return i < 0 ? std::string() : line_.substr(fields_[i].first, fields_[i].second - fields_[i].first);
  }
  std::size_t bad() const { return bad_; }

 private:
  std::ifstream f_;
  std::vector<std::string> header_;
  std::string line_;
  std::vector<std::pair<std::size_t, std::size_t>> fields_;
  bool ok_{false};
  std::size_t bad_{0};
};

// Bounded-memory percentiles: 400 logarithmic bins per decade over 1e-3 .. 1e7 (0.6 % wide),
// exact minimum and maximum. The percentile is the linear-interpolation rank of percentile().
class LogHistogram {
 public:
  static constexpr double kLo = 1e-3;
  static constexpr int kPerDecade = 400, kDecades = 10, kBins = kPerDecade * kDecades + 2;
  void add(double v) {
    if (std::isnan(v)) return;
    count_++;
    min_ = std::min(min_, v);
    max_ = std::max(max_, v);
    int b = 0;
    if (v > kLo) b = std::min(kBins - 1, 1 + static_cast<int>(std::floor(std::log10(v / kLo) * kPerDecade)));
    bins_[static_cast<std::size_t>(b)]++;
  }
  std::uint64_t count() const { return count_; }
  double max() const { return count_ ? max_ : std::nan(""); }
  double percentile(double p) const {
    if (!count_) return std::nan("");
    const double rank = p / 100.0 * static_cast<double>(count_ - 1);
    std::uint64_t seen = 0;
    for (int b = 0; b < kBins; ++b) {
      const auto n = bins_[static_cast<std::size_t>(b)];
      if (n && static_cast<double>(seen + n) > rank) {
        const double lo = b == 0 ? min_ : kLo * std::pow(10.0, static_cast<double>(b - 1) / kPerDecade);
        const double hi = b == 0 ? kLo : kLo * std::pow(10.0, static_cast<double>(b) / kPerDecade);
        const double frac = (rank - static_cast<double>(seen) + 0.5) / static_cast<double>(n);
        return std::clamp(lo + (hi - lo) * std::min(1.0, frac), min_, max_);
      }
      seen += n;
    }
    return max_;
  }

 private:
  std::vector<std::uint64_t> bins_ = std::vector<std::uint64_t>(kBins, 0);
  std::uint64_t count_{0};
  double min_{INFINITY}, max_{-INFINITY};
};

// Rows of one file: count, first and last k, gaps in k (in real time also what the control
// path itself dropped), rows out of k order.
struct Extent {
  std::uint64_t rows{0}, first_k{0}, last_k{0}, k_gaps{0}, disordered{0};
  void add(std::uint64_t k) {
    if (rows == 0) {
      first_k = k;
      k_gaps += k;  // k starts at 0
    } else if (k > last_k + 1) {
      k_gaps += k - last_k - 1;
    } else if (k < last_k) {
      disordered++;
    }
    if (rows == 0 || k > last_k) last_k = k;
    rows++;
  }
};

std::uint64_t lockstep_steps(const Scenario& s) { return s.clock.last_sample(); }

nlohmann::json rejections_json(const std::map<std::string, RejectTable>& by_role) {
  nlohmann::json o = nlohmann::json::object();
  for (const auto& [role, table] : by_role) {
    nlohmann::json& r = o[role];
    r = nlohmann::json::object();
    for (const auto& [key, n] : table) {
      const auto dot = key.rfind('.');
      const std::string topic = key.substr(0, dot), reason = dot == std::string::npos ? "?" : key.substr(dot + 1);
      nlohmann::json& slot = r[topic][reason];
      slot = (slot.is_number() ? slot.get<std::uint64_t>() : 0) + n;
    }
  }
  return o;
}

nlohmann::json channel_json(const ChannelCounters& c) {
  nlohmann::json j = counters_json(c);
  j["bits_ratio"] = c.raw_bits ? static_cast<double>(c.bits_sent) / static_cast<double>(c.raw_bits) : std::nan("");
  return j;
}

}  // namespace

namespace {

// Timing fidelity of one signal in real time (docs/TOPICS.md, "Timing"): the lateness of each row,
// send_ns - intended_ns [us] (rows without an intended time, e.g. the actuator's timeouts, left out).
struct TimingTally {
  LogHistogram lateness;
  std::uint64_t late = 0;  // rows later than the tolerance
  void add(double us, double tolerance_us) {
    lateness.add(us);
    if (us > tolerance_us) late++;
  }
  // More than 1 % of the samples later than the tolerance.
  bool degraded() const { return lateness.count() > 0 && 100 * late > lateness.count(); }
  nlohmann::json json() const {
    return {{"samples", lateness.count()},
            {"late_samples", late},
            {"lateness_p50_us", lateness.percentile(50)},
            {"lateness_p99_us", lateness.percentile(99)},
            {"lateness_p999_us", lateness.percentile(99.9)},
            {"lateness_max_us", lateness.max()}};
  }
};

// The signals on the control path, in its order: the timing verdict looks at each.
constexpr const char* kTimedSignals[] = {"measurement", "measurement_q", "command", "command_q", "input"};

// What one pass over a loop's files yields: every file's extent, and from the state, telemetry
// and input files the figures of the summary.
struct LoopScan {
  std::map<std::string, Extent> ext;
  double x10 = 0, worst = 0, max_z_after = 0, final_t = 0, final_x1 = 0, final_theta = 0;
  LogHistogram latency;
  std::uint64_t saturated = 0;
  std::map<std::string, TimingTally> timing;  // by signal (real time)
};

LoopScan scan_loop_files(const Scenario& s, const LoopConfig& loop, const std::filesystem::path& d) {
  LoopScan sc;
  const TrueErrors true_errors(loop);  // the same z as the z1..zn columns
  const double xs = loop.controller.setpoint;
  for (const char* sig : kSignals) {
    CsvReader f((d / (std::string(sig) + ".csv")).string());
    Extent& e = sc.ext[sig];
    const std::string name = sig;
    std::vector<int> xcols;
    int c_t = f.col("t"), c_sensor = f.col("sensor_ns"), c_send = f.col("send_ns"), c_flags = f.col("flags"),
        c_theta = f.col("theta_hat1"), c_intended = f.col("intended_ns");
    TimingTally* timing = s.clock.mode == ClockMode::Realtime && c_intended >= 0 ? &sc.timing[sig] : nullptr;
    const double tolerance_us = s.clock.timing_tolerance * 1e6;
    for (int i = 1; f.col("x" + std::to_string(i)) >= 0; ++i) xcols.push_back(f.col("x" + std::to_string(i)));
    Eigen::VectorXd x(static_cast<Eigen::Index>(xcols.size()));
    while (f.next()) {
      e.add(f.k());
      if (timing) {
        const std::int64_t intended = f.integer(c_intended), send = f.integer(c_send);
        if (intended > 0 && send > 0) timing->add(static_cast<double>(send - intended) * 1e-3, tolerance_us);
      }
      if (name == "state" && !xcols.empty()) {
        for (std::size_t i = 0; i < xcols.size(); ++i) x(static_cast<Eigen::Index>(i)) = f.num(xcols[i]);
        if (e.rows == 1) sc.x10 = x(0);
        sc.worst = std::max(sc.worst, (xs >= sc.x10) ? x(0) - xs : xs - x(0));
        sc.final_t = f.num(c_t);
        sc.final_x1 = x(0);
        if (sc.final_t >= s.recording.transient) sc.max_z_after = std::max(sc.max_z_after, true_errors(x).norm());
      } else if (name == "telemetry") {
        if (c_theta >= 0) sc.final_theta = f.num(c_theta);
      } else if (name == "input") {
        const std::int64_t sensor = f.integer(c_sensor), send = f.integer(c_send);
        if (sensor > 0 && send > sensor) sc.latency.add(static_cast<double>(send - sensor) * 1e-3);
        if (static_cast<std::uint32_t>(f.integer(c_flags)) & kFlagSaturated) sc.saturated++;
      }
    }
  }
  return sc;
}

// Per process: its last heartbeat and what it rejected; the rejections of every process.
void processes_json(const LoopMeta& m, nlohmann::json& L) {
  nlohmann::json procs = nlohmann::json::object();
  std::map<std::string, RejectTable> rejected;
  std::uint64_t misses = 0, timeouts = 0;
  for (const auto& [role, p] : m.processes) {
    misses += p.deadline_misses;
    timeouts += p.timeouts;
    RejectTable t = parse_rejections(p.detail);
    std::uint64_t total = 0;
    for (const auto& [key, n] : t) total += n;
    procs[role] = {
        {"pid", p.pid},           {"state", p.state},  {"k", p.k},          {"deadline_misses", p.deadline_misses},
        {"timeouts", p.timeouts}, {"rejected", total}, {"detail", p.detail}};
    if (total) rejected[role] = std::move(t);
  }
  if (!m.recorder_rejected.empty())
    rejected["recorder"] = RejectTable(m.recorder_rejected.begin(), m.recorder_rejected.end());
  L["deadline_misses"] = misses;
  L["actuator_timeouts"] = timeouts;
  L["processes"] = procs;
  L["rejected"] = rejections_json(rejected);
}

// An external controller need not publish telemetry (docs/EXTERNAL.md): what needs it is then
// reported as not available, with this reason, instead of an incomplete record.
constexpr const char* kNoTelemetry =
    "the external controller publishes no telemetry (optional for an external unit; docs/EXTERNAL.md)";
bool telemetry_available(const LoopConfig& loop, const LoopScan& sc) {
  return sc.ext.at("telemetry").rows > 0 || !unit_external(loop, "controller");
}

// The records' extent; "lost": samples published that the recorder did not record (the
// middleware's count and gaps in the writer's sequence numbers); lockstep: "missing" rows of
// 0..N, each incomplete file named in `incomplete`. Returns the loop's lost samples.
std::uint64_t records_json(const LoopConfig& loop, const LoopScan& sc, const LoopMeta& m, bool lockstep,
                           std::uint64_t N, std::vector<std::string>& incomplete, nlohmann::json& L) {
  nlohmann::json recs = nlohmann::json::object();
  std::uint64_t loop_lost = 0;
  for (const char* sig : kSignals) {
    const Extent& e = sc.ext.at(sig);
    const auto it = m.lost_middleware.find(sig);
    const std::uint64_t lost = it == m.lost_middleware.end() ? 0 : it->second;
    nlohmann::json r = {{"rows", e.rows},
                        {"first_k", e.rows ? nlohmann::json(e.first_k) : nlohmann::json(nullptr)},
                        {"last_k", e.rows ? nlohmann::json(e.last_k) : nlohmann::json(nullptr)},
                        {"k_gaps", e.k_gaps},
                        {"disordered", e.disordered},
                        {"lost", lost}};
    if (e.rows == 0 && !telemetry_available(loop, sc) && std::string(sig) == "telemetry") {
      r["available"] = false;
      r["reason"] = kNoTelemetry;
    } else if (lockstep) {
      const std::uint64_t missing = e.rows >= N + 1 ? 0 : N + 1 - e.rows;
      r["missing"] = missing;
      if (missing || e.k_gaps || e.disordered)
        incomplete.push_back(loop.name + "/" + sig + ".csv has " + std::to_string(e.rows) + " of " +
                             std::to_string(N + 1) + " rows (" + std::to_string(missing) + " missing)");
    }
    loop_lost += lost;
    recs[sig] = r;
  }
  L["records"] = recs;
  L["records_lost"] = loop_lost;
  return loop_lost;
}

// Real time: how closely the run kept the timing the scenario specifies. The loop's figures are
// those of `input` (what the actuator applied, the end of the path); each channel gets its
// deliveries' figures and the packets whose hops alone outlasted the delay; the verdict is
// degraded when any signal on the control path has more than 1 % of its samples later than
// clock.timing_tolerance, and the reason names the first such signal.
void timing_json(const Scenario& s, const LoopConfig& loop, const LoopScan& sc, const LoopMeta& m, nlohmann::json& L) {
  const double tolerance_us = s.clock.timing_tolerance * 1e6;
  const auto tally = [&](const char* sig) {
    const auto it = sc.timing.find(sig);
    return it == sc.timing.end() ? TimingTally{} : it->second;
  };
  nlohmann::json signals = nlohmann::json::object();
  std::string reason;
  // Anchored, the measurement's lateness is the hop from the plant to the sensor (it samples the
  // plant's state of each instant when it arrives): the uplink's delay absorbs it, and what it
  // does not absorb is measurement_q's lateness. So it is reported, not judged (unless the uplink
  // is an external unit, which anchors nothing).
  const bool measurement_absorbed = s.clock.anchoring && !unit_external(loop, "uplink");
  for (const char* sig : kTimedSignals) {
    const TimingTally t = tally(sig);
    signals[sig] = t.json();
    const bool judged = !(measurement_absorbed && std::string(sig) == "measurement");
    signals[sig]["judged"] = judged;
    if (judged && reason.empty() && t.degraded()) {
      std::ostringstream r;
      // The count decides (more than 1 %); the p99 of the histogram is its estimate and may sit
      // just below the tolerance when the late samples are barely over 1 %.
      r << std::fixed << std::setprecision(0) << sig << ": " << t.late << " of " << t.lateness.count()
        << " samples later than clock.timing_tolerance " << tolerance_us << " us (" << std::setprecision(1)
        << 100.0 * static_cast<double>(t.late) / static_cast<double>(t.lateness.count())
        << " %, more than 1 %; lateness p99 " << std::setprecision(0) << t.lateness.percentile(99) << " us)";
      reason = r.str();
    }
  }
  signals["state"] = tally("state").json();
  nlohmann::json T = tally("input").json();
  T["intended"] = s.clock.anchoring
                      ? "sensor stamp + the configured delays on the path + the controller's computation (anchored)"
                      : "sensor stamp + the configured delays on the path + the controller's computation (not "
                        "anchored: clock.anchoring false, the hops add)";
  T["anchoring"] = s.clock.anchoring;
  T["tolerance_us"] = tolerance_us;
  T["verdict"] = reason.empty() ? "ok" : "degraded";
  T["reason"] = reason;
  T["signals"] = signals;
  L["timing"] = T;
  for (const auto& [dir, sig, c] :
       {std::tuple{"uplink", "measurement_q", &m.uplink}, std::tuple{"downlink", "command_q", &m.downlink}}) {
    nlohmann::json ct = tally(sig).json();
    ct["late_hops"] = c->late;
    // Published this much before the delivery, the consumer holding it (the channel's intended
    // time is its publication, its consumer's the delivery).
    ct["lead_us"] = static_cast<double>(delivery_lead_ns(s, loop, std::string(dir) == "uplink")) * 1e-3;
    L[dir]["timing"] = ct;
  }
}

nlohmann::json loop_json(const Scenario& s, const LoopConfig& loop, const LoopScan& sc, const LoopMeta& m) {
  const double xs = loop.controller.setpoint;
  nlohmann::json L;
  L["name"] = loop.name;
  const Extent& st = sc.ext.at("state");
  L["samples"] = st.rows;
  L["final_time"] = sc.final_t;
  L["final_x1"] = st.rows ? sc.final_x1 : 0.0;
  L["final_error"] = st.rows ? std::abs(sc.final_x1 - xs) : 0.0;
  L["overshoot"] = st.rows ? (std::abs(xs - sc.x10) > 1e-12 ? sc.worst / std::abs(xs - sc.x10) : sc.worst) : 0.0;
  if (telemetry_available(loop, sc)) {
    L["final_theta_hat"] = sc.final_theta;
  } else {
    L["final_theta_hat"] = nullptr;
    L["not_available"] = {{"final_theta_hat", kNoTelemetry}};
  }
  L["max_z_after_transient"] = sc.max_z_after;
  const Theorem1Result bound = theorem1_for_loop(s, loop);
  const bool held = bound.condition_holds && sc.max_z_after <= bound.bound + kBoundTolerance;
  L["theorem1"] = {
      {"condition_49_holds", bound.condition_holds},
      {"bound", bound.bound},
      {"held", (!bound.condition_holds || bound.bound == 0.0) ? nlohmann::json(nullptr) : nlohmann::json(held)},
      {"margin", bound.margin},
      {"lipschitz", bound.in.lipschitz_source}};
  L["uplink"] = channel_json(m.uplink);
  L["downlink"] = channel_json(m.downlink);
  L["saturated_inputs"] = sc.saturated;
  const LogHistogram& lat = sc.latency;
  L["latency_us"] = {{"count", lat.count()},      {"p50", lat.percentile(50)},    {"p90", lat.percentile(90)},
                     {"p99", lat.percentile(99)}, {"p999", lat.percentile(99.9)}, {"max", lat.max()}};
  processes_json(m, L);
  if (s.clock.mode == ClockMode::Realtime) timing_json(s, loop, sc, m, L);
  return L;
}

}  // namespace

namespace {
// A medium's figures from its frame file: utilization = offered frame time / run time (above 1: more
// offered than the medium can carry), carried = delivered frame time / run time, drops by cause,
// queueing delay (start - offer) percentiles of the delivered frames, and the same per channel.
struct MediumTally {
  std::uint64_t frames = 0, delivered = 0, waiting = 0, collisions = 0, payload_bits = 0;
  std::map<std::string, std::uint64_t> drops;
  double offered_time = 0, carried_time = 0;
  std::vector<double> delays;
  nlohmann::json json(double run_time) const {
    std::uint64_t dropped = 0;
    for (const auto& [why, n] : drops) dropped += n;
    const auto pct = [&](double p) { return delays.empty() ? std::nan("") : percentile(delays, p); };
    nlohmann::json j = {{"frames", frames},
                        {"delivered", delivered},
                        {"drops", dropped},
                        {"drops_by_cause", drops},
                        {"waiting_at_end", waiting},
                        {"collisions", collisions},
                        {"payload_bits", payload_bits},
                        {"utilization", offered_time / run_time},
                        {"carried", carried_time / run_time},
                        {"queue_delay_p50", pct(50)},
                        {"queue_delay_p99", pct(99)},
                        {"queue_delay_max", pct(100)}};
    if (j["drops_by_cause"].is_null()) j["drops_by_cause"] = nlohmann::json::object();
    return j;
  }
};

nlohmann::json media_json(const Scenario& s, const std::filesystem::path& dir) {
  nlohmann::json out = nlohmann::json::array();
  const double run_time = static_cast<double>(lockstep_steps(s) + 1) * s.clock.period;
  for (const auto& m : s.networks) {
    CsvReader f((dir / "media" / (m.name + ".csv")).string());
    MediumTally all;
    std::map<std::string, MediumTally> per;
    const int c_ch = f.col("channel"), c_off = f.col("offer"), c_start = f.col("start"), c_pay = f.col("payload_bits"),
              c_bits = f.col("frame_bits"), c_fate = f.col("fate"), c_col = f.col("collisions");
    while (f.next()) {
      const std::string ch = f.text(c_ch), fate = f.text(c_fate);
      const double tx = static_cast<double>(f.integer(c_bits)) / m.config.bit_rate;
      for (MediumTally* t : {&all, &per[ch]}) {
        t->frames++;
        t->payload_bits += static_cast<std::uint64_t>(f.integer(c_pay));
        t->offered_time += tx;
        t->collisions += static_cast<std::uint64_t>(f.integer(c_col));
        if (fate == "delivered") {
          t->delivered++;
          t->carried_time += tx;
          t->delays.push_back(f.num(c_start) - f.num(c_off));
        } else if (fate == "waiting") {
          t->waiting++;
        } else {
          t->drops[fate]++;
        }
      }
    }
    nlohmann::json j = {{"name", m.name},
                        {"mac", to_string(m.config.mac)},
                        {"bit_rate", m.config.bit_rate},
                        {"overhead_bits", m.config.overhead_bits},
                        {"queue", m.config.queue}};
    j.update(all.json(run_time));
    nlohmann::json pc = nlohmann::json::object();
    for (const auto& c : medium_channels(s, m.name)) pc[c.name] = per[c.name].json(run_time);
    j["per_channel"] = pc;
    j["run_time"] = run_time;
    j["records"] = f.ok();
    out.push_back(j);
  }
  return out;
}
}  // namespace

nlohmann::json summarize_records(const Scenario& s, const std::string& dir, const RunMeta& meta) {
  namespace fs = std::filesystem;
  nlohmann::json out = {{"scenario", s.name},
                        {"mode", meta.mode},
                        {"period", s.clock.period},
                        {"duration", s.clock.duration},
                        {"transient", s.recording.transient},
                        {"wall_seconds", meta.wall_seconds}};
  const bool lockstep = meta.mode == "lockstep" || meta.mode == "sim";
  const std::uint64_t N = lockstep_steps(s);
  std::string status = meta.status, reason = meta.reason;
  std::vector<std::string> incomplete;
  std::uint64_t lost_total = 0;
  nlohmann::json loops = nlohmann::json::array();
  for (const LoopConfig& loop : s.loops) {
    const LoopMeta* lm = nullptr;
    for (const auto& l : meta.loops)
      if (l.name == loop.name) lm = &l;
    const fs::path d = fs::path(dir) / loop.name;
    if (!lm && !fs::exists(d / "state.csv")) continue;  // a loop this run did not record
    const LoopMeta empty{loop.name, {}, {}, {}, {}, {}};
    const LoopMeta& m = lm ? *lm : empty;
    const LoopScan sc = scan_loop_files(s, loop, d);
    nlohmann::json L = loop_json(s, loop, sc, m);
    lost_total += records_json(loop, sc, m, lockstep, N, incomplete, L);
    loops.push_back(L);
  }
  out["loops"] = loops;
  if (!s.networks.empty()) out["media"] = media_json(s, dir);
  out["records_lost"] = lost_total;
  if (status == "ok" && meta.mode == "lockstep" && !incomplete.empty()) {
    status = "failed";
    reason = "incomplete lockstep records: " + incomplete.front() +
             (incomplete.size() > 1 ? " (and " + std::to_string(incomplete.size() - 1) + " more files)" : "");
  }
  if (status == "ok" && meta.mode == "realtime" && lost_total > 0 && !s.recording.allow_loss) {
    status = "failed";
    reason = "the recorder lost " + std::to_string(lost_total) + " samples (recording.allow_loss: false)";
  }
  out["status"] = status;
  out["reason"] = reason;
  if (!incomplete.empty()) out["incomplete"] = incomplete;
  if (s.clock.mode == ClockMode::Realtime) {  // the run's timing: the first degraded loop's reason
    std::string why;
    for (const auto& L : loops)
      if (why.empty() && L.contains("timing") && L["timing"]["verdict"] == "degraded")
        why = L["name"].get<std::string>() + ": " + L["timing"]["reason"].get<std::string>();
    out["timing"] = {{"verdict", why.empty() ? "ok" : "degraded"},
                     {"reason", why},
                     {"tolerance_us", s.clock.timing_tolerance * 1e6}};
  }
  return out;
}

std::string summary_table(const nlohmann::json& sum) {
  std::ostringstream o;
  o << std::left << std::setw(14) << "loop" << std::right << std::setw(9) << "samples" << std::setw(11) << "final x1"
    << std::setw(11) << "|e(T)|" << std::setw(10) << "oversh." << std::setw(12) << "max||z||" << std::setw(11)
    << "Thm1 bnd" << std::setw(7) << "held" << std::setw(10) << "up bits%" << std::setw(10) << "dn bits%"
    << std::setw(9) << "misses" << std::setw(11) << "p99 [us]" << std::setw(12) << "late p99"
    << "\n";
  const auto d = [](const nlohmann::json& j) { return j.is_number() ? j.get<double>() : std::nan(""); };
  for (const auto& L : sum["loops"]) {
    const auto& th = L["theorem1"];
    const auto pct = [&](const nlohmann::json& c) {
      const double raw = d(c["raw_bits"]);
      return raw > 0 ? 100.0 * d(c["bits_sent"]) / raw : 0.0;
    };
    const bool cond = th["condition_49_holds"].get<bool>();
    o << std::left << std::setw(14) << L["name"].get<std::string>() << std::right << std::setw(9)
      << L["samples"].get<std::uint64_t>() << std::fixed << std::setprecision(4) << std::setw(11) << d(L["final_x1"])
      << std::setw(11) << d(L["final_error"]) << std::setw(10) << d(L["overshoot"]) << std::setw(12)
      << d(L["max_z_after_transient"]) << std::setw(11) << (cond ? d(th["bound"]) : std::nan("")) << std::setw(7)
      << (th["held"].is_null() ? "n/a" : (th["held"].get<bool>() ? "yes" : "NO")) << std::setprecision(1)
      << std::setw(10) << pct(L["uplink"]) << std::setw(10) << pct(L["downlink"]) << std::setw(9)
      << L["deadline_misses"].get<std::uint64_t>() << std::setw(11) << d(L["latency_us"]["p99"]);
    if (L.contains("timing"))
      o << std::setw(12) << d(L["timing"]["lateness_p99_us"]);
    else
      o << std::setw(12) << "-";
    o << "\n";
  }
  if (sum.contains("timing") && sum["timing"]["verdict"] == "degraded")
    o << "timing: DEGRADED: " << sum["timing"]["reason"].get<std::string>()
      << " (the emulator's own lateness, not the network's: docs/TOPICS.md, \"Timing\")\n";
  if (sum.contains("media"))
    for (const auto& m : sum["media"])
      o << "medium " << m["name"].get<std::string>() << " (" << m["mac"].get<std::string>() << "): utilization "
        << std::setprecision(3) << d(m["utilization"]) << ", " << m["frames"].get<std::uint64_t>() << " frames, "
        << m["drops"].get<std::uint64_t>() << " dropped, queueing delay p50 " << 1e3 * d(m["queue_delay_p50"])
        << " ms, p99 " << 1e3 * d(m["queue_delay_p99"]) << " ms, max " << 1e3 * d(m["queue_delay_max"]) << " ms\n";
  return o.str();
}

}  // namespace ncs
