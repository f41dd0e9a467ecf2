#include "semvis/sfm/surface_mesh.h"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "semvis/core/check.h"
#include "semvis/render/bvh.h"
#include "semvis/sfm/surface_mesh_testing.h"

namespace semvis {
namespace {

using ::testing::HasSubstr;

constexpr double kRadius = 50.0;  // pixels, as an unscaled reconstruction would be

// Uniform points on a sphere with radial Gaussian noise (noise_fraction x radius) and
// `outliers` points uniform in the cube of side 3 r (most of them far off the surface).
std::vector<Eigen::Vector3d> NoisySphere(int points, double noise_fraction, int outliers,
                                         unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(-1.5 * kRadius, 1.5 * kRadius);
  std::vector<Eigen::Vector3d> cloud;
  for (int i = 0; i < points; ++i) {
    const Eigen::Vector3d dir = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    cloud.push_back(dir * kRadius * (1.0 + noise_fraction * normal(rng)));
  }
  for (int i = 0; i < outliers; ++i) cloud.emplace_back(uniform(rng), uniform(rng), uniform(rng));
  return cloud;
}

// A 36-frame rotation series about the world y axis; a point is observed in a frame when its
// outward radial direction faces that camera (as a real opaque grain would be).
void SeriesAround(const std::vector<Eigen::Vector3d>& cloud, Reconstruction* rec,
                  MeasurementMatrix* observations) {
  const int frames = 36;
  const int points = static_cast<int>(cloud.size());
  rec->frames.resize(frames);
  observations->m = Eigen::MatrixXd::Zero(2 * frames, points);
  observations->w = Eigen::MatrixXd::Zero(2 * frames, points);
  for (int f = 0; f < frames; ++f) {
    const double angle = 2 * std::numbers::pi * f / frames;
    const Eigen::Matrix3d r = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
    rec->frames[f].camera_from_world = r;
    const Eigen::Vector3d to_camera = -r.row(2).transpose();
    for (int p = 0; p < points; ++p) {
      if (cloud[p].normalized().dot(to_camera) > 0.2) {
        observations->w(2 * f, p) = observations->w(2 * f + 1, p) = 1;
      }
    }
  }
  rec->points.resize(points);
  for (int p = 0; p < points; ++p) rec->points[p].position = cloud[p];
}

void ExpectSphereMesh(const SurfaceMeshResult& result) {
  ASSERT_TRUE(result.ok) << result.message;
  EXPECT_TRUE(result.watertight) << result.message;
  EXPECT_GT(result.triangles, 1000);
  double worst = 0, sum = 0;
  for (const Eigen::Vector3d& v : result.mesh.vertices) {
    const double off = std::abs(v.norm() - kRadius);
    worst = std::max(worst, off);
    sum += off;
  }
  // Noise is 1% of r per point (sigma); Poisson averages it: the mean offset stays under 1%
  // and no vertex strays beyond 4 sigma.
  EXPECT_LT(worst, 0.04 * kRadius);
  EXPECT_LT(sum / result.mesh.vertices.size(), 0.01 * kRadius);
  const double area = 4 * std::numbers::pi * kRadius * kRadius;
  std::printf("mesh: %d triangles, closed %d, max |d - r| %.4f r, mean %.4f r, area %+.2f%%\n",
              result.triangles, result.watertight, worst / kRadius,
              sum / result.mesh.vertices.size() / kRadius, 100 * (result.area / area - 1));
  EXPECT_NEAR(result.area, area, 0.03 * area);
  const double volume = 4.0 / 3.0 * std::numbers::pi * std::pow(kRadius, 3);
  EXPECT_NEAR(result.volume, volume, 0.05 * volume);  // positive: wound outward
}

// Vertices of `mesh` farther than `distance` from every point of `cloud` (brute force over a
// sample of the vertices is enough for these sizes).
int VerticesFarFrom(const TriangleMesh& mesh, const std::vector<Eigen::Vector3d>& cloud,
                    double distance) {
  int far = 0;
  for (std::size_t v = 0; v < mesh.vertices.size(); v += 7) {
    double best = 1e300;
    for (const Eigen::Vector3d& p : cloud)
      best = std::min(best, (p - mesh.vertices[v]).squaredNorm());
    far += best > distance * distance;
  }
  return far;
}

// Before issue 17's fix the second case (grain 8000, substrate 1000, far 300, seed 17, noise
// 0.2) failed inside CGAL's mesher after 66 s and 1.2 GB ("... is already inserted on
// surface"), and clouds like the others gave unclosed meshes of 19k-155k triangles whose size
// changed with the far points' seed: the mean k-NN spacing, set by the far points that the 2%
// cap kept, scaled every tolerance. Now the far points go and the mesh lies on the grain and
// the substrate.
TEST(SurfaceMesh, GrainOnSubstrateWithFarPointsGivesTheGrainAndTheSubstrate) {
  struct Case {
    int grain, substrate, far;
    unsigned seed;
    double noise;
  };
  for (const Case c : {Case{6000, 3000, 300, 1, 0.5}, Case{8000, 1000, 300, 17, 0.2},
                       Case{8000, 1000, 600, 3, 0.2}}) {
    const GrainCloud cloud = GrainOnSubstrate(c.grain, c.substrate, c.far, c.seed, 250.0, c.noise);
    const SurfaceMeshResult result =
        ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, SurfaceMeshOptions{});
    std::printf(
        "grain %d substrate %d far %d: ok %d (%s); %d outliers (%d outside the extent), "
        "%d points to Poisson, %ld Delaunay vertices, %d triangles, %d parts dropped\n",
        c.grain, c.substrate, c.far, result.ok, result.message.c_str(), result.outliers_removed,
        result.outliers_outside_extent, result.thinned_points, result.delaunay_vertices,
        result.triangles, result.components_dropped);
    ASSERT_TRUE(result.ok) << result.message;
    // Nearly all far points go (those that land near the grain or substrate may stay, and
    // rightly), and at most 1% of the real ones.
    EXPECT_GE(result.outliers_removed, c.far * 9 / 10);
    EXPECT_LE(result.outliers_removed, c.far + (c.grain + c.substrate) / 100);
    // Bounded size: the triangles grow with the points Poisson sees, not with the far points.
    EXPECT_LT(result.triangles, 15 * result.thinned_points);
    EXPECT_LT(result.delaunay_vertices, 10L * result.thinned_points);
    // The surface stays with the points: no bubble around a far point survives. (The substrate
    // is an open sheet, so Poisson's level set may run on beyond its rim; that part lies in the
    // substrate's plane, within 2 grain radii of the centre.)
    const std::vector<Eigen::Vector3d> near(cloud.points.begin(),
                                            cloud.points.begin() + c.grain + c.substrate);
    int off = 0;
    for (const Eigen::Vector3d& v : result.mesh.vertices) off += v.norm() > 2000.0;
    EXPECT_EQ(off, 0);
    // All but a few percent of the vertices lie within 25 px (50 noise sigmas) of a grain or
    // substrate point: the rest close the grain's hidden underside and continue the sheet.
    const int far_from_grain = VerticesFarFrom(result.mesh, near, 25.0);
    std::printf("  %d of %zu sampled vertices farther than 25 px from the grain and substrate\n",
                far_from_grain, result.mesh.vertices.size() / 7);
    EXPECT_LT(far_from_grain, static_cast<int>(result.mesh.vertices.size()) / 7 * 6 / 100);
  }
}

TEST(SurfaceMesh, SameCloudGivesTheSameMeshInAndOutOfProcess) {
  const GrainCloud cloud = GrainOnSubstrate(4000, 1000, 200, 5);
  SurfaceMeshOptions in_process;
  in_process.budget_seconds = in_process.budget_memory_mb = 0;
  const SurfaceMeshResult a =
      ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, SurfaceMeshOptions{});
  const SurfaceMeshResult b =
      ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, SurfaceMeshOptions{});
  const SurfaceMeshResult c = ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, in_process);
  ASSERT_TRUE(a.ok) << a.message;
  ASSERT_GT(a.triangles, 1000);
  for (const SurfaceMeshResult* r : {&b, &c}) {
    ASSERT_EQ(r->mesh.vertices.size(), a.mesh.vertices.size());
    ASSERT_EQ(r->mesh.triangles.size(), a.mesh.triangles.size());
    for (std::size_t i = 0; i < a.mesh.vertices.size(); ++i) {
      ASSERT_EQ(r->mesh.vertices[i], a.mesh.vertices[i]) << "vertex " << i;  // bit for bit
    }
    for (std::size_t i = 0; i < a.mesh.triangles.size(); ++i) {
      ASSERT_EQ(r->mesh.triangles[i], a.mesh.triangles[i]) << "triangle " << i;
    }
  }
}

// A spent budget is an outcome with its reason, not a crash or a runaway.
TEST(SurfaceMesh, SpentMemoryBudgetStopsWithTheReason) {
  const GrainCloud cloud = GrainOnSubstrate(4000, 1000, 0, 6);
  SurfaceMeshOptions options;
  options.budget_memory_mb = 1;  // far below what the Delaunay refinement needs
  const SurfaceMeshResult result =
      ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, options);
  EXPECT_FALSE(result.ok);
  EXPECT_THAT(result.message, HasSubstr("memory budget of 1 MB"));
  EXPECT_TRUE(result.mesh.triangles.empty());
  EXPECT_EQ(result.input_points, 5000);  // the statistics before Poisson are still there
}

TEST(SurfaceMesh, NoisySphereOrientedByCamerasIsClosedAndOnTheSphere) {
  const std::vector<Eigen::Vector3d> cloud = NoisySphere(5000, 0.01, 50, 7);
  Reconstruction rec;
  MeasurementMatrix observations;
  SeriesAround(cloud, &rec, &observations);
  const std::vector<Eigen::Vector3d> toward = TowardViewerDirections(rec, observations);
  // Every surface point lies in the y = const circle the cameras sweep, so it is seen.
  int unseen = 0;
  for (int p = 0; p < 5000; ++p) unseen += toward[p].squaredNorm() == 0;
  EXPECT_LT(unseen, 250);  // only near the poles (|y| > 0.98 r)
  const SurfaceMeshResult result = ReconstructSurfaceMesh(cloud, toward, SurfaceMeshOptions{});
  // Most of the 50 planted ones (uniform in the cube: some land on the sphere within the
  // noise, and stay), and few real points: no cap, a local test.
  EXPECT_GE(result.outliers_removed, 30);
  EXPECT_LE(result.outliers_removed, 60);
  ExpectSphereMesh(result);
}

// Two tracks matched onto the same texture end at one position; CGAL's mesher rejects a
// repeated point (an assertion inside its Delaunay insertion), so they are removed first.
TEST(SurfaceMesh, RepeatedPointsAreRemovedBeforePoisson) {
  std::vector<Eigen::Vector3d> cloud = NoisySphere(5000, 0.01, 0, 9);
  for (int i = 0; i < 40; ++i) cloud.push_back(cloud[i * 97]);
  Reconstruction rec;
  MeasurementMatrix observations;
  SeriesAround(cloud, &rec, &observations);
  const SurfaceMeshResult result = ReconstructSurfaceMesh(
      cloud, TowardViewerDirections(rec, observations), SurfaceMeshOptions{});
  EXPECT_EQ(result.duplicates_removed, 40);
  ExpectSphereMesh(result);
}

TEST(SurfaceMesh, NoisySphereOrientedByPropagation) {
  const SurfaceMeshResult result =
      ReconstructSurfaceMesh(NoisySphere(5000, 0.01, 0, 11), {}, SurfaceMeshOptions{});
  EXPECT_LT(result.unoriented_removed, 50);
  ExpectSphereMesh(result);
}

// Radius of a star-shaped test surface in direction d (unit): a sphere with four bumps of
// +-10% about the z axis, r = R (1 + 0.1 Re((d_x + i d_y)^4)), smooth everywhere.
double BumpyRadius(const Eigen::Vector3d& d) {
  const double x2 = d.x() * d.x(), y2 = d.y() * d.y();
  return kRadius * (1.0 + 0.1 * (x2 * x2 - 6 * x2 * y2 + y2 * y2));
}

std::vector<Eigen::Vector3d> NoisyBumpySphere(int points, double noise_fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Eigen::Vector3d> cloud;
  for (int i = 0; i < points; ++i) {
    const Eigen::Vector3d dir = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    cloud.push_back(dir * BumpyRadius(dir) * (1.0 + noise_fraction * normal(rng)));
  }
  return cloud;
}

// Per vertex of `mesh`: |distance along its ray from the origin to `reference`| (the surfaces
// are star-shaped about the origin, so this bounds the distance between them from above).
std::vector<double> RadialGaps(const TriangleMesh& mesh, const TriangleMesh& reference) {
  const Bvh bvh(reference);
  std::vector<double> gaps;
  for (const Eigen::Vector3d& v : mesh.vertices) {
    Bvh::Hit hit;
    // Unit-length direction: t is the radius of the reference surface along it.
    const bool found = bvh.Intersect(Eigen::Vector3d::Zero(), v.normalized(), 0.0, 1e9, &hit);
    gaps.push_back(found ? std::abs(hit.t - v.norm()) : 1e9);
  }
  return gaps;
}

TEST(SurfaceMesh, ThinnedCloudGivesNearlyTheSameSurface) {
  const std::vector<Eigen::Vector3d> cloud = NoisyBumpySphere(24000, 0.004, 5);
  SurfaceMeshOptions full_options;
  full_options.max_points = 0;
  const SurfaceMeshResult full = ReconstructSurfaceMesh(cloud, {}, full_options);
  SurfaceMeshOptions thin_options;
  thin_options.max_points = 4000;
  const SurfaceMeshResult thin = ReconstructSurfaceMesh(cloud, {}, thin_options);
  ASSERT_TRUE(full.ok) << full.message;
  ASSERT_TRUE(thin.ok) << thin.message;
  EXPECT_TRUE(thin.watertight);
  EXPECT_GT(full.thinned_points, 23000);  // not thinned: all but outliers / unoriented
  EXPECT_LE(thin.thinned_points, 4000);
  EXPECT_GE(thin.thinned_points, 3000);  // the grid search lands near the target
  // Thin to full, per vertex of the thinned mesh; and both to the true surface.
  const std::vector<double> gaps = RadialGaps(thin.mesh, full.mesh);
  double worst = 0, sum = 0;
  for (double g : gaps) worst = std::max(worst, g), sum += g;
  const double mean = sum / gaps.size();
  const auto truth_error = [](const SurfaceMeshResult& r) {
    double total = 0;
    for (const Eigen::Vector3d& v : r.mesh.vertices) {
      total += std::abs(v.norm() - BumpyRadius(v.normalized()));
    }
    return total / r.mesh.vertices.size();
  };
  const double full_truth = truth_error(full), thin_truth = truth_error(thin);
  std::printf(
      "full: %d points, %d triangles; thinned: %d points, %d triangles; thin to full "
      "max %.4f r mean %.4f r; to truth: full %.4f r, thin %.4f r\n",
      full.thinned_points, full.triangles, thin.thinned_points, thin.triangles, worst / kRadius,
      mean / kRadius, full_truth / kRadius, thin_truth / kRadius);
  // The worst vertex is a crossing on a long edge of Poisson's coarser tetrahedra (CGAL's
  // surface mesher, before issue 17, resampled the same function: 0.02 r); the mean is 0.0025 r.
  EXPECT_LT(worst, 0.035 * kRadius);
  EXPECT_LT(mean, 0.004 * kRadius);
  EXPECT_LT(thin_truth, 0.005 * kRadius);
  EXPECT_NEAR(thin.area, full.area, 0.01 * full.area);
  EXPECT_NEAR(thin.volume, full.volume, 0.01 * full.volume);
}

TEST(SurfaceMesh, ScaleDoesNotMatter) {
  std::vector<Eigen::Vector3d> cloud = NoisySphere(2000, 0.01, 0, 3);
  for (Eigen::Vector3d& p : cloud) p = p * 1e-8 + Eigen::Vector3d(2e-6, 0, 0);  // metres
  const SurfaceMeshResult result = ReconstructSurfaceMesh(cloud, {}, SurfaceMeshOptions{});
  ASSERT_TRUE(result.ok) << result.message;
  const double r = kRadius * 1e-8;
  EXPECT_NEAR(result.area, 4 * std::numbers::pi * r * r, 0.04 * 4 * std::numbers::pi * r * r);
  // In units of r whatever the cloud's units: measured 0.068 r on the 2000 points, 0.071 r once
  // clusters closer than half the spacing are merged (1866 points); n uniform points on the
  // sphere lie ~sqrt(4 pi / n) r = 0.08 r apart.
  std::printf("average spacing %.4f r\n", result.average_spacing / r);
  EXPECT_NEAR(result.average_spacing / r, 0.07, 0.015);
}

TEST(SurfaceMesh, DegenerateInputIsAClearError) {
  const SurfaceMeshOptions options;
  const auto message = [&](const std::vector<Eigen::Vector3d>& cloud,
                           const std::vector<Eigen::Vector3d>& toward = {}) -> std::string {
    try {
      ReconstructSurfaceMesh(cloud, toward, options);
    } catch (const InvalidArgument& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_THAT(message(NoisySphere(50, 0.01, 0, 1)), HasSubstr("needs at least 100 points, got 50"));
  std::vector<Eigen::Vector3d> line, plane;
  for (int i = 0; i < 500; ++i) {
    line.emplace_back(i, 2.0 * i, -i);
    plane.emplace_back(i % 25, i / 25, 0.0);
  }
  EXPECT_THAT(message(line), HasSubstr("on a line"));
  EXPECT_THAT(message(plane), HasSubstr("in a plane"));
  std::vector<Eigen::Vector3d> same(500, Eigen::Vector3d(1, 2, 3));
  EXPECT_THAT(message(same), HasSubstr("coincide"));
  std::vector<Eigen::Vector3d> with_nan = NoisySphere(500, 0.01, 0, 1);
  with_nan[7].y() = std::nan("");
  EXPECT_THAT(message(with_nan), HasSubstr("point 7 is not finite"));
  EXPECT_THAT(message(NoisySphere(500, 0.01, 0, 1), {Eigen::Vector3d::UnitX()}),
              HasSubstr("1 view directions for 500 points"));
  SurfaceMeshOptions bad;
  bad.normal_neighbours = 2;
  EXPECT_FALSE(bad.Check());
  SurfaceMeshOptions too_few;
  too_few.max_points = too_few.min_points - 1;  // thinning below what the mesher needs
  EXPECT_FALSE(too_few.Check());
  EXPECT_THROW(ReconstructSurfaceMesh(NoisySphere(500, 0.01, 0, 1), {}, bad), InvalidArgument);
}

TEST(SurfaceMesh, ViewDirectionsNeedMatchingShapes) {
  Reconstruction rec;
  rec.frames.resize(3);
  rec.points.resize(4);
  MeasurementMatrix observations;
  observations.m = observations.w = Eigen::MatrixXd::Zero(6, 5);
  EXPECT_THROW(TowardViewerDirections(rec, observations), InvalidArgument);
  observations.m = observations.w = Eigen::MatrixXd::Zero(6, 4);
  observations.w.col(2).setOnes();
  const std::vector<Eigen::Vector3d> toward = TowardViewerDirections(rec, observations);
  EXPECT_TRUE(toward[0].isZero());
  EXPECT_TRUE(toward[2].isApprox(Eigen::Vector3d(0, 0, -3)));  // identity cameras look along +z
}

// 2,000 points on a sphere of radius 50 with 0.1 noise, and five planted 5 units off it.
std::vector<Eigen::Vector3d> SphereWithOffPoints() {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> normal;
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    points.push_back((50 + 0.1 * normal(rng)) * d);
  }
  for (int i = 0; i < 5; ++i) points.push_back(points[i * 100] * (55.0 / 50.0));
  return points;
}

TEST(LocalPlaneDistances, FindThePointsOffTheSurface) {
  const std::vector<Eigen::Vector3d> points = SphereWithOffPoints();
  const std::vector<double> d = LocalPlaneDistances(points, 16);
  ASSERT_EQ(d.size(), points.size());
  std::vector<double> clean(d.begin(), d.begin() + 2000);
  std::nth_element(clean.begin(), clean.begin() + 1000, clean.end());
  const double median = clean[1000];
  // Noise 0.1 plus the sag of the sphere under the neighbours' plane (~0.3).
  EXPECT_LT(median, 0.6);
  for (int i = 0; i < 5; ++i) EXPECT_GT(d[2000 + i], 4.0) << "planted point " << i;
  EXPECT_THROW(LocalPlaneDistances(points, 2), InvalidArgument);
  EXPECT_THROW(LocalPlaneDistances({points.begin(), points.begin() + 10}, 16), InvalidArgument);
}

TEST(EstimateNormals, SphereNormalsAreRadial) {
  std::vector<Eigen::Vector3d> points = SphereWithOffPoints();
  points.resize(2000);
  const std::vector<Eigen::Vector3d> normals = EstimateNormals(points, 24);
  ASSERT_EQ(normals.size(), points.size());
  double worst = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    EXPECT_NEAR(normals[i].norm(), 1.0, 1e-9);
    worst =
        std::max(worst, std::acos(std::min(1.0, std::abs(normals[i].dot(points[i].normalized())))));
  }
  EXPECT_LT(worst * 180 / std::numbers::pi, 8.0);
}

}  // namespace
}  // namespace semvis
