// ncs-bench-compute: what one lockstep sample costs without any middleware. Runs the loop of a
// scenario in one process exactly as ncs-sim does (plant, sensor, uplink, controller, downlink,
// actuator) and times every unit separately, so that the emulator's per-hop time can be split into
// computation and middleware. The controller is timed as the node calls it (returning a fresh
// ControlStep, with the Eigen copies from and to the IDL sequences) and through the
// non-allocating overload, to show what allocation per sample costs.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "common/cli_args.hpp"

#include "actuator/actuator_model.hpp"
#include "channel/network.hpp"
#include "common/dds_participant.hpp"
#include "common/scenario.hpp"
#include "controller/backstepping.hpp"
#include "plant/plant_model.hpp"
#include "sensor/sensor_model.hpp"
#include "tools/bench/bench_stats.hpp"

namespace {

using ncs::dds::monotonic_ns;

// Nanosecond timings as microsecond statistics.
std::string stats_json(const std::vector<double>& ns) {
  std::vector<double> us;
  us.reserve(ns.size());
  for (double x : ns) us.push_back(x * 1e-3);
  return ncs::bench::stats_json(us);
}

}  // namespace

int main(int argc, char** argv) {
  ncs::ScenarioArgs sa;
  std::string json;
  long steps = -1;
  bool quiet = false;
  CLI::App app{"ncs-bench-compute: per-unit computation time of one lockstep sample (no DDS)"};
  sa.add_to(app);
  app.add_option("--steps", steps, "samples (default: clock.duration / clock.period)");
  app.add_option("--json", json, "write the figures as JSON here");
  app.add_flag("--quiet", quiet, "print nothing");
  CLI11_PARSE(app, argc, argv);
  try {
    const ncs::Scenario s = ncs::load_scenario(sa.file, sa.sets);
    const ncs::LoopConfig& loop = s.loops.at(0);
    const double T = s.clock.period;
    if (steps < 0) steps = static_cast<long>(s.clock.last_sample());
    const int n = loop.plant.order;
    ncs::Plant plant(loop.plant);
    ncs::SensorModel sensor(loop.sensor);
    ncs::LockstepLink up(loop.uplink.quantizer, loop.uplink.network, n, T,
                         loop.plant.x0.size() == n ? loop.plant.x0 : Eigen::VectorXd::Zero(n));
    ncs::LockstepLink down(loop.downlink.quantizer, loop.downlink.network, 1, T, Eigen::VectorXd::Zero(1));
    const ncs::BacksteppingController law(loop.controller, ncs::controller_model(loop));
    const ncs::ActuatorModel actuator(loop.actuator);
    Eigen::VectorXd theta_hat = loop.controller.theta_hat0, theta_b = theta_hat;
    std::vector<double> t_plant, t_sensor, t_up, t_ctrl_node, t_ctrl_noalloc, t_down, t_act, t_total;
    for (auto* v : {&t_plant, &t_sensor, &t_up, &t_ctrl_node, &t_ctrl_noalloc, &t_down, &t_act, &t_total})
      v->reserve(static_cast<std::size_t>(steps));
    std::vector<double> seq_in(static_cast<std::size_t>(n)), seq_out(static_cast<std::size_t>(n));
    ncs::ControlStep reuse;
    for (long k = 0; k < steps; ++k) {
      const auto a = monotonic_ns();
      const Eigen::VectorXd y = sensor.measure(plant.x());
      const auto b = monotonic_ns();
      const ncs::Delivery xq = up.step(static_cast<std::uint64_t>(k), y);
      const auto c = monotonic_ns();
      // As controller/controller_node.cpp: sequence -> VectorXd, step() returning a ControlStep, VectorXd -> sequences.
      seq_in.assign(xq.value.data(), xq.value.data() + xq.value.size());
      const Eigen::VectorXd x_in = Eigen::Map<const Eigen::VectorXd>(seq_in.data(), n);
      const ncs::ControlStep cs = law.step(x_in, theta_hat, T);
      seq_out.assign(cs.z.data(), cs.z.data() + cs.z.size());
      const auto d = monotonic_ns();
      // The non-allocating overload on the same input (its own estimate, so both follow the same law).
      law.step(xq.value, theta_b, T, reuse);
      theta_b = reuse.theta_hat_next;
      const auto e = monotonic_ns();
      theta_hat = cs.theta_hat_next;
      const ncs::Delivery uq = down.step(static_cast<std::uint64_t>(k), Eigen::VectorXd::Constant(1, cs.v));
      const auto f = monotonic_ns();
      const ncs::ActuatorOutput o = actuator.apply(uq.value(0));
      const auto g = monotonic_ns();
      plant.advance(o.u, T);
      const auto h = monotonic_ns();
      t_sensor.push_back(static_cast<double>(b - a));
      t_up.push_back(static_cast<double>(c - b));
      t_ctrl_node.push_back(static_cast<double>(d - c));
      t_ctrl_noalloc.push_back(static_cast<double>(e - d));
      t_down.push_back(static_cast<double>(f - e));
      t_act.push_back(static_cast<double>(g - f));
      t_plant.push_back(static_cast<double>(h - g));
      t_total.push_back(static_cast<double>((h - a) - (e - d)));
    }
    std::ostringstream j;
    j << "{\"scenario\": \"" << s.name << "\", \"n\": " << n << ", \"steps\": " << steps << ",\n \"us\": {"
      << "\"sensor\": " << stats_json(t_sensor) << ",\n  \"uplink\": " << stats_json(t_up)
      << ",\n  \"controller_as_node\": " << stats_json(t_ctrl_node)
      << ",\n  \"controller_no_alloc\": " << stats_json(t_ctrl_noalloc) << ",\n  \"downlink\": " << stats_json(t_down)
      << ",\n  \"actuator\": " << stats_json(t_act) << ",\n  \"plant\": " << stats_json(t_plant)
      << ",\n  \"sample_total\": " << stats_json(t_total) << "}}\n";
    if (!json.empty()) std::ofstream(json) << j.str();
    if (!quiet) std::cout << j.str();
  } catch (const std::exception& e) {
    std::cerr << "ncs-bench-compute: error: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
