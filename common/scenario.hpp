// The scenario: one plain struct per unit of Fig. 1, composed into one run description.
// Loaded from YAML with defaults, then `--set PATH=VALUE` overrides; every error names
// the file, the YAML path, the line and what was expected.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>

#include "actuator/actuator_config.hpp"
#include "bridge/bridge_config.hpp"
#include "channel/channel_config.hpp"
#include "channel/medium_config.hpp"
#include "common/clock_config.hpp"
#include "common/config_archive.hpp"
#include "common/expr.hpp"
#include "common/security_config.hpp"
#include "controller/controller_config.hpp"
#include "plant/plant_config.hpp"
#include "sensor/sensor_config.hpp"

namespace ncs {

// Loop and variant names: 1-31 characters from [A-Za-z0-9_-] (they become folder and file names).
bool valid_scenario_name(const std::string& name);

// Thrown for any problem in a scenario file or override; what() is the full message.
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class Transport { Loopback, Udp, DiscoveryServer };

std::string to_string(Transport t);
// "loopback", "udp", "discovery-server"; throws std::invalid_argument naming the field.
Transport parse_transport(const std::string& s);

struct DdsConfig {
  int domain{-1};  // -1: the launcher chooses a free one
  Transport transport{Transport::Loopback};
  std::string discovery_server{"127.0.0.1:11811"};  // discovery-server: address:port of `fastdds discovery`
  int participant_range{64};                        // loopback: initial peers per host (participant ids probed)
  bool shared_memory{true};                         // loopback/udp: add the shared-memory transport
  bool data_sharing{true};                          // data-sharing delivery for bounded types on one host
  int history_depth{64};  // realtime: KEEP_LAST depth of sample writers and of the recorder's readers
  int reader_depth{1};    // realtime: KEEP_LAST depth of the control path's readers (1: latest value)
  bool reliable_control{
      false};  // realtime: control path readers RELIABLE (false: BEST_EFFORT; the recorder is always reliable)
  double liveliness_lease{2.0};  // [s] automatic liveliness lease of every writer
  double deadline_factor{3.0};   // realtime: reader deadline = factor * period
  // How samples reach the nodes: "listener" (on the middleware's receive threads), "worker" (one
  // thread of the process runs every callback), "waitset" (one thread of the process waits on a
  // DDS WaitSet of every reader and takes), "auto" (worker for a lockstep process serving several
  // loops, listener otherwise; see common/dds_participant.cpp).
  std::string dispatch{"auto"};
  // Lockstep control-path readers: "best-effort" (a strictly sequential loop cannot overrun a
  // history: a sample lost would stop the loop at step_timeout, never pass silently), "reliable",
  // or "auto": best-effort on the loopback transport, reliable across hosts (udp, discovery-server).
  // Writers stay reliable either way (the recorder and external readers may ask for reliability).
  std::string lockstep_control{"auto"};
  // History memory of every sample endpoint: "preallocated-realloc" (default), "preallocated",
  // "dynamic" or "dynamic-reusable" (the dynamic ones rule data-sharing out).
  std::string history_memory{"preallocated-realloc"};
  std::string publish_mode{
      "sync"};  // "sync": write() delivers in the caller's thread; "async": a publisher thread does
  std::string layout{
      "per-loop"};  // "per-loop": one process per role per loop; "per-role": one process per role serving all loops
  std::string profiles_file;  // a Fast DDS XML profiles file: its default participant profile replaces dds.transport
  bool ros2_names{false};     // ROS 2 conventions: topics "rt/ncs/<loop>/<signal>", types "ncs::msg::dds_::<T>_"
  SecurityConfig security;    // DDS Security (common/security_config.hpp, docs/SECURITY.md)

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(domain).doc("DDS domain 0..232 (-1: the launcher chooses a free one)").check([](const int& v) {
      return expect(v >= -1 && v <= 232, "expected 0..232 (or -1: chosen by the launcher)");
    }));
    a->Visit(
        NCS_NVP(transport).doc("loopback, udp or discovery-server").text_as(parse_transport, [](const Transport& t) {
          return to_string(t);
        }));
    a->Visit(NCS_NVP(discovery_server)
                 .doc("discovery-server: HOST:PORT of `fastdds discovery`")
                 .check([](const std::string& v) {
                   const auto colon = v.rfind(':');
                   const std::string port = colon == std::string::npos ? "" : v.substr(colon + 1);
                   const bool ok = colon != std::string::npos && colon != 0 && !port.empty() && port.size() <= 5 &&
                                   port.find_first_not_of("0123456789") == std::string::npos && std::stoi(port) >= 1 &&
                                   std::stoi(port) <= 65535;
                   return expect(ok, "expected HOST:PORT with a port 1..65535, got '" + v + "'");
                 }));
    a->Visit(NCS_NVP(participant_range)
                 .doc("loopback: initial peers per host (participant ids probed)")
                 .check([](const int& v) { return expect(v >= 2 && v <= 512, "expected 2..512"); }));
    a->Visit(NCS_NVP(shared_memory).doc("loopback/udp: add the shared-memory transport"));
    a->Visit(NCS_NVP(data_sharing).doc("data-sharing delivery for bounded types on one host"));
    a->Visit(NCS_NVP(history_depth)
                 .doc("realtime: KEEP_LAST depth of sample writers and of the recorder's readers")
                 .check([](const int& v) { return expect(v >= 1 && v <= 10000, "expected 1..10000"); }));
    a->Visit(NCS_NVP(reader_depth)
                 .doc("realtime: KEEP_LAST depth of the control path's readers")
                 .check([this](const int& v) {
                   return expect(v >= 1 && v <= history_depth,
                                 "expected 1..history_depth (" + std::to_string(history_depth) + ")");
                 }));
    a->Visit(NCS_NVP(reliable_control).doc("realtime: control path readers RELIABLE (false: BEST_EFFORT)"));
    a->Visit(NCS_NVP(liveliness_lease).doc("[s] automatic liveliness lease of every writer").check([](const double& v) {
      return expect(v >= 1e-3 && v <= kConfigMaxTimeout,
                    "expected 0.001 <= liveliness_lease <= 3600 s, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(deadline_factor).doc("realtime: reader deadline = factor * period").check([](const double& v) {
      return expect(v >= 1 && v <= 1000, "expected 1 <= deadline_factor <= 1000, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(layout)
                 .doc("per-loop or per-role (one process per role serving all loops)")
                 .check([](const std::string& v) {
                   return expect(v == "per-loop" || v == "per-role", "expected per-loop or per-role");
                 }));
    a->Visit(NCS_NVP(profiles_file)
                 .doc("Fast DDS XML profiles file (\"\": none); its default participant profile sets the transport "
                      "instead of dds.transport")
                 .check([](const std::string& v) {
                   return expect(v.empty() || v.find('\n') == std::string::npos, "expected a file path");
                 }));
    a->Visit(NCS_NVP(ros2_names).doc("ROS 2 names: topics rt/ncs/<loop>/<signal>, types ncs::msg::dds_::<Type>_"));
    a->Visit(NCS_NVP(dispatch)
                 .doc("auto, listener, worker or waitset: which thread runs the sample callbacks")
                 .check([](const std::string& v) {
                   return expect(v == "auto" || v == "listener" || v == "worker" || v == "waitset",
                                 "expected auto, listener, worker or waitset, got '" + v + "'");
                 }));
    a->Visit(NCS_NVP(lockstep_control)
                 .doc("lockstep control-path readers: auto (best-effort on loopback, reliable across hosts), "
                      "best-effort or reliable")
                 .check([](const std::string& v) {
                   return expect(v == "auto" || v == "best-effort" || v == "reliable",
                                 "expected auto, best-effort or reliable, got '" + v + "'");
                 }));
    a->Visit(
        NCS_NVP(history_memory)
            .doc("history memory of sample endpoints: preallocated-realloc, preallocated, dynamic or dynamic-reusable")
            .check([](const std::string& v) {
              return expect(
                  v == "preallocated-realloc" || v == "preallocated" || v == "dynamic" || v == "dynamic-reusable",
                  "expected preallocated-realloc, preallocated, dynamic or dynamic-reusable, got '" + v + "'");
            }));
    a->Visit(NCS_NVP(publish_mode)
                 .doc("sync (write delivers in the caller's thread) or async (a publisher thread)")
                 .check([](const std::string& v) {
                   return expect(v == "sync" || v == "async", "expected sync or async, got '" + v + "'");
                 }));
    a->Visit(NCS_NVP(security).doc("DDS Security: authentication, access control, encryption (docs/SECURITY.md)"));
  }
};

struct LoopConfig {
  std::string name;
  std::string plant_process{"plant"};  // "plant" (simulated) or "bridge" (QBot 2e hardware in the loop)
  PlantConfig plant;
  // What the controller knows of psi/phi: by default the plant's own functions.
  std::optional<std::string> controller_psi;
  std::optional<std::vector<std::string>> controller_phi;
  SensorConfig sensor;
  ChannelConfig uplink;
  ControllerConfig controller;
  ChannelConfig downlink;
  ActuatorConfig actuator;
  BridgeConfig bridge;
};

struct RecordingConfig {
  bool enabled{true};
  double transient{-1.0};        // [s] after this, max ||z|| is compared with Theorem 1 (-1: half the duration)
  double lipschitz_region{2.0};  // half-width of the box around (x_s, 0, ...) for estimated Lipschitz constants
  int nice{10};                  // realtime: nice value of ncs-record: the loop's processes take the CPU first
  bool allow_loss{false};        // realtime: a run whose recorder lost samples still succeeds (the loss is reported)
  // Who writes the signal files: "local" (lockstep: each unit appends the rows of the samples it
  // publishes to the run's folder, so nothing on the control path waits for an observer),
  // "observer" (ncs-record subscribes to every topic; the plant waits for its acknowledgments in
  // lockstep), "auto" (local in lockstep, observer in real time). Resolved at load: never "auto".
  std::string collect{"auto"};
  // What the signal rows are written as: "csv" (<out>/<loop>/<signal>.csv), "mcap" (<out>/run.mcap,
  // the samples' CDR bytes, docs/RECORDING.md) or "both".
  std::string format{"both"};
  std::optional<double> L_psi;  // given Lipschitz constants (else estimated on the region)
  std::optional<double> L_phi;

  // transient -1 and collect auto are resolved by load_scenario (they depend on the clock).
  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(enabled).doc("record the signals and write the summary"));
    // >= duration is allowed: `--set clock.duration=2` on a file with transient 10.
    a->Visit(NCS_NVP(transient)
                 .doc("[s] after this, max ||z|| is compared with Theorem 1 (-1: half the duration)")
                 .check([](const double& v) {
                   return expect(v == -1.0 || v >= 0,
                                 "expected -1 (half the duration) or a time >= 0 s, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(lipschitz_region)
                 .doc("half-width of the box around (x_s, 0, ...) for estimated Lipschitz constants")
                 .check([](const double& v) {
                   return expect(v > 0 && v <= 1e6, "expected 0 < lipschitz_region <= 1e6, got " + config_number(v));
                 }));
    a->Visit(NCS_NVP(nice).doc("realtime: nice value 0..19 of ncs-record").check([](const int& v) {
      return expect(v >= 0 && v <= 19, "expected 0..19");
    }));
    a->Visit(NCS_NVP(allow_loss).doc("realtime: a run whose recorder lost samples still succeeds"));
    a->Visit(NCS_NVP(collect)
                 .doc("auto (= local), local (the units write the rows of what they publish, off the control path) or "
                      "observer (ncs-record subscribes to every signal)")
                 .check([](const std::string& v) {
                   return expect(v == "auto" || v == "local" || v == "observer",
                                 "expected auto, local or observer, got '" + v + "'");
                 }));
    a->Visit(NCS_NVP(format)
                 .doc("csv (<out>/<loop>/<signal>.csv), mcap (<out>/run.mcap, docs/RECORDING.md) or both")
                 .check([](const std::string& v) {
                   return expect(v == "csv" || v == "mcap" || v == "both",
                                 "expected csv, mcap or both, got '" + v + "'");
                 }));
    a->Visit(NCS_NVP(L_psi)
                 .doc("given Lipschitz constant of psi (else estimated on the region)")
                 .check([](const std::optional<double>& v) {
                   return expect(!v || *v >= 0,
                                 "expected a Lipschitz constant >= 0, got " + config_number(v.value_or(0)));
                 }));
    a->Visit(NCS_NVP(L_phi)
                 .doc("given Lipschitz constant of phi (else estimated on the region)")
                 .check([](const std::optional<double>& v) {
                   return expect(!v || *v >= 0,
                                 "expected a Lipschitz constant >= 0, got " + config_number(v.value_or(0)));
                 }));
  }
};

struct Variant {
  std::string name;
  std::vector<std::string> sets;  // PATH=VALUE overrides
};

struct NamedMedium {
  std::string name;
  MediumConfig config;
};

struct Scenario {
  std::string name;
  std::string description;
  std::string source;  // file it came from
  DdsConfig dds;
  ClockConfig clock;
  RecordingConfig recording;
  std::vector<LoopConfig> loops;
  std::vector<Variant> variants;
  std::vector<NamedMedium> networks;  // shared media (docs/NETWORKS.md), in file order
};

// The (from, to) ports of every channel on the medium, by index (Medium's ports argument).
std::vector<std::pair<std::string, std::string>> medium_ports(const std::vector<MediumChannel>& channels);
std::vector<MediumChannel> medium_channels(const Scenario& s, const std::string& medium);
const NamedMedium* find_medium(const Scenario& s, const std::string& name);  // nullptr if absent
// The loops with a channel on the medium, in loop order (the loops its ncs-medium serves).
std::vector<std::string> medium_loops(const Scenario& s, const std::string& medium);

// True when the units write the signal files themselves (recording.collect resolved to local).
inline bool records_locally(const Scenario& s) { return s.recording.enabled && s.recording.collect == "local"; }
// recording.format: which files the signal rows go to.
inline bool records_csv(const Scenario& s) { return s.recording.format != "mcap"; }
inline bool records_mcap(const Scenario& s) { return s.recording.enabled && s.recording.format != "csv"; }

// Loads a scenario file, applies overrides ("loops.0.uplink.quantizer.delta=0.1",
// "loops.*.plant.x0=[0.5, 0]", "clock.period=0.001") and validates everything.
Scenario load_scenario(const std::string& path, const std::vector<std::string>& overrides = {});
// The fully resolved scenario (every default filled in) as YAML, loadable again by load_scenario.
std::string to_yaml(const Scenario& s);

// The model the controller of a loop uses (plant's functions unless overridden).
ModelFunctions controller_model(const LoopConfig& loop);
// The roles of a loop served by the user's own programs (loops.<loop>.<role>.external: true,
// docs/EXTERNAL.md), in chain order: the launcher starts no process for them.
std::vector<std::string> external_roles(const LoopConfig& loop);
bool unit_external(const LoopConfig& loop, const std::string& role);
// Real time: how much before a sample's intended delivery the loop's uplink (downlink) publishes
// it, its consumer the controller (actuator) holding it until then [ns]: clock.delivery_lead, at
// most the channel's network.delay. 0 in lockstep, without anchoring, and when the channel or its
// consumer is an external unit (which would not hold it).
std::int64_t delivery_lead_ns(const Scenario& s, const LoopConfig& loop, bool uplink);
// The loop with the given name; throws ScenarioError listing the names if absent.
const LoopConfig& find_loop(const Scenario& s, const std::string& name);

}  // namespace ncs
