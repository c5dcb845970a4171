#include "common/dds_security.hpp"

#include "common/dds_contract.hpp"

#include <fstream>

#include "common/dds_participant.hpp"
#include "common/roles.hpp"
#include "common/topics.hpp"

namespace ncs::dds {

std::string identity_name(const std::string& role, const std::vector<std::string>& loops, const std::string& instance) {
  if (!instance.empty()) return role + "." + instance;
  return role + "." + (loops.size() == 1 ? loops[0] : std::string("all"));
}

void role_topics(const Scenario& s, const std::string& role, const std::string& loop, std::vector<std::string>& pub,
                 std::vector<std::string>& sub) {
  // The names on the wire (with dds.ros2_names the rt/ prefix): what the permissions must match.
  const auto t = [&](const char* signal) { return wire_topic(s, topic_name(loop, signal)); };
  // One grant per role whatever the clock mode and the recording (one keystore serves every run of
  // the scenario): the plant may read the recorder's acknowledgments (used in lockstep with
  // recording.collect: observer) and the recorder may read every signal (not read with local
  // recording). Nothing beyond docs/TOPICS.md's publisher/subscriber columns.
  // Every process publishes and reads its loop's heartbeats (common/dds_process.cpp, HeartbeatLink).
  pub.push_back(t(topic::kHeartbeat));
  sub.push_back(t(topic::kHeartbeat));
  for (const RoleEndpoint& e : role_endpoints(role)) (e.publish ? pub : sub).push_back(t(e.signal));
}

std::vector<Identity> run_identities(const Scenario& s) {
  std::vector<Identity> out;
  const auto add = [&](const std::string& role, const std::vector<std::string>& loops,
                       const std::string& instance = {}) {
    if (loops.empty()) return;
    Identity id{identity_name(role, loops, instance), role, loops, {}, {}};
    for (const auto& l : loops) role_topics(s, role, l, id.publish, id.subscribe);
    out.push_back(std::move(id));
  };
  std::vector<std::string> all, sim;
  for (const auto& l : s.loops) {
    all.push_back(l.name);
    if (l.plant_process == "plant") sim.push_back(l.name);
  }
  const std::vector<std::string> middle(kMiddleRoles.begin(), kMiddleRoles.end());
  if (s.recording.enabled) add("recorder", all);
  if (s.dds.layout == "per-role") {
    for (const auto& role : middle) add(role, all);
    add("plant", sim);
  } else {
    for (const auto& l : s.loops) {
      for (const auto& role : middle) add(role, {l.name});
      if (l.plant_process == "plant") add("plant", {l.name});
    }
  }
  for (const auto& l : s.loops)
    if (l.plant_process == "bridge") add("bridge", {l.name});
  for (const auto& m : s.networks) add("medium", medium_loops(s, m.name), m.name);  // one ncs-medium per medium in use
  return out;
}

IdentityFiles identity_files(const SecurityConfig& c, const std::string& identity) {
  const std::string k = c.keystore + "/";
  const std::string e = k + "enclaves/" + identity + "/";
  return {k + "public/identity_ca.cert.pem",
          e + "cert.pem",
          e + "key.pem",
          k + "public/permissions_ca.cert.pem",
          k + "governance/governance_" + c.protection + ".p7s",
          e + "permissions.p7s"};
}

void apply_security(eprosima::fastdds::dds::DomainParticipantQos& q, const SecurityConfig& c,
                    const std::string& identity) {
  if (identity.empty())
    throw Error("dds.security.enabled: this participant has no identity (a program outside the run?)");
  const IdentityFiles f = identity_files(c, identity);
  for (const std::string* p :
       {&f.identity_ca, &f.identity_certificate, &f.private_key, &f.permissions_ca, &f.governance, &f.permissions}) {
    std::ifstream in(*p);
    if (!in)
      throw Error("DDS Security: identity '" + identity + "': cannot read " + *p +
                  " (create the keystore with `tools/ncs keys SCENARIO --keystore " + c.keystore +
                  "`, or set dds.security.enabled: false)");
  }
  auto& props = q.properties().properties();
  const auto set = [&](const std::string& name, const std::string& value) { props.emplace_back(name, value); };
  set("dds.sec.auth.plugin", "builtin.PKI-DH");
  set("dds.sec.auth.builtin.PKI-DH.identity_ca", "file://" + f.identity_ca);
  set("dds.sec.auth.builtin.PKI-DH.identity_certificate", "file://" + f.identity_certificate);
  set("dds.sec.auth.builtin.PKI-DH.private_key", "file://" + f.private_key);
  set("dds.sec.access.plugin", "builtin.Access-Permissions");
  set("dds.sec.access.builtin.Access-Permissions.permissions_ca", "file://" + f.permissions_ca);
  set("dds.sec.access.builtin.Access-Permissions.governance", "file://" + f.governance);
  set("dds.sec.access.builtin.Access-Permissions.permissions", "file://" + f.permissions);
  set("dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC");
}

}  // namespace ncs::dds
