// Scenario loading: defaults, overrides, replication, round trip, and errors that name
// the file, the line, the YAML path and what was expected.
#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/scenario.hpp"

using ncs::load_scenario;
using ncs::ScenarioError;
using ::testing::HasSubstr;

namespace {

std::string write(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / ("ncs-test-scenario-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto p = dir / name;
  std::ofstream(p) << text;
  return p.string();
}

const char* kSection5 = R"(name: s5
clock: {mode: lockstep, period: 0.01, duration: 1.0}
loops:
  - name: qbot
    plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}
    uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}}
    controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, setpoint: 1.0}
    downlink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.08}}
)";

std::string error_of(const std::string& file, const std::vector<std::string>& sets = {}) {
  try {
    load_scenario(file, sets);
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

std::string with(const std::string& from, const std::string& to) {
  std::string s = kSection5;
  const auto i = s.find(from);
  EXPECT_NE(i, std::string::npos) << from;
  return s.replace(i, from.size(), to);
}

}  // namespace

TEST(Scenario, DefaultsAndValues) {
  const auto s = load_scenario(write("ok.yaml", kSection5));
  ASSERT_EQ(s.loops.size(), 1u);
  const auto& l = s.loops[0];
  EXPECT_EQ(s.dds.transport, ncs::Transport::Loopback);
  EXPECT_EQ(s.dds.domain, -1);
  EXPECT_EQ(l.plant.order, 2);
  EXPECT_DOUBLE_EQ(l.controller.c(1), 0.9);
  EXPECT_DOUBLE_EQ(l.controller.gamma(0, 0), 0.1);
  EXPECT_EQ(l.controller.theta_hat0.size(), 1);
  EXPECT_EQ(l.uplink.quantizer.kind, ncs::QuantizerKind::Logarithmic);
  EXPECT_DOUBLE_EQ(s.recording.transient, 0.5);  // half the duration by default
}

TEST(Scenario, ErrorsNameFileLinePathAndExpectation) {
  const auto f1 = write("bad_delta.yaml", with("delta: 0.06, y_min: 0.04", "delta: 1.5, y_min: 0.04"));
  const auto e1 = error_of(f1);
  EXPECT_THAT(e1, HasSubstr("bad_delta.yaml:6"));
  EXPECT_THAT(e1, HasSubstr("loops[0].uplink.quantizer"));
  EXPECT_THAT(e1, HasSubstr("delta"));
  EXPECT_THAT(e1, HasSubstr("1.5"));

  const auto e2 = error_of(write("typo.yaml", with("setpoint: 1.0", "setpont: 1.0")));
  EXPECT_THAT(e2, HasSubstr("loops[0].controller.setpont"));
  EXPECT_THAT(e2, HasSubstr("unknown key"));
  EXPECT_THAT(e2, HasSubstr("setpoint"));  // lists the accepted keys

  const auto e3 = error_of(write("type.yaml", with("period: 0.01", "period: fast")));
  EXPECT_THAT(e3, HasSubstr("clock.period"));
  EXPECT_THAT(e3, HasSubstr("expected a number, got 'fast'"));

  const auto e4 = error_of(write("dims.yaml", with("c: [1.5, 0.9]", "c: [1.5, 0.9, 2.0]")));
  EXPECT_THAT(e4, HasSubstr("loops[0].controller"));
  EXPECT_THAT(e4, HasSubstr("3"));

  const auto e5 = error_of(write("expr.yaml", with("plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}",
                                                   "plant: {model: nth-order, order: 2, psi: 'x1 + x3', phi: ['-x2^2'], "
                                                   "theta: [0.1], x0: [0.0, 0.0]}")));
  EXPECT_THAT(e5, HasSubstr("loops[0].plant"));
  EXPECT_THAT(e5, HasSubstr("x1 + x3"));
  EXPECT_THAT(e5, HasSubstr("position"));

  const auto e6 = error_of(write("depth.yaml", with("period: 0.01", "period: 0.01, realtime_priority: 120")));
  EXPECT_THAT(e6, HasSubstr("clock.realtime_priority"));
  EXPECT_THAT(e6, HasSubstr("1..99"));

  EXPECT_THAT(error_of("/nonexistent/s.yaml"), HasSubstr("/nonexistent/s.yaml: cannot open"));
  EXPECT_THAT(error_of(write("syntax.yaml", "name: [unclosed\n")), HasSubstr("YAML syntax error"));
}

TEST(Scenario, OverridesByIndexNameAndWildcard) {
  const auto f = write("ov.yaml", kSection5);
  auto s = load_scenario(f, {"clock.period=0.001", "loops.0.controller.setpoint=0.5"});
  EXPECT_DOUBLE_EQ(s.clock.period, 0.001);
  EXPECT_DOUBLE_EQ(s.loops[0].controller.setpoint, 0.5);
  s = load_scenario(f, {"loops.qbot.plant.x0=[0.25, 0]", "loops.*.uplink.quantizer.kind=none"});
  EXPECT_DOUBLE_EQ(s.loops[0].plant.x0(0), 0.25);
  EXPECT_EQ(s.loops[0].uplink.quantizer.kind, ncs::QuantizerKind::None);
  EXPECT_THAT(error_of(f, {"loops.7.plant.x0=[0, 0]"}), HasSubstr("no element '7'"));
  EXPECT_THAT(error_of(f, {"clock.period"}), HasSubstr("expected PATH=VALUE"));
  EXPECT_THAT(error_of(f, {"clock.period=-1"}), HasSubstr("clock.period"));
}

TEST(Scenario, ReplicateAndLoopDefaults) {
  const std::string text = R"(name: multi
loop_defaults:
  plant: {model: qbot, theta: [0.1]}
  controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, setpoint: 1.0}
loops:
  - {name: a, replicate: 3}
  - {name: b, controller: {setpoint: 2.0}}
)";
  const auto s = load_scenario(write("multi.yaml", text));
  ASSERT_EQ(s.loops.size(), 4u);
  EXPECT_EQ(s.loops[0].name, "a0");
  EXPECT_EQ(s.loops[2].name, "a2");
  EXPECT_NE(s.loops[0].sensor.seed, s.loops[1].sensor.seed);  // independent copies
  EXPECT_DOUBLE_EQ(s.loops[3].controller.setpoint, 2.0);
  EXPECT_DOUBLE_EQ(s.loops[3].controller.c(0), 1.5);  // defaults merged under the loop's own values
  const auto dup = write("dup.yaml", std::string(text) + "  - {name: b}\n");
  EXPECT_THAT(error_of(dup), HasSubstr("duplicate loop name 'b'"));
}

TEST(Scenario, ResolvedCopyLoadsToTheSameScenario) {
  const auto s = load_scenario(write("rt.yaml", kSection5), {"loops.0.actuator.u_max=2.5"});
  const auto r = load_scenario(write("rt.resolved.yaml", ncs::to_yaml(s)));
  EXPECT_EQ(ncs::to_yaml(r), ncs::to_yaml(s));
  EXPECT_DOUBLE_EQ(r.loops[0].actuator.u_max, 2.5);
  EXPECT_TRUE(std::isinf(r.loops[0].actuator.u_min));
  EXPECT_EQ(r.loops[0].controller.gamma, s.loops[0].controller.gamma);
}

TEST(Scenario, BridgeLoopsNeedTheRobotModel) {
  const auto e = error_of(write("br.yaml", kSection5), {"loops.0.plant_process=bridge", "loops.0.plant.model=nth-order",
                                                         "loops.0.plant.phi=['-x2^2']", "loops.0.plant.psi=0"});
  EXPECT_THAT(e, HasSubstr("bridge"));
  EXPECT_THAT(error_of(write("wd.yaml", kSection5), {"loops.0.bridge.watchdog=0.9"}), HasSubstr("watchdog"));
}
