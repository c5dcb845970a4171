// dds.security in the scenario and the DDS layer (docs/SECURITY.md): the defaults that follow the
// run's reach, validation, the identities of a run with their topics (least privilege), and a
// participant that refuses to start on a missing credential, naming the file. No traffic: the
// participants here fail before anything is created.
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <unistd.h>

#include "tests/file_test_util.hpp"
#include "common/dds_participant.hpp"
#include "common/dds_security.hpp"
#include "common/scenario.hpp"

namespace {

#define EXPECT_CONTAINS(text, part) EXPECT_NE(std::string(text).find(part), std::string::npos) << (text)

std::string write(const std::string& name, const std::string& text) {
  return ncs::testing::write_test_file("security", name, text);
}

const char* kScenario = R"(name: sec
clock: {mode: lockstep, period: 0.01, duration: 1.0}
loops:
  - name: qbot
    plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}
    controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, setpoint: 1.0}
)";

ncs::Scenario load(const std::vector<std::string>& sets = {}) {
  return ncs::load_scenario(write("s.yaml", kScenario), sets);
}

std::string error_of(const std::vector<std::string>& sets) {
  try {
    load(sets);
  } catch (const ncs::ScenarioError& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(SecurityConfig, DefaultFollowsReach) {
  EXPECT_FALSE(*load().dds.security.enabled);  // loopback: this host only
  const auto udp = load({"dds.transport=udp"});
  EXPECT_TRUE(*udp.dds.security.enabled);
  EXPECT_EQ(udp.dds.security.default_reason, "transport udp");
  // discovery-server: on by default, which Fast DDS 2.9.1 cannot do: refused unless written false.
  const std::string ds = error_of({"dds.transport=discovery-server"});
  EXPECT_CONTAINS(ds, "dds.security.enabled");
  EXPECT_CONTAINS(ds, "cannot secure discovery through a server");
  EXPECT_CONTAINS(ds, "dds.security.enabled: false");
  EXPECT_FALSE(*load({"dds.transport=discovery-server", "dds.security.enabled=false"}).dds.security.enabled);
  EXPECT_FALSE(*load({"dds.transport=udp", "dds.security.enabled=false"}).dds.security.enabled);  // explicit
  EXPECT_TRUE(*load({"dds.security.enabled=true"}).dds.security.enabled);
  // A bridge on a real device is reachable from the robot's side; the simulated base is not.
  const std::vector<std::string> bridge{"clock.mode=realtime", "loops.0.plant_process=bridge"};
  auto real = bridge;
  real.push_back("loops.0.bridge.device=/dev/ttyUSB7");
  EXPECT_TRUE(*load(real).dds.security.enabled);
  EXPECT_FALSE(*load(bridge).dds.security.enabled);  // device: sim
}

TEST(SecurityConfig, KeystoreResolvedAndValidated) {
  const auto s = load({"dds.security.keystore=ks"});
  EXPECT_EQ(s.dds.security.keystore.front(), '/');
  EXPECT_EQ(s.dds.security.keystore.substr(s.dds.security.keystore.size() - 3), "/ks");
  EXPECT_EQ(load({"dds.security.keystore=/abs/ks"}).dds.security.keystore, "/abs/ks");
  const std::string e = error_of({"dds.security.protection=rot13"});
  EXPECT_CONTAINS(e, "s.yaml");
  EXPECT_CONTAINS(e, "dds.security.protection");
  EXPECT_CONTAINS(e, "expected encrypt, sign or none, got 'rot13'");
  EXPECT_CONTAINS(error_of({"dds.security.enabled=perhaps"}), "dds.security.enabled");
  // The resolved copy keeps the resolution (the units load it).
  const auto again = ncs::load_scenario(write("r.yaml", ncs::to_yaml(load({"dds.transport=udp"}))));
  EXPECT_TRUE(*again.dds.security.enabled);
}

TEST(SecurityLayer, IdentitiesGrantTheirRoleOnly) {
  const auto ids = ncs::dds::run_identities(load());
  std::set<std::string> names;
  for (const auto& id : ids) names.insert(id.name);
  EXPECT_EQ(names, (std::set<std::string>{"recorder.qbot", "sensor.qbot", "uplink.qbot", "controller.qbot",
                                          "downlink.qbot", "actuator.qbot", "plant.qbot"}));
  for (const auto& id : ids) {
    const std::set<std::string> pub(id.publish.begin(), id.publish.end());
    // Only the actuator may publish the plant's input, only the controller the command.
    EXPECT_EQ(pub.count("ncs/qbot/input") == 1, id.role == "actuator") << id.name;
    EXPECT_EQ(pub.count("ncs/qbot/command") == 1, id.role == "controller") << id.name;
    EXPECT_EQ(pub.count("ncs/qbot/state") == 1, id.role == "plant") << id.name;
  }
  const auto per_role = ncs::dds::run_identities(load({"dds.layout=per-role"}));
  names.clear();
  for (const auto& id : per_role) names.insert(id.name);
  EXPECT_TRUE(names.count("sensor.qbot"));  // one loop: the per-role process serves it alone
  EXPECT_EQ(ncs::dds::identity_name("sensor", {"a", "b"}), "sensor.all");
}

TEST(SecurityLayer, MissingCredentialNamesTheFile) {
  const auto s = load({"dds.security.enabled=true", "dds.security.keystore=/nonexistent-ncs-keystore"});
  try {
    ncs::dds::Participant p(s, 0, "ncs-sensor/qbot", 1, true, "sensor.qbot");
    FAIL() << "a participant started without its credentials";
  } catch (const ncs::dds::Error& e) {
    EXPECT_CONTAINS(e.what(), "/nonexistent-ncs-keystore/public/identity_ca.cert.pem");
    EXPECT_CONTAINS(e.what(), "tools/ncs keys");
  }
  try {
    ncs::dds::Participant p(s, 0, "ncs-intruder/qbot", 1, true, "");
    FAIL() << "a secured participant started without an identity";
  } catch (const ncs::dds::Error& e) {
    EXPECT_CONTAINS(e.what(), "no identity");
  }
}
