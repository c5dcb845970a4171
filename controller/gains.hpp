// Constant partial derivatives of the backstepping virtual controls (10)-(11).
//
// With z_1 = x_1 - x_s (docs/paper/errata.md: set-point regulation) every alpha_i is linear in (x_1 - x_s, x_2, ...,
// x_i):
//   alpha_i(x) = sum_k A(i-1, k-1) * (x_k - x_s [k == 1]),
// so d alpha_i / d x_k = A(i-1, k-1) are constants depending only on c. They are derived by carrying alpha_i
// as a coefficient vector through (10)-(11), NOT by the printed Remark 1 recursion (wrong for i >= 3,
// docs/paper/errata.md).
#pragma once

#include <Eigen/Dense>

namespace ncs {

// n x n lower-triangular A with A(i-1, k-1) = d alpha_i / d x_k (i = 1..n, k = 1..i).
// Row n-1 is alpha_n, which the final control (12)/(24) uses. n = 1: A = [-c1]; n = 2: [[-c1, 0], [-1-c1 c2, -c1-c2]].
// Throws std::invalid_argument if c is empty or any c_i <= 0 (or not finite).
Eigen::MatrixXd backstepping_gains(const Eigen::VectorXd& c);

// n x n unit lower-triangular T with z = T * (x - x_s e_1), i.e. (8)-(9): row 0 = e_1, row i-1 = e_i - A.row(i-2).
// Its inverse maps errors back to states (Lemma 1, (27): x - x_s e_1 = T^{-1} z). Same validation as above.
Eigen::MatrixXd backstepping_error_matrix(const Eigen::VectorXd& c);

}  // namespace ncs
