#include "common/scenario.hpp"

#include <filesystem>

#include <algorithm>
#include <cmath>
#include <cctype>
#include <cstdlib>
#include <unistd.h>
#include <optional>
#include <type_traits>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <set>
#include <sstream>

#include <yaml-cpp/yaml.h>

#include "common/enum_names.hpp"
#include "common/expr.hpp"
#include "common/roles.hpp"
#include "common/scenario_fields.hpp"
#include "plant/plant_model.hpp"

namespace ncs {
namespace {

// MAX_DIM of idl/ncs.idl: the longest vector a topic carries (plant order n, number of parameters r).
constexpr int kMaxDim = kScenarioMaxDim;
// Every float read from a scenario must be finite and |value| <= kMaxMagnitude unless its field allows
// infinity (actuator.u_min/u_max); tighter ranges are checked per field.
constexpr double kMaxMagnitude = kScenarioMaxMagnitude;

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
  [[noreturn]] void fail(const std::string& msg, const YAML::Node& at = YAML::Node()) const {
    fail_at(msg, line_of(at));
  }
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
      fail_key(key,
               "expected a mapping, got nothing (null); write '" + key + ": {}' for the defaults or remove the key");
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
      fail_key(key, "expected at most " + std::to_string(kMaxDim) + " values (MAX_DIM of idl/ncs.idl), got " +
                        std::to_string(n.size()));
    Eigen::VectorXd v(static_cast<Eigen::Index>(n.size()));
    for (std::size_t i = 0; i < n.size(); ++i)
      v(static_cast<Eigen::Index>(i)) = as<double>(key + "[" + std::to_string(i) + "]", n[i]);
    return v;
  }

  // A square matrix given as a scalar (times identity of size dim), a list (diagonal) or a list of rows.
  Eigen::MatrixXd matrix(const std::string& key, Eigen::Index dim, const Eigen::MatrixXd& fallback) {
    used_.insert(key);
    if (!has(key)) return fallback;
    YAML::Node n = child(key);
    if (n.IsScalar()) return as<double>(key, n) * Eigen::MatrixXd::Identity(dim, dim);
    if (!n.IsSequence()) fail_key(key, "expected a number, a list (diagonal) or a list of rows");
    if (n.size() > static_cast<std::size_t>(kMaxDim) ||
        (n.size() > 0 && n[0].IsSequence() && n[0].size() > static_cast<std::size_t>(kMaxDim)))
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
                        (max_entries == static_cast<std::size_t>(kMaxDim) ? " (MAX_DIM of idl/ncs.idl)" : "") +
                        ", got " + std::to_string(n.size()));
    std::vector<std::string> out;
    for (std::size_t i = 0; i < n.size(); ++i)
      out.push_back(as<std::string>(key + "[" + std::to_string(i) + "]", n[i]));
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
        if (s == "inf" || s == ".inf" || s == "+inf" || s == "+.inf" || s == ".Inf" || s == ".INF" || s == "+.Inf" ||
            s == "+.INF")
          out = std::numeric_limits<T>::infinity();
        else if (s == "-inf" || s == "-.inf" || s == "-.Inf" || s == "-.INF")
          out = -std::numeric_limits<T>::infinity();
        else
          out = n.as<T>();
      } else if constexpr (std::is_integral_v<T> && std::is_unsigned_v<T>) {
        const auto s = n.as<std::string>();
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos)
          throw YAML::Exception(n.Mark(), "not unsigned");
        out = n.as<T>();
      } else {
        out = n.as<T>();
      }
    } catch (const YAML::Exception&) {
      std::string what = std::is_same_v<T, bool>       ? "true or false"
                         : std::is_floating_point_v<T> ? "a number"
                         : std::is_integral_v<T>       ? (std::is_unsigned_v<T> ? "an integer >= 0" : "an integer")
                                                       : "a string";
      std::string got = n.IsScalar()     ? "'" + n.Scalar() + "'"
                        : n.IsSequence() ? "a list"
                        : n.IsMap()      ? "a mapping"
                                         : "nothing (null)";
      Reader(YAML::Node(), join(key), file_).fail("expected " + what + ", got " + got, n);
    }
    if constexpr (std::is_floating_point_v<T>) {
      if (std::isnan(out))
        Reader(YAML::Node(), join(key), file_).fail("expected a finite number, got '" + n.Scalar() + "'", n);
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

class YamlReadArchive;
template <typename T, typename = void>
struct has_serialize : std::false_type {};
template <typename T>
struct has_serialize<T, std::void_t<decltype(std::declval<T&>().Serialize(std::declval<YamlReadArchive*>()))>>
    : std::true_type {};
template <typename T, typename = void>
struct has_validate : std::false_type {};
template <typename T>
struct has_validate<T, std::void_t<decltype(validate(std::declval<const T&>()))>> : std::true_type {};
template <typename T>
struct is_optional : std::false_type {};
template <typename T>
struct is_optional<std::optional<T>> : std::true_type {};

// The reading archive: decodes the fields of one map in list order (the struct's values before
// decoding are the defaults), then, at finish(), rejects unknown keys and runs the range checks in list
// order. A field that is itself a config struct is a nested map, decoded, finished and validated
// (its validate(), if it has one) before the next field.
class YamlReadArchive {
 public:
  explicit YamlReadArchive(Reader& r) : r_(r) {}
  YamlReadArchive(const YamlReadArchive&) = delete;
  YamlReadArchive& operator=(const YamlReadArchive&) = delete;

  template <typename T>
  void Visit(const Field<T>& f) {
    *f.value = read(f);
    if (f.check_now_fn) report(f.name, f.check_now_fn(*f.value));
    if (f.check_fn)
      checks_.push_back(
          [this, name = std::string(f.name), check = f.check_fn, value = f.value] { report(name, check(*value)); });
  }
  // Unknown keys, then the range checks.
  void finish() {
    r_.finish();
    for (const auto& c : checks_) c();
  }

 private:
  void report(const std::string& name, const std::string& msg) const {
    if (!msg.empty()) r_.fail_key(name, msg);
  }
  template <typename T>
  T read(const Field<T>& f) {
    const std::string name = f.name;
    T fallback = f.fallback_fn ? f.fallback_fn() : *f.value;
    if constexpr (std::is_same_v<T, PositionConfig>) {
      // A position is also written [x, y] (numbers or expressions).
      if (r_.has(name) && r_.child(name).IsScalar() && r_.child(name).Scalar().empty()) {  // "": the default
        r_.touch(name);
        return PositionConfig{};
      }
      if (r_.has(name) && r_.child(name).IsSequence()) {
        r_.touch(name);
        const YAML::Node n = r_.child(name);
        if (n.size() != 2)
          r_.fail_key(name, "expected [x, y] or {x: ..., y: ...}, got a list of " + std::to_string(n.size()));
        // A number is checked as one (finite, |v| <= 1e9: the error names its line) and kept as its text.
        const auto coordinate = [&](std::size_t i) {
          const std::string key = name + "[" + std::to_string(i) + "]";
          double v = 0.0;
          if (n[i].IsScalar() && YAML::convert<double>::decode(n[i], v)) r_.as<double>(key, n[i]);
          return r_.as<std::string>(key, n[i]);
        };
        return PositionConfig{coordinate(0), coordinate(1)};
      }
    }
    if constexpr (has_serialize<T>::value) {
      Reader sub = r_.sub(name);
      decode_into(sub, fallback);
      return fallback;
    } else if constexpr (std::is_enum_v<T>) {
      if (!r_.has(name)) {
        r_.touch(name);
        return fallback;
      }
      const auto text = r_.get<std::string>(name, "");
      T out = fallback;
      checked(r_, [&] { out = f.parse_fn(text); });
      return out;
    } else if constexpr (std::is_same_v<T, double>) {
      return f.allow_inf ? r_.get_unbounded(name, fallback) : r_.get<double>(name, fallback);
    } else if constexpr (std::is_same_v<T, Eigen::VectorXd>) {
      return r_.vector(name, fallback);
    } else if constexpr (std::is_same_v<T, Eigen::MatrixXd>) {
      return r_.matrix(name, fallback.rows(), fallback);  // a scalar stands for itself times the default's identity
    } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
      return r_.strings(name, fallback, f.max_entries ? f.max_entries : static_cast<std::size_t>(kMaxDim));
    } else if constexpr (is_optional<T>::value) {
      if (!r_.has(name)) {
        r_.touch(name);
        return fallback;
      }
      return r_.optional<typename T::value_type>(name);
    } else {
      return r_.get<T>(name, fallback);
    }
  }

 public:
  // Decodes a config struct from its own map: fields, unknown keys, range checks, validate().
  template <typename T>
  static void decode_into(Reader& r, T& cfg) {
    YamlReadArchive a(r);
    cfg.Serialize(&a);
    a.finish();
    if constexpr (has_validate<T>::value) checked(r, [&] { validate(cfg); });
  }

 private:
  Reader& r_;
  std::vector<std::function<void()>> checks_;
};

template <typename T>
T decode(Reader r, T cfg = T()) {
  YamlReadArchive::decode_into(r, cfg);
  return cfg;
}

PlantConfig decode_plant(Reader r) {
  PlantConfig p;
  YamlReadArchive a(r);
  p.Serialize(&a);
  a.finish();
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
  l.sensor = decode<SensorConfig>(r.sub("sensor"));
  l.uplink = decode<ChannelConfig>(r.sub("uplink"));
  l.downlink = decode<ChannelConfig>(r.sub("downlink"));
  {
    // The controller's map also holds what the controller knows of psi/phi (a loop-level choice: the
    // default is the plant's own functions); its defaults depend on n and r of that model.
    Reader c = r.sub("controller");
    const int n = l.plant.order;
    l.controller_psi = c.optional<std::string>("psi");
    if (c.has("phi")) l.controller_phi = c.strings("phi", {});
    const ModelFunctions model = [&] {
      try {
        return controller_model(l);
      } catch (const std::exception& e) {
        c.fail(e.what());
      }
    }();
    ControllerConfig& k = l.controller;
    k.c = Eigen::VectorXd::Ones(n);
    k.gamma = Eigen::MatrixXd::Identity(model.r, model.r);
    k.theta_hat0 = Eigen::VectorXd::Zero(model.r);
    YamlReadArchive a(c);
    k.Serialize(&a);
    a.finish();
    checked(c, [&] { validate(k, model); });
  }
  l.actuator = decode<ActuatorConfig>(r.sub("actuator"));
  l.bridge = decode<BridgeConfig>(r.sub("bridge"));
  r.finish();
  if (l.plant_process == "bridge" && l.plant.model != "qbot") r.fail("plant_process 'bridge' needs plant.model 'qbot'");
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
  Reader(YAML::Node(), path, file)
      .fail("expected an integer >= 0, got " + (n.IsScalar() ? "'" + n.Scalar() + "'" : std::string("a non-scalar")),
            n);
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
    if (l["name"] && !l["name"].IsScalar())
      Reader(YAML::Node(), where + ".name", file).fail("expected a string", l["name"]);
    const std::string base = l["name"] ? l["name"].as<std::string>() : "loop";
    const std::uint64_t sensor_seed =
        l["sensor"] && l["sensor"].IsMap() ? seed_of(l["sensor"]["seed"], where + ".sensor.seed", file) : 1;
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
    for (std::size_t i = 0; i < n.size(); ++i)
      check_keys(n[i], path + "[" + std::to_string(i) + "]", file, count, depth + 1);
    return;
  }
  if (!n.IsMap()) return;
  std::map<std::string, int> first_line;
  for (const auto& kv : n) {
    if (!kv.first.IsScalar())
      Reader(YAML::Node(), path.empty() ? "<top>" : path, file)
          .fail("expected a plain key (a string), got a complex key", kv.first);
    const std::string key = kv.first.Scalar();
    const std::string where = path.empty() ? key : path + "." + key;
    const auto [it, inserted] = first_line.emplace(key, kv.first.Mark().line);
    if (!inserted)
      Reader(YAML::Node(), where, file)
          .fail(it->second >= 0 ? "duplicate key (first at line " + std::to_string(it->second + 1) + ")"
                                : "duplicate key",
                kv.first);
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
      throw ScenarioError(file + ":" + std::to_string(line) +
                          ": tab character in indentation (YAML indents with spaces only)");
    i = end + 1;
    ++line;
  }
}

// Applies one PATH=VALUE override; VALUE is parsed as YAML ("[0.5, 0]", "true", "0.1").
void apply_override(YAML::Node root, const std::string& spec, const std::string& file) {
  const auto eq = spec.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ScenarioError(file + ": override '" + spec +
                        "': expected PATH=VALUE (e.g. loops.0.uplink.quantizer.delta=0.1)");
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

  std::function<void(YAML::Node, std::size_t, const std::string&)> walk = [&](YAML::Node node, std::size_t i,
                                                                              const std::string& where) {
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

namespace {
constexpr std::pair<Transport, const char*> kTransportNames[] = {
    {Transport::Loopback, "loopback"}, {Transport::Udp, "udp"}, {Transport::DiscoveryServer, "discovery-server"}};
}  // namespace

std::string to_string(Transport t) { return enum_name(kTransportNames, t); }

Transport parse_transport(const std::string& t) {
  if (const auto v = enum_parse(kTransportNames, t)) return *v;
  throw std::invalid_argument("transport: expected loopback, udp or discovery-server, got '" + t + "'");
}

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

std::vector<std::string> external_roles(const LoopConfig& l) {
  const bool external[] = {l.sensor.external, l.uplink.external, l.controller.external, l.downlink.external,
                           l.actuator.external};  // in the order of kMiddleRoles
  static_assert(sizeof external / sizeof external[0] == kMiddleRoles.size());
  std::vector<std::string> out;
  for (std::size_t i = 0; i < kMiddleRoles.size(); ++i)
    if (external[i]) out.emplace_back(kMiddleRoles[i]);
  return out;
}

bool unit_external(const LoopConfig& l, const std::string& role) {
  const auto ext = external_roles(l);
  return std::find(ext.begin(), ext.end(), role) != ext.end();
}

std::int64_t delivery_lead_ns(const Scenario& s, const LoopConfig& l, bool uplink) {
  const ChannelConfig& c = uplink ? l.uplink : l.downlink;
  const bool consumer_external = uplink ? l.controller.external : l.actuator.external;
  if (s.clock.mode != ClockMode::Realtime || !s.clock.anchoring || c.external || consumer_external) return 0;
  return std::max<std::int64_t>(0, std::llround(std::min(s.clock.delivery_lead, c.network.delay) * 1e9));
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
// A bridge device that is a pseudo-terminal (ncs-kobuki-sim's link) drives no real base.
bool is_pseudo_terminal(const std::string& device) {
  char buf[4096];
  const char* real = realpath(device.c_str(), buf);
  return real && (std::string(real).rfind("/dev/pts/", 0) == 0 || std::string(real) == "/dev/ptmx");
}

// dds.security: an unset `enabled` follows the reach of the run (docs/SECURITY.md); a relative
// keystore is made absolute (processes read the resolved copy from elsewhere).
void resolve_security(Scenario& s, const YAML::Node& root, const std::string& path) {
  SecurityConfig& sec = s.dds.security;
  if (!sec.enabled) {
    if (s.dds.transport != Transport::Loopback) sec.default_reason = "transport " + to_string(s.dds.transport);
    for (const auto& l : s.loops)
      if (l.plant_process == "bridge" && l.bridge.device != "sim" && !is_pseudo_terminal(l.bridge.device) &&
          sec.default_reason.empty())
        sec.default_reason = "loop '" + l.name + "' drives the real device " + l.bridge.device;
    sec.enabled = !sec.default_reason.empty();
  }
  if (*sec.enabled && s.dds.transport == Transport::DiscoveryServer)
    Reader(root["dds"], "dds.security.enabled", path)
        .fail(std::string(sec.default_reason.empty()
                              ? ""
                              : "the discovery-server transport is reachable from the network, so "
                                "security is on by default; but ") +
              "Fast DDS 2.9.1 cannot secure discovery through a server (a secured client's endpoints are refused by "
              "the security manager, docs/SECURITY.md): use transport udp with security, or write "
              "dds.security.enabled: false to run it unprotected");
  if (!sec.keystore.empty() && sec.keystore[0] != '/') {
    const char* base = std::getenv("NCS_KEYSTORE_BASE");
    std::string dir = base && *base ? std::string(base) : std::string();
    if (dir.empty()) {
      char buf[4096];
      if (getcwd(buf, sizeof buf)) dir = buf;
    }
    if (dir.empty())
      Reader(root["dds"], "dds.security.keystore", path).fail("cannot resolve the relative keystore path");
    sec.keystore = dir + "/" + sec.keystore;
  }
}

// networks: NAME -> medium; every channel's network.medium names one of them; a tdma schedule
// names attached channels (docs/NETWORKS.md).
// The network of loop i's uplink (up) or downlink: its medium exists (`names`: the media
// defined), suits the channel (not external; ports of a switch; positions only on a wireless one).
void check_channel_network(const Scenario& s, std::size_t i, bool up, const YAML::Node& root, const std::string& path,
                           const std::string& names) {
  const ChannelConfig& ch = up ? s.loops[i].uplink : s.loops[i].downlink;
  const NetworkConfig& n = ch.network;
  if (!n.medium.empty() && ch.external)  // the medium talks to ncs-channel over its own topics
    Reader(root["loops"][i], "loops[" + std::to_string(i) + "]." + (up ? "uplink" : "downlink") + ".network", path)
        .fail_key("medium",
                  "expected no shared medium on an external channel (ncs-medium exchanges frames with "
                  "ncs-channel only; docs/NETWORKS.md), got '" +
                      n.medium + "'");
  const NamedMedium* on = n.medium.empty() ? nullptr : find_medium(s, n.medium);
  if (on && on->config.mac == MacKind::Switched) {
    const auto chans = medium_channels(s, n.medium);
    const std::string name = s.loops[i].name + (up ? ".uplink" : ".downlink");
    for (const auto& c : chans)
      if (c.name == name && c.port_from == c.port_to)
        Reader(root["loops"][i], "loops[" + std::to_string(i) + "]." + (up ? "uplink" : "downlink") + ".network", path)
            .fail_key("port_to",
                      "expected another port than port_from ('" + c.port_from + "'): a frame crosses the switch");
  }
  if (on && on->config.mac == MacKind::Wireless) {
    Reader where(root["loops"][i], "loops[" + std::to_string(i) + "]." + (up ? "uplink" : "downlink") + ".network",
                 path);
    const int order = s.loops[i].plant.order;
    for (const auto& [key, pos] : {std::pair<const char*, const PositionConfig*>{"position_from", &n.position_from},
                                   {"position_to", &n.position_to}})
      for (const auto* e : {&pos->x, &pos->y}) {
        if (e->empty()) continue;
        try {
          const Expression ex(*e, order, std::string(key) + (e == &pos->x ? ".x" : ".y"));
          // A downlink's positions are evaluated on its loop's uplink samples: the uplink must be on the medium.
          if (!up && (!ex.used_states().empty() || ex.uses_time()) && s.loops[i].uplink.network.medium != n.medium)
            where.fail_key(key, "expected a fixed position: the loop's uplink is not on medium '" + n.medium +
                                    "', whose samples a downlink's position is evaluated on, got '" + *e + "'");
        } catch (const ExpressionError& err) {
          where.fail_key(key, err.what());
        }
      }
  } else if (on && !(n.position_from.empty() && n.position_to.empty())) {
    Reader(root["loops"][i], "loops[" + std::to_string(i) + "]." + (up ? "uplink" : "downlink") + ".network", path)
        .fail_key(
            n.position_from.empty() ? "position_to" : "position_from",
            "expected no position on a " + to_string(on->config.mac) + " medium (positions are for mac: wireless)");
  }
  if (n.medium.empty() || on) return;
  Reader(root["loops"][i], "loops[" + std::to_string(i) + "]." + (up ? "uplink" : "downlink") + ".network", path)
      .fail_key("medium", "expected the name of a medium under 'networks:' (" +
                              (names.empty() ? "none defined" : names) + "), got '" + n.medium + "'");
}

// A medium's schedule names its attached channels, and each of them when the MAC needs it.
void check_medium(const Scenario& s, const NamedMedium& m, const YAML::Node& nets, const std::string& path) {
  std::vector<std::string> channels;
  for (const auto& c : medium_channels(s, m.name)) channels.push_back(c.name);
  for (const auto& e : m.config.schedule)
    if (std::find(channels.begin(), channels.end(), e) == channels.end())
      Reader(nets[m.name], "networks." + m.name, path)
          .fail_key("schedule", "expected channels attached to this medium (LOOP.uplink or LOOP.downlink: " +
                                    (channels.empty() ? std::string("none attached") : channels.front() + ", ...") +
                                    "), got '" + e + "'");
  const MacKind mac = m.config.mac;
  if (mac == MacKind::Wireless && m.config.max_be < m.config.min_be)
    Reader(nets[m.name], "networks." + m.name, path)
        .fail_key("max_be", "expected max_be >= min_be (" + std::to_string(m.config.min_be) + "), got " +
                                std::to_string(m.config.max_be));
  if ((mac == MacKind::Tdma || mac == MacKind::RoundRobin || mac == MacKind::Fdma) && !m.config.schedule.empty())
    for (const auto& c : channels)
      if (std::find(m.config.schedule.begin(), m.config.schedule.end(), c) == m.config.schedule.end())
        Reader(nets[m.name], "networks." + m.name, path)
            .fail_key("schedule", std::string("expected ") +
                                      (mac == MacKind::Tdma         ? "a slot"
                                       : mac == MacKind::RoundRobin ? "a turn of the token"
                                                                    : "a band") +
                                      " for every attached channel, '" + c + "' has none");
}

void decode_networks(Scenario& s, Reader& r, const YAML::Node& root, const std::string& path) {
  r.touch("networks");
  const YAML::Node nets = root["networks"];
  if (nets && !nets.IsNull() && !nets.IsMap())
    Reader(nets, "networks", path).fail("expected a mapping NAME: {bit_rate, overhead_bits, queue, mac, ...}");
  for (auto it = nets.begin(); nets && nets.IsMap() && it != nets.end(); ++it) {
    const std::string name = it->first.as<std::string>();
    // The medium process's heartbeat role is "medium:NAME" (31 characters on the wire).
    if (!valid_scenario_name(name) || name.size() > 24)
      Reader(it->first, "networks", path)
          .fail("expected medium names of 1-24 characters from [A-Za-z0-9_-], got '" + name + "'");
    s.networks.push_back({name, decode<MediumConfig>(Reader(it->second, "networks." + name, path))});
  }
  std::string names;
  for (const auto& m : s.networks) names += (names.empty() ? "" : ", ") + m.name;
  for (std::size_t i = 0; i < s.loops.size(); ++i)
    for (const bool up : {true, false}) check_channel_network(s, i, up, root, path, names);
  for (const auto& m : s.networks) check_medium(s, m, nets, path);
}

// The scenario file's YAML tree, its keys checked, with the overrides applied (loops expanded).
YAML::Node load_tree(const std::string& path, const std::vector<std::string>& overrides) {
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
  // `loops.L.replicate=N` sets how many copies the file's loop entry L becomes (an index or the
  // entry's name; a sweep over the number of loops): applied before the loops are expanded, every
  // other override after, to the expanded loops (name0 .. name{N-1}).
  std::vector<std::string> after;
  for (const auto& o : overrides) {
    const std::string p = o.substr(0, o.find('='));
    const auto dot = p.find('.', 6);
    if (p.rfind("loops.", 0) == 0 && dot != std::string::npos && p.substr(dot) == ".replicate")
      apply_override(root, o, path);
    else
      after.push_back(o);
  }
  root["loops"] = expand_loops(root, path);
  root.remove("loop_defaults");
  for (const auto& o : after) apply_override(root, o, path);
  return root;
}

// dds.profiles_file: relative to the scenario's folder; it must exist now.
void resolve_profiles_file(Scenario& s, Reader& r, const std::string& path) {
  if (s.dds.profiles_file.empty()) return;
  std::filesystem::path pf(s.dds.profiles_file);
  if (pf.is_relative()) pf = std::filesystem::absolute(std::filesystem::path(path).parent_path() / pf);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(pf, ec))
    r.sub("dds").fail_key("profiles_file",
                          "expected a Fast DDS XML profiles file, '" + pf.string() + "' does not exist");
  s.dds.profiles_file = pf.lexically_normal().string();
}

void decode_loops(Scenario& s, Reader& r, YAML::Node& root, const std::string& path) {
  r.touch("loops");
  YAML::Node loops = root["loops"];
  if (!loops || loops.size() == 0) r.fail("expected at least one loop under 'loops'");
  std::set<std::string> names;
  for (std::size_t i = 0; i < loops.size(); ++i) {
    s.loops.push_back(decode_loop(Reader(loops[i], "loops[" + std::to_string(i) + "]", path)));
    if (!names.insert(s.loops.back().name).second)
      Reader(loops[i], "loops[" + std::to_string(i) + "].name", path)
          .fail("duplicate loop name '" + s.loops.back().name + "'");
  }
}

void decode_variants(Scenario& s, Reader& r, YAML::Node& root, const std::string& path) {
  r.touch("variants");
  YAML::Node vs = root["variants"];
  if (vs && !vs.IsSequence()) Reader(vs, "variants", path).fail("expected a list of {name, set: [PATH=VALUE, ...]}");
  for (std::size_t i = 0; vs && i < vs.size(); ++i) {
    Reader v(vs[i], "variants[" + std::to_string(i) + "]", path);
    Variant var;
    var.name = v.require<std::string>("name");
    if (!valid_scenario_name(var.name))
      v.fail_key("name",
                 "expected 1-31 characters from [A-Za-z0-9_-] (it names the output folder), got '" + var.name + "'");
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

Scenario load_unchecked(const std::string& path, const std::vector<std::string>& overrides) {
  YAML::Node root = load_tree(path, overrides);
  Scenario s;
  s.source = path;
  Reader r(root, "", path);
  s.name = r.require<std::string>("name");
  s.description = r.get<std::string>("description", "");
  s.dds = decode<DdsConfig>(r.sub("dds"));
  resolve_profiles_file(s, r, path);
  s.clock = decode<ClockConfig>(r.sub("clock"));
  {
    Reader q = r.sub("recording");
    RecordingConfig& c = s.recording;
    c = decode<RecordingConfig>(q);
    // Cross-field: what -1 and auto mean depends on the clock.
    if (c.transient == -1.0) c.transient = 0.5 * s.clock.duration;
    // Both clock modes record locally by default: each unit queues the rows it publishes (lock-free)
    // and writes them off the control path, so no sample is lost to an observer short of CPU.
    if (c.collect == "auto") c.collect = "local";
  }
  decode_loops(s, r, root, path);
  decode_variants(s, r, root, path);
  decode_networks(s, r, root, path);
  r.finish();
  resolve_security(s, root, path);
  for (std::size_t i = 0; i < s.loops.size(); ++i)
    if (s.loops[i].plant_process == "bridge" && s.clock.mode != ClockMode::Realtime)
      Reader(root["clock"], "clock.mode", path)
          .fail("loop '" + s.loops[i].name +
                "' runs through the QBot bridge (plant_process: bridge), which needs 'realtime', got 'lockstep'");
  return s;
}
}  // namespace

const NamedMedium* find_medium(const Scenario& s, const std::string& name) {
  for (const auto& m : s.networks)
    if (m.name == name) return &m;
  return nullptr;
}

std::vector<MediumChannel> medium_channels(const Scenario& s, const std::string& medium) {
  std::vector<MediumChannel> out;
  for (std::size_t i = 0; i < s.loops.size(); ++i)
    for (const bool up : {true, false}) {
      const NetworkConfig& n = (up ? s.loops[i].uplink : s.loops[i].downlink).network;
      if (n.medium != medium) continue;
      const std::string& l = s.loops[i].name;
      const std::string plant = l + ".plant", controller = l + ".controller";
      MediumChannel c;
      c.name = l + (up ? ".uplink" : ".downlink");
      c.loop = i;
      c.uplink = up;
      c.priority = n.priority;
      c.port_from = !n.port_from.empty() ? n.port_from : up ? plant : controller;
      c.port_to = !n.port_to.empty() ? n.port_to : up ? controller : plant;
      // wireless: the positions, "0" where none is given; a downlink takes its uplink's the other
      // way round when that is on the same medium.
      PositionConfig from = n.position_from, to = n.position_to;
      const NetworkConfig& upn = s.loops[i].uplink.network;
      if (!up && upn.medium == medium) {
        if (from.empty()) from = upn.position_to;
        if (to.empty()) to = upn.position_from;
      }
      c.from_x = from.x.empty() ? "0" : from.x;
      c.from_y = from.y.empty() ? "0" : from.y;
      c.to_x = to.x.empty() ? "0" : to.x;
      c.to_y = to.y.empty() ? "0" : to.y;
      c.order = s.loops[i].plant.order;
      c.x0 = s.loops[i].plant.x0.size() == c.order ? s.loops[i].plant.x0 : Eigen::VectorXd::Zero(c.order);
      out.push_back(std::move(c));
    }
  return out;
}

std::vector<std::pair<std::string, std::string>> medium_ports(const std::vector<MediumChannel>& channels) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& c : channels) out.emplace_back(c.port_from, c.port_to);
  return out;
}

std::vector<std::string> medium_loops(const Scenario& s, const std::string& medium) {
  std::vector<std::string> out;
  for (const auto& c : medium_channels(s, medium)) {
    const std::string& name = s.loops[c.loop].name;
    if (out.empty() || out.back() != name) out.push_back(name);
  }
  return out;
}

Scenario load_scenario(const std::string& path, const std::vector<std::string>& overrides) {
  try {
    return load_unchecked(path, overrides);
  } catch (const YAML::Exception& e) {  // a structure the decoders did not expect (e.g. a list where a map belongs)
    throw ScenarioError(path + ":" + std::to_string(std::max(e.mark.line, 0) + 1) +
                        ": unexpected YAML structure: " + e.msg);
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

// The writing archive: every field in list order (an empty list of strings and an unset optional are
// left out; they read back as the same value).
class YamlWriteArchive {
 public:
  explicit YamlWriteArchive(YAML::Node node) : n_(std::move(node)) {}
  template <typename T>
  void Visit(const Field<T>& f) {
    put(f.name, *f.value, f);
  }
  template <typename T>
  static YAML::Node write(T cfg) {  // a copy: Serialize is not const
    YamlWriteArchive a{YAML::Node(YAML::NodeType::Map)};
    cfg.Serialize(&a);
    return a.n_;
  }
  const YAML::Node& node() const { return n_; }

 private:
  template <typename T, typename U>
  void put(const char* name, const U& v, const Field<T>& f) {
    if constexpr (has_serialize<U>::value) {
      n_[name] = write(v);
    } else if constexpr (std::is_enum_v<U>) {
      n_[name] = f.print_fn(v);
    } else if constexpr (std::is_same_v<U, double>) {
      n_[name] = num(v);
    } else if constexpr (std::is_same_v<U, Eigen::VectorXd>) {
      n_[name] = vec(v);
    } else if constexpr (std::is_same_v<U, Eigen::MatrixXd>) {
      YAML::Node g(YAML::NodeType::Sequence);
      for (Eigen::Index i = 0; i < v.rows(); ++i) g.push_back(vec(v.row(i).transpose()));
      n_[name] = g;
    } else if constexpr (std::is_same_v<U, std::vector<std::string>>) {
      for (const auto& s : v) n_[name].push_back(s);
    } else if constexpr (is_optional<U>::value) {
      if (v) put(name, *v, f);
    } else {
      n_[name] = v;
    }
  }

  YAML::Node n_;
};

// The doc archive: path, default (written by the writing archive) and doc line of every field.
class DocArchive {
 public:
  DocArchive(std::string prefix, std::vector<ScenarioField>& out) : prefix_(std::move(prefix)), out_(out) {}
  template <typename T>
  void Visit(const Field<T>& f) {
    const std::string path = prefix_ + f.name;
    if constexpr (has_serialize<T>::value) {
      out_.push_back({path, "", f.text});
      T copy = *f.value;
      DocArchive sub(path + ".", out_);
      copy.Serialize(&sub);
    } else {
      // The default as the writing archive writes it, in flow style.
      YamlWriteArchive w{YAML::Node(YAML::NodeType::Map)};
      w.Visit(f);
      const YAML::Node n = w.node()[f.name];
      std::string text;
      bool sized_by_plant = false;  // c, gamma, theta_hat0, x0: their defaults depend on n and r
      if constexpr (std::is_same_v<T, Eigen::VectorXd> || std::is_same_v<T, Eigen::MatrixXd>)
        sized_by_plant = f.value->size() == 0;
      if (n && !sized_by_plant) {
        YAML::Emitter e;
        e.SetDoublePrecision(17);
        e << YAML::Flow << n;
        text = e.c_str();
      }
      out_.push_back({path, text, f.text});
    }
  }
  template <typename T>
  static void list(const std::string& prefix, T cfg, std::vector<ScenarioField>& out) {
    DocArchive a(prefix, out);
    cfg.Serialize(&a);
  }

 private:
  std::string prefix_;
  std::vector<ScenarioField>& out_;
};
}  // namespace

std::vector<ScenarioField> scenario_fields() {
  std::vector<ScenarioField> out;
  DocArchive::list("dds.", DdsConfig(), out);
  DocArchive::list("clock.", ClockConfig(), out);
  DocArchive::list("recording.", RecordingConfig(), out);
  DocArchive::list("loops[].plant.", PlantConfig(), out);
  DocArchive::list("loops[].sensor.", SensorConfig(), out);
  DocArchive::list("loops[].uplink.", ChannelConfig(), out);
  DocArchive::list("loops[].controller.", ControllerConfig(), out);
  out.push_back({"loops[].controller.psi", "", "what the controller knows of psi (default: the plant's)"});
  out.push_back({"loops[].controller.phi", "", "what the controller knows of phi (default: the plant's)"});
  DocArchive::list("loops[].downlink.", ChannelConfig(), out);
  DocArchive::list("loops[].actuator.", ActuatorConfig(), out);
  DocArchive::list("loops[].bridge.", BridgeConfig(), out);
  DocArchive::list("networks.NAME.", MediumConfig(), out);
  return out;
}

std::string to_yaml(const Scenario& s) {
  YAML::Node root;
  root["name"] = s.name;
  root["description"] = s.description;
  root["dds"] = YamlWriteArchive::write(s.dds);
  root["clock"] = YamlWriteArchive::write(s.clock);
  root["recording"] = YamlWriteArchive::write(s.recording);
  for (const auto& l : s.loops) {
    YAML::Node n;
    n["name"] = l.name;
    n["plant_process"] = l.plant_process;
    n["plant"] = YamlWriteArchive::write(l.plant);
    n["sensor"] = YamlWriteArchive::write(l.sensor);
    n["uplink"] = YamlWriteArchive::write(l.uplink);
    n["downlink"] = YamlWriteArchive::write(l.downlink);
    YAML::Node k = YamlWriteArchive::write(l.controller);
    if (l.controller_psi) k["psi"] = *l.controller_psi;
    if (l.controller_phi)
      for (const auto& f : *l.controller_phi) k["phi"].push_back(f);
    n["controller"] = k;
    n["actuator"] = YamlWriteArchive::write(l.actuator);
    n["bridge"] = YamlWriteArchive::write(l.bridge);
    root["loops"].push_back(n);
  }
  for (const auto& m : s.networks) root["networks"][m.name] = YamlWriteArchive::write(m.config);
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
