// What an external unit (loops.<loop>.<role>.external: true, docs/EXTERNAL.md) must publish and
// subscribe: topic, type and the QoS of the emulator's own endpoints it has to match, derived from
// the QoS the participant really creates (writer_qos / reader_qos), so it cannot drift.
#pragma once

#include <string>
#include <vector>

#include "common/scenario.hpp"

namespace ncs::dds {

// One endpoint a role's process creates in its loop (docs/TOPICS.md), defined here once: the
// external-unit contract below, DDS Security's permissions (common/dds_security.cpp) and
// `ncs-check` read this table. Every role also publishes and reads the loop's heartbeats.
struct RoleEndpoint {
  const char* signal;  // ncs/<loop>/<signal>
  const char* type;    // idl/ncs.idl
  bool publish;        // the role writes it (else reads it)
  bool sample;         // Sample class (else Status)
  bool required;       // an external unit must have it for the loop to run (false: statistics, the
                       // recorder's acknowledgments, the controller's telemetry)
  bool medium{false};  // only with a shared medium (network.medium): the channel's frames and their fate
};
// sensor, uplink, controller, downlink, actuator, plant, bridge, recorder, medium (ncs-medium: the
// endpoints of both channels of each loop it serves); throws Error for another.
const std::vector<RoleEndpoint>& role_endpoints(const std::string& role);
// Throws Error unless the table lets `role`'s process have a writer (writer: true) or a reader of
// `topic` ("ncs/<loop>/<signal>"; every role's "heartbeat" is everyone's): a node cannot create an
// endpoint that the external contract, DDS Security's permissions and ncs-check do not know of.
void check_role_endpoint(const std::string& role, const std::string& topic, bool writer);
// The roles that publish `signal` in a loop (from the same table): "state" -> plant, bridge.
std::vector<std::string> publishing_roles(const std::string& signal);
// The roles that subscribe to `signal` in a loop: "measurement_q" -> controller, recorder.
std::vector<std::string> subscribing_roles(const std::string& signal);

struct EndpointContract {
  std::string direction;  // "publish" or "subscribe" (what the external unit does)
  std::string topic;      // DDS topic name
  std::string type;       // DDS type name (idl/ncs.idl)
  std::string qos;        // the QoS to use, one line
  bool required{true};    // false: optional (heartbeats, channel statistics)
};

// The endpoints of `role` in `loop` (sensor, uplink, controller, downlink, actuator).
std::vector<EndpointContract> external_contract(const Scenario& s, const LoopConfig& loop, const std::string& role);

}  // namespace ncs::dds
