// DDS Security of a run (docs/SECURITY.md): which process of the scenario holds which identity,
// the topics each role publishes and subscribes (defined here once: `ncs-check` prints them and
// `tools/ncs keys` signs exactly these into each identity's permissions), and the participant
// properties that load an identity from the keystore.
#pragma once

#include <string>
#include <vector>

#include <fastdds/dds/domain/qos/DomainParticipantQos.hpp>

#include "common/scenario.hpp"

namespace ncs::dds {

// One process of a run as the keystore knows it.
struct Identity {
  std::string name;                  // "sensor.loop0", "recorder.all"
  std::string role;                  // plant, bridge, sensor, uplink, controller, downlink, actuator, recorder, medium
  std::vector<std::string> loops;    // the loops it serves
  std::vector<std::string> publish;  // topic names (docs/TOPICS.md)
  std::vector<std::string> subscribe;
};

// The identity name of a process of `role` serving `loops` ("<role>.<loop>", "<role>.all" for several);
// a process of one named instance (ncs-medium --medium NAME) is "<role>.<instance>" ("medium.bus").
std::string identity_name(const std::string& role, const std::vector<std::string>& loops,
                          const std::string& instance = {});
// The topics of `role` in one loop, as its nodes create them (docs/TOPICS.md).
void role_topics(const Scenario& s, const std::string& role, const std::string& loop, std::vector<std::string>& publish,
                 std::vector<std::string>& subscribe);
// Every process the launcher starts for the scenario (tools/ncslib/supervise.py), with its topics.
std::vector<Identity> run_identities(const Scenario& s);

// The files of an identity in the keystore (tools/ncslib/keys.py writes them).
struct IdentityFiles {
  std::string identity_ca, identity_certificate, private_key, permissions_ca, governance, permissions;
};
IdentityFiles identity_files(const SecurityConfig& c, const std::string& identity);

// Adds the security plugins' properties for `identity` to the participant QoS. Throws Error naming
// the file when one is missing or unreadable, or the identity name is empty.
void apply_security(eprosima::fastdds::dds::DomainParticipantQos& q, const SecurityConfig& c,
                    const std::string& identity);

}  // namespace ncs::dds
