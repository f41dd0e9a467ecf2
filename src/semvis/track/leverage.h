// Leverage of each row of a weighted least-squares problem (thesis sec. 4.6, eq. 4.37).
//
// For min_a sum_i w_i (j_i a - d_i)^2 the hat matrix is W^1/2 J (J^T W J)^+ J^T W^1/2; its
// diagonal h_ii (0 <= h_ii <= 1, sum = rank) is how much sample i's own residual decides its
// fitted value. A sample with a large h_ii pins a direction of the pose that few others see
// (the tip edges of a gripper arm are the only ones that fix y at 200x), so it must not be
// rejected as an outlier just because its residual is large: its residual is large precisely
// because the pose is off in that direction.
//
// Computed from a thin Householder QR with column pivoting of W^1/2 J B (B: an optional
// basis of the free directions, e.g. the null space of the optical-axis constraint), without
// the m x m hat matrix: h_ii is the squared norm of row i of the thin Q. Columns are scaled to
// unit norm first (translations in metres and rotations in radians differ by orders of
// magnitude); this leaves h unchanged and makes the rank tolerance meaningful. Cost
// O(m k^2) for k <= 6 columns; allocation-free once the buffers have grown to m rows.
// Hand-written because it is the tracker's hot loop and Eigen's QR allocates per call.
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

namespace semvis {

using JacobianRow = Eigen::Matrix<double, 1, 6>;

class LeverageQr {
 public:
  // Fills leverage[i] = h_ii for rows[i] * basis (6 x k, k <= 6) weighted by weights[i] >= 0
  // (rows with weight 0 get h = 0). Returns the numerical rank: pivots whose remaining
  // column norm falls below `relative_tolerance` times the largest are dropped.
  int Compute(std::span<const JacobianRow> rows, std::span<const double> weights,
              const Eigen::Ref<const Eigen::MatrixXd>& basis, std::span<double> leverage,
              double relative_tolerance = 1e-8);

 private:
  std::vector<double> a_;  // m x k, column-major: W^1/2 J B, then the Householder vectors
  std::vector<double> q_;  // m x rank, column-major: the thin Q
};

// Montgomery's cut-off for a high-leverage observation: h_ii > 2 p / m, twice the mean
// leverage (p = rank, m = rows with weight > 0).
inline double HighLeverageThreshold(int rank, int rows) {
  return rows > 0 ? 2.0 * rank / rows : 1.0;
}

}  // namespace semvis
