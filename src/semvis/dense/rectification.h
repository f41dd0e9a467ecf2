// Cameras of a reconstruction as 3x4 projections, and the rectification of a stereo pair.
//
// ViewCamera: pixel ~ P [X; 1] (X world units). Scaled orthographic (sfm/affine_camera.h):
// P = [s R.topRows<2>() t; 0 0 0 1]. Perspective (sfm/pipeline.h): P = K [R T],
// K = [f 0 cx; 0 f cy; 0 0 1], (cx, cy) = ((W - 1) / 2, (H - 1) / 2).
//
// Rectification: homographies rectified_from_a and rectified_from_b (affine ones for affine
// cameras) after which every world point lands on the same row in both images; the disparity
// d = x_a - x_b is zero at `reference_point` (the sparse centroid).
// Affine cameras (the epipolar lines of each image are parallel): rows are the direction
// m^T u with m_a^T A_a = m_b^T A_b (the one-dimensional null space of [A_a^T, -A_b^T]), so
// rectified a is a rotation of image a; rectified b gets the affine map that agrees with
// rectified a on the plane through the reference point perpendicular to the mean viewing
// direction (a rotation and shear of image b).
// Perspective cameras: cv::stereoRectify (zero distortion), transposed when the baseline is
// vertical, and shifted so that the reference point has zero disparity.
// The canvas is the bounding box of both warped images (limited to 3x the image's side).
#pragma once

#include <Eigen/Core>

#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct ViewCamera {
  Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero();
  bool affine = true;
  Eigen::Vector3d viewing_direction = Eigen::Vector3d::UnitZ();  // world frame, unit

  Eigen::Vector2d Project(const Eigen::Vector3d& x_in_world) const {
    const Eigen::Vector3d h = P.leftCols<3>() * x_in_world + P.col(3);
    return h.head<2>() / h.z();
  }
};

// Throws InvalidArgument for a frame index out of range or a non-positive image size, and for a
// perspective reconstruction without a focal length.
ViewCamera CameraOfFrame(const Reconstruction& reconstruction, int frame, int width, int height);

// Angle between the viewing directions, radians.
double BaselineAngle(const ViewCamera& a, const ViewCamera& b);

struct Rectification {
  Eigen::Matrix3d rectified_from_a = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d rectified_from_b = Eigen::Matrix3d::Identity();
  // Their inverses, which FromRectifiedA / B use (RectifyPair sets them; call UpdateInverses
  // after changing the two above).
  Eigen::Matrix3d a_from_rectified = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d b_from_rectified = Eigen::Matrix3d::Identity();
  int width = 0, height = 0;  // canvas, pixels

  void UpdateInverses();

  Eigen::Vector2d ToRectifiedA(const Eigen::Vector2d& u_a) const;
  Eigen::Vector2d ToRectifiedB(const Eigen::Vector2d& u_b) const;
  Eigen::Vector2d FromRectifiedA(const Eigen::Vector2d& r) const;
  Eigen::Vector2d FromRectifiedB(const Eigen::Vector2d& r) const;
};

// Both images width x height. Throws InvalidArgument when the cameras are of different models or
// have no baseline (parallel viewing directions).
Rectification RectifyPair(const ViewCamera& a, const ViewCamera& b, int width, int height,
                          const Eigen::Vector3d& reference_point);

// Least-squares triangulation (DLT rows u P_3 - P_1, v P_3 - P_2 of both cameras, solved for X;
// exact for affine cameras) of the pixel u_a in a and u_b in b.
Eigen::Vector3d Triangulate(const ViewCamera& a, const ViewCamera& b, const Eigen::Vector2d& u_a,
                            const Eigen::Vector2d& u_b);

// The same for many pixels of one pair: for affine cameras the rows do not depend on the pixel,
// so X = M^+ ([u_a; u_b] - [t_a; t_b]) with M^+ computed once.
class PairTriangulator {
 public:
  PairTriangulator() = default;
  PairTriangulator(const ViewCamera& a, const ViewCamera& b);
  Eigen::Vector3d operator()(const Eigen::Vector2d& u_a, const Eigen::Vector2d& u_b) const;

 private:
  ViewCamera a_, b_;
  bool affine_ = false;
  Eigen::Matrix<double, 3, 4> pseudo_inverse_ = Eigen::Matrix<double, 3, 4>::Zero();
  Eigen::Vector4d offset_ = Eigen::Vector4d::Zero();
};

}  // namespace semvis
