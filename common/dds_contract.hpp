// What an external unit (loops.<loop>.<role>.external: true, docs/EXTERNAL.md) must publish and
// subscribe: topic, type and the QoS of the emulator's own endpoints it has to match, derived from
// the QoS the participant really creates (writer_qos / reader_qos), so it cannot drift.
#pragma once

#include <string>
#include <vector>

#include "common/scenario.hpp"

namespace ncs::dds {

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
