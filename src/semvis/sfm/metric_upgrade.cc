#include "semvis/sfm/metric_upgrade.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// x^T L y as a row over vech(L) = [L00 L11 L22 L01 L02 L12].
Eigen::Matrix<double, 1, 6> QuadraticRow(const Eigen::Vector3d& x, const Eigen::Vector3d& y) {
  Eigen::Matrix<double, 1, 6> row;
  row << x(0) * y(0), x(1) * y(1), x(2) * y(2), x(0) * y(1) + x(1) * y(0),
      x(0) * y(2) + x(2) * y(0), x(1) * y(2) + x(2) * y(1);
  return row;
}

// Closest s * [orthonormal rows] to the 2x3 camera: the polar factor (M M^T)^(-1/2) M, with s the
// mean singular value; completed by the cross product.
Eigen::Matrix3d RotationFromRows(const Eigen::Matrix<double, 2, 3>& rows, double* scale) {
  const Eigen::Matrix2d gram = rows * rows.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(gram);
  const Eigen::Vector2d sigma = eigen.eigenvalues().cwiseMax(1e-300).cwiseSqrt();
  *scale = sigma.mean();
  const Eigen::Matrix2d inverse_root =
      eigen.eigenvectors() * sigma.cwiseInverse().asDiagonal() * eigen.eigenvectors().transpose();
  const Eigen::Matrix<double, 2, 3> polar = inverse_root * rows;
  Eigen::Matrix3d r;
  r.row(0) = polar.row(0);
  r.row(1) = polar.row(1);
  r.row(2) = polar.row(0).cross(polar.row(1));
  return r;
}

}  // namespace

double RelativeRotationAngle(const Eigen::Matrix3d& target_from_world,
                             const Eigen::Matrix3d& source_from_world) {
  const Eigen::Matrix3d relative = target_from_world * source_from_world.transpose();
  // Robust for small and large angles: atan2 of the skew part's norm and the trace.
  const Eigen::Vector3d skew(relative(2, 1) - relative(1, 2), relative(0, 2) - relative(2, 0),
                             relative(1, 0) - relative(0, 1));
  return std::atan2(0.5 * skew.norm(), 0.5 * (relative.trace() - 1.0));
}

MetricUpgradeResult MetricUpgrade(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  SEMVIS_CHECK(a.cols() == 4 && a.rows() >= 2 && a.rows() % 2 == 0,
               "metric upgrade needs 2F x 4 affine cameras, got " << a.rows() << " x "
                                                                  << a.cols());
  SEMVIS_CHECK(b.cols() == 4, "metric upgrade needs P x 4 points [X 1], got " << b.rows() << " x "
                                                                              << b.cols());
  SEMVIS_CHECK(a.allFinite() && b.allFinite(), "metric upgrade: factors are not finite");
  const int num_frames = static_cast<int>(a.rows() / 2);
  MetricUpgradeResult result;

  // Eq. 5.4: two homogeneous equations per frame in L = Q Q^T. Rows are normalised per frame so
  // that frames of different scale weigh alike.
  Eigen::MatrixXd system(2 * num_frames, 6);
  for (int f = 0; f < num_frames; ++f) {
    const Eigen::Vector3d x = a.row(2 * f).head<3>().transpose();
    const Eigen::Vector3d y = a.row(2 * f + 1).head<3>().transpose();
    const double weight = 1.0 / std::max(x.squaredNorm() + y.squaredNorm(), 1e-300);
    system.row(2 * f) = weight * (QuadraticRow(x, x) - QuadraticRow(y, y));
    system.row(2 * f + 1) = weight * QuadraticRow(x, y);
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(system, Eigen::ComputeFullV);
  const Eigen::VectorXd sigma = svd.singularValues();
  if (sigma.size() < 6 || !(sigma(4) > 1e-8 * sigma(0))) {
    result.message = "metric upgrade is ambiguous: the views do not constrain the metric (" +
                     std::to_string(num_frames) + " frames)";
    return result;
  }
  Eigen::Matrix<double, 6, 1> l = svd.matrixV().col(5);
  Eigen::Matrix3d big_l;
  big_l << l(0), l(3), l(4), l(3), l(1), l(5), l(4), l(5), l(2);
  if (big_l.trace() < 0) big_l = -big_l;

  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(big_l);
  Eigen::Vector3d values = eigen.eigenvalues();
  std::ostringstream message;
  message << "metric upgrade";
  if (!(values(0) > 1e-9 * values(2))) {
    message << "; L not positive definite (eigenvalues " << values.transpose()
            << "), nearest PSD used";
    values = values.cwiseMax(1e-9 * values(2));
  }
  Eigen::Matrix3d q = eigen.eigenvectors() * values.cwiseSqrt().asDiagonal();

  // Gauge: first frame's rotation the identity, mean scale one.
  const Eigen::Matrix<double, 2, 3> first = a.topLeftCorner<2, 3>() * q;
  double first_scale = 1.0;
  Eigen::Matrix3d first_rotation = RotationFromRows(first, &first_scale);
  if (first_rotation.determinant() < 0) first_rotation = -first_rotation;
  q = q * first_rotation.transpose();
  double mean_scale = 0.0;
  for (int f = 0; f < num_frames; ++f) {
    mean_scale += (a.block<2, 3>(2 * f, 0) * q).rowwise().norm().mean();
  }
  mean_scale /= num_frames;
  if (!(mean_scale > 0.0) || !std::isfinite(mean_scale)) {
    result.message = "metric upgrade failed: degenerate cameras";
    return result;
  }
  q /= mean_scale;

  double residual2 = 0.0;
  for (int f = 0; f < num_frames; ++f) {
    const Eigen::Matrix<double, 2, 3> rows = a.block<2, 3>(2 * f, 0) * q;
    const double n1 = rows.row(0).squaredNorm();
    const double n2 = rows.row(1).squaredNorm();
    const double sum = std::max(n1 + n2, 1e-300);
    const double e1 = (n1 - n2) / sum;
    const double e2 = 2.0 * rows.row(0).dot(rows.row(1)) / sum;
    residual2 += e1 * e1 + e2 * e2;
    double scale = 0.0;
    result.camera_from_world.push_back(RotationFromRows(rows, &scale));
    result.scales.push_back(scale);
    result.translations.emplace_back(a(2 * f, 3), a(2 * f + 1, 3));
  }
  result.orthonormality_rms = std::sqrt(residual2 / num_frames);
  const Eigen::Matrix3d q_inverse = q.inverse();
  result.points = q_inverse * b.leftCols<3>().transpose();
  result.q = q;
  result.ok = result.points.allFinite();
  message << ": orthonormality rms " << result.orthonormality_rms;
  result.message = result.ok ? message.str() : "metric upgrade failed: non-finite points";
  return result;
}

}  // namespace semvis
