#include "semvis/microscope/trajectory.h"

#include <algorithm>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool IsUnit(const Eigen::Vector3d& v) { return v.allFinite() && std::abs(v.norm() - 1.0) < 1e-6; }
bool Finite(double x) { return std::isfinite(x); }

SE3 Translation(const Eigen::Vector3d& t) { return SE3(SO3(), t); }

// Rotation by `angle` about the line through `point` along `axis`: T(p) R T(-p).
SE3 RotationAbout(const Eigen::Vector3d& axis, const Eigen::Vector3d& point, double angle) {
  const SO3 r = SO3::Exp(axis * angle);
  return SE3(r, point - r.matrix() * point);
}

double Elapsed(double t, double start) { return std::max(0.0, t - start); }

struct PoseVisitor {
  double t;

  SE3 operator()(const StaticMotion& m) const { return m.pose; }

  SE3 operator()(const WaypointMotion& m) const {
    const auto& w = m.waypoints;
    if (t <= w.front().time_s) return w.front().pose;
    if (t >= w.back().time_s) return w.back().pose;
    const auto it = std::upper_bound(w.begin(), w.end(), t,
                                     [](double x, const Waypoint& p) { return x < p.time_s; });
    const Waypoint& b = *it;
    const Waypoint& a = *(it - 1);
    return SE3::Interpolate(a.pose, b.pose, (t - a.time_s) / (b.time_s - a.time_s));
  }

  SE3 operator()(const RectanglePath& m) const {
    const double perimeter = 2.0 * (m.width_m + m.height_m);
    if (perimeter <= 0 || m.speed_m_per_s <= 0) return SE3();
    double s = std::fmod(m.speed_m_per_s * Elapsed(t, m.start_s), perimeter);
    double x = 0, y = 0;
    if (s < m.width_m) {
      x = s;
    } else if ((s -= m.width_m) < m.height_m) {
      x = m.width_m;
      y = s;
    } else if ((s -= m.height_m) < m.width_m) {
      x = m.width_m - s;
      y = m.height_m;
    } else {
      s -= m.width_m;
      y = m.height_m - s;
    }
    return Translation(x * m.axis_u + y * m.axis_v);
  }

  SE3 operator()(const CirclePath& m) const {
    if (m.radius_m <= 0) return SE3();
    const double phi = m.speed_m_per_s * Elapsed(t, m.start_s) / m.radius_m;
    return Translation(m.radius_m * ((std::cos(phi) - 1.0) * m.axis_u + std::sin(phi) * m.axis_v));
  }

  SE3 operator()(const OpeningMotion& m) const {
    const double dt = Elapsed(t, m.start_s);
    double a = 0;
    if (m.profile == OpeningMotion::Profile::kPeriodic) {
      a = m.amplitude_m * 0.5 * (1.0 - std::cos(2.0 * kPi * dt / m.period_s));
    } else {
      a = std::clamp(m.rate_m_per_s * dt, -m.amplitude_m, m.amplitude_m);
    }
    return Translation(a * m.axis);
  }

  SE3 operator()(const RotationMotion& m) const {
    const double dt = Elapsed(t, m.start_s);
    const double angle = m.step_rad != 0
                             ? m.angle0_rad + m.step_rad * std::floor(dt / m.step_period_s)
                             : m.angle0_rad + m.rate_rad_per_s * dt;
    return RotationAbout(m.axis, m.point_m, angle);
  }

  SE3 operator()(const GoniometerMotion& m) const {
    return RotationAbout(m.axis, m.point_m, GoniometerAngle(m, t));
  }

  SE3 operator()(const VibrationMotion& m) const {
    return Translation(m.amplitude_m * std::sin(2.0 * kPi * m.frequency_hz * t + m.phase_rad));
  }
};

struct CheckVisitor {
  void operator()(const StaticMotion&) const {}
  void operator()(const WaypointMotion& m) const {
    SEMVIS_CHECK(!m.waypoints.empty(), "waypoint motion needs at least one waypoint");
    for (std::size_t i = 0; i < m.waypoints.size(); ++i) {
      SEMVIS_CHECK(Finite(m.waypoints[i].time_s), "waypoint " << i << ": time is not finite");
      SEMVIS_CHECK(i == 0 || m.waypoints[i].time_s > m.waypoints[i - 1].time_s,
                   "waypoint " << i << ": times must increase strictly");
    }
  }
  void operator()(const RectanglePath& m) const {
    SEMVIS_CHECK(Finite(m.width_m) && m.width_m >= 0 && Finite(m.height_m) && m.height_m >= 0 &&
                     m.width_m + m.height_m > 0,
                 "rectangle path: width and height must be >= 0 and not both 0");
    SEMVIS_CHECK(Finite(m.speed_m_per_s) && m.speed_m_per_s >= 0,
                 "rectangle path: speed must be >= 0, got " << m.speed_m_per_s);
    SEMVIS_CHECK(IsUnit(m.axis_u) && IsUnit(m.axis_v) && std::abs(m.axis_u.dot(m.axis_v)) < 1e-6,
                 "rectangle path: axes must be orthonormal");
    SEMVIS_CHECK(Finite(m.start_s), "rectangle path: start time is not finite");
  }
  void operator()(const CirclePath& m) const {
    SEMVIS_CHECK(Finite(m.radius_m) && m.radius_m > 0, "circle path: radius must be > 0");
    SEMVIS_CHECK(Finite(m.speed_m_per_s) && m.speed_m_per_s >= 0,
                 "circle path: speed must be >= 0, got " << m.speed_m_per_s);
    SEMVIS_CHECK(IsUnit(m.axis_u) && IsUnit(m.axis_v) && std::abs(m.axis_u.dot(m.axis_v)) < 1e-6,
                 "circle path: axes must be orthonormal");
    SEMVIS_CHECK(Finite(m.start_s), "circle path: start time is not finite");
  }
  void operator()(const OpeningMotion& m) const {
    SEMVIS_CHECK(IsUnit(m.axis), "opening motion: axis must be a unit vector");
    SEMVIS_CHECK(Finite(m.amplitude_m) && m.amplitude_m >= 0,
                 "opening motion: amplitude must be >= 0");
    SEMVIS_CHECK(m.profile != OpeningMotion::Profile::kPeriodic ||
                     (Finite(m.period_s) && m.period_s > 0),
                 "opening motion: period must be > 0");
    SEMVIS_CHECK(Finite(m.rate_m_per_s) && Finite(m.start_s),
                 "opening motion: rate and start must be finite");
  }
  void operator()(const RotationMotion& m) const {
    SEMVIS_CHECK(IsUnit(m.axis), "rotation motion: axis must be a unit vector");
    SEMVIS_CHECK(m.point_m.allFinite() && Finite(m.angle0_rad) && Finite(m.rate_rad_per_s) &&
                     Finite(m.step_rad) && Finite(m.start_s),
                 "rotation motion: values must be finite");
    SEMVIS_CHECK(m.step_rad == 0 || (Finite(m.step_period_s) && m.step_period_s > 0),
                 "rotation motion: step period must be > 0");
  }
  void operator()(const GoniometerMotion& m) const {
    SEMVIS_CHECK(IsUnit(m.axis), "goniometer: axis must be a unit vector");
    SEMVIS_CHECK(Finite(m.rad_per_m) && m.rad_per_m != 0, "goniometer: gain must be non-zero");
    SEMVIS_CHECK(m.point_m.allFinite() && Finite(m.displacement0_m) && Finite(m.rate_m_per_s) &&
                     Finite(m.step_m) && Finite(m.start_s),
                 "goniometer: values must be finite");
    SEMVIS_CHECK(m.step_m == 0 || (Finite(m.step_period_s) && m.step_period_s > 0),
                 "goniometer: step period must be > 0");
  }
  void operator()(const VibrationMotion& m) const {
    SEMVIS_CHECK(m.amplitude_m.allFinite() && Finite(m.frequency_hz) && m.frequency_hz >= 0 &&
                     Finite(m.phase_rad),
                 "vibration: amplitude, frequency (>= 0) and phase must be finite");
  }
};

}  // namespace

void CheckMotion(const Motion& motion) { std::visit(CheckVisitor{}, motion); }

SE3 MotionPose(const Motion& motion, double t_s) { return std::visit(PoseVisitor{t_s}, motion); }

double GoniometerAngle(const GoniometerMotion& m, double t_s) {
  const double dt = Elapsed(t_s, m.start_s);
  const double d = m.step_m != 0 ? m.displacement0_m + m.step_m * std::floor(dt / m.step_period_s)
                                 : m.displacement0_m + m.rate_m_per_s * dt;
  return m.rad_per_m * d;
}

Trajectory& Trajectory::Then(const Motion& motion) {
  CheckMotion(motion);
  motions_.push_back(motion);
  return *this;
}

Trajectory& Trajectory::After(const Motion& motion) {
  CheckMotion(motion);
  motions_.insert(motions_.begin(), motion);
  return *this;
}

SE3 Trajectory::Pose(double t_s) const {
  SE3 pose;
  for (const Motion& m : motions_) pose = pose * MotionPose(m, t_s);
  return pose;
}

bool Trajectory::IsStatic() const {
  return std::all_of(motions_.begin(), motions_.end(),
                     [](const Motion& m) { return std::holds_alternative<StaticMotion>(m); });
}

}  // namespace semvis
