// Pose trajectories of simulated bodies: parent_from_model(t) = M_0(t) * M_1(t) * ... * M_n-1(t).
//
// Each motion is a rigid motion over time; the chain composes left to right, so the first
// motions are the base (a path in the parent frame) and the later ones are local motions in
// the frame the earlier ones set up (gripper opening along the arm's axis, a goniometer in
// its holder). Times in seconds on the simulator clock, lengths in metres, angles in radians.
// Translational paths (rectangle, circle) start at the identity at their start time and loop.
//
// Nanohelix goniometer (thesis sec. 5.2): angle = rad_per_m * displacement, 171.3 deg/um by
// default, displacement linear in time (continuous) or stepped once per period.
#pragma once

#include <Eigen/Core>
#include <variant>
#include <vector>

#include "semvis/lie/se3.h"

namespace semvis {

// A constant pose.
struct StaticMotion {
  SE3 pose;
};

struct Waypoint {
  double time_s = 0;
  SE3 pose;
};

// Piecewise geodesic between waypoints (SE3::Interpolate); held constant before the first and
// after the last. Times strictly increasing, at least one waypoint.
struct WaypointMotion {
  std::vector<Waypoint> waypoints;
};

// Translation around a width x height rectangle in the plane spanned by the unit vectors
// axis_u, axis_v, at constant speed: +u, +v, -u, -v (thesis Table 4.7). Starts at the origin.
struct RectanglePath {
  double width_m = 0;
  double height_m = 0;
  double speed_m_per_s = 0;
  Eigen::Vector3d axis_u = Eigen::Vector3d::UnitX();
  Eigen::Vector3d axis_v = Eigen::Vector3d::UnitY();
  double start_s = 0;  // at rest at the origin before this time
};

// Translation around a circle of the given radius at constant speed (thesis Table 4.6):
// offset = r ((cos phi - 1) axis_u + sin phi axis_v), phi = speed (t - start) / r.
struct CirclePath {
  double radius_m = 0;
  double speed_m_per_s = 0;
  Eigen::Vector3d axis_u = Eigen::Vector3d::UnitX();
  Eigen::Vector3d axis_v = Eigen::Vector3d::UnitY();
  double start_s = 0;
};

// Gripper arm opening/closing: translation by a(t) along `axis` (unit; give the two arms
// opposite axes). Periodic: a = amplitude (1 - cos(2 pi (t - start) / period)) / 2.
// Ramp: a = clamp(rate (t - start), -amplitude, amplitude) (negative rate closes).
struct OpeningMotion {
  enum class Profile { kPeriodic, kRamp };
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  Profile profile = Profile::kPeriodic;
  double amplitude_m = 0;  // >= 0
  double period_s = 1;     // periodic
  double rate_m_per_s = 0; // ramp
  double start_s = 0;
};

// Rotation about the line through `point_m` along `axis` (unit):
// angle = angle0 + rate (t - start) (continuous), or angle0 + step * floor((t - start)/period)
// when step_rad != 0 (a stage that moves between frames, e.g. a tilt series).
struct RotationMotion {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitY();
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  double angle0_rad = 0;
  double rate_rad_per_s = 0;
  double step_rad = 0;
  double step_period_s = 1;
  double start_s = 0;
};

// Dual-chirality nanohelix goniometer (sec. 5.2): a RotationMotion whose angle is
// rad_per_m * displacement, displacement = d0 + rate (t - start) or d0 + step floor(...).
struct GoniometerMotion {
  static constexpr double kDegPerUm = 171.3;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitY();
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  double rad_per_m = kDegPerUm * 3.14159265358979323846 / 180.0 * 1e6;
  double displacement0_m = 0;
  double rate_m_per_s = 0;
  double step_m = 0;
  double step_period_s = 1;
  double start_s = 0;
};

// Sinusoidal translation, amplitude (metres, a vector) sin(2 pi f t + phase): stick-slip
// vibration of a compliant end effector (thesis Fig. 4.14).
struct VibrationMotion {
  Eigen::Vector3d amplitude_m = Eigen::Vector3d::Zero();
  double frequency_hz = 0;
  double phase_rad = 0;
};

using Motion = std::variant<StaticMotion, WaypointMotion, RectanglePath, CirclePath,
                            OpeningMotion, RotationMotion, GoniometerMotion, VibrationMotion>;

// Throws InvalidArgument naming the problem (non-unit axis, negative speed, unsorted
// waypoints, ...).
void CheckMotion(const Motion& motion);
SE3 MotionPose(const Motion& motion, double t_s);
// Angle of a goniometer at time t (radians).
double GoniometerAngle(const GoniometerMotion& motion, double t_s);

class Trajectory {
 public:
  Trajectory() = default;
  explicit Trajectory(const SE3& pose) { motions_.push_back(StaticMotion{pose}); }
  // Appends a motion on the right (checked).
  Trajectory& Then(const Motion& motion);
  // Prepends a motion on the left: Trajectory(base) = base * this.
  Trajectory& After(const Motion& motion);

  SE3 Pose(double t_s) const;
  bool IsStatic() const;  // only StaticMotion (or none): the pose never changes
  const std::vector<Motion>& motions() const { return motions_; }

 private:
  std::vector<Motion> motions_;
};

}  // namespace semvis
