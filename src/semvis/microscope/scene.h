// The scene of the simulated SEM: rigid bodies over a textured substrate, seen by a camera
// built from the SEM focal model, with specimen drift and charging.
//
// Frames. camera: z along the beam, away from the column (camera.h). world (the specimen
// frame): origin on the optical axis in the working plane (z = d_w + d_o in the camera frame,
// sem_optics.h), x right and y down in the image, z along the beam. Bodies are posed by
// world_from_model(t) (their Trajectory); the camera sees
//   camera_from_model(t) = camera_from_world(t) * world_from_model(t),
//   camera_from_world(t) = T(drift(t)) * Rz(rotation_rate t) * camera_from_world,
// so drift moves bodies and substrate together, as stage/specimen drift does (thesis sec. 3.5:
// linear, uniform over the image, ~10 nm/min on the DSM 962), and the ground-truth poses
// include it. Units: metres, seconds, radians; drift offsets are in the camera's x-y plane.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/lie/se3.h"
#include "semvis/mesh/mesh.h"
#include "semvis/microscope/trajectory.h"

namespace semvis {

// Surface texture fixed to a body: the yield of a surface point p (model frame, metres) is
// multiplied by Factor(p) = 1 + amplitude * (0.6 n(p / g) + 0.4 n(2 p / g)), n smooth 3D value
// noise in [-1, 1] on a lattice of grain size g. It stands for relief and material contrast
// finer than the mesh (the granules and perforations of a pollen exine): it moves with the
// body, so image features stay on the surface as it turns, unlike shading, which follows the
// beam. Off by default (the gripper, cantilever and probe models are smooth machined parts).
struct BodyTexture {
  double amplitude = 0.0;  // in [0, 1); 0: untextured
  double grain_size_m = 0.3e-6;
  std::uint64_t seed = 5;
  bool Check() const;
  double Factor(const Eigen::Vector3d& p_model) const;
};

struct SceneBody {
  std::string name;
  std::shared_ptr<const TriangleMesh> mesh;
  double yield = 0.5;      // SE yield delta0 of a face at normal incidence (contrast.h)
  BodyTexture texture;
  // Shading normal for the tilt yield: false, the triangle's own normal (flat faces of CAD
  // parts keep sharp edges); true, the vertex normals (area-weighted means of the adjacent
  // triangles' normals) interpolated barycentrically over each triangle, for meshes that
  // tessellate a smooth surface (a pollen grain): flat shading there draws every facet with
  // its own view-dependent brightness, a pattern the real smooth surface does not have.
  bool smooth_shading = false;
  Trajectory trajectory;   // world_from_model(t)
};

// A plane z_world = offset_m facing the beam, with a seeded grain texture: the yield is
// yield * Texture(x, y), Texture = 1 + amplitude * (0.6 n(p / g) + 0.4 n(p / 3g)), n smooth
// value noise in [-1, 1] on a lattice of grain size g. The flat-area brightness varies a
// little, so phase correlation can measure drift on it.
struct Substrate {
  bool enabled = true;
  double offset_m = 0.0;             // > 0: beneath the working plane
  double yield = 0.25;
  double texture_amplitude = 0.15;
  double grain_size_m = 2e-6;
  std::uint64_t seed = 7;
  bool Check() const;
  double Texture(double x_m, double y_m) const;
};

// drift(t) = velocity t + vibration_amplitude sin(2 pi f t + phase) (camera x-y, metres),
// plus per-line horizontal jitter of the beam (pixels, Gaussian, seeded per scan and line).
// A rotational drift turns the specimen about the optical axis (camera z, through the
// principal point) by rotation_rate t: a field that is not uniform, each point moving at
// rotation_rate times its distance from the axis (Scene::CameraFromWorld).
struct DriftModel {
  Eigen::Vector2d velocity_m_per_s = Eigen::Vector2d(10e-9 / 60.0, 0.0);  // 10 nm/min along x
  double rotation_rad_per_s = 0.0;  // about camera +z (x towards y in the image)
  Eigen::Vector2d vibration_amplitude_m = Eigen::Vector2d::Zero();
  double vibration_frequency_hz = 0.0;
  double vibration_phase_rad = 0.0;
  double line_jitter_px = 0.0;
  bool Check() const;
  Eigen::Vector2d OffsetM(double t_s) const;
  bool IsZero() const;
};

// Charging (thesis Fig. 4.13): slow random excursions of brightness and contrast,
// gain(t) = 1 + gain_amplitude s1(t), offset(t) = offset_amplitude s2(t) (in yield units),
// s1, s2 sums of four sinusoids with seeded periods in [time_scale, 4 time_scale] and phases,
// normalised to unit RMS.
struct ChargingModel {
  bool enabled = false;
  double gain_amplitude = 0.15;
  double offset_amplitude = 0.05;
  double time_scale_s = 2.0;
  std::uint64_t seed = 11;
  bool Check() const;
  double Gain(double t_s) const;
  double Offset(double t_s) const;
};

struct Scene {
  Camera camera;                 // images the nominal grid of the simulated SEM (simulated_sem.h)
  SE3 camera_from_world;         // without drift
  double magnification = 0;      // of `camera` (metadata)
  double working_distance_m = 0;
  double pixel_size_m = 0;       // of `camera`, at the working plane
  std::vector<SceneBody> bodies;
  Substrate substrate;
  DriftModel drift;
  ChargingModel charging;

  // Throws InvalidArgument naming the body or part that is wrong.
  void Check() const;
  SE3 CameraFromWorld(double t_s) const;
  SE3 CameraFromModel(int body, double t_s) const;
};

enum class Projection { kPerspective, kParallel, kAuto };

// A scene with no bodies, the camera of SemOptics at (M, d_w, width x height): perspective,
// parallel, or auto (parallel when SemOptics::Regime says it is within 1 px over the depth of
// field), the world origin at z = d_w + d_o.
Scene MakeEmptyScene(const SemOptics& optics, double magnification, double working_distance_m,
                     int width, int height, Projection projection);

}  // namespace semvis
