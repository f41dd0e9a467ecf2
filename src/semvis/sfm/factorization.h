// Missing-data matrix factorization for affine structure from motion (thesis sec. 5.1.2).
//
// Solves min_{A,B} ||W .* (M - A B^T)||_F^2 (eq. 5.6) with A: 2F x R (cameras, one pair of rows
// per frame) and B: P x R (points). With `affine`, B's last column is fixed to ones, so A's last
// column is the per-row translation and A[:, :R-1] B[:, :R-1]^T the rotational part (eq. 5.8).
// The solution is defined up to the gauge A -> A G, B -> B G^-T (affine: G keeps B's ones).
//
// Pipeline: a batch start (Tomasi-Kanade, eq. 5.3, on complete data; Camera Basis Constraints,
// eqs. 5.7-5.19 after Tardif et al. 2007, otherwise), then a second-order refinement:
// Levenberg-Marquardt on the variable-projection cost f(A) = min_B ||W .* (M - A B^T)||^2 with
// the Ruhe-Wedin (RW2) Gauss-Newton matrix, the gauge projected out and A retracted to
// orthonormal columns (Hong & Fitzgibbon 2015, "Secrets of matrix factorization"), and optional
// restarts from perturbed and random starts, keeping the lowest cost.
// rms = sqrt(||W .* (M - A B^T)||_F^2 / nnz(W)), nnz counting scalar entries; pixels.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "semvis/sfm/measurement_matrix.h"

namespace semvis {

struct FactorizationOptions {
  int rank = 4;                 // R; affine SfM: 4 (3D + translation)
  bool affine = true;           // last column of B fixed to ones (translation)
  int max_iterations = 300;     // LM iterations per start (accepted or rejected steps)
  double tolerance = 1e-12;     // stop when an accepted step lowers the cost by less (relative)
  int restarts = 0;             // extra starts: perturbed batch start, random starts
  std::uint64_t seed = 1;       // for the restarts
  int block_frames = 3;         // CBC: consecutive frames per complete sub-block
  int min_block_points = 0;     // CBC: points a sub-block needs; 0: 2 * rank
  bool Check() const;
};

struct FactorizationResult {
  Eigen::MatrixXd a;            // 2F x R
  Eigen::MatrixXd b;            // P x R (affine: last column ones)
  double rms = 0.0;             // pixels
  int iterations = 0;           // LM iterations of the returned run
  int total_iterations = 0;     // over all starts
  bool converged = false;       // the returned run met the tolerance
  int best_start = 0;           // 0: the batch start, k: restart k
  double start_rms = 0.0;       // rms of the batch start
  std::string message;
};

// rms = sqrt(||W .* (M - A B^T)||^2 / nnz(W)).
double FactorizationRms(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                        const Eigen::MatrixXd& b);

// Per-point linear least squares on the observed rows ("triangulation"): B = argmin given A.
// Affine: B's last column is ones and A's last column the translation. Points seen in fewer
// rows than there are free unknowns get the minimum-norm solution.
Eigen::MatrixXd SolveStructure(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                               bool affine);

// Tomasi-Kanade (eq. 5.3): SVD of the complete M (affine: of M minus its row means, which are
// the translations). Globally optimal on complete data. Throws if data is missing.
FactorizationResult TomasiKanade(const MeasurementMatrix& data, const FactorizationOptions& options);

// Camera Basis Constraints (Tardif et al. 2007; eqs. 5.7-5.19): complete sub-blocks of
// consecutive frames, the SVD basis of each (centred, eq. 5.10, when affine), the sparse
// least-squares alignment of the bases with the gauge fixed on R rows (eqs. 5.14-5.16), the joint
// translation (eqs. 5.17-5.18), frames no block covers resected, then triangulation. Needs an even
// number of rows (a frame is seen when both its rows are). On failure (no blocks, a disconnected
// chain) returns converged = false and says why in `message`.
FactorizationResult CameraBasisConstraints(const MeasurementMatrix& data,
                                           const FactorizationOptions& options);

// One LM / VarPro refinement from the cameras `a_start` (2F x R); B is eliminated exactly.
FactorizationResult RefineFactorization(const MeasurementMatrix& data,
                                        const Eigen::MatrixXd& a_start,
                                        const FactorizationOptions& options);

// Batch start (Tomasi-Kanade when complete, CBC otherwise, a random start if CBC fails), then
// refinement, then `restarts` more refinements; returns the lowest-cost run.
FactorizationResult Factorize(const MeasurementMatrix& data, const FactorizationOptions& options);

}  // namespace semvis
