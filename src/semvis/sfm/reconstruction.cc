#include "semvis/sfm/reconstruction.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {

void FitRotationAxis(Reconstruction& reconstruction) {
  std::vector<ReconstructedFrame>& frames = reconstruction.frames;
  if (frames.empty()) return;
  std::vector<Eigen::Vector3d> steps;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (std::size_t f = 1; f < frames.size(); ++f) {
    const Eigen::AngleAxisd step(frames[f].camera_from_world *
                                 frames[f - 1].camera_from_world.transpose());
    steps.push_back(step.angle() * step.axis());
    scatter += steps.back() * steps.back().transpose();
  }
  frames[0].angle_rad = 0.0;
  if (steps.empty()) return;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(scatter);
  Eigen::Vector3d axis = eigen.eigenvectors().col(2);
  double turn = 0;
  for (const Eigen::Vector3d& w : steps) turn += w.dot(axis);
  if (turn < 0) axis = -axis;
  double off_axis_sq = 0;
  for (std::size_t f = 1; f < frames.size(); ++f) {
    const Eigen::Vector3d& w = steps[f - 1];
    frames[f].angle_rad = frames[f - 1].angle_rad + w.dot(axis);
    off_axis_sq += (w - w.dot(axis) * axis).squaredNorm();
  }
  reconstruction.axis = axis;
  reconstruction.axis_rms_rad = std::sqrt(off_axis_sq / steps.size());
}

void MirrorDepth(Reconstruction& reconstruction) {
  SEMVIS_CHECK(reconstruction.camera_model != "perspective",
               "MirrorDepth: a perspective reconstruction has no depth-reversed twin");
  const Eigen::Matrix3d d = Eigen::Vector3d(1, 1, -1).asDiagonal();
  for (ReconstructedPoint& point : reconstruction.points) point.position = d * point.position;
  for (ReconstructedFrame& frame : reconstruction.frames) {
    frame.camera_from_world = d * frame.camera_from_world * d;
  }
  FitRotationAxis(reconstruction);
}

std::vector<double> PositionSigmas(const Reconstruction& reconstruction,
                                   const MeasurementMatrix& observations) {
  const int frames = observations.Frames();
  SEMVIS_CHECK(frames == static_cast<int>(reconstruction.frames.size()),
               "PositionSigmas: " << frames << " frames of observations for "
                                  << reconstruction.frames.size() << " cameras");
  std::vector<double> sigma(observations.Cols());
  for (int k = 0; k < observations.Cols(); ++k) {
    Eigen::Matrix3d information = Eigen::Matrix3d::Zero();
    for (int f = 0; f < frames; ++f) {
      if (observations.w(2 * f, k) == 0) continue;
      const ReconstructedFrame& frame = reconstruction.frames[f];
      const Eigen::Matrix<double, 2, 3> a = frame.Linear();
      information += a.transpose() * a;
    }
    const double smallest =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(information).eigenvalues()(0);
    sigma[k] = smallest > 0 ? 1 / std::sqrt(smallest) : std::numeric_limits<double>::infinity();
  }
  return sigma;
}

}  // namespace semvis
