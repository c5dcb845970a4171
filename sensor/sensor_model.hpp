// The sensor of Fig. 1: samples x(t_k) and adds seeded Gaussian noise (none by default).
#pragma once

#include <cstdint>
#include <random>

#include <Eigen/Dense>

#include "sensor/sensor_config.hpp"

namespace ncs {

class SensorModel {
 public:
  explicit SensorModel(const SensorConfig& cfg) : cfg_(cfg), rng_(cfg.seed) {}
  // y_k = x(t_k) + w_k, w_k ~ N(0, noise_std^2) per component, drawn in component order.
  Eigen::VectorXd measure(const Eigen::VectorXd& x) {
    if (cfg_.noise_std == 0.0) return x;
    Eigen::VectorXd y = x;
    for (Eigen::Index i = 0; i < y.size(); ++i) y(i) += cfg_.noise_std * normal_(rng_);
    return y;
  }

 private:
  SensorConfig cfg_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace ncs
