// Test and bench input for sfm/surface_mesh.h (header only; not part of the library).
#pragma once

#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace semvis {

// The shape of the real cloud whose mesh ran away (issue 17): a grain (an ellipsoid cap of
// `grain_radius`, its lower part hidden in the substrate) on a flat substrate square of
// half-side 3 radii, both seen from above (toward_viewer +z), sampled with Gaussian noise
// `noise` (world units) per coordinate, plus `far` points scattered uniformly in a cube of
// half-side 20 radii around it, each seen from a direction within ~8 degrees of +z. Units:
// pixels of a ~1000 px image.
struct GrainCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector3d> toward_viewer;
};

inline GrainCloud GrainOnSubstrate(int grain_points, int substrate_points, int far, unsigned seed,
                                   double grain_radius = 250.0, double noise = 0.5) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  GrainCloud cloud;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const double sink = 0.3 * grain_radius;  // the grain's centre above the substrate
  while (static_cast<int>(cloud.points.size()) < grain_points) {
    const Eigen::Vector3d d = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    // Ellipsoid semi-axes 1.0, 0.8, 0.7 of the radius; only the part above the substrate and
    // facing the cameras (d.z > -0.1) is reconstructed.
    const Eigen::Vector3d p(grain_radius * d.x(), 0.8 * grain_radius * d.y(),
                            sink + 0.7 * grain_radius * d.z());
    if (p.z() <= 0 || d.z() < -0.1) continue;
    cloud.points.push_back(p + noise * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    cloud.toward_viewer.push_back(up);
  }
  for (int i = 0; i < substrate_points;) {
    const Eigen::Vector3d p(3 * grain_radius * unit(rng), 3 * grain_radius * unit(rng), 0.0);
    const double x = p.x() / grain_radius, y = p.y() / (0.8 * grain_radius);
    if (x * x + y * y < 1.0) continue;  // under the grain
    cloud.points.push_back(p + noise * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    cloud.toward_viewer.push_back(up);
    ++i;
  }
  for (int i = 0; i < far; ++i) {
    cloud.points.emplace_back(20 * grain_radius * unit(rng), 20 * grain_radius * unit(rng),
                              20 * grain_radius * unit(rng));
    cloud.toward_viewer.push_back(Eigen::Vector3d(0.15 * unit(rng), 0.15 * unit(rng), 1.0));
  }
  return cloud;
}

}  // namespace semvis
