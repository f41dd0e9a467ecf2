// Constraints on the tracker's pose update (thesis sec. 4.4, eq. 4.15-4.30).
//
// The update of every body is a twist alpha_b in its own model frame (H_b <- H_b Exp(alpha_b),
// eq. 4.12; [v w], SI units). Coupled bodies are solved together, x = [alpha_1; alpha_2; ...],
// subject to equality rows E x = 0 and inequality rows C x <= c, each built at the current poses:
// - planar (eq. 4.16-4.17): no translation along the plane normal n (model frame) and no rotation
//   about axes perpendicular to it;
// - optical axis (eq. 4.18-4.22): no translation along the camera's z axis, c Ad(H) alpha = 0;
//   one row per group of linked bodies (the link carries it to the others up to their free
//   directions; a second, nearly dependent row would lock a free direction);
// - linked (eq. 4.23-4.26): body b moves with body a except along `free` twist directions given
//   in a's model frame, c alpha_a - c Ad(H_a^-1 H_b) alpha_b = 0 for every c orthogonal to them
//   (the gripper's arms move together except along the opening direction);
// - kinematics (eq. 4.27-4.28): the body is a manipulator's end effector; its update lies in the
//   span of the body Jacobian's columns xi_i^+ = Ad^-1(e^{xi_i theta_i} ... e^{xi_n theta_n} H)
//   xi_i, with H = station_from_model at theta = 0. Eq. 4.29 (K^T alpha = K^T K) needs the joint
//   step of every image, which the tracker does not receive; the span is what the joint twists
//   alone give (a PPR stage: two translations and one rotation);
// - direction (eq. 4.30): each component of alpha has the sign of K (zero components free);
// - inequality: a general row, twist . alpha_b <= max (SI), e.g. a bound on the step per image.
// SE(2) mode (update [v1 v2 w]) accepts linked, direction and inequality constraints.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"

namespace semvis {

enum class ConstraintType { kPlanar, kOpticalAxis, kLinked, kKinematics, kDirection, kInequality };
const char* ConstraintTypeName(ConstraintType type);

struct Joint {
  Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();  // station frame, [v w]
  double position = 0.0;  // theta, m or rad
};

struct TrackConstraint {
  ConstraintType type = ConstraintType::kOpticalAxis;
  int body = 0;
  int other_body = -1;  // kLinked: the body that follows `body`
  Eigen::Vector3d normal_in_model = Eigen::Vector3d::UnitZ();  // kPlanar
  std::vector<Eigen::VectorXd> free;  // kLinked: free twist directions (6 or 3), body's frame
  std::vector<Joint> joints;          // kKinematics, base to tip
  SE3 station_from_model;             // kKinematics, at theta = 0
  Eigen::VectorXd twist;              // kDirection (K), kInequality (row); 6 or 3
  double max = 0.0;                   // kInequality
};

struct ConstraintSet {
  std::vector<TrackConstraint> constraints;
  bool empty() const { return constraints.empty(); }
  // Throws InvalidArgument naming the constraint (by index) for a body out of range, a
  // non-finite value, a twist of the wrong size, or a type SE(2) does not support.
  void Check(int bodies, bool se2) const;
};

// Bodies coupled by linked constraints, each group sorted; every body is in exactly one group.
std::vector<std::vector<int>> CoupledGroups(const ConstraintSet& set, int bodies);

// Fixed capacity, so that building rows every iteration allocates nothing.
constexpr int kMaxCoupledUnknowns = 24;  // four bodies in SE(3)
constexpr int kMaxConstraintRows = 48;
using ConstraintMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor,
                                       kMaxConstraintRows, kMaxCoupledUnknowns>;
using ConstraintBound = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxConstraintRows, 1>;
struct ConstraintRows {
  ConstraintMatrix equality;    // E, E x = 0
  ConstraintMatrix inequality;  // C, C x <= bound
  ConstraintBound bound;
};

// The rows of the constraints that involve only bodies of `group` (E x = 0, C x <= bound), at
// the current poses; the columns of body group[i] are [dof * i, dof * (i + 1)), dof 6 (SE(3))
// or 3 (SE(2)). `optical_axis` adds eq. 4.22 for every body of the group (the parallel camera's
// unobservable z, or the option). `camera_from_model` holds every body's pose; in SE(2)
// `planar` does. Throws InvalidArgument when the rows exceed the fixed capacity.
void BuildConstraintRows(const ConstraintSet& set, std::span<const int> group, bool se2,
                         bool optical_axis, std::span<const SE3> camera_from_model,
                         std::span<const SE2> planar, ConstraintRows* rows);

// Eq. 4.28: the body Jacobian's columns at the joints' positions, in the model frame.
std::vector<Eigen::Matrix<double, 6, 1>> BodyJacobianColumns(std::span<const Joint> joints,
                                                             const SE3& station_from_model);

}  // namespace semvis
