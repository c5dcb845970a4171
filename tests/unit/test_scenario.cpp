// Scenario loading: defaults, overrides, replication, round trip, and errors that name
// the file, the line, the YAML path and what was expected.
#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <set>

#include <yaml-cpp/yaml.h>

#include "tests/file_test_util.hpp"
#include "common/scenario.hpp"
#include "common/scenario_fields.hpp"

using ncs::load_scenario;
using ncs::ScenarioError;
using ::testing::HasSubstr;

namespace {

std::string write(const std::string& name, const std::string& text) {
  return ncs::testing::write_test_file("scenario", name, text);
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

// The message names every one of these.
void expect_contains(const std::string& message, std::initializer_list<const char*> parts) {
  for (const char* part : parts) EXPECT_THAT(message, HasSubstr(part));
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
  expect_contains(e1, {"bad_delta.yaml:6", "loops[0].uplink.quantizer", "delta", "1.5"});

  const auto e2 = error_of(write("typo.yaml", with("setpoint: 1.0", "setpont: 1.0")));
  expect_contains(e2, {"loops[0].controller.setpont", "unknown key", "setpoint"});  // lists the accepted keys

  const auto e3 = error_of(write("type.yaml", with("period: 0.01", "period: fast")));
  EXPECT_THAT(e3, HasSubstr("clock.period"));
  EXPECT_THAT(e3, HasSubstr("expected a number, got 'fast'"));

  const auto e4 = error_of(write("dims.yaml", with("c: [1.5, 0.9]", "c: [1.5, 0.9, 2.0]")));
  EXPECT_THAT(e4, HasSubstr("loops[0].controller"));
  EXPECT_THAT(e4, HasSubstr("3"));

  const auto e5 =
      error_of(write("expr.yaml", with("plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}",
                                       "plant: {model: nth-order, order: 2, psi: 'x1 + x3', phi: ['-x2^2'], "
                                       "theta: [0.1], x0: [0.0, 0.0]}")));
  expect_contains(e5, {"loops[0].plant", "x1 + x3", "position"});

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

// clock.delivery_lead by default: 1 ms, at most half the period (the channels then publish
// between the grid's instants, where the plant, the controller and the actuator wake); a value
// given is kept, and so is the tolerance's own default (a tenth of the period).
TEST(Scenario, DefaultsThatFollowThePeriod) {
  const auto f = write("lead.yaml", kSection5);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"clock.period=0.01"}).clock.delivery_lead, 0.001);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"clock.period=0.001"}).clock.delivery_lead, 0.0005);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"clock.period=0.001"}).clock.timing_tolerance, 0.0001);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"clock.period=0.001", "clock.delivery_lead=0.0009"}).clock.delivery_lead, 0.0009);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"clock.delivery_lead=0"}).clock.delivery_lead, 0.0);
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

// --- Validation holes: non-finite numbers, ranges, duplicate keys, tabs, truncation, names. ---

TEST(ScenarioValidation, NonFiniteNumbersAreRefusedPerFieldKind) {
  struct Case {
    std::string set, field;
  };
  const std::vector<Case> cases = {
      {"recording.transient=.nan", "recording.transient"},  // scalar float
      {"recording.lipschitz_region=.inf", "recording.lipschitz_region"},
      {"recording.L_psi=-.inf", "recording.L_psi"},  // optional float
      {"loops.0.actuator.safe_input=.nan", "loops[0].actuator.safe_input"},
      {"loops.0.actuator.timeout=.inf", "loops[0].actuator.timeout"},
      {"loops.0.actuator.u_max=.nan", "loops[0].actuator.u_max"},                // may be +inf, never NaN
      {"loops.0.plant.x0=[0, .nan]", "loops[0].plant.x0[1]"},                    // vector entry
      {"loops.0.controller.gamma=[[.inf]]", "loops[0].controller.gamma[0][0]"},  // matrix entry
      {"loops.0.controller.gamma=.nan", "loops[0].controller.gamma"},            // matrix as scalar
      {"loops.0.uplink.network.delay=.inf", "loops[0].uplink.network.delay"},
      {"loops.0.uplink.quantizer.max_magnitude=.inf", "loops[0].uplink.quantizer.max_magnitude"},
      {"clock.period=.nan", "clock.period"},
      {"clock.step_timeout=.inf", "clock.step_timeout"},
      {"dds.liveliness_lease=.inf", "dds.liveliness_lease"},
      {"loops.0.sensor.noise_std=.nan", "loops[0].sensor.noise_std"},
      {"loops.0.controller.setpoint=1e300", "loops[0].controller.setpoint"},  // beyond |x| <= 1e9
  };
  const auto f = write("nonfinite.yaml", kSection5);
  for (const auto& c : cases) {
    const auto e = error_of(f, {c.set});
    EXPECT_THAT(e, HasSubstr(c.field + ":")) << c.set;
    EXPECT_THAT(e, HasSubstr("nonfinite.yaml")) << c.set;
  }
  // In the file, the error also names the line.
  const auto e = error_of(write("nan_line.yaml", with("setpoint: 1.0", "setpoint: .nan")));
  EXPECT_THAT(e, HasSubstr("nan_line.yaml:7: loops[0].controller.setpoint: expected a finite number"));
  // The documented exception: actuator limits may be infinite.
  const auto s = load_scenario(f, {"loops.0.actuator.u_min=-.inf", "loops.0.actuator.u_max=.inf"});
  EXPECT_TRUE(std::isinf(s.loops[0].actuator.u_max));
  EXPECT_THAT(error_of(f, {"loops.0.actuator.u_min=.inf"}), HasSubstr("loops[0].actuator.u_min"));
}

TEST(ScenarioValidation, RangesWithUpperBounds) {
  const auto f = write("ranges.yaml", kSection5);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"clock.realtime_step=1e-7", "clock.realtime_step"},
      {"clock.realtime_step=0.02", "clock.realtime_step"},  // > period
      {"clock.state_rate_factor=0.5", "clock.state_rate_factor"},
      {"clock.state_rate_factor=2000", "clock.state_rate_factor"},
      {"clock.duration=0", "clock.duration"},
      {"clock.duration=2e6", "clock.duration"},  // 2e8 samples
      {"clock.step_timeout=0", "clock.step_timeout"},
      {"clock.startup_timeout=7200", "clock.startup_timeout"},
      {"recording.transient=2e9", "recording.transient"},   // beyond |x| <= 1e9
      {"recording.transient=-0.5", "recording.transient"},  // only -1 means "default"
      {"loops.0.actuator.timeout=-1", "loops[0].actuator.timeout"},
      {"loops.0.bridge.connect_timeout=0", "loops[0].bridge.connect_timeout"},
      {"loops.0.plant.substeps=200000", "loops[0].plant.substeps"},
      {"loops.0.sensor.noise_std=-0.1", "loops[0].sensor.noise_std"},
      {"loops.0.sensor.seed=-1", "loops[0].sensor.seed"},
      {"loops.0.uplink.network.loss_probability=1.5", "loops[0].uplink.network.loss_probability"},
      {"loops.0.uplink.network.jitter=-1", "loops[0].uplink.network.jitter"},
      {"loops.0.uplink.quantizer.delta=1.0", "loops[0].uplink.quantizer.delta"},
      {"loops.0.uplink.quantizer.y_min=0", "loops[0].uplink.quantizer.y_min"},
      {"dds.history_depth=100000", "dds.history_depth"},
      {"dds.deadline_factor=1e4", "dds.deadline_factor"},
  };
  for (const auto& c : cases) EXPECT_THAT(error_of(f, {c.first}), HasSubstr(c.second + ":")) << c.first;
  // Valid edges are accepted.
  const auto s = load_scenario(f, {"recording.transient=0", "loops.0.actuator.timeout=0", "clock.realtime_step=0.01",
                                   "loops.0.sensor.seed=0", "clock.state_rate_factor=1000"});
  EXPECT_DOUBLE_EQ(s.recording.transient, 0.0);
  EXPECT_DOUBLE_EQ(load_scenario(f, {"recording.transient=-1"}).recording.transient, 0.5);
}

TEST(ScenarioValidation, OrderAndSizesAtMostMaxDim) {
  std::string x0 = "[0";
  for (int i = 1; i < 33; ++i) x0 += ", 0";
  x0 += "]";
  const auto f =
      write("order.yaml", with("plant: {model: qbot, theta: [0.1], x0: [0.0, 0.0]}",
                               "plant: {model: nth-order, order: 33, phi: ['x1'], theta: [0.1], x0: " + x0 + "}"));
  const auto e = error_of(f);
  EXPECT_THAT(e, HasSubstr("order.yaml:5: loops[0].plant.order: expected 1..32"));
  const auto g = write("x0big.yaml", with("x0: [0.0, 0.0]", "x0: " + x0));
  EXPECT_THAT(error_of(g), HasSubstr("loops[0].plant.x0: expected at most 32 values"));
  EXPECT_THAT(error_of(write("order0.yaml", kSection5), {"loops.0.plant.order=0"}), HasSubstr("loops[0].plant.order"));
}

TEST(ScenarioValidation, DuplicateKeysNameBothLines) {
  const std::string text = "name: d\nclock:\n  period: 0.01\n  duration: 1.0\n  period: 0.02\n" +
                           std::string(kSection5).substr(std::string(kSection5).find("loops:"));
  EXPECT_THAT(error_of(write("dupkey.yaml", text)),
              HasSubstr("dupkey.yaml:5: clock.period: duplicate key (first at line 3)"));
  // In a flow map inside a loop, and inside variants.
  EXPECT_THAT(error_of(write("dupflow.yaml", with("setpoint: 1.0", "setpoint: 1.0, c: [1, 1]"))),
              HasSubstr("dupflow.yaml:7: loops[0].controller.c: duplicate key (first at line 7)"));
  EXPECT_THAT(error_of(write("dupvar.yaml", std::string(kSection5) + "variants:\n  - {name: a, set: [], name: b}\n")),
              HasSubstr("dupvar.yaml:10: variants[0].name: duplicate key (first at line 10)"));
  EXPECT_THAT(error_of(write("duptop.yaml", std::string(kSection5) + "name: again\n")),
              HasSubstr("duptop.yaml:9: name: duplicate key (first at line 1)"));
  EXPECT_THAT(error_of(write("dupset.yaml", kSection5), {"loops.0.actuator={u_max: 1, u_max: 2}"}),
              HasSubstr("duplicate key"));
}

TEST(ScenarioValidation, TabsAndTruncationNameTheLine) {
  std::string tab = kSection5;
  tab.replace(tab.find("    plant"), 4, "\t");
  EXPECT_THAT(error_of(write("tab.yaml", tab)), HasSubstr("tab.yaml:5: tab character in indentation"));
  // Cut at every byte: never a crash, always the file and a line (or a valid prefix).
  const std::string full = kSection5;
  int rejected = 0;
  for (std::size_t n = 0; n < full.size(); ++n) {
    const auto f = write("cut.yaml", full.substr(0, n));
    const auto e = error_of(f);
    if (e.empty()) continue;
    ++rejected;
    EXPECT_THAT(e, ::testing::MatchesRegex(".*cut\\.yaml:[0-9]+: .*")) << "cut at " << n << ": " << e;
  }
  EXPECT_GT(rejected, static_cast<int>(full.size()) / 2);
}

TEST(ScenarioValidation, LoopAndVariantNames) {
  EXPECT_THAT(error_of(write("ln.yaml", with("name: qbot", "name: ../x"))),
              HasSubstr("ln.yaml:4: loops[0].name: expected 1-31 characters from [A-Za-z0-9_-], got '../x'"));
  EXPECT_THAT(error_of(write("ln2.yaml", with("name: qbot", "name: " + std::string(32, 'a')))),
              HasSubstr("loops[0].name"));
  EXPECT_THAT(error_of(write("vn.yaml", std::string(kSection5) + "variants:\n  - {name: ../x, set: []}\n")),
              HasSubstr("vn.yaml:10: variants[0].name: expected 1-31 characters"));
  EXPECT_THAT(error_of(write("vn2.yaml", std::string(kSection5) + "variants:\n  - {name: a}\n  - {name: a}\n")),
              HasSubstr("duplicate variant name 'a'"));
  EXPECT_THAT(error_of(write("vn3.yaml", std::string(kSection5) + "variants:\n  - {name: a, set: [nonsense]}\n")),
              HasSubstr("variants[0].set"));
  // A replicated name must stay within 31 characters.
  EXPECT_THAT(error_of(write("rep.yaml", with("name: qbot", "name: " + std::string(31, 'a') + "\n    replicate: 2"))),
              ::testing::MatchesRegex(".*rep\\.yaml:[0-9]+: loops\\[0\\]\\.name: expected 1-31.*"));
  EXPECT_TRUE(ncs::valid_scenario_name("case_1-b"));
  EXPECT_FALSE(ncs::valid_scenario_name("a b"));
}

TEST(ScenarioValidation, LoopDefaultsKeepLinesAndLoopsStayIndependent) {
  const std::string text =
      "name: multi\nloop_defaults:\n  plant: {model: qbot, theta: [0.1]}\n"
      "  controller: {c: [1.5, 0.9], gamma: 0.1, L_theta: 0.2, setpoint: .nan}\n"
      "loops:\n  - {name: a, replicate: 2}\n";
  EXPECT_THAT(error_of(write("ld.yaml", text)),
              HasSubstr("ld.yaml:4: loops[0].controller.setpoint: expected a finite number"));
  std::string ok = text;
  ok.replace(ok.find(".nan"), 4, "1.0");
  const auto f = write("ld_ok.yaml", ok);
  const auto s = load_scenario(f, {"loops.a0.controller.setpoint=2.0"});
  EXPECT_DOUBLE_EQ(s.loops[0].controller.setpoint, 2.0);
  EXPECT_DOUBLE_EQ(s.loops[1].controller.setpoint, 1.0);  // an override of one copy does not reach the other
  EXPECT_NE(s.loops[0].uplink.network.seed, s.loops[1].uplink.network.seed);
}

// The field lists drive the reference too: every field has a documentation line, and every key the
// writer emits for a resolved scenario is listed.
TEST(Scenario, FieldReferenceCoversEveryKey) {
  const auto fields = ncs::scenario_fields();
  std::set<std::string> paths;
  for (const auto& f : fields) {
    EXPECT_FALSE(f.doc.empty()) << f.path;
    paths.insert(f.path);
  }
  EXPECT_TRUE(paths.count("clock.period"));
  EXPECT_TRUE(paths.count("loops[].uplink.quantizer.delta"));
  EXPECT_TRUE(paths.count("loops[].downlink.network.seed"));
  const YAML::Node n = YAML::Load(ncs::to_yaml(load_scenario(write("fields.yaml", kSection5))));
  for (const char* section : {"dds", "clock", "recording"})
    for (const auto& kv : n[section])
      EXPECT_TRUE(paths.count(std::string(section) + "." + kv.first.as<std::string>())) << kv.first;
  for (const auto& unit : n["loops"][0]) {
    if (!unit.second.IsMap()) continue;
    for (const auto& kv : unit.second) {
      const std::string p = "loops[]." + unit.first.as<std::string>() + "." + kv.first.as<std::string>();
      EXPECT_TRUE(paths.count(p)) << p;
    }
  }
}

// External units (docs/EXTERNAL.md): per unit of the chain, resolved and round-tripped; with
// local recording the launcher still records (the recorder takes the external topics).
TEST(Scenario, ExternalUnits) {
  const auto file = write("ext.yaml", kSection5);
  const auto none = load_scenario(file);
  EXPECT_TRUE(ncs::external_roles(none.loops[0]).empty());
  const auto s = load_scenario(file, {"loops.qbot.controller.external=true", "loops.qbot.uplink.external=true"});
  EXPECT_EQ(ncs::external_roles(s.loops[0]), (std::vector<std::string>{"uplink", "controller"}));
  EXPECT_TRUE(ncs::unit_external(s.loops[0], "controller"));
  EXPECT_FALSE(ncs::unit_external(s.loops[0], "downlink"));
  EXPECT_FALSE(ncs::unit_external(s.loops[0], "plant"));
  EXPECT_EQ(s.recording.collect, "local");
  const auto again = load_scenario(write("ext-resolved.yaml", ncs::to_yaml(s)));
  EXPECT_EQ(ncs::external_roles(again.loops[0]), ncs::external_roles(s.loops[0]));
  EXPECT_THAT(error_of(file, {"loops.qbot.controller.external=maybe"}), HasSubstr("loops[0].controller.external"));
  // The plant is the loop's clock: it cannot be external.
  EXPECT_THAT(error_of(file, {"loops.qbot.plant.external=true"}), HasSubstr("external"));
}

TEST(Scenario, ProfilesFileAndRos2Names) {
  const auto file = write("prof.yaml", kSection5);
  const auto profile = write("my_profiles.xml", "<profiles/>");
  // Relative to the scenario's folder, stored absolute (the resolved copy lives elsewhere).
  const auto s = load_scenario(file, {"dds.profiles_file=my_profiles.xml", "dds.ros2_names=true"});
  EXPECT_EQ(s.dds.profiles_file, std::filesystem::path(profile).lexically_normal().string());
  EXPECT_TRUE(s.dds.ros2_names);
  const std::string err = error_of(file, {"dds.profiles_file=missing.xml"});
  EXPECT_THAT(err, HasSubstr("dds.profiles_file"));
  EXPECT_THAT(err, HasSubstr("does not exist"));
  EXPECT_THAT(err, HasSubstr(file));
}

TEST(Scenario, NetworksAttachChannelsAndRoundTrip) {
  const std::string net = std::string(kSection5) +
                          "networks:\n  bus: {mac: tdma, bit_rate: 125000, overhead_bits: 47, queue: 8, slot: 0.001}\n";
  const std::string text = [&] {
    std::string t = net;
    const auto i = t.find("uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}}");
    return t.replace(
        i, 66,
        "uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}, network: {medium: bus, priority: 3}}");
  }();
  const auto s = load_scenario(write("net.yaml", text));
  ASSERT_EQ(s.networks.size(), 1u);
  EXPECT_EQ(s.networks[0].config.mac, ncs::MacKind::Tdma);
  EXPECT_EQ(s.networks[0].config.queue, 8);
  const auto ch = ncs::medium_channels(s, "bus");
  ASSERT_EQ(ch.size(), 1u);
  EXPECT_EQ(ch[0].name, "qbot.uplink");
  EXPECT_EQ(ch[0].priority, 3);
  const auto again = load_scenario(write("net-again.yaml", ncs::to_yaml(s)));
  ASSERT_EQ(again.networks.size(), 1u);
  EXPECT_EQ(again.networks[0].config.slot, 0.001);
  EXPECT_EQ(again.loops[0].uplink.network.medium, "bus");
  // Without networks the resolved file has none.
  EXPECT_EQ(ncs::to_yaml(load_scenario(write("nonet.yaml", kSection5))).find("networks"), std::string::npos);

  expect_contains(
      error_of(write("net-bad.yaml", text), {"loops.0.uplink.network.medium=nope"}),
      {"loops[0].uplink.network.medium", "expected the name of a medium under 'networks:' (bus)", "'nope'"});
  expect_contains(error_of(write("net-bad.yaml", text), {"networks.bus.schedule=[qbot.downlink]"}),
                  {"networks.bus.schedule", "'qbot.downlink'"});
  expect_contains(error_of(write("net-bad.yaml", text), {"networks.bus.slot=0"}),
                  {"networks.bus.slot", "for mac tdma"});
  expect_contains(error_of(write("net-bad.yaml", text), {"networks.bus.mac=ring"}),
                  {"networks.bus", "expected one of fifo, priority, tdma, csma"});
  expect_contains(error_of(write("net-bad.yaml", text), {"networks.bus.bit_rate=0"}), {"networks.bus.bit_rate"});
  expect_contains(error_of(write("net-bad.yaml", text), {"networks.bus.mac=csma", "networks.bus.propagation=0.001"}),
                  {"networks.bus.propagation", "shortest frame"});
}

// recording.format (docs/RECORDING.md): both by default, csv/mcap select the files; a bad value names the
// file, the field and what it expects; the resolved copy keeps it.
TEST(Scenario, RecordingFormat) {
  const auto file = write("format.yaml", kSection5);
  const auto s = load_scenario(file);
  EXPECT_EQ(s.recording.format, "both");
  EXPECT_TRUE(ncs::records_csv(s));
  EXPECT_TRUE(ncs::records_mcap(s));
  const auto csv = load_scenario(file, {"recording.format=csv"});
  EXPECT_TRUE(ncs::records_csv(csv));
  EXPECT_FALSE(ncs::records_mcap(csv));
  const auto mcap = load_scenario(file, {"recording.format=mcap"});
  EXPECT_FALSE(ncs::records_csv(mcap));
  EXPECT_TRUE(ncs::records_mcap(mcap));
  EXPECT_EQ(load_scenario(write("format-resolved.yaml", ncs::to_yaml(mcap))).recording.format, "mcap");
  expect_contains(error_of(file, {"recording.format=xml"}),
                  {"format.yaml", "recording.format", "expected csv, mcap or both"});
}

TEST(Scenario, PathLossExpressionIsCompiledWhenRead) {
  const std::string text =
      with("uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}}",
           "uplink: {quantizer: {kind: logarithmic, delta: 0.06, y_min: 0.04}, network: {medium: air}}") +
      "networks:\n  air: {mac: wireless, path_loss_expr: \"40 + 30 * log10(max(d, 1))\"}\n";
  const std::string file = write("pathloss.yaml", text);
  const auto s = load_scenario(file);
  ASSERT_EQ(s.networks.size(), 1u);
  EXPECT_EQ(s.networks[0].config.path_loss_expr, "40 + 30 * log10(max(d, 1))");
  EXPECT_EQ(load_scenario(write("pathloss-again.yaml", ncs::to_yaml(s))).networks[0].config.path_loss_expr,
            "40 + 30 * log10(max(d, 1))");
  // A name that is not d: the file, the field, the text, the position and what the variables are.
  expect_contains(error_of(file, {"networks.air.path_loss_expr=40 + 30 * log10(x)"}),
                  {"pathloss.yaml", "networks.air.path_loss_expr", "expression of the distance d",
                   "'40 + 30 * log10(x)' at position", "unknown name 'x'; variables are d"});
  expect_contains(error_of(file, {"networks.air.path_loss_expr=40 +"}),
                  {"networks.air.path_loss_expr", "in expression '40 +'"});
}
