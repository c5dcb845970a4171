// The scenario: one plain struct per unit of Fig. 1, composed into one run description.
// Loaded from YAML with defaults, then `--set PATH=VALUE` overrides; every error names
// the file, the YAML path, the line and what was expected.
#pragma once

#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "channel/network.hpp"
#include "channel/quantizer.hpp"
#include "controller/backstepping.hpp"
#include "plant/plant_model.hpp"

namespace ncs {

// MAX_DIM of idl/ncs.idl: upper bound of plant.order and of every vector/matrix size in a scenario.
inline constexpr int kScenarioMaxDim = 32;
// Every float of a scenario is finite with |value| <= this, unless its field documents +-inf (actuator limits).
inline constexpr double kScenarioMaxMagnitude = 1e9;

// Loop and variant names: 1-31 characters from [A-Za-z0-9_-] (they become folder and file names).
bool valid_scenario_name(const std::string& name);

// Thrown for any problem in a scenario file or override; what() is the full message.
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class Transport { Loopback, Udp, DiscoveryServer };
enum class ClockMode { Lockstep, Realtime };

struct DdsConfig {
  int domain{-1};                        // -1: the launcher chooses a free one
  Transport transport{Transport::Loopback};
  std::string discovery_server{"127.0.0.1:11811"};  // discovery-server: address:port of `fastdds discovery`
  int participant_range{64};             // loopback: initial peers per host (participant ids probed)
  bool shared_memory{true};              // loopback/udp: add the shared-memory transport
  bool data_sharing{true};               // data-sharing delivery for bounded types on one host
  int history_depth{64};                 // realtime: KEEP_LAST depth of sample writers and of the recorder's readers
  int reader_depth{1};                   // realtime: KEEP_LAST depth of the control path's readers (1: latest value)
  bool reliable_control{false};          // realtime: control path readers RELIABLE (false: BEST_EFFORT; the recorder is always reliable)
  double liveliness_lease{2.0};          // [s] automatic liveliness lease of every writer
  double deadline_factor{3.0};           // realtime: reader deadline = factor * period
  // How samples reach the nodes: "listener" (on the middleware's receive threads), "worker" (one
  // thread of the process runs every callback), "auto" (worker for a lockstep process serving
  // several loops, listener otherwise; see common/dds_participant.cpp).
  std::string dispatch{"auto"};
  std::string layout{"per-loop"};        // "per-loop": one process per role per loop; "per-role": one process per role serving all loops
};

struct ClockConfig {
  ClockMode mode{ClockMode::Lockstep};
  double period{0.01};                   // sample period T [s]
  double duration{10.0};                 // simulated (lockstep) or wall (realtime) length [s]
  double step_timeout{5.0};              // lockstep: bounded wait for a peer [s]
  double startup_timeout{20.0};          // every process: wait for its peers to match [s]
  double realtime_step{1e-3};            // realtime plant: internal integration step [s]
  double state_rate_factor{1.0};         // realtime plant: publish state this many times per period
  int realtime_priority{0};              // realtime: SCHED_FIFO priority (1..99) of the loop's processes; 0: normal scheduling
};

struct SensorConfig {
  double noise_std{0.0};                 // additive Gaussian measurement noise (per component)
  std::uint64_t seed{1};
};

struct ChannelConfig {
  QuantizerConfig quantizer;
  NetworkConfig network;
};

struct ActuatorConfig {
  double u_min{-std::numeric_limits<double>::infinity()};
  double u_max{std::numeric_limits<double>::infinity()};
  double timeout{0.0};                   // realtime: command timeout [s] (0: 5 periods)
  double safe_input{0.0};                // applied after a timeout
};

struct BridgeConfig {
  std::string device{"sim"};             // "sim": start ncs-kobuki-sim on a pty; else a tty path (/dev/kobuki)
  double watchdog{0.2};                  // [s] zero speed when no fresh input within this time
  double max_speed{0.5};                 // [m/s] |speed| limit (Kobuki max 0.7)
  double max_accel{1.0};                 // [m/s^2] speed change limit
  double connect_timeout{2.0};           // [s] refuse to run if the base does not answer
  std::string position_source{"odometry"};  // "odometry" or "topic" (external positioning system)
};

struct LoopConfig {
  std::string name;
  std::string plant_process{"plant"};    // "plant" (simulated) or "bridge" (QBot 2e hardware in the loop)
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
  double transient{-1.0};                // [s] after this, max ||z|| is compared with Theorem 1 (-1: half the duration)
  double lipschitz_region{2.0};          // half-width of the box around (x_s, 0, ...) for estimated Lipschitz constants
  int nice{10};                          // realtime: nice value of ncs-record: the loop's processes take the CPU first
  bool allow_loss{false};                // realtime: a run whose recorder lost samples still succeeds (the loss is reported)
  // Who writes the signal files: "local" (lockstep: each unit appends the rows of the samples it
  // publishes to the run's folder, so nothing on the control path waits for an observer),
  // "observer" (ncs-record subscribes to every topic; the plant waits for its acknowledgments in
  // lockstep), "auto" (local in lockstep, observer in real time). Resolved at load: never "auto".
  std::string collect{"auto"};
  std::optional<double> L_psi;           // given Lipschitz constants (else estimated on the region)
  std::optional<double> L_phi;
};

struct Variant {
  std::string name;
  std::vector<std::string> sets;         // PATH=VALUE overrides
};

struct Scenario {
  std::string name;
  std::string description;
  std::string source;                    // file it came from
  DdsConfig dds;
  ClockConfig clock;
  RecordingConfig recording;
  std::vector<LoopConfig> loops;
  std::vector<Variant> variants;
};

// True when the units write the signal files themselves (recording.collect resolved to local).
inline bool records_locally(const Scenario& s) { return s.recording.enabled && s.recording.collect == "local"; }

// Loads a scenario file, applies overrides ("loops.0.uplink.quantizer.delta=0.1",
// "loops.*.plant.x0=[0.5, 0]", "clock.period=0.001") and validates everything.
Scenario load_scenario(const std::string& path, const std::vector<std::string>& overrides = {});
// The fully resolved scenario (every default filled in) as YAML, loadable again by load_scenario.
std::string to_yaml(const Scenario& s);

std::string to_string(Transport t);
std::string to_string(ClockMode m);

// The model the controller of a loop uses (plant's functions unless overridden).
ModelFunctions controller_model(const LoopConfig& loop);
// The loop with the given name; throws ScenarioError listing the names if absent.
const LoopConfig& find_loop(const Scenario& s, const std::string& name);

}  // namespace ncs
