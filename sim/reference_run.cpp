#include "sim/reference_run.hpp"

#include <cmath>
#include <stdexcept>

#include "actuator/actuator_unit.hpp"
#include "controller/controller_unit.hpp"
#include "plant/plant_unit.hpp"
#include "sensor/sensor_unit.hpp"

namespace ncs {
namespace {
SignalRecord signal(const Stamp& st, const Delivery& d) {
  return SignalRecord{st, d.value, d.sign, d.level, flags_of(d), d.source_k, d.bits};
}
}  // namespace

LoopRecord reference_loop(const Scenario& s, const LoopConfig& loop) {
  const double T = s.clock.period;
  const auto N = static_cast<std::uint64_t>(std::llround(s.clock.duration / T));
  const int n = loop.plant.order;
  PlantUnit unit(loop.plant, s.clock);
  const Plant& plant = unit.plant();
  SensorUnit sensor(loop.sensor, T, N);
  LockstepLink up(loop.uplink.quantizer, loop.uplink.network, n, T,
                  loop.plant.x0.size() == n ? loop.plant.x0 : Eigen::VectorXd::Zero(n));
  LockstepLink down(loop.downlink.quantizer, loop.downlink.network, 1, T, Eigen::VectorXd::Zero(1));
  ControllerUnit controller(loop.controller, controller_model(loop), T, false);
  ActuatorUnit actuator(loop.actuator, T, N, false);

  const TrueErrors true_errors(loop);
  LoopRecord rec;
  rec.name = loop.name;
  double u_prev = 0.0;
  for (std::uint64_t k = 0; k <= N; ++k) {
    const Stamp st{k, static_cast<double>(k) * T, 0, 0, 0};
    rec.state.push_back({st, plant.x(), plant.pose(), u_prev, true_errors(plant.x())});
    const Eigen::VectorXd y = sensor.measure(plant.x());
    rec.measurement.push_back({st, y});
    const Delivery xq = up.step(k, y);
    rec.measurement_q.push_back(signal(st, xq));
    const ControllerOutput c = controller.step(k, st.t, xq.value);
    if (!c.failure.empty()) throw std::runtime_error("loop " + loop.name + ": controller: " + c.failure);
    rec.command.push_back({st, c.v});
    rec.telemetry.push_back({st, c.theta_hat, c.z, c.alpha_n, c.v, c.V, 0.0});
    const Delivery uq = down.step(k, Eigen::VectorXd::Constant(1, c.v));
    rec.command_q.push_back(signal(st, uq));
    const AppliedOutput o = actuator.command(k, st.t, uq.value(0), (flags_of(uq) & kFlagHeld) != 0, 0);
    rec.input.push_back({st, o.u, o.u_requested, o.flags});
    if (k < N) {
      unit.step(o.u);
      u_prev = o.u;
    }
  }
  rec.uplink = up.counters();
  rec.downlink = down.counters();
  return rec;
}

RunRecord reference_run(const Scenario& s) {
  RunRecord run;
  run.mode = "sim";
  for (const auto& loop : s.loops) run.loops.push_back(reference_loop(s, loop));
  return run;
}

}  // namespace ncs
