// Helpers shared by the unit tests.
#pragma once

#include <initializer_list>

#include <Eigen/Dense>

namespace ncs::testing {

// An Eigen vector from a list: vec({1, 2.5}).
inline Eigen::VectorXd vec(std::initializer_list<double> v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (double e : v) x[i++] = e;
  return x;
}

}  // namespace ncs::testing
