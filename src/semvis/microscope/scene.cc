#include "semvis/microscope/scene.h"

#include <cmath>

#include "semvis/core/check.h"
#include "semvis/core/hash.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool Finite(double x) { return std::isfinite(x); }


// Lattice value in [-1, 1] for integer cell (i, j): one SplitMix64 finaliser.
double LatticeValue(std::int64_t i, std::int64_t j, std::uint64_t seed) {
  const std::uint64_t h = SplitMix64(seed + static_cast<std::uint64_t>(i) * 0x9E3779B97F4A7C15ull +
                              static_cast<std::uint64_t>(j) * 0xC2B2AE3D27D4EB4Full);
  return static_cast<double>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

// Smooth value noise: lattice values blended with the quintic fade.
double ValueNoise(double x, double y, std::uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto i = static_cast<std::int64_t>(fx), j = static_cast<std::int64_t>(fy);
  const double tx = x - fx, ty = y - fy;
  const double sx = tx * tx * tx * (tx * (tx * 6 - 15) + 10);
  const double sy = ty * ty * ty * (ty * (ty * 6 - 15) + 10);
  const double a = LatticeValue(i, j, seed), b = LatticeValue(i + 1, j, seed);
  const double c = LatticeValue(i, j + 1, seed), d = LatticeValue(i + 1, j + 1, seed);
  return (a + (b - a) * sx) * (1 - sy) + (c + (d - c) * sx) * sy;
}

// Smooth 3D value noise: the eight lattice values around p blended with the quintic fade.
double ValueNoise3(const Eigen::Vector3d& p, std::uint64_t seed) {
  const Eigen::Vector3d f = p.array().floor();
  const Eigen::Vector3d t = p - f;
  const Eigen::Vector3d s = t.array().cube() * (t.array() * (t.array() * 6 - 15) + 10);
  const auto i = static_cast<std::int64_t>(f.x()), j = static_cast<std::int64_t>(f.y());
  const auto k = static_cast<std::int64_t>(f.z());
  double plane[2];
  for (int dz = 0; dz < 2; ++dz) {
    const std::uint64_t layer = SplitMix64(seed + static_cast<std::uint64_t>(k + dz) * 0x165667B19E3779F9ull);
    const double a = LatticeValue(i, j, layer), b = LatticeValue(i + 1, j, layer);
    const double c = LatticeValue(i, j + 1, layer), d = LatticeValue(i + 1, j + 1, layer);
    plane[dz] = (a + (b - a) * s.x()) * (1 - s.y()) + (c + (d - c) * s.x()) * s.y();
  }
  return plane[0] + (plane[1] - plane[0]) * s.z();
}

// Unit-RMS sum of four sinusoids with seeded periods in [T, 4T] and phases.
double SlowProcess(double t, double time_scale, std::uint64_t seed) {
  double sum = 0;
  for (int k = 0; k < 4; ++k) {
    const double r1 = static_cast<double>(SplitMix64(seed * 8 + 2 * k) >> 11) / 9007199254740992.0;
    const double r2 = static_cast<double>(SplitMix64(seed * 8 + 2 * k + 1) >> 11) / 9007199254740992.0;
    const double period = time_scale * (1.0 + 3.0 * r1);
    sum += std::sin(2.0 * kPi * t / period + 2.0 * kPi * r2);
  }
  return sum * std::sqrt(2.0 / 4.0);
}

}  // namespace

bool Substrate::Check() const {
  return Finite(offset_m) && Finite(yield) && yield >= 0 && Finite(texture_amplitude) &&
         texture_amplitude >= 0 && texture_amplitude < 1 && Finite(grain_size_m) &&
         grain_size_m > 0;
}

double Substrate::Texture(double x_m, double y_m) const {
  if (texture_amplitude == 0) return 1.0;
  const double x = x_m / grain_size_m, y = y_m / grain_size_m;
  return 1.0 + texture_amplitude *
                   (0.6 * ValueNoise(x, y, seed) + 0.4 * ValueNoise(x / 3.0, y / 3.0, SplitMix64(seed + 1)));
}

bool BodyTexture::Check() const {
  return Finite(amplitude) && amplitude >= 0 && amplitude < 1 && Finite(grain_size_m) &&
         grain_size_m > 0;
}

double BodyTexture::Factor(const Eigen::Vector3d& p_model) const {
  if (amplitude == 0) return 1.0;
  const Eigen::Vector3d x = p_model / grain_size_m;
  return 1.0 + amplitude * (0.6 * ValueNoise3(x, seed) + 0.4 * ValueNoise3(2.0 * x, SplitMix64(seed + 1)));
}

bool DriftModel::Check() const {
  return velocity_m_per_s.allFinite() && vibration_amplitude_m.allFinite() &&
         Finite(rotation_rad_per_s) &&
         Finite(vibration_frequency_hz) && vibration_frequency_hz >= 0 &&
         Finite(vibration_phase_rad) && Finite(line_jitter_px) && line_jitter_px >= 0 &&
         line_jitter_px <= 16;
}

Eigen::Vector2d DriftModel::OffsetM(double t_s) const {
  Eigen::Vector2d d = velocity_m_per_s * t_s;
  if (vibration_frequency_hz > 0) {
    d += vibration_amplitude_m *
         std::sin(2.0 * kPi * vibration_frequency_hz * t_s + vibration_phase_rad);
  }
  return d;
}

bool DriftModel::IsZero() const {
  return velocity_m_per_s.isZero() && rotation_rad_per_s == 0 &&
         (vibration_amplitude_m.isZero() || vibration_frequency_hz == 0);
}

bool ChargingModel::Check() const {
  return Finite(gain_amplitude) && gain_amplitude >= 0 && gain_amplitude < 1 &&
         Finite(offset_amplitude) && offset_amplitude >= 0 && Finite(time_scale_s) &&
         time_scale_s > 0;
}

double ChargingModel::Gain(double t_s) const {
  return enabled ? 1.0 + gain_amplitude * SlowProcess(t_s, time_scale_s, seed) : 1.0;
}

double ChargingModel::Offset(double t_s) const {
  return enabled ? offset_amplitude * SlowProcess(t_s, time_scale_s, seed + 1000003) : 0.0;
}

void Scene::Check() const {
  SEMVIS_CHECK(CheckCamera(camera), "scene camera is invalid");
  SEMVIS_CHECK(camera_from_world.translation().allFinite(), "scene camera_from_world is not finite");
  SEMVIS_CHECK(substrate.Check(), "scene substrate: yield >= 0, texture amplitude in [0, 1), "
                                  "grain size > 0 expected");
  SEMVIS_CHECK(drift.Check(), "scene drift: finite values, frequency >= 0, jitter in [0, 16] px");
  SEMVIS_CHECK(charging.Check(), "scene charging: amplitudes >= 0 (gain < 1), time scale > 0");
  for (std::size_t i = 0; i < bodies.size(); ++i) {
    const SceneBody& b = bodies[i];
    SEMVIS_CHECK(b.mesh && !b.mesh->empty(), "body " << i << " (" << b.name << ") has no mesh");
    SEMVIS_CHECK(Finite(b.yield) && b.yield >= 0,
                 "body " << i << " (" << b.name << "): yield must be >= 0");
    SEMVIS_CHECK(b.texture.Check(), "body " << i << " (" << b.name
                                            << "): texture amplitude in [0, 1), grain size > 0 expected");
    for (const Eigen::Vector3i& t : b.mesh->triangles) {
      SEMVIS_CHECK(t.minCoeff() >= 0 && t.maxCoeff() < static_cast<int>(b.mesh->vertices.size()),
                   "body " << i << " (" << b.name << "): triangle index outside the mesh");
    }
  }
}

SE3 Scene::CameraFromWorld(double t_s) const {
  const Eigen::Vector2d d = drift.OffsetM(t_s);
  const SO3 rotation = drift.rotation_rad_per_s == 0
                           ? SO3()
                           : SO3::Exp(Eigen::Vector3d(0.0, 0.0, drift.rotation_rad_per_s * t_s));
  return SE3(rotation, Eigen::Vector3d(d.x(), d.y(), 0.0)) * camera_from_world;
}

SE3 Scene::CameraFromModel(int body, double t_s) const {
  SEMVIS_CHECK(body >= 0 && body < static_cast<int>(bodies.size()),
               "body index " << body << " out of range");
  return CameraFromWorld(t_s) * bodies[body].trajectory.Pose(t_s);
}

Scene MakeEmptyScene(const SemOptics& optics, double magnification, double working_distance_m,
                     int width, int height, Projection projection) {
  SEMVIS_CHECK(optics.Check(), "SemOptics is invalid");
  bool parallel = projection == Projection::kParallel;
  if (projection == Projection::kAuto) {
    parallel = optics.Regime(magnification, working_distance_m, width, height, 0.0).parallel_ok;
  }
  Scene scene;
  if (parallel) {
    scene.camera = optics.Parallel(magnification, working_distance_m, width, height);
  } else {
    scene.camera = optics.Perspective(magnification, working_distance_m, width, height);
  }
  scene.camera_from_world =
      SE3(SO3(), Eigen::Vector3d(0, 0, working_distance_m + optics.offset_m));
  scene.magnification = magnification;
  scene.working_distance_m = working_distance_m;
  scene.pixel_size_m = optics.PixelSizeM(magnification, width);
  return scene;
}

}  // namespace semvis
