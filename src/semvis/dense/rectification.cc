#include "semvis/dense/rectification.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "semvis/core/check.h"

namespace semvis {

namespace {

Eigen::Vector2d ApplyHomography(const Eigen::Matrix3d& h, const Eigen::Vector2d& u) {
  const Eigen::Vector3d p = h * u.homogeneous();
  return p.head<2>() / p.z();
}

Eigen::Matrix3d Translation(double x, double y) {
  Eigen::Matrix3d t = Eigen::Matrix3d::Identity();
  t(0, 2) = x;
  t(1, 2) = y;
  return t;
}

// Affine rectification (see the header): rows m^T u with m_a^T A_a = m_b^T A_b; columns agree
// on the plane through `reference` perpendicular to the mean viewing direction.
Rectification RectifyAffine(const ViewCamera& a, const ViewCamera& b,
                            const Eigen::Vector3d& reference) {
  const Eigen::Matrix<double, 2, 3> A_a = a.P.topLeftCorner<2, 3>();
  const Eigen::Matrix<double, 2, 3> A_b = b.P.topLeftCorner<2, 3>();
  const Eigen::Vector2d t_a = a.P.topRightCorner<2, 1>();
  const Eigen::Vector2d t_b = b.P.topRightCorner<2, 1>();
  Eigen::MatrixXd n(3, 4);  // dynamic: GCC 12 misreads the fixed-size SVD's initialisation
  n << A_a.transpose(), -A_b.transpose();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(n, Eigen::ComputeFullV);
  Eigen::Vector4d m = svd.matrixV().col(3);
  // A null space of dimension > 1 means the viewing directions coincide: no baseline.
  SEMVIS_CHECK(svd.singularValues()(2) > 1e-9 * svd.singularValues()(0),
               "the two cameras have no baseline (parallel viewing directions)");
  m /= m.head<2>().norm();
  if (m.y() < 0 || (m.y() == 0 && m.x() < 0)) m = -m;  // the smaller rotation of image a
  const Eigen::Vector2d m_a = m.head<2>(), m_b = m.tail<2>();
  const Eigen::Vector2d n_a(m_a.y(), -m_a.x());  // [n_a^T; m_a^T] is a rotation

  Eigen::Vector3d w = a.viewing_direction + b.viewing_direction;
  w.normalize();
  Eigen::Vector3d e1 = w.unitOrthogonal();
  Eigen::Matrix<double, 3, 2> e;
  e << e1, w.cross(e1);
  const Eigen::Matrix2d Ab_e = A_b * e, Aa_e = A_a * e;
  const Eigen::Vector2d n_b = Ab_e.transpose().fullPivLu().solve(Aa_e.transpose() * n_a);

  Rectification r;
  r.rectified_from_a << n_a.x(), n_a.y(), 0, m_a.x(), m_a.y(), 0, 0, 0, 1;
  const double c_y = m_a.dot(t_a) - m_b.dot(t_b);
  const double c_x = n_a.dot(A_a * reference + t_a) - n_b.dot(A_b * reference + t_b);
  r.rectified_from_b << n_b.x(), n_b.y(), c_x, m_b.x(), m_b.y(), c_y, 0, 0, 1;
  SEMVIS_CHECK(std::abs(r.rectified_from_b.topLeftCorner<2, 2>().determinant()) > 1e-9,
               "the two cameras have no baseline (degenerate rectification)");
  return r;
}

// cv::stereoRectify on K [R T] cameras; rows made horizontal (the caller zeroes the reference
// point's disparity).
Rectification RectifyPerspective(const ViewCamera& a, const ViewCamera& b, int width,
                                 int height) {
  // P = K [R T] with K = [f 0 cx; 0 f cy; 0 0 1]: P_1 - cx P_3 = f [R_1 T_1], |R_1| = 1.
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  const auto decompose = [&](const ViewCamera& c, Eigen::Matrix3d* k, Eigen::Matrix3d* rot,
                             Eigen::Vector3d* t) {
    const Eigen::Matrix3d m = c.P.leftCols<3>();
    const double focal = (m.row(0) - centre.x() * m.row(2)).norm();
    k->setIdentity();
    (*k)(0, 0) = (*k)(1, 1) = focal;
    (*k)(0, 2) = centre.x();
    (*k)(1, 2) = centre.y();
    *rot = k->inverse() * m;
    *t = k->inverse() * c.P.col(3);
  };
  Eigen::Matrix3d k_a, r_a, k_b, r_b;
  Eigen::Vector3d t_a, t_b;
  decompose(a, &k_a, &r_a, &t_a);
  decompose(b, &k_b, &r_b, &t_b);
  const Eigen::Matrix3d r_ba = r_b * r_a.transpose();
  const Eigen::Vector3d t_ba = t_b - r_ba * t_a;
  SEMVIS_CHECK(t_ba.norm() > 0, "the two cameras have no baseline (same centre)");
  cv::Mat K1, K2, R, T, R1, R2, P1, P2, Q;
  cv::eigen2cv(k_a, K1);
  cv::eigen2cv(k_b, K2);
  cv::eigen2cv(r_ba, R);
  cv::eigen2cv(t_ba, T);
  cv::stereoRectify(K1, cv::Mat(), K2, cv::Mat(), cv::Size(width, height), R, T, R1, R2, P1, P2,
                    Q, cv::CALIB_ZERO_DISPARITY, -1);
  Eigen::Matrix3d e_r1, e_r2;
  Eigen::Matrix<double, 3, 4> e_p1, e_p2;
  cv::cv2eigen(R1, e_r1);
  cv::cv2eigen(R2, e_r2);
  cv::cv2eigen(P1, e_p1);
  cv::cv2eigen(P2, e_p2);
  Rectification r;
  r.rectified_from_a = e_p1.leftCols<3>() * e_r1 * k_a.inverse();
  r.rectified_from_b = e_p2.leftCols<3>() * e_r2 * k_b.inverse();
  if (std::abs(e_p2(1, 3)) > std::abs(e_p2(0, 3))) {  // vertical baseline: transpose both
    Eigen::Matrix3d swap;
    swap << 0, 1, 0, 1, 0, 0, 0, 0, 1;
    r.rectified_from_a = swap * r.rectified_from_a;
    r.rectified_from_b = swap * r.rectified_from_b;
  }
  return r;
}

}  // namespace

ViewCamera CameraOfFrame(const Reconstruction& reconstruction, int frame, int width, int height) {
  SEMVIS_CHECK(frame >= 0 && frame < static_cast<int>(reconstruction.frames.size()),
               "frame " << frame << " out of range (" << reconstruction.frames.size() << " frames)");
  SEMVIS_CHECK(width > 0 && height > 0, "image size must be positive, got " << width << "x" << height);
  const ReconstructedFrame& f = reconstruction.frames[frame];
  ViewCamera c;
  c.viewing_direction = f.camera_from_world.row(2).transpose().normalized();
  if (reconstruction.camera_model == "perspective") {
    SEMVIS_CHECK(reconstruction.focal_length_px > 0,
                 "perspective reconstruction without a focal length");
    Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
    k(0, 0) = k(1, 1) = reconstruction.focal_length_px;
    k(0, 2) = 0.5 * (width - 1);
    k(1, 2) = 0.5 * (height - 1);
    c.P << k * f.camera_from_world, k * f.translation;
    c.affine = false;
  } else {
    c.P.topLeftCorner<2, 3>() = f.Linear();
    c.P.topRightCorner<2, 1>() = f.translation_px;
    c.P(2, 3) = 1.0;
  }
  return c;
}

double BaselineAngle(const ViewCamera& a, const ViewCamera& b) {
  return std::acos(std::clamp(a.viewing_direction.dot(b.viewing_direction), -1.0, 1.0));
}

Eigen::Vector2d Rectification::ToRectifiedA(const Eigen::Vector2d& u_a) const {
  return ApplyHomography(rectified_from_a, u_a);
}
Eigen::Vector2d Rectification::ToRectifiedB(const Eigen::Vector2d& u_b) const {
  return ApplyHomography(rectified_from_b, u_b);
}
Eigen::Vector2d Rectification::FromRectifiedA(const Eigen::Vector2d& r) const {
  return ApplyHomography(a_from_rectified, r);
}
Eigen::Vector2d Rectification::FromRectifiedB(const Eigen::Vector2d& r) const {
  return ApplyHomography(b_from_rectified, r);
}
void Rectification::UpdateInverses() {
  a_from_rectified = rectified_from_a.inverse();
  b_from_rectified = rectified_from_b.inverse();
}

Rectification RectifyPair(const ViewCamera& a, const ViewCamera& b, int width, int height,
                          const Eigen::Vector3d& reference_point) {
  SEMVIS_CHECK(a.affine == b.affine, "the two cameras are of different models");
  SEMVIS_CHECK(width > 0 && height > 0, "image size must be positive, got " << width << "x" << height);
  SEMVIS_CHECK(BaselineAngle(a, b) > 1e-6, "the two cameras have no baseline (parallel viewing directions)");
  Rectification r = a.affine ? RectifyAffine(a, b, reference_point)
                             : RectifyPerspective(a, b, width, height);
  // Zero disparity at the reference point (already so for affine cameras).
  const double d = r.ToRectifiedA(a.Project(reference_point)).x() -
                   r.ToRectifiedB(b.Project(reference_point)).x();
  r.rectified_from_b = Translation(d, 0) * r.rectified_from_b;
  // Canvas: both images' corners, one shift for both (keeps rows and disparities).
  double lo_x = INFINITY, lo_y = INFINITY, hi_x = -INFINITY, hi_y = -INFINITY;
  for (const Eigen::Matrix3d* h : {&r.rectified_from_a, &r.rectified_from_b}) {
    for (const Eigen::Vector2d& corner :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(width - 1, 0), Eigen::Vector2d(0, height - 1),
          Eigen::Vector2d(width - 1, height - 1)}) {
      const Eigen::Vector2d p = ApplyHomography(*h, corner);
      lo_x = std::min(lo_x, p.x());
      lo_y = std::min(lo_y, p.y());
      hi_x = std::max(hi_x, p.x());
      hi_y = std::max(hi_y, p.y());
    }
  }
  const double max_side = 3.0 * std::max(width, height);
  r.rectified_from_a = Translation(-std::floor(lo_x), -std::floor(lo_y)) * r.rectified_from_a;
  r.rectified_from_b = Translation(-std::floor(lo_x), -std::floor(lo_y)) * r.rectified_from_b;
  r.width = static_cast<int>(std::min(max_side, std::ceil(hi_x) - std::floor(lo_x) + 1));
  r.height = static_cast<int>(std::min(max_side, std::ceil(hi_y) - std::floor(lo_y) + 1));
  r.UpdateInverses();
  return r;
}

Eigen::Vector3d Triangulate(const ViewCamera& a, const ViewCamera& b, const Eigen::Vector2d& u_a,
                            const Eigen::Vector2d& u_b) {
  Eigen::Matrix<double, 4, 4> rows;
  rows.row(0) = u_a.x() * a.P.row(2) - a.P.row(0);
  rows.row(1) = u_a.y() * a.P.row(2) - a.P.row(1);
  rows.row(2) = u_b.x() * b.P.row(2) - b.P.row(0);
  rows.row(3) = u_b.y() * b.P.row(2) - b.P.row(1);
  const Eigen::Matrix<double, 4, 3> m = rows.leftCols<3>();
  const Eigen::Vector4d rhs = -rows.col(3);
  return (m.transpose() * m).ldlt().solve(m.transpose() * rhs);
}

PairTriangulator::PairTriangulator(const ViewCamera& a, const ViewCamera& b)
    : a_(a), b_(b), affine_(a.affine && b.affine) {
  if (!affine_) return;
  Eigen::Matrix<double, 4, 3> m;
  m << a.P.topLeftCorner<2, 3>(), b.P.topLeftCorner<2, 3>();
  pseudo_inverse_ = (m.transpose() * m).inverse() * m.transpose();
  offset_ << a.P.topRightCorner<2, 1>(), b.P.topRightCorner<2, 1>();
}

Eigen::Vector3d PairTriangulator::operator()(const Eigen::Vector2d& u_a,
                                             const Eigen::Vector2d& u_b) const {
  if (!affine_) return Triangulate(a_, b_, u_a, u_b);
  Eigen::Vector4d u;
  u << u_a, u_b;
  return pseudo_inverse_ * (u - offset_);
}

}  // namespace semvis
