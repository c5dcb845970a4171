// Where the radios of a wireless medium are (docs/NETWORKS.md): each attached channel's sender and
// receiver positions are expressions of its loop's plant state x1..xn and t (a number: a fixed
// position, e.g. an access point), evaluated at each frame's offer on the latest sample of the
// loop's uplink, that is, the measurement y_k the uplink channel carries (the sensor's, noise
// included) and its sample time t_k. A downlink's frames use their loop's latest uplink sample.
// Before a loop's first uplink sample the positions are evaluated on the plant's x0 at t = 0.
// ncs-sim (sim/reference_run.cpp) and ncs-medium (from the y carried in MediumOffer) call this
// with the same samples in the same order, so they place every frame alike.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <memory>
#include <vector>

#include "channel/medium.hpp"
#include "common/expr.hpp"
#include "channel/medium_config.hpp"

namespace ncs {

class MediumPositions {
 public:
  // The channels of one medium (medium_channels); expressions compile only for a wireless medium
  // (wireless: false leaves every position at the origin). Throws ExpressionError.
  MediumPositions(const std::vector<MediumChannel>& channels, bool wireless);
  // An uplink's input sample (its loop's state as the uplink carries it) at sample time t.
  void sample(std::size_t channel, const Eigen::VectorXd& y, double t);
  // The sender's and the receiver's position of a frame of the channel offered now.
  std::pair<Point, Point> at(std::size_t channel) const;
  // Sets the frame's positions (at(frame.channel)).
  MediumFrame place(MediumFrame f) const;

 private:
  struct Loop {
    Eigen::VectorXd y;
    double t{0.0};
  };
  std::vector<std::size_t> loop_of_;  // channel -> index into loops_
  std::vector<Loop> loops_;
  std::vector<std::array<std::unique_ptr<Expression>, 4>> expr_;  // from x, from y, to x, to y (empty: not wireless)
};

}  // namespace ncs
