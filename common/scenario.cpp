#include "common/scenario.hpp"

#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>

#include "common/expr.hpp"

namespace ncs {
namespace {

// MAX_DIM of idl/ncs.idl: the longest vector a topic carries (plant order n, number of parameters r).
constexpr int kMaxDim = kScenarioMaxDim;
// Every float read from a scenario must be finite and |value| <= kMaxMagnitude unless its field allows
// infinity (actuator.u_min/u_max); tighter ranges are checked per field.
constexpr double kMaxMagnitude = kScenarioMaxMagnitude;
constexpr double kMaxTimeout = 3600.0;  // [s] upper bound of every timeout and lease

std::string num_text(double d) {
  std::ostringstream os;
  os.precision(17);
  os << d;
  return os.str();
}

// A YAML map being decoded: remembers its path, which keys were read, and reports
// errors as "<file>:<line>: <path>: <message>".
class Reader {
 public:
  Reader(YAML::Node node, std::string path, const std::string& file)
      : node_(std::move(node)), path_(std::move(path)), file_(file) {
    if (node_ && !node_.IsNull() && !node_.IsMap()) fail("expected a mapping");
  }

  // The line (0-based) of `at`, else of this map, else of its first key with a position (maps
  // rebuilt by loop_defaults/replicate have none of their own); -1 if nothing has one.
  int line_of(const YAML::Node& at) const {
    if (at.Mark().line >= 0) return at.Mark().line;
    if (node_.Mark().line >= 0) return node_.Mark().line;
    if (node_ && node_.IsMap())
      for (const auto& kv : node_)
        if (kv.first.Mark().line >= 0) return kv.first.Mark().line;
    return -1;
  }
  // The line of a key's value, else of the key itself (values rebuilt by loop_defaults/replicate have none).
  int key_line(const std::string& key) const {
    if (child(key).Mark().line >= 0) return child(key).Mark().line;
    if (node_ && node_.IsMap())
      for (const auto& kv : node_)
        if (kv.first.IsScalar() && kv.first.Scalar() == key && kv.first.Mark().line >= 0) return kv.first.Mark().line;
    return line_of(YAML::Node());
  }
  [[noreturn]] void fail(const std::string& msg, const YAML::Node& at = YAML::Node()) const { fail_at(msg, line_of(at)); }
  [[noreturn]] void fail_at(const std::string& msg, int line) const {
    std::ostringstream os;
    os << file_;
    if (line >= 0) os << ":" << line + 1;
    os << ": " << (path_.empty() ? "<top>" : path_) << ": " << msg;
    throw ScenarioError(os.str());
  }
  [[noreturn]] void fail_key(const std::string& key, const std::string& msg) const {
    Reader(YAML::Node(), join(key), file_).fail_at(msg, key_line(key));
  }

  std::string join(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  bool has(const std::string& key) const { return node_ && node_.IsMap() && node_[key]; }
  YAML::Node child(const std::string& key) const {
    if (!has(key)) return YAML::Node();
    return node_[key];
  }
  void touch(const std::string& key) { used_.insert(key); }
  Reader sub(const std::string& key) {
    used_.insert(key);
    // `key:` with nothing after it is almost always a cut or mangled file: say so (`key: {}` means defaults).
    if (has(key) && child(key).IsNull())
      fail_key(key, "expected a mapping, got nothing (null); write '" + key + ": {}' for the defaults or remove the key");
    return Reader(child(key), join(key), file_);
  }

  template <typename T>
  T get(const std::string& key, const T& fallback) {
    used_.insert(key);
    if (!has(key)) return fallback;
    return as<T>(key, child(key));
  }
  // A float that may also be -inf/+inf (documented per field in docs/SCENARIOS.md).
  double get_unbounded(const std::string& key, double fallback) {
    used_.insert(key);
    if (!has(key)) return fallback;
    return as<double>(key, child(key), true);
  }
  template <typename T>
  T require(const std::string& key) {
    used_.insert(key);
    if (!has(key)) fail("missing required key '" + key + "'");
    return as<T>(key, child(key));
  }
  template <typename T>
  std::optional<T> optional(const std::string& key) {
    used_.insert(key);
    if (!has(key)) return std::nullopt;
    return as<T>(key, child(key));
  }

  Eigen::VectorXd vector(const std::string& key, const Eigen::VectorXd& fallback) {
    used_.insert(key);
    if (!has(key)) return fallback;
    YAML::Node n = child(key);
    if (n.IsScalar()) return Eigen::VectorXd::Constant(1, as<double>(key, n));
    if (!n.IsSequence()) fail_key(key, "expected a number or a list of numbers");
    if (n.size() > static_cast<std::size_t>(kMaxDim))
      fail_key(key, "expected at most " + std::to_string(kMaxDim) + " values (MAX_DIM of idl/ncs.idl), got " + std::to_string(n.size()));
    Eigen::VectorXd v(static_cast<Eigen::Index>(n.size()));
    for (std::size_t i = 0; i < n.size(); ++i) v(static_cast<Eigen::Index>(i)) = as<double>(key + "[" + std::to_string(i) + "]", n[i]);
    return v;
  }

  // A square matrix given as a scalar (times identity of size dim), a list (diagonal) or a list of rows.
  Eigen::MatrixXd matrix(const std::string& key, Eigen::Index dim, const Eigen::MatrixXd& fallback) {
    used_.insert(key);
    if (!has(key)) return fallback;
    YAML::Node n = child(key);
    if (n.IsScalar()) return as<double>(key, n) * Eigen::MatrixXd::Identity(dim, dim);
    if (!n.IsSequence()) fail_key(key, "expected a number, a list (diagonal) or a list of rows");
    if (n.size() > static_cast<std::size_t>(kMaxDim) || (n.size() > 0 && n[0].IsSequence() && n[0].size() > static_cast<std::size_t>(kMaxDim)))
      fail_key(key, "expected at most " + std::to_string(kMaxDim) + " rows and columns (MAX_DIM of idl/ncs.idl)");
    if (n.size() > 0 && n[0].IsSequence()) {
      Eigen::MatrixXd m(static_cast<Eigen::Index>(n.size()), static_cast<Eigen::Index>(n[0].size()));
      for (std::size_t i = 0; i < n.size(); ++i) {
        if (!n[i].IsSequence() || n[i].size() != n[0].size()) fail_key(key, "rows of unequal length");
        for (std::size_t j = 0; j < n[i].size(); ++j)
          m(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
              as<double>(key + "[" + std::to_string(i) + "][" + std::to_string(j) + "]", n[i][j]);
      }
      return m;
    }
    return vector(key, Eigen::VectorXd()).asDiagonal();
  }

  std::vector<std::string> strings(const std::string& key, const std::vector<std::string>& fallback,
                                   std::size_t max_entries = static_cast<std::size_t>(kMaxDim)) {
    used_.insert(key);
    if (!has(key)) return fallback;
    YAML::Node n = child(key);
    if (n.IsScalar()) return {as<std::string>(key, n)};
    if (!n.IsSequence()) fail_key(key, "expected a string or a list of strings");
    if (n.size() > max_entries)
      fail_key(key, "expected at most " + std::to_string(max_entries) + " entries" +
                        (max_entries == static_cast<std::size_t>(kMaxDim) ? " (MAX_DIM of idl/ncs.idl)" : "") + ", got " +
                        std::to_string(n.size()));
    std::vector<std::string> out;
    for (std::size_t i = 0; i < n.size(); ++i) out.push_back(as<std::string>(key + "[" + std::to_string(i) + "]", n[i]));
    return out;
  }

  // Rejects keys nobody read (typos) and names the accepted ones.
  void finish() const {
    if (!node_ || !node_.IsMap()) return;
    for (const auto& kv : node_) {
      const auto key = kv.first.as<std::string>();
      if (used_.count(key)) continue;
      std::string known;
      for (const auto& k : used_) known += (known.empty() ? "" : ", ") + k;
      Reader(YAML::Node(), join(key), file_).fail("unknown key (expected one of: " + known + ")", kv.first);
    }
  }

  // The one place a scalar is decoded. Floats: NaN is always refused; +-inf only with allow_inf; finite
  // values must satisfy |value| <= kMaxMagnitude. Strings must be scalars (not lists, maps or null).
  template <typename T>
  T as(const std::string& key, const YAML::Node& n, bool allow_inf = false) const {
    T out{};
    try {
      if (!n.IsScalar()) throw YAML::Exception(n.Mark(), "not a scalar");
      if constexpr (std::is_same_v<T, bool>) {
        out = n.as<bool>();
      } else if constexpr (std::is_floating_point_v<T>) {
        const auto s = n.as<std::string>();
        if (s == "inf" || s == ".inf" || s == "+inf" || s == "+.inf" || s == ".Inf" || s == ".INF" || s == "+.Inf" || s == "+.INF")
          out = std::numeric_limits<T>::infinity();
        else if (s == "-inf" || s == "-.inf" || s == "-.Inf" || s == "-.INF")
          out = -std::numeric_limits<T>::infinity();
        else
          out = n.as<T>();
      } else if constexpr (std::is_integral_v<T> && std::is_unsigned_v<T>) {
        const auto s = n.as<std::string>();
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) throw YAML::Exception(n.Mark(), "not unsigned");
        out = n.as<T>();
      } else {
        out = n.as<T>();
      }
    } catch (const YAML::Exception&) {
      std::string what = std::is_same_v<T, bool> ? "true or false"
                         : std::is_floating_point_v<T> ? "a number"
                         : std::is_integral_v<T>       ? (std::is_unsigned_v<T> ? "an integer >= 0" : "an integer")
                                                       : "a string";
      std::string got = n.IsScalar() ? "'" + n.Scalar() + "'"
                        : n.IsSequence() ? "a list"
                        : n.IsMap()      ? "a mapping"
                                         : "nothing (null)";
      Reader(YAML::Node(), join(key), file_).fail("expected " + what + ", got " + got, n);
    }
    if constexpr (std::is_floating_point_v<T>) {
      if (std::isnan(out)) Reader(YAML::Node(), join(key), file_).fail("expected a finite number, got '" + n.Scalar() + "'", n);
      if (std::isinf(out) && !allow_inf)
        Reader(YAML::Node(), join(key), file_).fail("expected a finite number, got '" + n.Scalar() + "'", n);
      if (std::isfinite(out) && !(std::fabs(out) <= kMaxMagnitude))
        Reader(YAML::Node(), join(key), file_).fail("expected |value| <= 1e9, got '" + n.Scalar() + "'", n);
    }
    return out;
  }

  const std::string& path() const { return path_; }
  const std::string& file() const { return file_; }

 private:
  YAML::Node node_;
  std::string path_;
  const std::string& file_;
  std::set<std::string> used_;
};

// Runs a validate() of a unit and re-throws its std::invalid_argument with file and path. Messages
// start with the field ("delta: ...", "phi[1]: ...", "controller.c: ..."): when that field is a key
// of this map, the error points at its line and names its full path.
template <typename F>
void checked(const Reader& r, F&& f) {
  try {
    f();
  } catch (const ScenarioError&) {
    throw;
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    const auto colon = msg.find(": ");
    if (colon != std::string::npos && colon > 0 && msg.find(' ') > colon) {
      std::string field = msg.substr(0, colon);
      const auto last_dot = r.path().rfind('.');
      const std::string section = r.path().substr(last_dot == std::string::npos ? 0 : last_dot + 1);
      if (field.rfind(section + ".", 0) == 0) field = field.substr(section.size() + 1);
      const std::string key = field.substr(0, field.find('['));
      if (!key.empty() && key.find('.') == std::string::npos && r.has(key))
        Reader(YAML::Node(), r.join(field), r.file()).fail_at(msg.substr(colon + 2), r.key_line(key));
    }
    r.fail(msg);
  }
}

QuantizerConfig decode_quantizer(Reader r) {
  QuantizerConfig q;
  const auto kind = r.get<std::string>("kind", "none");
  checked(r, [&] { q.kind = parse_quantizer_kind(kind); });
  q.delta = r.get<double>("delta", q.delta);
  q.y_min = r.get<double>("y_min", q.y_min);
  q.step = r.get<double>("step", q.step);
  q.max_level = r.get<long>("max_level", q.max_level);
  q.max_magnitude = r.get<double>("max_magnitude", q.max_magnitude);
  q.latch = r.get<bool>("latch", q.latch);
  r.finish();
  // Also for the kinds that do not use them: a negative or out-of-range value is a mistake.
  if (!(q.delta >= 0 && q.delta < 1)) r.fail_key("delta", "expected 0 <= delta < 1 (0 < delta < 1 for logarithmic/hysteresis), got " + num_text(q.delta));
  if (!(q.y_min >= 0)) r.fail_key("y_min", "expected y_min >= 0 (> 0 for logarithmic/hysteresis), got " + num_text(q.y_min));
  if (!(q.step >= 0)) r.fail_key("step", "expected step >= 0 (> 0 for uniform/uniform-hysteresis), got " + num_text(q.step));
  checked(r, [&] { validate(q); });
  return q;
}

NetworkConfig decode_network(Reader r) {
  NetworkConfig n;
  n.delay = r.get<double>("delay", n.delay);
  n.jitter = r.get<double>("jitter", n.jitter);
  const auto loss = r.get<std::string>("loss", "none");
  checked(r, [&] { n.loss = parse_loss_model(loss); });
  n.loss_probability = r.get<double>("loss_probability", n.loss_probability);
  n.p_good_to_bad = r.get<double>("p_good_to_bad", n.p_good_to_bad);
  n.p_bad_to_good = r.get<double>("p_bad_to_good", n.p_bad_to_good);
  n.loss_good = r.get<double>("loss_good", n.loss_good);
  n.loss_bad = r.get<double>("loss_bad", n.loss_bad);
  n.send_on_change = r.get<bool>("send_on_change", n.send_on_change);
  n.seed = r.get<std::uint64_t>("seed", n.seed);
  r.finish();
  checked(r, [&] { validate(n); });
  if (!(n.delay <= kMaxTimeout)) r.fail_key("delay", "expected 0 <= delay <= 3600 s, got " + num_text(n.delay));
  if (!(n.jitter <= kMaxTimeout)) r.fail_key("jitter", "expected 0 <= jitter <= 3600 s, got " + num_text(n.jitter));
  return n;
}

ChannelConfig decode_channel(Reader r) {
  ChannelConfig c;
  c.quantizer = decode_quantizer(r.sub("quantizer"));
  c.network = decode_network(r.sub("network"));
  r.finish();
  return c;
}

PlantConfig decode_plant(Reader r) {
  PlantConfig p;
  p.model = r.get<std::string>("model", p.model);
  p.order = r.get<int>("order", p.model == "qbot" ? 2 : p.order);
  if (p.order < 1 || p.order > kMaxDim)
    r.fail_key("order", "expected 1.." + std::to_string(kMaxDim) + " (MAX_DIM of idl/ncs.idl), got " + std::to_string(p.order));
  p.psi = r.get<std::string>("psi", p.psi);
  p.phi = r.strings("phi", p.phi);
  p.theta = r.vector("theta", p.theta);
  p.x0 = r.vector("x0", Eigen::VectorXd::Zero(p.order));
  p.disturbance = r.get<std::string>("disturbance", p.disturbance);
  p.damping = r.get<std::string>("damping", p.damping);
  p.integrator = r.get<std::string>("integrator", p.integrator);
  p.substeps = r.get<int>("substeps", p.substeps);
  p.abs_tol = r.get<double>("abs_tol", p.abs_tol);
  p.rel_tol = r.get<double>("rel_tol", p.rel_tol);
  r.finish();
  if (p.substeps < 1 || p.substeps > 100000) r.fail_key("substeps", "expected 1..100000, got " + std::to_string(p.substeps));
  if (!(p.abs_tol > 0 && p.abs_tol <= 1)) r.fail_key("abs_tol", "expected 0 < abs_tol <= 1, got " + num_text(p.abs_tol));
  if (!(p.rel_tol >= 0 && p.rel_tol <= 1)) r.fail_key("rel_tol", "expected 0 <= rel_tol <= 1, got " + num_text(p.rel_tol));
  checked(r, [&] {
    validate(p);
    Plant check(p);  // compiles the expressions: errors carry text and position
  });
  return p;
}

LoopConfig decode_loop(Reader r) {
  LoopConfig l;
  l.name = r.require<std::string>("name");
  if (!valid_scenario_name(l.name))
    r.fail_key("name", "expected 1-31 characters from [A-Za-z0-9_-], got '" + l.name + "'");
  l.plant_process = r.get<std::string>("plant_process", l.plant_process);
  if (l.plant_process != "plant" && l.plant_process != "bridge")
    r.fail_key("plant_process", "expected 'plant' or 'bridge', got '" + l.plant_process + "'");
  l.plant = decode_plant(r.sub("plant"));
  {
    Reader s = r.sub("sensor");
    l.sensor.noise_std = s.get<double>("noise_std", l.sensor.noise_std);
    l.sensor.seed = s.get<std::uint64_t>("seed", l.sensor.seed);
    s.finish();
    if (!(l.sensor.noise_std >= 0)) s.fail_key("noise_std", "expected noise_std >= 0, got " + num_text(l.sensor.noise_std));
  }
  l.uplink = decode_channel(r.sub("uplink"));
  l.downlink = decode_channel(r.sub("downlink"));
  {
    Reader c = r.sub("controller");
    const int n = l.plant.order;
    ControllerConfig& k = l.controller;
    k.c = c.vector("c", Eigen::VectorXd::Ones(n));
    l.controller_psi = c.optional<std::string>("psi");
    if (c.has("phi")) l.controller_phi = c.strings("phi", {});
    const ModelFunctions model = [&] {
      try {
        return controller_model(l);
      } catch (const std::exception& e) {
        c.fail(e.what());
      }
    }();
    k.gamma = c.matrix("gamma", model.r, Eigen::MatrixXd::Identity(model.r, model.r));
    k.L_theta = c.get<double>("L_theta", k.L_theta);
    k.theta_hat0 = c.vector("theta_hat0", Eigen::VectorXd::Zero(model.r));
    k.setpoint = c.get<double>("setpoint", k.setpoint);
    k.projection = c.get<bool>("projection", k.projection);
    c.finish();
    checked(c, [&] { validate(k, model); });
  }
  {
    Reader a = r.sub("actuator");
    l.actuator.u_min = a.get_unbounded("u_min", l.actuator.u_min);  // -inf: no lower limit
    l.actuator.u_max = a.get_unbounded("u_max", l.actuator.u_max);  // +inf: no upper limit
    l.actuator.timeout = a.get<double>("timeout", l.actuator.timeout);
    l.actuator.safe_input = a.get<double>("safe_input", l.actuator.safe_input);
    a.finish();
    if (l.actuator.u_min == std::numeric_limits<double>::infinity())
      a.fail_key("u_min", "expected a finite number or -.inf (no lower limit), got +inf");
    if (l.actuator.u_max == -std::numeric_limits<double>::infinity())
      a.fail_key("u_max", "expected a finite number or .inf (no upper limit), got -inf");
    if (!(l.actuator.u_min < l.actuator.u_max))
      a.fail_key(a.has("u_max") ? "u_max" : "u_min", "expected u_min < u_max, got u_min = " + num_text(l.actuator.u_min) +
                                                         ", u_max = " + num_text(l.actuator.u_max));
    if (!(l.actuator.timeout >= 0 && l.actuator.timeout <= kMaxTimeout))
      a.fail_key("timeout", "expected 0 <= timeout <= 3600 s (0: 5 periods), got " + num_text(l.actuator.timeout));
  }
  {
    Reader b = r.sub("bridge");
    BridgeConfig& c = l.bridge;
    c.device = b.get<std::string>("device", c.device);
    c.watchdog = b.get<double>("watchdog", c.watchdog);
    c.max_speed = b.get<double>("max_speed", c.max_speed);
    c.max_accel = b.get<double>("max_accel", c.max_accel);
    c.connect_timeout = b.get<double>("connect_timeout", c.connect_timeout);
    c.position_source = b.get<std::string>("position_source", c.position_source);
    b.finish();
    if (!(c.watchdog > 0 && c.watchdog < 0.6)) b.fail_key("watchdog", "expected 0 < watchdog < 0.6 s");
    if (!(c.max_speed > 0 && c.max_speed <= 0.7)) b.fail_key("max_speed", "expected 0 < max_speed <= 0.7 m/s (Kobuki limit)");
    if (!(c.max_accel > 0 && c.max_accel <= 100)) b.fail_key("max_accel", "expected 0 < max_accel <= 100 m/s^2, got " + num_text(c.max_accel));
    if (!(c.connect_timeout > 0 && c.connect_timeout <= kMaxTimeout))
      b.fail_key("connect_timeout", "expected 0 < connect_timeout <= 3600 s, got " + num_text(c.connect_timeout));
    if (c.position_source != "odometry" && c.position_source != "topic")
      b.fail_key("position_source", "expected 'odometry' or 'topic'");
  }
  r.finish();
  if (l.plant_process == "bridge" && l.plant.model != "qbot")
    r.fail("plant_process 'bridge' needs plant.model 'qbot'");
  return l;
}

// A deep copy of the maps and sequences (fresh nodes: an override of one loop never reaches another)
// that shares the original key and scalar nodes, so that errors still carry their line numbers.
// Shared scalars are only ever replaced (node[key] = YAML::Node(...)), never assigned in place.
YAML::Node copy_tree(const YAML::Node& n) {
  if (n.IsMap()) {
    YAML::Node out(YAML::NodeType::Map);
    for (const auto& kv : n) out[kv.first] = copy_tree(kv.second);
    return out;
  }
  if (n.IsSequence()) {
    YAML::Node out(YAML::NodeType::Sequence);
    for (const auto& e : n) out.push_back(copy_tree(e));
    return out;
  }
  return n;
}

// Deep-merges `defaults` under `node` (node's values win), as a fresh tree (copy_tree).
YAML::Node merged(const YAML::Node& defaults, const YAML::Node& node) {
  // Without defaults the loop is its own subtree of the document: no copy (copying a big resolved
  // file's loops one by one is quadratic in yaml-cpp's node memory; replicate still copies).
  if (!defaults || !defaults.IsMap() || !node.IsMap()) return node;
  YAML::Node out = copy_tree(defaults);
  for (const auto& kv : node) {
    const auto key = kv.first.as<std::string>();
    const YAML::Node& cout = out;
    const YAML::Node prev = cout[key];
    if (prev && prev.IsMap() && kv.second.IsMap())
      out[key] = merged(prev, kv.second);
    else if (prev)
      out[key] = copy_tree(kv.second);
    else
      out[kv.first] = copy_tree(kv.second);
  }
  return out;
}

// A seed of a loop being replicated (an unsigned integer), with the error naming its place.
std::uint64_t seed_of(const YAML::Node& n, const std::string& path, const std::string& file) {
  if (!n) return 1;
  try {
    const auto s = n.IsScalar() ? n.Scalar() : std::string();
    if (!s.empty() && s.find_first_not_of("0123456789") == std::string::npos) return n.as<std::uint64_t>();
  } catch (const YAML::Exception&) {
  }
  Reader(YAML::Node(), path, file).fail("expected an integer >= 0, got " + (n.IsScalar() ? "'" + n.Scalar() + "'" : std::string("a non-scalar")), n);
}

// loop_defaults merged into each loop; `replicate: N` expands a loop into name0..name{N-1}
// with seeds offset so the copies are independent.
YAML::Node expand_loops(const YAML::Node& root, const std::string& file) {
  YAML::Node loops = root["loops"];
  YAML::Node defaults = root["loop_defaults"];
  YAML::Node out(YAML::NodeType::Sequence);
  if (defaults && !defaults.IsMap() && !defaults.IsNull())
    Reader(YAML::Node(), "loop_defaults", file).fail("expected a mapping (keys of a loop)", defaults);
  if (!loops) return out;
  if (!loops.IsSequence()) Reader(YAML::Node(), "loops", file).fail("expected a list of loops", loops);
  for (std::size_t i = 0; i < loops.size(); ++i) {
    const std::string where = "loops[" + std::to_string(i) + "]";
    YAML::Node l = merged(defaults, loops[i]);
    if (!l.IsMap() || !l["replicate"]) {
      out.push_back(l);
      continue;
    }
    int count = 0;
    try {
      count = l["replicate"].as<int>();
    } catch (const YAML::Exception&) {
    }
    if (count < 1 || count > 1024)
      Reader(YAML::Node(), where + ".replicate", file).fail("expected an integer 1..1024", l["replicate"]);
    if (l["name"] && !l["name"].IsScalar()) Reader(YAML::Node(), where + ".name", file).fail("expected a string", l["name"]);
    const std::string base = l["name"] ? l["name"].as<std::string>() : "loop";
    const std::uint64_t sensor_seed = l["sensor"] && l["sensor"].IsMap() ? seed_of(l["sensor"]["seed"], where + ".sensor.seed", file) : 1;
    std::uint64_t net_seed[2] = {1, 1};
    const char* channels[2] = {"uplink", "downlink"};
    for (int ch = 0; ch < 2; ++ch) {
      const YAML::Node c = l[channels[ch]];
      if (c && c.IsMap() && c["network"] && c["network"].IsMap())
        net_seed[ch] = seed_of(c["network"]["seed"], where + "." + channels[ch] + ".network.seed", file);
    }
    for (int j = 0; j < count; ++j) {
      YAML::Node c = copy_tree(l);
      c.remove("replicate");
      c["name"] = YAML::Node(base + std::to_string(j));
      if (!c["sensor"] || !c["sensor"].IsMap()) c["sensor"] = YAML::Node(YAML::NodeType::Map);
      c["sensor"]["seed"] = YAML::Node(sensor_seed + static_cast<std::uint64_t>(j));
      for (int ch = 0; ch < 2; ++ch) {
        if (!c[channels[ch]] || !c[channels[ch]].IsMap()) c[channels[ch]] = YAML::Node(YAML::NodeType::Map);
        YAML::Node chan = c[channels[ch]];
        if (!chan["network"] || !chan["network"].IsMap()) chan["network"] = YAML::Node(YAML::NodeType::Map);
        chan["network"]["seed"] = YAML::Node(net_seed[ch] + 1000 * static_cast<std::uint64_t>(j));
      }
      out.push_back(c);
    }
  }
  return out;
}

// Every map of a document, recursively: keys are strings and appear once. `count` bounds the work
// (aliases can make a small file a huge tree).
void check_keys(const YAML::Node& n, const std::string& path, const std::string& file, std::size_t& count, int depth) {
  if (++count > 1000000 || depth > 64)
    Reader(YAML::Node(), path.empty() ? "<top>" : path, file).fail("document too large or too deeply nested", n);
  if (n.IsSequence()) {
    for (std::size_t i = 0; i < n.size(); ++i) check_keys(n[i], path + "[" + std::to_string(i) + "]", file, count, depth + 1);
    return;
  }
  if (!n.IsMap()) return;
  std::map<std::string, int> first_line;
  for (const auto& kv : n) {
    if (!kv.first.IsScalar())
      Reader(YAML::Node(), path.empty() ? "<top>" : path, file).fail("expected a plain key (a string), got a complex key", kv.first);
    const std::string key = kv.first.Scalar();
    const std::string where = path.empty() ? key : path + "." + key;
    const auto [it, inserted] = first_line.emplace(key, kv.first.Mark().line);
    if (!inserted)
      Reader(YAML::Node(), where, file)
          .fail(it->second >= 0 ? "duplicate key (first at line " + std::to_string(it->second + 1) + ")" : "duplicate key", kv.first);
    check_keys(kv.second, where, file, count, depth + 1);
  }
}

// YAML forbids tabs in indentation; say so with the line instead of a puzzling parser message.
void check_tabs(const std::string& text, const std::string& file) {
  std::size_t line = 1;
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t end = std::min(text.find('\n', i), text.size());
    const std::size_t first = text.find_first_not_of(" \t", i);
    if (first < end && text.find('\t', i) < first && text[first] != '\r')
      throw ScenarioError(file + ":" + std::to_string(line) + ": tab character in indentation (YAML indents with spaces only)");
    i = end + 1;
    ++line;
  }
}

// Applies one PATH=VALUE override; VALUE is parsed as YAML ("[0.5, 0]", "true", "0.1").
void apply_override(YAML::Node root, const std::string& spec, const std::string& file) {
  const auto eq = spec.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ScenarioError(file + ": override '" + spec + "': expected PATH=VALUE (e.g. loops.0.uplink.quantizer.delta=0.1)");
  const std::string path = spec.substr(0, eq);
  YAML::Node value;
  try {
    value = YAML::Load(spec.substr(eq + 1));
    std::size_t count = 0;
    check_keys(value, path, "override '" + spec + "'", count, 0);
  } catch (const YAML::Exception& e) {
    throw ScenarioError(file + ": override '" + spec + "': value is not valid YAML: " + e.msg);
  } catch (const ScenarioError& e) {
    throw ScenarioError(file + ": " + e.what());
  }
  std::vector<std::string> parts;
  std::stringstream ss(path);
  for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);

  std::function<void(YAML::Node, std::size_t, const std::string&)> walk = [&](YAML::Node node, std::size_t i, const std::string& where) {
    const std::string& key = parts[i];
    const bool last = i + 1 == parts.size();
    if (node.IsSequence()) {
      std::vector<std::size_t> idx;
      if (key == "*") {
        for (std::size_t j = 0; j < node.size(); ++j) idx.push_back(j);
      } else {
        std::size_t j = 0;
        bool numeric = !key.empty() && key.size() <= 9 && key.find_first_not_of("0123456789") == std::string::npos;
        if (numeric) j = std::stoul(key);
        if (!numeric) {  // a loop may be addressed by name
          numeric = false;
          for (std::size_t k = 0; k < node.size(); ++k)
            if (node[k].IsMap() && node[k]["name"] && node[k]["name"].as<std::string>() == key) {
              j = k;
              numeric = true;
            }
        }
        if (!numeric || j >= node.size())
          throw ScenarioError(file + ": override '" + spec + "': " + where + " has no element '" + key + "' (" +
                              std::to_string(node.size()) + " elements; use an index, a loop name or *)");
        idx.push_back(j);
      }
      for (auto j : idx) {
        if (last)
          node[j] = YAML::Clone(value);
        else
          walk(node[j], i + 1, where + "." + std::to_string(j));
      }
      return;
    }
    if (!node.IsMap() && !node.IsNull())
      throw ScenarioError(file + ": override '" + spec + "': " + where + " is a value, not a mapping");
    if (last) {
      node[key] = YAML::Clone(value);
      return;
    }
    YAML::Node next = node[key];
    if (!next) {
      node[key] = YAML::Node(YAML::NodeType::Map);
      next = node[key];
    }
    walk(next, i + 1, where.empty() ? key : where + "." + key);
  };
  walk(root, 0, "");
}

}  // namespace

bool valid_scenario_name(const std::string& n) {
  return !n.empty() && n.size() <= 31 &&
         n.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-") == std::string::npos;
}

std::string to_string(Transport t) {
  switch (t) {
    case Transport::Loopback: return "loopback";
    case Transport::Udp: return "udp";
    case Transport::DiscoveryServer: return "discovery-server";
  }
  return "?";
}
std::string to_string(ClockMode m) { return m == ClockMode::Lockstep ? "lockstep" : "realtime"; }

ModelFunctions controller_model(const LoopConfig& loop) {
  const PlantConfig& p = loop.plant;
  std::string psi = p.psi;
  std::vector<std::string> phi = p.phi;
  if (!loop.controller_psi && !loop.controller_phi && p.model == "qbot")
    return make_model_preset(p.damping == "v2" ? "qbot" : "qbot-abs", 2);
  if (p.model == "qbot") {
    psi = "0";
    phi = {p.damping == "v2" ? "-x2^2" : "-x2*abs(x2)"};
  }
  if (loop.controller_psi) psi = *loop.controller_psi;
  if (loop.controller_phi) phi = *loop.controller_phi;
  return make_model(psi, phi, p.order);
}

const LoopConfig& find_loop(const Scenario& s, const std::string& name) {
  for (const auto& l : s.loops)
    if (l.name == name) return l;
  std::string names;
  for (const auto& l : s.loops) names += (names.empty() ? "" : ", ") + l.name;
  throw ScenarioError(s.source + ": no loop named '" + name + "' (loops: " + names + ")");
}

}  // namespace ncs

namespace ncs {

namespace {
Scenario load_unchecked(const std::string& path, const std::vector<std::string>& overrides) {
  YAML::Node root;
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw ScenarioError(path + ": cannot open scenario file");
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    check_tabs(text, path);
    try {
      root = YAML::Load(text);
    } catch (const YAML::Exception& e) {
      throw ScenarioError(path + ":" + std::to_string(std::max(e.mark.line, 0) + 1) + ": YAML syntax error: " + e.msg);
    }
    std::size_t count = 0;
    check_keys(root, "", path, count, 0);
  }
  if (!root.IsMap())
    throw ScenarioError(path + ":" + std::to_string(std::max(root.Mark().line, 0) + 1) +
                        ": expected a mapping at the top (name, dds, clock, loops, ...)");
  root["loops"] = expand_loops(root, path);
  root.remove("loop_defaults");
  for (const auto& o : overrides) apply_override(root, o, path);

  Scenario s;
  s.source = path;
  Reader r(root, "", path);
  s.name = r.require<std::string>("name");
  s.description = r.get<std::string>("description", "");
  {
    Reader d = r.sub("dds");
    DdsConfig& c = s.dds;
    c.domain = d.get<int>("domain", c.domain);
    const auto t = d.get<std::string>("transport", "loopback");
    if (t == "loopback") c.transport = Transport::Loopback;
    else if (t == "udp") c.transport = Transport::Udp;
    else if (t == "discovery-server") c.transport = Transport::DiscoveryServer;
    else d.fail_key("transport", "expected loopback, udp or discovery-server, got '" + t + "'");
    c.discovery_server = d.get<std::string>("discovery_server", c.discovery_server);
    c.participant_range = d.get<int>("participant_range", c.participant_range);
    c.shared_memory = d.get<bool>("shared_memory", c.shared_memory);
    c.data_sharing = d.get<bool>("data_sharing", c.data_sharing);
    c.history_depth = d.get<int>("history_depth", c.history_depth);
    c.reader_depth = d.get<int>("reader_depth", c.reader_depth);
    c.reliable_control = d.get<bool>("reliable_control", c.reliable_control);
    c.liveliness_lease = d.get<double>("liveliness_lease", c.liveliness_lease);
    c.deadline_factor = d.get<double>("deadline_factor", c.deadline_factor);
    c.layout = d.get<std::string>("layout", c.layout);
    c.dispatch = d.get<std::string>("dispatch", c.dispatch);
    d.finish();
    if (c.domain < -1 || c.domain > 232) d.fail_key("domain", "expected 0..232 (or -1: chosen by the launcher)");
    if (c.participant_range < 2 || c.participant_range > 512) d.fail_key("participant_range", "expected 2..512");
    if (c.history_depth < 1 || c.history_depth > 10000) d.fail_key("history_depth", "expected 1..10000");
    if (c.reader_depth < 1 || c.reader_depth > c.history_depth)
      d.fail_key("reader_depth", "expected 1..history_depth (" + std::to_string(c.history_depth) + ")");
    if (!(c.liveliness_lease >= 1e-3 && c.liveliness_lease <= kMaxTimeout))
      d.fail_key("liveliness_lease", "expected 0.001 <= liveliness_lease <= 3600 s, got " + num_text(c.liveliness_lease));
    if (!(c.deadline_factor >= 1 && c.deadline_factor <= 1000))
      d.fail_key("deadline_factor", "expected 1 <= deadline_factor <= 1000, got " + num_text(c.deadline_factor));
    if (c.layout != "per-loop" && c.layout != "per-role") d.fail_key("layout", "expected per-loop or per-role");
    {
      const auto colon = c.discovery_server.rfind(':');
      const std::string port = colon == std::string::npos ? "" : c.discovery_server.substr(colon + 1);
      if (colon == std::string::npos || colon == 0 || port.empty() || port.size() > 5 ||
          port.find_first_not_of("0123456789") != std::string::npos || std::stoi(port) < 1 || std::stoi(port) > 65535)
        d.fail_key("discovery_server", "expected HOST:PORT with a port 1..65535, got '" + c.discovery_server + "'");
    }
    if (c.dispatch != "auto" && c.dispatch != "listener" && c.dispatch != "worker")
      d.fail_key("dispatch", "expected auto, listener or worker, got '" + c.dispatch + "'");
  }
  {
    Reader k = r.sub("clock");
    ClockConfig& c = s.clock;
    const auto m = k.get<std::string>("mode", "lockstep");
    if (m == "lockstep") c.mode = ClockMode::Lockstep;
    else if (m == "realtime") c.mode = ClockMode::Realtime;
    else k.fail_key("mode", "expected lockstep or realtime, got '" + m + "'");
    c.period = k.get<double>("period", c.period);
    c.duration = k.get<double>("duration", c.duration);
    c.step_timeout = k.get<double>("step_timeout", c.step_timeout);
    c.startup_timeout = k.get<double>("startup_timeout", c.startup_timeout);
    c.realtime_step = k.get<double>("realtime_step", std::min(c.realtime_step, c.period));
    c.state_rate_factor = k.get<double>("state_rate_factor", c.state_rate_factor);
    c.realtime_priority = k.get<int>("realtime_priority", c.realtime_priority);
    k.finish();
    if (!(c.period >= 1e-6 && c.period <= 10)) k.fail_key("period", "expected 1e-6 <= period <= 10 s, got " + num_text(c.period));
    if (!(c.duration > 0)) k.fail_key("duration", "expected duration > 0 s, got " + num_text(c.duration));
    if (!(c.duration / c.period <= 1e8))
      k.fail_key("duration", "expected at most 1e8 samples (duration / period), got " + num_text(c.duration / c.period));
    if (!(c.step_timeout > 0 && c.step_timeout <= kMaxTimeout))
      k.fail_key("step_timeout", "expected 0 < step_timeout <= 3600 s, got " + num_text(c.step_timeout));
    if (!(c.startup_timeout > 0 && c.startup_timeout <= kMaxTimeout))
      k.fail_key("startup_timeout", "expected 0 < startup_timeout <= 3600 s, got " + num_text(c.startup_timeout));
    if (!(c.realtime_step >= 1e-6 && c.realtime_step <= c.period))
      k.fail_key("realtime_step", "expected 1e-6 <= realtime_step <= period (" + num_text(c.period) + " s), got " + num_text(c.realtime_step));
    if (!(c.state_rate_factor >= 1 && c.state_rate_factor <= 1000))
      k.fail_key("state_rate_factor", "expected 1 <= state_rate_factor <= 1000, got " + num_text(c.state_rate_factor));
    if (c.realtime_priority < 0 || c.realtime_priority > 99) k.fail_key("realtime_priority", "expected 0 (off) or a SCHED_FIFO priority 1..99");
  }
  {
    Reader q = r.sub("recording");
    RecordingConfig& c = s.recording;
    c.enabled = q.get<bool>("enabled", c.enabled);
    c.transient = q.get<double>("transient", c.transient);
    c.lipschitz_region = q.get<double>("lipschitz_region", c.lipschitz_region);
    c.nice = q.get<int>("nice", c.nice);
    c.allow_loss = q.get<bool>("allow_loss", c.allow_loss);
    c.collect = q.get<std::string>("collect", c.collect);
    c.L_psi = q.optional<double>("L_psi");
    c.L_phi = q.optional<double>("L_phi");
    q.finish();
    if (c.transient == -1.0)
      c.transient = 0.5 * s.clock.duration;
    else if (!(c.transient >= 0))  // >= duration is allowed: `--set clock.duration=2` on a file with transient 10
      q.fail_key("transient", "expected -1 (half the duration) or a time >= 0 s, got " + num_text(c.transient));
    if (!(c.lipschitz_region > 0 && c.lipschitz_region <= 1e6))
      q.fail_key("lipschitz_region", "expected 0 < lipschitz_region <= 1e6, got " + num_text(c.lipschitz_region));
    if (c.L_psi && !(*c.L_psi >= 0)) q.fail_key("L_psi", "expected a Lipschitz constant >= 0, got " + num_text(*c.L_psi));
    if (c.L_phi && !(*c.L_phi >= 0)) q.fail_key("L_phi", "expected a Lipschitz constant >= 0, got " + num_text(*c.L_phi));
    if (c.nice < 0 || c.nice > 19) q.fail_key("nice", "expected 0..19");
    if (c.collect == "auto") c.collect = s.clock.mode == ClockMode::Lockstep ? "local" : "observer";
    if (c.collect != "local" && c.collect != "observer")
      q.fail_key("collect", "expected auto, local or observer, got '" + c.collect + "'");
    if (c.collect == "local" && s.clock.mode != ClockMode::Lockstep)
      q.fail_key("collect", "local is for lockstep runs (in real time a unit writing files would be on the control "
                            "path): use auto or observer");
  }
  {
    r.touch("loops");
    YAML::Node loops = root["loops"];
    if (!loops || loops.size() == 0) r.fail("expected at least one loop under 'loops'");
    std::set<std::string> names;
    for (std::size_t i = 0; i < loops.size(); ++i) {
      s.loops.push_back(decode_loop(Reader(loops[i], "loops[" + std::to_string(i) + "]", path)));
      if (!names.insert(s.loops.back().name).second)
        Reader(loops[i], "loops[" + std::to_string(i) + "].name", path).fail("duplicate loop name '" + s.loops.back().name + "'");
    }
  }
  {
    r.touch("variants");
    YAML::Node vs = root["variants"];
    if (vs && !vs.IsSequence()) Reader(vs, "variants", path).fail("expected a list of {name, set: [PATH=VALUE, ...]}");
    for (std::size_t i = 0; vs && i < vs.size(); ++i) {
      Reader v(vs[i], "variants[" + std::to_string(i) + "]", path);
      Variant var;
      var.name = v.require<std::string>("name");
      if (!valid_scenario_name(var.name))
        v.fail_key("name", "expected 1-31 characters from [A-Za-z0-9_-] (it names the output folder), got '" + var.name + "'");
      for (const auto& other : s.variants)
        if (other.name == var.name) v.fail_key("name", "duplicate variant name '" + var.name + "'");
      var.sets = v.strings("set", {}, 1000);
      for (std::size_t j = 0; j < var.sets.size(); ++j)
        if (var.sets[j].find('=') == std::string::npos || var.sets[j].find('=') == 0)
          v.fail_key("set", "expected PATH=VALUE entries, got '" + var.sets[j] + "' (entry " + std::to_string(j) + ")");
      v.finish();
      s.variants.push_back(var);
    }
  }
  r.finish();
  for (std::size_t i = 0; i < s.loops.size(); ++i)
    if (s.loops[i].plant_process == "bridge" && s.clock.mode != ClockMode::Realtime)
      Reader(root["clock"], "clock.mode", path)
          .fail("loop '" + s.loops[i].name + "' runs through the QBot bridge (plant_process: bridge), which needs 'realtime', got 'lockstep'");
  return s;
}
}  // namespace

Scenario load_scenario(const std::string& path, const std::vector<std::string>& overrides) {
  try {
    return load_unchecked(path, overrides);
  } catch (const YAML::Exception& e) {  // a structure the decoders did not expect (e.g. a list where a map belongs)
    throw ScenarioError(path + ":" + std::to_string(std::max(e.mark.line, 0) + 1) + ": unexpected YAML structure: " + e.msg);
  }
}

namespace {
YAML::Node vec(const Eigen::VectorXd& v) {
  YAML::Node n(YAML::NodeType::Sequence);
  for (Eigen::Index i = 0; i < v.size(); ++i) n.push_back(v(i));
  n.SetStyle(YAML::EmitterStyle::Flow);
  return n;
}
YAML::Node num(double d) {
  if (std::isinf(d)) return YAML::Node(d > 0 ? ".inf" : "-.inf");
  return YAML::Node(d);
}
YAML::Node quantizer_yaml(const QuantizerConfig& q) {
  YAML::Node n;
  n["kind"] = to_string(q.kind);
  n["delta"] = q.delta;
  n["y_min"] = q.y_min;
  n["step"] = q.step;
  n["max_level"] = q.max_level;
  n["max_magnitude"] = q.max_magnitude;
  n["latch"] = q.latch;
  return n;
}
YAML::Node channel_yaml(const ChannelConfig& c) {
  YAML::Node n;
  n["quantizer"] = quantizer_yaml(c.quantizer);
  YAML::Node w;
  const NetworkConfig& k = c.network;
  w["delay"] = k.delay;
  w["jitter"] = k.jitter;
  w["loss"] = k.loss == LossModel::None ? "none" : (k.loss == LossModel::Bernoulli ? "bernoulli" : "gilbert-elliott");
  w["loss_probability"] = k.loss_probability;
  w["p_good_to_bad"] = k.p_good_to_bad;
  w["p_bad_to_good"] = k.p_bad_to_good;
  w["loss_good"] = k.loss_good;
  w["loss_bad"] = k.loss_bad;
  w["send_on_change"] = k.send_on_change;
  w["seed"] = k.seed;
  n["network"] = w;
  return n;
}
}  // namespace

std::string to_yaml(const Scenario& s) {
  YAML::Node root;
  root["name"] = s.name;
  root["description"] = s.description;
  YAML::Node d;
  d["domain"] = s.dds.domain;
  d["transport"] = to_string(s.dds.transport);
  d["discovery_server"] = s.dds.discovery_server;
  d["participant_range"] = s.dds.participant_range;
  d["shared_memory"] = s.dds.shared_memory;
  d["data_sharing"] = s.dds.data_sharing;
  d["history_depth"] = s.dds.history_depth;
  d["reader_depth"] = s.dds.reader_depth;
  d["reliable_control"] = s.dds.reliable_control;
  d["liveliness_lease"] = s.dds.liveliness_lease;
  d["deadline_factor"] = s.dds.deadline_factor;
  d["layout"] = s.dds.layout;
  d["dispatch"] = s.dds.dispatch;
  root["dds"] = d;
  YAML::Node c;
  c["mode"] = to_string(s.clock.mode);
  c["period"] = s.clock.period;
  c["duration"] = s.clock.duration;
  c["step_timeout"] = s.clock.step_timeout;
  c["startup_timeout"] = s.clock.startup_timeout;
  c["realtime_step"] = s.clock.realtime_step;
  c["state_rate_factor"] = s.clock.state_rate_factor;
  c["realtime_priority"] = s.clock.realtime_priority;
  root["clock"] = c;
  YAML::Node rec;
  rec["enabled"] = s.recording.enabled;
  rec["transient"] = s.recording.transient;
  rec["lipschitz_region"] = s.recording.lipschitz_region;
  rec["nice"] = s.recording.nice;
  rec["allow_loss"] = s.recording.allow_loss;
  rec["collect"] = s.recording.collect;
  if (s.recording.L_psi) rec["L_psi"] = *s.recording.L_psi;
  if (s.recording.L_phi) rec["L_phi"] = *s.recording.L_phi;
  root["recording"] = rec;
  for (const auto& l : s.loops) {
    YAML::Node n;
    n["name"] = l.name;
    n["plant_process"] = l.plant_process;
    YAML::Node p;
    p["model"] = l.plant.model;
    p["order"] = l.plant.order;
    p["psi"] = l.plant.psi;
    for (const auto& f : l.plant.phi) p["phi"].push_back(f);
    p["theta"] = vec(l.plant.theta);
    p["x0"] = vec(l.plant.x0);
    p["disturbance"] = l.plant.disturbance;
    p["damping"] = l.plant.damping;
    p["integrator"] = l.plant.integrator;
    p["substeps"] = l.plant.substeps;
    p["abs_tol"] = l.plant.abs_tol;
    p["rel_tol"] = l.plant.rel_tol;
    n["plant"] = p;
    n["sensor"]["noise_std"] = l.sensor.noise_std;
    n["sensor"]["seed"] = l.sensor.seed;
    n["uplink"] = channel_yaml(l.uplink);
    n["downlink"] = channel_yaml(l.downlink);
    YAML::Node k;
    k["c"] = vec(l.controller.c);
    YAML::Node g(YAML::NodeType::Sequence);
    for (Eigen::Index i = 0; i < l.controller.gamma.rows(); ++i) g.push_back(vec(l.controller.gamma.row(i).transpose()));
    k["gamma"] = g;
    k["L_theta"] = l.controller.L_theta;
    k["theta_hat0"] = vec(l.controller.theta_hat0);
    k["setpoint"] = l.controller.setpoint;
    k["projection"] = l.controller.projection;
    if (l.controller_psi) k["psi"] = *l.controller_psi;
    if (l.controller_phi)
      for (const auto& f : *l.controller_phi) k["phi"].push_back(f);
    n["controller"] = k;
    n["actuator"]["u_min"] = num(l.actuator.u_min);
    n["actuator"]["u_max"] = num(l.actuator.u_max);
    n["actuator"]["timeout"] = l.actuator.timeout;
    n["actuator"]["safe_input"] = l.actuator.safe_input;
    n["bridge"]["device"] = l.bridge.device;
    n["bridge"]["watchdog"] = l.bridge.watchdog;
    n["bridge"]["max_speed"] = l.bridge.max_speed;
    n["bridge"]["max_accel"] = l.bridge.max_accel;
    n["bridge"]["connect_timeout"] = l.bridge.connect_timeout;
    n["bridge"]["position_source"] = l.bridge.position_source;
    root["loops"].push_back(n);
  }
  for (const auto& v : s.variants) {
    YAML::Node n;
    n["name"] = v.name;
    for (const auto& x : v.sets) n["set"].push_back(x);
    root["variants"].push_back(n);
  }
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << root;
  return std::string(out.c_str()) + "\n";
}

}  // namespace ncs
