#include "sim/reference_run.hpp"

#include <cmath>
#include <array>
#include <memory>
#include <stdexcept>

#include "actuator/actuator_unit.hpp"
#include "channel/medium_unit.hpp"
#include "controller/controller_unit.hpp"
#include "plant/plant_unit.hpp"
#include "sensor/sensor_unit.hpp"

namespace ncs {
namespace {
SignalRecord signal(const Stamp& st, const Delivery& d) {
  return SignalRecord{st, d.value, d.sign, d.level, flags_of(d), d.source_k, d.bits};
}

// Where a channel offers its frames: a medium of the run and its index there (-1: its own ideal link).
struct Port {
  int medium{-1};
  int channel{-1};
};

// The media of a run, each a MediumUnit (channel/medium_unit.hpp: the lockstep schedule of
// docs/NETWORKS.md, the one ncs-medium runs): a medium's phase runs once the last of its channels
// offered, and each channel's link hears then what became of its frames.
class Media {
 public:
  explicit Media(const Scenario& s) {
    for (const auto& m : s.networks) {
      auto channels = medium_channels(s, m.name);
      MediumRecord r;
      r.name = m.name;
      for (const auto& c : channels) r.channels.push_back(c.name);
      records_.push_back(r);
      channels_.push_back(channels);
      units_.push_back(
          std::make_unique<MediumUnit>(m.config, std::move(channels), s.clock.period, s.clock.last_sample()));
      units_.back()->on_decided(
          [this, i = units_.size() - 1](const FrameOutcome& o) { records_[i].frames.push_back(o); });
    }
    for (std::size_t i = 0; i < s.loops.size(); ++i) ports_.push_back({port(s, i, true), port(s, i, false)});
  }
  // Offers the packet of sample k (transmitted or not; y: the channel's input sample) to its
  // medium, or hands it straight to its own link.
  template <typename LinkOf>
  void offer(std::size_t loop, bool uplink, const Packet& p, const Eigen::VectorXd& y, LinkOf link_of) {
    const Port& pt = ports_[loop][uplink ? 0 : 1];
    if (pt.medium < 0) {
      if (p.transmitted) link_of(loop, uplink).outcome(p.k, true, 0.0);
      return;
    }
    const auto m = static_cast<std::size_t>(pt.medium);
    for (const ChannelReport& r :
         units_[m]->offer_lockstep(static_cast<std::size_t>(pt.channel), p.k, p.transmitted, p.bits, y)) {
      const MediumChannel& c = channels_[m][r.channel];
      for (const FrameOutcome& o : r.frames) link_of(c.loop, c.uplink).outcome(o.k, o.delivered(), o.medium_delay());
    }
  }
  std::vector<MediumRecord> finish() {
    for (std::size_t m = 0; m < units_.size(); ++m)
      for (const auto& o : units_[m]->still_waiting()) records_[m].frames.push_back(o);
    return records_;
  }

 private:
  Port port(const Scenario& s, std::size_t loop, bool uplink) const {
    const std::string& name = (uplink ? s.loops[loop].uplink : s.loops[loop].downlink).network.medium;
    if (name.empty()) return {};
    for (std::size_t m = 0; m < s.networks.size(); ++m) {
      if (s.networks[m].name != name) continue;
      for (std::size_t c = 0; c < channels_[m].size(); ++c)
        if (channels_[m][c].loop == loop && channels_[m][c].uplink == uplink)
          return {static_cast<int>(m), static_cast<int>(c)};
    }
    throw std::logic_error("medium '" + name + "' not found");
  }
  std::vector<std::unique_ptr<MediumUnit>> units_;
  std::vector<std::vector<MediumChannel>> channels_;
  std::vector<std::array<Port, 2>> ports_;
  std::vector<MediumRecord> records_;
};

// One loop of Fig. 1 in the three phases of a lockstep step: sense (state k, measurement, the
// uplink's offer), control (uplink delivery, controller, the downlink's offer), actuate (downlink
// delivery, actuator, one plant period). The unit classes are those of the processes.
class LoopRun {
 public:
  LoopRun(const Scenario& s, const LoopConfig& loop)
      : loop_(loop),
        T_(s.clock.period),
        N_(s.clock.last_sample()),
        n_(loop.plant.order),
        unit_(loop.plant, s.clock),
        sensor_(loop.sensor, T_, N_),
        up_(loop.uplink.quantizer, loop.uplink.network, n_, T_,
            loop.plant.x0.size() == n_ ? loop.plant.x0 : Eigen::VectorXd::Zero(n_)),
        down_(loop.downlink.quantizer, loop.downlink.network, 1, T_, Eigen::VectorXd::Zero(1)),
        controller_(loop.controller, controller_model(loop), T_, false),
        actuator_(loop.actuator, T_, N_, false),
        true_errors_(loop) {
    rec_.name = loop.name;
  }
  LockstepLink& link(bool uplink) { return uplink ? up_ : down_; }

  const Packet& sense(std::uint64_t k) {
    const Plant& plant = unit_.plant();
    st_ = Stamp{k, static_cast<double>(k) * T_, 0, 0, 0};
    rec_.state.push_back({st_, plant.x(), plant.pose(), u_prev_, true_errors_(plant.x())});
    y_ = sensor_.measure(plant.x());
    rec_.measurement.push_back({st_, y_});
    return up_.offer(k, y_);
  }
  const Packet& control(std::uint64_t k) {
    const Delivery xq = up_.deliver(k);
    rec_.measurement_q.push_back(signal(st_, xq));
    const ControllerOutput c = controller_.step(k, st_.t, xq.value);
    if (!c.failure.empty()) throw std::runtime_error("loop " + loop_.name + ": controller: " + c.failure);
    rec_.command.push_back({st_, c.v});
    rec_.telemetry.push_back({st_, c.theta_hat, c.z, c.alpha_n, c.v, c.V, 0.0});
    v_ = Eigen::VectorXd::Constant(1, c.v);
    return down_.offer(k, v_);
  }
  const Eigen::VectorXd& input(bool uplink) const { return uplink ? y_ : v_; }  // the channel's last input sample
  void actuate(std::uint64_t k) {
    const Delivery uq = down_.deliver(k);
    rec_.command_q.push_back(signal(st_, uq));
    const AppliedOutput o = actuator_.command(k, st_.t, uq.value(0), (flags_of(uq) & kFlagHeld) != 0, 0);
    rec_.input.push_back({st_, o.u, o.u_requested, o.flags});
    if (k < N_) {
      unit_.step(o.u);
      u_prev_ = o.u;
    }
  }
  LoopRecord finish() {
    rec_.uplink = up_.counters();
    rec_.downlink = down_.counters();
    return std::move(rec_);
  }

 private:
  const LoopConfig& loop_;
  double T_;
  std::uint64_t N_;
  int n_;
  PlantUnit unit_;
  SensorUnit sensor_;
  LockstepLink up_, down_;
  ControllerUnit controller_;
  ActuatorUnit actuator_;
  TrueErrors true_errors_;
  LoopRecord rec_;
  Stamp st_{};
  double u_prev_{0.0};
  Eigen::VectorXd y_, v_;
};
}  // namespace

LoopRecord reference_loop(const Scenario& s, const LoopConfig& loop) {
  Scenario one = s;
  one.loops = {loop};
  for (auto* ch : {&one.loops[0].uplink, &one.loops[0].downlink}) ch->network.medium.clear();  // alone: own links
  one.networks.clear();
  return std::move(reference_run(one).loops.front());
}

RunRecord reference_run(const Scenario& s) {
  const auto N = s.clock.last_sample();
  std::vector<std::unique_ptr<LoopRun>> loops;
  for (const auto& loop : s.loops) loops.push_back(std::make_unique<LoopRun>(s, loop));
  Media media(s);
  const auto link_of = [&](std::size_t loop, bool uplink) -> LockstepLink& { return loops[loop]->link(uplink); };
  for (std::uint64_t k = 0; k <= N; ++k) {
    for (std::size_t i = 0; i < loops.size(); ++i) {
      const Packet& p = loops[i]->sense(k);
      media.offer(i, true, p, loops[i]->input(true), link_of);
    }
    for (std::size_t i = 0; i < loops.size(); ++i) {
      const Packet& p = loops[i]->control(k);
      media.offer(i, false, p, loops[i]->input(false), link_of);
    }
    for (auto& l : loops) l->actuate(k);
  }
  RunRecord run;
  run.mode = "sim";
  for (auto& l : loops) run.loops.push_back(l->finish());
  run.media = media.finish();
  return run;
}

}  // namespace ncs
