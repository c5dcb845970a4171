#include "controller/gains.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace ncs {
namespace {

void check_c(const Eigen::VectorXd& c) {
  if (c.size() == 0) throw std::invalid_argument("controller.c: expected at least one gain c_1 > 0, got none");
  for (Eigen::Index i = 0; i < c.size(); ++i) {
    if (!(std::isfinite(c[i]) && c[i] > 0.0)) {
      std::ostringstream os;
      os << "controller.c: expected c_" << (i + 1) << " > 0 (finite), got " << c[i];
      throw std::invalid_argument(os.str());
    }
  }
}

}  // namespace

Eigen::MatrixXd backstepping_gains(const Eigen::VectorXd& c) {
  check_c(c);
  const Eigen::Index n = c.size();
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  // Row vectors of coefficients over (x_1 - x_s, x_2, ..., x_n).
  Eigen::RowVectorXd z_prev = Eigen::RowVectorXd::Zero(n);
  Eigen::RowVectorXd z = Eigen::RowVectorXd::Zero(n);
  z(0) = 1.0;                             // (8) z_1 = x_1 (- x_s)
  A.row(0) = -c(0) * z;                   // (10) alpha_1 = -c_1 z_1
  for (Eigen::Index i = 1; i < n; ++i) {  // i is 0-based: computes alpha_{i+1}
    z_prev = z;
    z = -A.row(i - 1);
    z(i) += 1.0;                                                   // (9) z_{i+1} = x_{i+1} - alpha_i
    Eigen::RowVectorXd a = -c(i) * z - z_prev;                     // (11) -c_{i+1} z_{i+1} - z_i
    for (Eigen::Index k = 0; k < i; ++k) a(k + 1) += A(i - 1, k);  // (11) + sum_k d alpha_i/d x_k * x_{k+1}
    A.row(i) = a;
  }
  return A;
}

Eigen::MatrixXd backstepping_error_matrix(const Eigen::VectorXd& c) {
  const Eigen::MatrixXd A = backstepping_gains(c);
  const Eigen::Index n = c.size();
  Eigen::MatrixXd T = Eigen::MatrixXd::Identity(n, n);            // (8) row 0 = e_1
  for (Eigen::Index i = 1; i < n; ++i) T.row(i) -= A.row(i - 1);  // (9) z_i = x_i - alpha_{i-1}
  return T;
}

}  // namespace ncs
