// Similarity alignment of a reconstructed cloud to a ground-truth mesh, shared by the evaluation
// programs (semvis_sfm_eval, semvis_dense_eval): nearest-triangle distances, Umeyama on paired
// points with trimming, trimmed ICP on the surface. Header only; never installed.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "semvis/eval/sim_series.h"
#include "semvis/mesh/mesh.h"
#include "semvis/render/bvh.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis::eval {

inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double x = q * (v.size() - 1);
  const auto k = static_cast<std::size_t>(x);
  return k + 1 < v.size() ? v[k] + (x - k) * (v[k + 1] - v[k]) : v[k];
}

// Nearest-triangle queries on a uniform grid of triangle bounding boxes.
class SurfaceDistance {
 public:
  SurfaceDistance(const TriangleMesh& mesh, double cell_m) : mesh_(mesh), cell_(cell_m) {
    const BoundingBox box = ComputeBoundingBox(mesh);
    lo_ = box.min.array() - cell_;
    dims_ = ((box.size().array() + 2 * cell_) / cell_).ceil().cast<int>().max(1);
    cells_.resize(static_cast<std::size_t>(dims_.prod()));
    for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
      Eigen::Vector3d a = mesh.vertices[mesh.triangles[t][0]], b = a;
      for (int k = 1; k < 3; ++k) {
        a = a.cwiseMin(mesh.vertices[mesh.triangles[t][k]]);
        b = b.cwiseMax(mesh.vertices[mesh.triangles[t][k]]);
      }
      const Eigen::Vector3i c0 = Cell(a), c1 = Cell(b);
      for (int z = c0.z(); z <= c1.z(); ++z)
        for (int y = c0.y(); y <= c1.y(); ++y)
          for (int x = c0.x(); x <= c1.x(); ++x) cells_[Index({x, y, z})].push_back(t);
    }
  }

  // Distance from p (model frame) to the surface; searches shells of cells until the best
  // distance found is below the shell's inner radius.
  double operator()(const Eigen::Vector3d& p) const { return (p - Closest(p)).norm(); }

  // The surface point nearest to p.
  Eigen::Vector3d Closest(const Eigen::Vector3d& p) const {
    const Eigen::Vector3i c = Cell(p);
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector3d nearest = p;
    const int max_ring = dims_.maxCoeff();
    for (int ring = 0; ring <= max_ring; ++ring) {
      if (best < (ring - 1) * cell_) break;
      for (int z = c.z() - ring; z <= c.z() + ring; ++z) {
        for (int y = c.y() - ring; y <= c.y() + ring; ++y) {
          for (int x = c.x() - ring; x <= c.x() + ring; ++x) {
            if (std::max({std::abs(x - c.x()), std::abs(y - c.y()), std::abs(z - c.z())}) != ring)
              continue;
            if (x < 0 || y < 0 || z < 0 || x >= dims_.x() || y >= dims_.y() || z >= dims_.z())
              continue;
            for (int t : cells_[Index({x, y, z})]) {
              const Eigen::Vector3d q = ClosestOnTriangle(p, t);
              const double d = (p - q).norm();
              if (d < best) {
                best = d;
                nearest = q;
              }
            }
          }
        }
      }
    }
    return nearest;
  }

 private:
  Eigen::Vector3i Cell(const Eigen::Vector3d& p) const {
    const Eigen::Vector3i c = ((p - lo_) / cell_).array().floor().cast<int>();
    return c.cwiseMax(0).cwiseMin(dims_ - Eigen::Vector3i::Ones());
  }
  std::size_t Index(const Eigen::Vector3i& c) const {
    return (static_cast<std::size_t>(c.z()) * dims_.y() + c.y()) * dims_.x() + c.x();
  }
  // Closest point on a triangle by its Voronoi regions (Ericson, Real-Time Collision
  // Detection, sec. 5.1.5).
  Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, int t) const {
    const Eigen::Vector3d& a = mesh_.vertices[mesh_.triangles[t][0]];
    const Eigen::Vector3d& b = mesh_.vertices[mesh_.triangles[t][1]];
    const Eigen::Vector3d& c = mesh_.vertices[mesh_.triangles[t][2]];
    const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
    const double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return a;
    const Eigen::Vector3d bp = p - b;
    const double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return b;
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
    const Eigen::Vector3d cp = p - c;
    const double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return c;
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) {
      return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
    }
    const double denom = 1.0 / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
  }

  const TriangleMesh& mesh_;
  double cell_;
  Eigen::Vector3d lo_;
  Eigen::Vector3i dims_;
  std::vector<std::vector<int>> cells_;
};

struct Alignment {
  bool ok = false;
  bool mirrored = false;
  double scale = 1;  // model units per world unit
  Eigen::Matrix3d model_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  int pairs = 0;
  double residual_m = 0;  // RMS over the kept pairs
};

// Umeyama's similarity (Eigen::umeyama) from world[keep] onto model[keep], into a.
inline void FitUmeyama(const std::vector<Eigen::Vector3d>& world, const std::vector<Eigen::Vector3d>& model,
                const std::vector<int>& keep, Alignment& a) {
  Eigen::Matrix3Xd src(3, keep.size()), dst(3, keep.size());
  for (std::size_t k = 0; k < keep.size(); ++k) {
    src.col(k) = world[keep[k]];
    dst.col(k) = model[keep[k]];
  }
  const Eigen::Matrix4d t = Eigen::umeyama(src, dst, true);
  const Eigen::Matrix3d sr = t.topLeftCorner<3, 3>();
  a.scale = std::cbrt(sr.determinant());
  a.model_from_world = sr / a.scale;
  a.translation = t.topRightCorner<3, 1>();
}

// Umeyama on (world point, true surface point) pairs, refitted on the inliers.
inline Alignment FitSimilarity(const std::vector<Eigen::Vector3d>& world,
                        const std::vector<Eigen::Vector3d>& model) {
  Alignment best;
  std::vector<int> keep(world.size());
  for (std::size_t k = 0; k < keep.size(); ++k) keep[k] = static_cast<int>(k);
  for (int round = 0; round < 3 && keep.size() >= 4; ++round) {
    FitUmeyama(world, model, keep, best);
    const Eigen::Matrix3d sr = best.scale * best.model_from_world;
    best.ok = true;
    std::vector<double> residual(world.size());
    for (std::size_t k = 0; k < world.size(); ++k) {
      residual[k] = (sr * world[k] + best.translation - model[k]).norm();
    }
    const double limit = 3 * Percentile(residual, 0.5);
    double sq = 0;
    keep.clear();
    for (std::size_t k = 0; k < world.size(); ++k) {
      if (residual[k] <= limit) {
        keep.push_back(static_cast<int>(k));
        sq += residual[k] * residual[k];
      }
    }
    best.pairs = static_cast<int>(keep.size());
    best.residual_m = std::sqrt(sq / std::max<std::size_t>(1, keep.size()));
  }
  return best;
}

// Trimmed ICP on the true surface: the similarity is refitted (Umeyama) to each point's nearest
// surface point, over the points within 3 median distances, ten times. The ray-cast pairs of
// FitSimilarity are a start only: near the limb a pixel ray grazes the surface, so a sub-pixel
// offset moves its hit point by micrometres, and those pairs tilt the fit. `world` is mirrored
// (z -> -z) first when a.mirrored.
inline void RefineOnSurface(const std::vector<Eigen::Vector3d>& world, const SurfaceDistance& surface,
                            Alignment& a) {
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  std::vector<Eigen::Vector3d> x(world.size());
  for (std::size_t k = 0; k < x.size(); ++k) x[k] = a.mirrored ? Eigen::Vector3d(mirror * world[k]) : world[k];
  if (x.size() < 4) return;
  for (int iteration = 0; iteration < 10; ++iteration) {
    std::vector<Eigen::Vector3d> nearest(x.size());
    std::vector<double> d(x.size());
    for (std::size_t k = 0; k < x.size(); ++k) {
      const Eigen::Vector3d y = a.scale * a.model_from_world * x[k] + a.translation;
      nearest[k] = surface.Closest(y);
      d[k] = (y - nearest[k]).norm();
    }
    const double limit = 3 * Percentile(d, 0.5);
    std::vector<int> keep;
    for (std::size_t k = 0; k < x.size(); ++k) {
      if (d[k] <= limit) keep.push_back(static_cast<int>(k));
    }
    if (keep.size() < 4) return;
    FitUmeyama(x, nearest, keep, a);
  }
}

// The start of the alignment: each reconstructed point paired with the surface point its first
// measurement sees (the pixel's ray cast into the posed mesh), Umeyama on the pairs for the cloud
// and for its depth mirror (z -> -z, the affine reversal), the better kept. nullopt: fewer than
// 10 pairs.
inline std::optional<Alignment> AlignByRays(const SimulatedSeries& series, const Reconstruction& rec,
                                            const Bvh& bvh) {
  std::vector<Eigen::Vector3d> world, model;
  for (const ReconstructedPoint& p : rec.points) {
    const int image = rec.frames[p.first_frame].image_index;
    const Ray ray = PixelRay(series.camera, p.first_xy_px);
    const SE3 model_from_camera = series.camera_from_model[image].Inverse();
    const Eigen::Vector3d origin = model_from_camera * ray.origin;
    const Eigen::Vector3d dir = model_from_camera.rotation() * ray.direction;
    Bvh::Hit hit;
    if (!bvh.Intersect(origin, dir, 0.0, std::numeric_limits<double>::infinity(), &hit)) continue;
    world.push_back(p.position);
    model.push_back(origin + hit.t * dir);
  }
  if (world.size() < 10) return std::nullopt;
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  std::vector<Eigen::Vector3d> world_mirrored(world.size());
  for (std::size_t k = 0; k < world.size(); ++k) world_mirrored[k] = mirror * world[k];
  const Alignment direct = FitSimilarity(world, model);
  Alignment mirrored = FitSimilarity(world_mirrored, model);
  mirrored.mirrored = true;
  return mirrored.residual_m < direct.residual_m ? mirrored : direct;
}

}  // namespace semvis::eval
