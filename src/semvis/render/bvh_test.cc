#include "semvis/render/bvh.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <random>

#include "semvis/render/ray_caster.h"
#include "semvis/render/test_scenes.h"

namespace semvis {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// A sphere plus a soup of random triangles of mixed sizes, scaled to micrometres.
TriangleMesh MakeTestMesh(std::mt19937* rng, double scale) {
  TriangleMesh mesh = testing::MakeLatLongSphere(20.0 * scale, 16, 32);
  std::uniform_real_distribution<double> pos(-30.0 * scale, 30.0 * scale);
  std::uniform_real_distribution<double> size(0.2 * scale, 8.0 * scale);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int i = 0; i < 1500; ++i) {
    const Eigen::Vector3d c(pos(*rng), pos(*rng), pos(*rng));
    const double s = size(*rng);
    const int base = static_cast<int>(mesh.vertices.size());
    for (int k = 0; k < 3; ++k) {
      mesh.vertices.push_back(c + s * Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng)));
    }
    mesh.triangles.emplace_back(base, base + 1, base + 2);
  }
  return mesh;
}

bool BruteForce(const TriangleMesh& mesh, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                double t_min, double t_max, Bvh::Hit* hit) {
  bool found = false;
  double closest = t_max;
  for (int i = 0; i < static_cast<int>(mesh.triangles.size()); ++i) {
    const Eigen::Vector3i& tri = mesh.triangles[i];
    double t, b1, b2;
    if (IntersectTriangle(o, d, mesh.vertices[tri[0]], mesh.vertices[tri[1]],
                          mesh.vertices[tri[2]], t_min, closest, &t, &b1, &b2)) {
      closest = t;
      found = true;
      *hit = {t, i, b1, b2};
    }
  }
  return found;
}

class BvhScaleTest : public ::testing::TestWithParam<double> {};

TEST_P(BvhScaleTest, AgreesWithBruteForceOnRandomRays) {
  const double scale = GetParam();
  std::mt19937 rng(11);
  const TriangleMesh mesh = MakeTestMesh(&rng, scale);
  const Bvh bvh(mesh);
  EXPECT_EQ(bvh.num_triangles(), static_cast<int>(mesh.triangles.size()));
  EXPECT_LT(bvh.depth(), 40);
  std::uniform_real_distribution<double> pos(-45.0 * scale, 45.0 * scale);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int hits = 0, mismatches = 0, occluded_mismatches = 0;
  for (int i = 0; i < 10000; ++i) {
    const Eigen::Vector3d o(pos(rng), pos(rng), pos(rng));
    Eigen::Vector3d d(normal(rng), normal(rng), normal(rng));
    if (i % 5 == 0) d = Eigen::Vector3d(0, 0, d.z() > 0 ? 1 : -1);  // axis-parallel rays
    // Segments (finite t_max) as well as rays.
    const double t_max = i % 3 == 0 ? unit(rng) * 60.0 * scale / d.norm() : kInf;
    const double t_min = i % 7 == 0 ? unit(rng) * 10.0 * scale / d.norm() : 0.0;
    Bvh::Hit expected, got;
    const bool e = BruteForce(mesh, o, d, t_min, t_max, &expected);
    const bool g = bvh.Intersect(o, d, t_min, t_max, &got);
    const bool occluded = bvh.Occluded(o, d, t_min, t_max);
    if (e != g) {
      ++mismatches;
      continue;
    }
    occluded_mismatches += occluded != e;
    if (!e) continue;
    ++hits;
    // Same t (the same triangle test); the triangle may differ only on an exact tie.
    if (got.t != expected.t) ++mismatches;
    if (got.triangle != expected.triangle && got.t != expected.t) ++mismatches;
    if (got.triangle == expected.triangle) {
      EXPECT_EQ(got.b1, expected.b1);
      EXPECT_EQ(got.b2, expected.b2);
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_EQ(occluded_mismatches, 0);
  EXPECT_GT(hits, 2000);
}

INSTANTIATE_TEST_SUITE_P(Scales, BvhScaleTest, ::testing::Values(1.0, 1e-6));

TEST(BvhTest, HitsAreOnTheTriangleAndDoubleSided) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1e-6, 0, 0}, {0, 1e-6, 0}};
  mesh.triangles = {Eigen::Vector3i(0, 1, 2)};
  const Bvh bvh(mesh);
  Bvh::Hit hit;
  ASSERT_TRUE(bvh.Intersect({0.25e-6, 0.25e-6, -1e-6}, {0, 0, 1}, 0, kInf, &hit));
  EXPECT_NEAR(hit.t, 1e-6, 1e-20);
  EXPECT_NEAR(hit.b1, 0.25, 1e-12);
  EXPECT_NEAR(hit.b2, 0.25, 1e-12);
  ASSERT_TRUE(bvh.Intersect({0.25e-6, 0.25e-6, 1e-6}, {0, 0, -2}, 0, kInf, &hit));
  EXPECT_NEAR(hit.t, 0.5e-6, 1e-20);
  EXPECT_FALSE(bvh.Intersect({0.25e-6, 0.25e-6, 1e-6}, {0, 0, 1}, 0, kInf, &hit));
  EXPECT_FALSE(bvh.Intersect({0.75e-6, 0.75e-6, -1e-6}, {0, 0, 1}, 0, kInf, &hit));
  EXPECT_FALSE(bvh.Intersect({0.25e-6, 0.25e-6, -1e-6}, {0, 0, 1}, 0, 0.9e-6, &hit));
  EXPECT_FALSE(bvh.Intersect({0.25e-6, 0.25e-6, -1e-6}, {1, 0, 0}, 0, kInf, &hit));  // parallel
  const Bvh empty(TriangleMesh{});
  EXPECT_TRUE(empty.empty());
  EXPECT_FALSE(empty.Intersect({0, 0, 0}, {0, 0, 1}, 0, kInf, &hit));
  EXPECT_FALSE(empty.Occluded({0, 0, 0}, {0, 0, 1}, 0, kInf));
  TriangleMesh broken = mesh;
  broken.triangles[0] = Eigen::Vector3i(0, 1, 3);
  EXPECT_THROW(Bvh{broken}, InvalidArgument);
}

TEST(BvhTest, DegenerateMeshesBuild) {
  // All triangles with the same centroid: the build must terminate with a bounded depth
  // (median splits) and still find the hits.
  TriangleMesh same;
  for (int i = 0; i < 200; ++i) {
    const double s = 1.0 + i;
    same.vertices.push_back({-s, -s, 0.0});
    same.vertices.push_back({2 * s, -s, 0.0});
    same.vertices.push_back({-s, 2 * s, 0.0});
    same.triangles.emplace_back(3 * i, 3 * i + 1, 3 * i + 2);
  }
  const Bvh bvh(same);
  EXPECT_LT(bvh.depth(), 40);
  Bvh::Hit hit;
  ASSERT_TRUE(bvh.Intersect({0, 0, -1}, {0, 0, 1}, 0, kInf, &hit));
  EXPECT_DOUBLE_EQ(hit.t, 1.0);
}

TEST(RayCasterTest, CastsInTheCameraFrameAcrossBodies) {
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(10e-6, 10e-6, 10e-6), 2);
  const SE3 near_pose(SO3::Exp(Eigen::Vector3d(0.3, 0.2, 0.1)), Eigen::Vector3d(0, 0, 1e-3));
  const SE3 far_pose(SO3::Exp(Eigen::Vector3d(-0.2, 0.4, 0)), Eigen::Vector3d(3e-6, 0, 1.1e-3));
  RayCaster caster;
  caster.SetBodies({{&box, far_pose, 8}, {&box, near_pose, 9}});
  SceneHit hit;
  const Ray ray{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()};
  ASSERT_TRUE(caster.Cast(ray, kInf, &hit));
  EXPECT_EQ(hit.body_id, 9);
  EXPECT_EQ(hit.body_index, 1);
  // The hit lies on the near box's surface, normal towards the camera.
  const Eigen::Vector3d p_model = near_pose.Inverse() * hit.p_in_camera;
  EXPECT_NEAR(p_model.cwiseAbs().maxCoeff(), 10e-6, 1e-15);
  EXPECT_LT(hit.normal_in_camera.z(), 0.0);
  EXPECT_NEAR(hit.normal_in_camera.norm(), 1.0, 1e-12);
  EXPECT_NEAR(hit.t, hit.p_in_camera.z(), 1e-18);
  // Beyond the near box's exit the far box is hit.
  SceneHit second;
  ASSERT_TRUE(caster.Cast(ray, 1.02e-3, kInf, &second));
  EXPECT_EQ(second.body_id, 8);
  EXPECT_TRUE(caster.Occluded(ray, 0, kInf));
  EXPECT_FALSE(caster.Occluded(ray, 0, 0.9e-3));
  // Moving the near body away leaves the far one.
  caster.SetPose(1, SE3(SO3(), Eigen::Vector3d(1e-3, 0, 1e-3)));
  ASSERT_TRUE(caster.Cast(ray, kInf, &hit));
  EXPECT_EQ(hit.body_id, 8);
  EXPECT_THROW(caster.SetPose(2, SE3()), InvalidArgument);

  // Visibility by ray casting: the near box's front centre is visible, the far box's
  // centre behind it is not; parallel camera as well.
  const PerspectiveCamera cam{1000, 1000, 0, 100, 100, 201, 201};
  caster.SetPose(1, near_pose);
  EXPECT_FALSE(IsVisibleRayCast(cam, caster, far_pose.translation(), 1e-8));
  SceneHit front;
  ASSERT_TRUE(caster.Cast(ray, kInf, &front));
  EXPECT_TRUE(IsVisibleRayCast(cam, caster, front.p_in_camera, 1e-9));
  const ParallelCamera par{1e6, 0, 100, 100, 201, 201};
  EXPECT_TRUE(IsVisibleRayCast(par, caster, front.p_in_camera, 1e-9));
  EXPECT_FALSE(IsVisibleRayCast(par, caster, far_pose.translation(), 1e-9));
  EXPECT_FALSE(IsVisibleRayCast(cam, caster, Eigen::Vector3d(1, 0, 1e-3), 1e-9));  // off image
}

TEST(RayCasterTest, AgreesWithTheZBufferAtPixelCentres) {
  const TriangleMesh sphere = testing::MakeLatLongSphere(30e-6, 32, 64);
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(25e-6, 8e-6, 8e-6), 2);
  const std::vector<RenderBody> bodies = {
      {&sphere, SE3(SO3::Exp(Eigen::Vector3d(0.3, 0.1, 0)), Eigen::Vector3d(0, 0, 0.5e-3)), 0},
      {&box, SE3(SO3::Exp(Eigen::Vector3d(0, 0.2, 0.5)), Eigen::Vector3d(5e-6, 5e-6, 0.46e-3)), 1}};
  const PerspectiveCamera cam{900, 880, 2, 80.3, 70.6, 160, 140};
  RenderBuffers buffers;
  Rasterize(cam, bodies, {}, &buffers);
  RayCaster caster;
  caster.SetBodies(bodies);
  int agree = 0, total = 0;
  double worst = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      SceneHit hit;
      const bool h = caster.Cast(PixelRay(cam, Eigen::Vector2d(u, v)), kInf, &hit);
      const bool r = buffers.body_id(u, v) >= 0;
      ++total;
      if (h != r) continue;
      if (!h) {
        ++agree;
        continue;
      }
      if (hit.body_id == buffers.body_id(u, v) && hit.triangle == buffers.triangle_id(u, v)) {
        ++agree;
        worst = std::max(worst, std::abs(hit.p_in_camera.z() - buffers.depth(u, v)) /
                                    buffers.depth(u, v));
      }
    }
  }
  // Differences only where a pixel ray passes (within rounding) through a shared edge or
  // the snapped (1/256 px) outline.
  EXPECT_GT(static_cast<double>(agree) / total, 0.995) << agree << " of " << total;
  EXPECT_LT(worst, 1e-9);
}

}  // namespace
}  // namespace semvis
