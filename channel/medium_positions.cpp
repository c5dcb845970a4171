#include "channel/medium_positions.hpp"

#include <map>
#include <stdexcept>

namespace ncs {

MediumPositions::MediumPositions(const std::vector<MediumChannel>& channels, bool wireless) {
  std::map<std::size_t, std::size_t> index;  // scenario loop -> loops_
  for (const auto& c : channels) {
    auto it = index.find(c.loop);
    if (it == index.end()) {
      it = index.emplace(c.loop, loops_.size()).first;
      loops_.push_back({c.x0.size() == c.order ? c.x0 : Eigen::VectorXd::Zero(c.order), 0.0});
    }
    loop_of_.push_back(it->second);
    std::array<std::unique_ptr<Expression>, 4> e;
    if (wireless) {
      const std::string w = c.name + ".position_";
      e[0] = std::make_unique<Expression>(c.from_x, c.order, w + "from.x");
      e[1] = std::make_unique<Expression>(c.from_y, c.order, w + "from.y");
      e[2] = std::make_unique<Expression>(c.to_x, c.order, w + "to.x");
      e[3] = std::make_unique<Expression>(c.to_y, c.order, w + "to.y");
    }
    expr_.push_back(std::move(e));
  }
}

void MediumPositions::sample(std::size_t channel, const Eigen::VectorXd& y, double t) {
  Loop& l = loops_.at(loop_of_.at(channel));
  if (y.size() != l.y.size())
    throw std::invalid_argument("position: a sample of " + std::to_string(y.size()) + " values, the plant has " +
                                std::to_string(l.y.size()));
  l.y = y;
  l.t = t;
}

std::pair<Point, Point> MediumPositions::at(std::size_t channel) const {
  const auto& e = expr_.at(channel);
  if (!e[0]) return {};
  const Loop& l = loops_[loop_of_[channel]];
  return {Point{e[0]->eval_checked(l.y, l.t), e[1]->eval_checked(l.y, l.t)},
          Point{e[2]->eval_checked(l.y, l.t), e[3]->eval_checked(l.y, l.t)}};
}

MediumFrame MediumPositions::place(MediumFrame f) const {
  const auto p = at(static_cast<std::size_t>(f.channel));
  f.from = p.first;
  f.to = p.second;
  return f;
}

}  // namespace ncs
