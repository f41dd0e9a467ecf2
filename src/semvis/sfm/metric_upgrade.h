// Euclidean (metric) upgrade of an affine factorization (thesis eqs. 5.4-5.5).
//
// Given M ~ A B^T with A = [A' t] (2F x 4) and B = [X' 1] (P x 4), finds Q (3x3) such that each
// frame's rows r1, r2 of A' Q satisfy |r1| = |r2| and r1 . r2 = 0 (scaled orthography): the
// symmetric L = Q Q^T solves a homogeneous linear least-squares problem (2 equations per frame),
// is made positive definite (nearest PSD), and Q = L^(1/2). Then A' Q = s_f R_f.topRows<2>(),
// points X = Q^-1 X'. The world frame is fixed by R_0 = I and by the mean scale being 1 (world
// units are pixels at the mean magnification); the affine depth-reversal (Necker) ambiguity
// remains: mirroring the world through a plane containing the viewing direction fits equally.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace semvis {

struct MetricUpgradeResult {
  bool ok = false;
  std::string message;
  Eigen::Matrix3d q = Eigen::Matrix3d::Identity();   // A'_metric = A' Q
  std::vector<Eigen::Matrix3d> camera_from_world;    // R_f: rows 1-2 from A' Q, row 3 = cross
  std::vector<double> scales;                        // s_f, pixels per world unit
  std::vector<Eigen::Vector2d> translations;         // t_f, pixels
  Eigen::Matrix3Xd points;                           // X_p in the world frame
  // RMS over frames of (|r1|^2 - |r2|^2, 2 r1.r2) / (|r1|^2 + |r2|^2): 0 for exact cameras.
  double orthonormality_rms = 0.0;
};

// a: 2F x 4 affine cameras, b: P x 4 with last column ones (an affine factorization, any gauge).
// Throws InvalidArgument for wrong shapes; an ambiguous or failed upgrade (too few or
// degenerate views) comes back with ok = false and the reason.
MetricUpgradeResult MetricUpgrade(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b);

// Rotation angle of target_from_source = R_target R_source^T, radians in [0, pi].
double RelativeRotationAngle(const Eigen::Matrix3d& target_from_world,
                             const Eigen::Matrix3d& source_from_world);

}  // namespace semvis
