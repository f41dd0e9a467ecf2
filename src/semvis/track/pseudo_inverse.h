// The pose update's solve before constraints came in, kept as a reference for the constrained
// solver's tests and benchmark: the pseudo-inverse of the column-scaled normal matrix
// (translations in metres and rotations in radians differ by orders of magnitude), singular
// values below `relative_cutoff` times the largest taken as zero, so a rank-deficient J (eq. 4.11
// remark) gives the minimum-norm update.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>
#include <cmath>

namespace semvis {

template <int N>
Eigen::Matrix<double, N, N> PseudoInverse(const Eigen::Matrix<double, N, N>& a,
                                          int* rank = nullptr, double relative_cutoff = 1e-9) {
  Eigen::Matrix<double, N, 1> scale;
  for (int i = 0; i < N; ++i) scale(i) = a(i, i) > 0 ? 1.0 / std::sqrt(a(i, i)) : 0.0;
  const Eigen::Matrix<double, N, N> scaled = scale.asDiagonal() * a * scale.asDiagonal();
  Eigen::JacobiSVD<Eigen::Matrix<double, N, N>> svd(scaled, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  Eigen::Matrix<double, N, 1> inv = Eigen::Matrix<double, N, 1>::Zero();
  int r = 0;
  for (int i = 0; i < N; ++i) {
    if (s(0) > 0 && s(i) > relative_cutoff * s(0)) {
      inv(i) = 1.0 / s(i);
      ++r;
    }
  }
  if (rank) *rank = r;
  return scale.asDiagonal() * (svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose()) *
         scale.asDiagonal();
}

}  // namespace semvis
