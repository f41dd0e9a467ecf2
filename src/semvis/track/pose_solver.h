// Normal equations of the weighted least squares for the pose update alpha (thesis eq. 4.11,
// 4.13): minimise sum_i w_i (J_i alpha - d_i)^2 over the N generator coefficients. Rows are
// accumulated into the N x N normal matrix (fixed size, allocation-free); the tracker solves them
// per group of coupled bodies (Tracker::SolveGroup, constrained_lsq.h).
#pragma once

#include <Eigen/Core>

namespace semvis {

template <int N>
struct NormalEquations {
  using Matrix = Eigen::Matrix<double, N, N>;
  using Vector = Eigen::Matrix<double, N, 1>;
  using Row = Eigen::Matrix<double, 1, N>;

  Matrix jtwj = Matrix::Zero();
  Vector jtwd = Vector::Zero();
  double dtwd = 0.0;
  double weight_sum = 0.0;
  int rows = 0;

  void Clear() { *this = NormalEquations(); }
  void Add(const Row& j, double d, double w) {
    jtwj.noalias() += w * j.transpose() * j;
    jtwd.noalias() += (w * d) * j.transpose();
    dtwd += w * d * d;
    weight_sum += w;
    ++rows;
  }
};

}  // namespace semvis
