// One shared medium of a run with its schedule, without DDS: what ncs-sim (sim/reference_run.cpp)
// and ncs-medium (channel/medium_node.cpp) both drive, so that the lockstep schedule of
// docs/NETWORKS.md is written once and both get the same frames in the same order.
//
// Lockstep: step k has two phases. The uplinks offer at kT and the medium decides every start
// before kT + T/2; the downlinks offer at kT + T/2 and it decides every start before (k+1)T. A
// phase runs once every channel of that phase offered its sample k (transmitted or not), in
// channel order; then each of the phase's channels gets one report: what was decided about its
// frames since its last report. The phases run strictly in order, so the loops on one medium
// advance together.
//
// Real time: a frame is offered when it arrives (medium time is the loops' sample time, its
// origin set by the first offer: arrival minus its t_k), the medium decides on the wall clock, and
// a frame's report is due when it leaves the medium (its finish), a dropped frame's at once; the
// reports due at one instant go out as one per channel.
#pragma once

#include <Eigen/Dense>

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <vector>

#include "channel/medium.hpp"
#include "channel/medium_config.hpp"
#include "channel/medium_positions.hpp"

namespace ncs {

// What became of one channel's frames since its previous report.
struct ChannelReport {
  std::size_t channel{0};
  std::uint64_t k{0};  // lockstep: the sample of the phase; real time: the channel's latest frame reported
  std::vector<FrameOutcome> frames;
};

class MediumUnit {
 public:
  // channels: medium_channels of the scenario (index order); period T and the last step N of the
  // run's clock. Throws std::invalid_argument (Medium's schedule checks) or ExpressionError (positions).
  MediumUnit(const MediumConfig& cfg, std::vector<MediumChannel> channels, double period, std::uint64_t last_step);

  const std::vector<MediumChannel>& channels() const { return channels_; }
  const Medium& medium() const { return *medium_; }
  // Called with every frame once it is decided, in the order of the decisions (the frame file).
  void on_decided(std::function<void(const FrameOutcome&)> f) { decided_ = std::move(f); }

  // Lockstep: channel c's sample k, transmitted or not, with its input sample y and payload bits.
  // Runs every phase this offer completes and returns their reports (each phase: one per channel
  // of the phase, in channel order). Throws std::runtime_error for an offer after the last step,
  // for a phase the medium has already run, or a second offer of one sample.
  std::vector<ChannelReport> offer_lockstep(std::size_t c, std::uint64_t k, bool transmitted, unsigned bits,
                                            const Eigen::VectorXd& y);
  std::uint64_t step() const { return k_; }  // lockstep: the step whose phases run next
  bool done() const { return done_; }        // lockstep: the last step's phases have run

  // Real time: a transmitted frame of channel c (sample k at sample time t_k) that arrived at
  // now_ns (monotonic); its report is due from due() (a dropped frame's at once).
  void offer_realtime(std::size_t c, std::uint64_t k, double t_k, unsigned bits, const Eigen::VectorXd& y,
                      std::int64_t now_ns);
  // Real time: decides up to now_ns and returns the reports due by then, one per channel.
  std::vector<ChannelReport> due(std::int64_t now_ns);
  // Real time: when due() must run next: the next report due, every 200 us while frames wait.
  std::int64_t next_due(std::int64_t now_ns, std::int64_t idle_ns) const;

  // The frames still waiting at the end of the run (fate Waiting), in channel order.
  std::vector<FrameOutcome> still_waiting() const { return medium_->still_waiting(); }

 private:
  struct Offered {
    bool transmitted{false};
    unsigned bits{0};
    Eigen::VectorXd y;
  };
  bool phase_ready() const;
  void run_phase(std::vector<ChannelReport>& out);
  void decided(const std::vector<FrameOutcome>& frames, std::int64_t now_ns);
  double seconds(std::int64_t now_ns) const { return static_cast<double>(now_ns - t0_) * 1e-9; }

  std::vector<MediumChannel> channels_;
  double T_;
  std::uint64_t last_step_;
  std::unique_ptr<Medium> medium_;
  std::unique_ptr<MediumPositions> positions_;
  std::function<void(const FrameOutcome&)> decided_;
  // lockstep
  std::vector<std::map<std::uint64_t, Offered>> pending_;  // offers by sample, per channel
  std::vector<std::vector<FrameOutcome>> unreported_;      // decided, not yet reported, per channel
  std::uint64_t k_{0};
  bool uplink_phase_{true};
  bool done_{false};
  // real time
  std::int64_t t0_{0};
  double last_offer_{0.0};
  std::multimap<std::int64_t, FrameOutcome> releases_;  // reports by due time
};

}  // namespace ncs
