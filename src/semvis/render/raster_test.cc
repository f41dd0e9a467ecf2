#include "semvis/render/raster.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <utility>
#include <variant>

#include "semvis/render/ray_caster.h"
#include "semvis/render/test_scenes.h"

namespace semvis {
namespace {

using testing::MakeBox;
using testing::MakeLatLongSphere;
using testing::MakeQuad;

PerspectiveCamera MakePerspective(int width = 320, int height = 240) {
  // Skewed, non-square pixels, principal point off centre: the general case of eq. 3.8.
  return PerspectiveCamera{700.0, 650.0, 4.0, width * 0.5 + 3.25, height * 0.5 - 2.5, width, height};
}

ParallelCamera MakeParallel(int width = 320, int height = 240) {
  return ParallelCamera{2.0e6, 1.5e4, width * 0.5 + 0.3, height * 0.5 - 0.7, width, height};
}

SE3 Pose(const Eigen::Vector3d& rotvec, const Eigen::Vector3d& t) {
  return SE3(SO3::Exp(rotvec), t);
}

int CountCovered(const RenderBuffers& buffers) {
  int n = 0;
  for (int v = 0; v < buffers.height(); ++v) {
    for (int u = 0; u < buffers.width(); ++u) n += buffers.body_id(u, v) >= 0;
  }
  return n;
}

// Area (px^2) of the projection of a convex closed mesh: every silhouette point is covered
// by one front and one back triangle, so half the sum of projected triangle areas.
double ProjectedConvexArea(const Camera& camera, const TriangleMesh& mesh, const SE3& pose) {
  double sum = 0;
  for (const Eigen::Vector3i& tri : mesh.triangles) {
    const Eigen::Vector2d a = Project(camera, pose * mesh.vertices[tri[0]]);
    const Eigen::Vector2d b = Project(camera, pose * mesh.vertices[tri[1]]);
    const Eigen::Vector2d c = Project(camera, pose * mesh.vertices[tri[2]]);
    const Eigen::Vector2d ab = b - a, ac = c - a;
    sum += 0.5 * std::abs(ab.x() * ac.y() - ab.y() * ac.x());
  }
  return 0.5 * sum;
}

class RasterCameraTest : public ::testing::TestWithParam<bool> {
 protected:
  Camera camera() const {
    return GetParam() ? Camera(MakeParallel()) : Camera(MakePerspective());
  }
  // A pose in front of the camera whose image of a ~60 um object spans ~100 px.
  double distance() const { return GetParam() ? 1e-3 : 0.42e-3; }
};

TEST_P(RasterCameraTest, CubeAreaMatchesAnalyticProjection) {
  const Camera cam = camera();
  const TriangleMesh cube = MakeBox(Eigen::Vector3d::Constant(30e-6));
  RenderBuffers buffers;
  for (int trial = 0; trial < 3; ++trial) {
    const SE3 pose = Pose(Eigen::Vector3d(0.4 + 0.3 * trial, -0.7, 0.2 * trial),
                          Eigen::Vector3d(4e-6 * trial, -3e-6, distance()));
    const RasterStats stats = Rasterize(cam, {{&cube, pose, 3}}, {}, &buffers);
    EXPECT_EQ(stats.triangles, 12);
    const double area = ProjectedConvexArea(cam, cube, pose);
    const int covered = CountCovered(buffers);
    ASSERT_GT(area, 5000.0);
    EXPECT_NEAR(covered / area, 1.0, 0.01) << "covered " << covered << " analytic " << area;
  }
}

TEST_P(RasterCameraTest, PlaneDepthIsExactAtPixelCentres) {
  const Camera cam = camera();
  // A tilted plane through (0, 0, distance) covering the whole image.
  const SE3 pose = Pose(Eigen::Vector3d(0.5, -0.35, 0.1), Eigen::Vector3d(0, 0, distance()));
  const double h = 2e-3;
  const TriangleMesh quad =
      MakeQuad({-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0});
  RenderBuffers buffers;
  Rasterize(cam, {{&quad, pose, 0}}, {}, &buffers);
  const Eigen::Vector3d n = pose.rotation().col(2);
  const double d = n.dot(pose.translation());
  double worst = 0;
  int covered = 0;
  for (int v = 0; v < buffers.height(); ++v) {
    for (int u = 0; u < buffers.width(); ++u) {
      if (buffers.body_id(u, v) < 0) continue;
      ++covered;
      const Ray ray = PixelRay(cam, Eigen::Vector2d(u, v));
      const double t = (d - n.dot(ray.origin)) / n.dot(ray.direction);
      const double z = ray.origin.z() + t * ray.direction.z();
      worst = std::max(worst, std::abs(buffers.depth(u, v) - z) / z);
    }
  }
  EXPECT_EQ(covered, buffers.width() * buffers.height());
  EXPECT_LT(worst, 1e-9);
}

// Every pixel centre of a tiled region is covered by exactly one triangle, whatever the
// vertex positions: renders each triangle alone and counts.
TEST_P(RasterCameraTest, SharedEdgesCoveredExactlyOnce) {
  const bool parallel = GetParam();
  const int width = 48, height = 40;
  // Parallel: 1024 px/m and vertices on a quarter-pixel lattice, so many edges and vertices
  // fall exactly on pixel centres (the fill rule's hard cases). Perspective: jittered grid.
  const Camera cam = parallel ? Camera(ParallelCamera{1024.0, 0.0, 0.0, 0.0, width, height})
                              : Camera(PerspectiveCamera{300.0, 280.0, 1.5, 23.7, 19.2, width, height});
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> quarter(-6, 6);
  std::uniform_real_distribution<double> jitter(-0.45, 0.45);
  const int n = 9;
  TriangleMesh grid;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const bool border = i == 0 || j == 0 || i == n || j == n;
      // The border lies outside the image so that every pixel must be covered.
      double u = -4.0 + (width + 8.0) * j / n;
      double v = -4.0 + (height + 8.0) * i / n;
      if (!border) {
        if (parallel) {
          u = std::round(u) + 0.25 * quarter(rng);
          v = std::round(v) + 0.25 * quarter(rng);
        } else {
          u += 3.0 * jitter(rng);
          v += 3.0 * jitter(rng);
        }
      }
      if (parallel) {
        grid.vertices.emplace_back(u / 1024.0, v / 1024.0, 0.37);
      } else {
        const double z = 1e-3;
        const double yn = (v - 19.2) / 280.0;
        const double xn = (u - 23.7 - 1.5 * yn) / 300.0;
        grid.vertices.emplace_back(xn * z, yn * z, z);
      }
    }
  }
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const int a = i * (n + 1) + j, b = a + 1, c = a + n + 2, d = a + n + 1;
      if ((i + j) % 3 == 0) {
        grid.triangles.emplace_back(a, b, c);
        grid.triangles.emplace_back(a, c, d);
      } else {
        grid.triangles.emplace_back(a, b, d);
        grid.triangles.emplace_back(b, c, d);
      }
    }
  }
  std::vector<int> count(width * height, 0);
  RenderBuffers buffers;
  TriangleMesh one;
  one.vertices = grid.vertices;
  one.triangles.resize(1);
  for (const Eigen::Vector3i& tri : grid.triangles) {
    one.triangles[0] = tri;
    Rasterize(cam, {{&one, SE3(), 0}}, {}, &buffers);
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) count[v * width + u] += buffers.body_id(u, v) >= 0;
    }
  }
  int wrong = 0;
  for (int c : count) wrong += c != 1;
  EXPECT_EQ(wrong, 0);
  // The whole mesh at once covers everything too.
  Rasterize(cam, {{&grid, SE3(), 0}}, {}, &buffers);
  EXPECT_EQ(CountCovered(buffers), width * height);
}

TEST(RasterTest, FanAroundPixelCentreCoversOnce) {
  const int width = 21, height = 21;
  const Camera cam = ParallelCamera{1024.0, 0.0, 0.0, 0.0, width, height};
  TriangleMesh fan;
  fan.vertices.emplace_back(10.0 / 1024, 10.0 / 1024, 1.0);
  const int spokes = 8;
  for (int k = 0; k < spokes; ++k) {
    // Spokes through pixel centres: directions (±1, 0), (0, ±1), (±1, ±1), scaled by 8 px.
    const int du[8] = {8, 8, 0, -8, -8, -8, 0, 8};
    const int dv[8] = {0, 8, 8, 8, 0, -8, -8, -8};
    fan.vertices.emplace_back((10.0 + du[k]) / 1024, (10.0 + dv[k]) / 1024, 1.0);
  }
  std::vector<int> count(width * height, 0);
  RenderBuffers buffers;
  TriangleMesh one;
  one.vertices = fan.vertices;
  one.triangles.resize(1);
  for (int k = 0; k < spokes; ++k) {
    one.triangles[0] = Eigen::Vector3i(0, 1 + k, 1 + (k + 1) % spokes);
    Rasterize(cam, {{&one, SE3(), 0}}, {}, &buffers);
    for (int v = 0; v < height; ++v) {
      for (int u = 0; u < width; ++u) count[v * width + u] += buffers.body_id(u, v) >= 0;
    }
  }
  // The fan's hull is the square of half side 8 around (10, 10): every pixel strictly
  // inside it exactly once, the centre (the shared vertex) included; nothing outside.
  int inside_wrong = 0, outside = 0;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const bool inside = std::abs(u - 10) < 8 && std::abs(v - 10) < 8;
      if (inside) inside_wrong += count[v * width + u] != 1;
      if (std::abs(u - 10) > 8 || std::abs(v - 10) > 8) outside += count[v * width + u];
    }
  }
  EXPECT_EQ(count[10 * width + 10], 1);
  EXPECT_EQ(inside_wrong, 0);
  EXPECT_EQ(outside, 0);
}

TEST_P(RasterCameraTest, BackFacesAreRendered) {
  const Camera cam = camera();
  const SE3 pose = Pose(Eigen::Vector3d(0.2, 0.3, 0.0), Eigen::Vector3d(0, 0, distance()));
  TriangleMesh tri;
  tri.vertices = {{-30e-6, -20e-6, 0}, {25e-6, -25e-6, 0}, {0, 30e-6, 0}};
  tri.triangles = {Eigen::Vector3i(0, 1, 2)};
  TriangleMesh flipped = tri;
  flipped.triangles = {Eigen::Vector3i(0, 2, 1)};
  RenderBuffers a, b;
  Rasterize(cam, {{&tri, pose, 0}}, {}, &a);
  Rasterize(cam, {{&flipped, pose, 0}}, {}, &b);
  EXPECT_GT(CountCovered(a), 1000);
  EXPECT_EQ(a.body_id.size(), b.body_id.size());
  for (std::size_t i = 0; i < a.body_id.size(); ++i) {
    ASSERT_EQ(a.body_id.data()[i], b.body_id.data()[i]) << i;
    ASSERT_EQ(a.depth.data()[i], b.depth.data()[i]) << i;
  }

  // An open box (the face towards the camera removed): its inside is seen, at the far face.
  const double half = 30e-6;
  TriangleMesh box = MakeBox(Eigen::Vector3d::Constant(half));
  std::erase_if(box.triangles, [&](const Eigen::Vector3i& t) {
    return box.vertices[t[0]].z() < 0 && box.vertices[t[1]].z() < 0 && box.vertices[t[2]].z() < 0;
  });
  ASSERT_EQ(box.triangles.size(), 10u);
  const SE3 straight(SO3(), Eigen::Vector3d(0, 0, distance()));
  Rasterize(cam, {{&box, straight, 4}}, {}, &a);
  const Eigen::Vector2d centre = Project(cam, straight.translation());
  const int u = static_cast<int>(std::lround(centre.x()));
  const int v = static_cast<int>(std::lround(centre.y()));
  ASSERT_EQ(a.body_id(u, v), 4);
  const double z_far = distance() + half;
  EXPECT_NEAR(a.depth(u, v), z_far, 1e-9 * z_far);
}

TEST_P(RasterCameraTest, NearerBodyWinsWhateverTheOrder) {
  const Camera cam = camera();
  const TriangleMesh box = MakeBox(Eigen::Vector3d(30e-6, 20e-6, 10e-6), 2);
  const SE3 near_pose = Pose(Eigen::Vector3d(0.1, 0.2, 0.3), Eigen::Vector3d(-10e-6, 0, distance()));
  const SE3 far_pose =
      Pose(Eigen::Vector3d(-0.2, 0.1, -0.4), Eigen::Vector3d(12e-6, 5e-6, distance() + 40e-6));
  RenderBuffers ab, ba, only_near, only_far;
  Rasterize(cam, {{&box, near_pose, 1}, {&box, far_pose, 2}}, {}, &ab);
  Rasterize(cam, {{&box, far_pose, 2}, {&box, near_pose, 1}}, {}, &ba);
  Rasterize(cam, {{&box, near_pose, 1}}, {}, &only_near);
  Rasterize(cam, {{&box, far_pose, 2}}, {}, &only_far);
  int overlap = 0;
  for (int v = 0; v < ab.height(); ++v) {
    for (int u = 0; u < ab.width(); ++u) {
      ASSERT_EQ(ab.body_id(u, v), ba.body_id(u, v));
      ASSERT_EQ(ab.depth(u, v), ba.depth(u, v));
      const bool n = only_near.body_id(u, v) >= 0, f = only_far.body_id(u, v) >= 0;
      if (n) {
        ASSERT_EQ(ab.body_id(u, v), 1);
        ASSERT_EQ(ab.depth(u, v), only_near.depth(u, v));
      } else if (f) {
        ASSERT_EQ(ab.body_id(u, v), 2);
      } else {
        ASSERT_EQ(ab.body_id(u, v), -1);
      }
      overlap += n && f;
    }
  }
  EXPECT_GT(overlap, 200);
}

TEST_P(RasterCameraTest, BandsTouchOnlyTheirRowsAndComposeTheFullFrame) {
  const Camera cam = camera();
  const TriangleMesh sphere = MakeLatLongSphere(35e-6, 24, 48);
  const SE3 pose_a = Pose(Eigen::Vector3d(0.3, 0.1, 0), Eigen::Vector3d(0, 0, distance()));
  const SE3 pose_b = Pose(Eigen::Vector3d(0.0, 0.5, 0.2), Eigen::Vector3d(6e-6, -4e-6, distance()));
  RenderBuffers full_a, full_b, mixed;
  Rasterize(cam, {{&sphere, pose_a, 1}}, {}, &full_a);
  Rasterize(cam, {{&sphere, pose_b, 2}}, {}, &full_b);
  mixed = full_a;
  RasterOptions band;
  band.row_begin = 100;
  band.row_end = 140;
  band.col_begin = 120;
  band.col_end = 200;
  const RasterStats stats = Rasterize(cam, {{&sphere, pose_b, 2}}, band, &mixed);
  EXPECT_LT(stats.triangles_drawn, static_cast<int>(sphere.triangles.size()) / 2);
  int changed = 0;
  for (int v = 0; v < mixed.height(); ++v) {
    for (int u = 0; u < mixed.width(); ++u) {
      const bool in_band = v >= 100 && v < 140 && u >= 120 && u < 200;
      const RenderBuffers& expected = in_band ? full_b : full_a;
      ASSERT_EQ(mixed.body_id(u, v), expected.body_id(u, v)) << u << "," << v;
      ASSERT_EQ(mixed.depth(u, v), expected.depth(u, v)) << u << "," << v;
      ASSERT_EQ(mixed.triangle_id(u, v), expected.triangle_id(u, v));
      changed += in_band && full_a.body_id(u, v) != full_b.body_id(u, v);
    }
  }
  EXPECT_GT(changed, 100);

  // Bands of 7 rows with the same pose compose exactly the full frame.
  RenderBuffers composed;
  composed.Resize(full_a.width(), full_a.height());
  composed.depth.data()[0] = -1.0;  // must be overwritten by the first band's clear
  for (int r = 0; r < full_a.height(); r += 7) {
    RasterOptions o;
    o.row_begin = r;
    o.row_end = std::min(r + 7, full_a.height());
    Rasterize(cam, {{&sphere, pose_a, 1}}, o, &composed);
  }
  for (std::size_t i = 0; i < composed.depth.size(); ++i) {
    ASSERT_EQ(composed.depth.data()[i], full_a.depth.data()[i]) << i;
    ASSERT_EQ(composed.triangle_id.data()[i], full_a.triangle_id.data()[i]) << i;
  }
}

INSTANTIATE_TEST_SUITE_P(BothModels, RasterCameraTest, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? "Parallel" : "Perspective";
                         });

TEST(RasterTest, NearPlaneClipsAFloorThatPassesBehindTheCamera) {
  // A floor y = h from z = -1 m (behind the camera) to z = +1 m; the clipped vertices land
  // far outside the image (the 128-bit path).
  const PerspectiveCamera cam{500.0, 500.0, 0.0, 159.5, 119.5, 320, 240};
  const double h = 0.1;
  const TriangleMesh floor =
      MakeQuad({-1, h, -1}, {1, h, -1}, {1, h, 1}, {-1, h, 1});
  RenderBuffers buffers;
  const RasterStats stats = Rasterize(cam, {{&floor, SE3(), 0}}, {}, &buffers);
  EXPECT_EQ(stats.triangles_clipped, 2);
  EXPECT_EQ(stats.triangles_dropped, 0);
  int mismatches = 0, covered = 0;
  double worst = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const double yn = (v - cam.v0) / cam.fv;
      const double xn = (u - cam.u0) / cam.fu;
      bool expected = false;
      double z = 0;
      bool near_border = false;
      if (yn > 0) {
        z = h / yn;
        const double x = xn * z;
        expected = z <= 1.0 && std::abs(x) <= 1.0;
        near_border = std::abs(z - 1.0) < 0.01 || std::abs(std::abs(x) - 1.0) < 0.01;
      }
      const bool got = buffers.body_id(u, v) >= 0;
      if (got != expected && !near_border) ++mismatches;
      if (got && expected) {
        ++covered;
        worst = std::max(worst, std::abs(buffers.depth(u, v) - z) / z);
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(covered, 320 * 40);
  EXPECT_LT(worst, 1e-9);
}

TEST(RasterTest, TrianglesBehindThePerspectiveCameraAreSkipped) {
  const PerspectiveCamera cam{500.0, 500.0, 0.0, 159.5, 119.5, 320, 240};
  TriangleMesh tri;
  tri.vertices = {{-0.1, -0.1, -1}, {0.1, -0.1, -1}, {0, 0.1, -1}};
  tri.triangles = {Eigen::Vector3i(0, 1, 2)};
  RenderBuffers buffers;
  const RasterStats stats = Rasterize(cam, {{&tri, SE3(), 0}}, {}, &buffers);
  EXPECT_EQ(stats.triangles_drawn, 0);
  EXPECT_EQ(CountCovered(buffers), 0);
  // The parallel model has no near plane: the same triangle is drawn.
  const ParallelCamera par{1000.0, 0.0, 159.5, 119.5, 320, 240};
  Rasterize(par, {{&tri, SE3(), 0}}, {}, &buffers);
  EXPECT_GT(CountCovered(buffers), 1000);
  EXPECT_EQ(buffers.depth(160, 120), -1.0);
}

TEST(RasterTest, SurfaceAtAndNormalsMatchTheCube) {
  const Camera cam = MakePerspective();
  const double half = 30e-6;
  const TriangleMesh cube = MakeBox(Eigen::Vector3d::Constant(half));
  const SE3 pose = Pose(Eigen::Vector3d(0.5, -0.6, 0.2), Eigen::Vector3d(2e-6, 1e-6, 0.42e-3));
  const std::vector<RenderBody> bodies = {{&cube, pose, 5}};
  RenderBuffers buffers;
  Rasterize(cam, bodies, {}, &buffers);
  Image<Eigen::Vector3f> normals;
  RenderNormals(cam, bodies, buffers, 0, buffers.height(), &normals);
  const SE3 model_from_camera = pose.Inverse();
  int checked = 0;
  for (int v = 0; v < buffers.height(); ++v) {
    for (int u = 0; u < buffers.width(); ++u) {
      SurfaceSample s;
      const bool hit = SurfaceAt(cam, bodies, buffers, u, v, &s);
      ASSERT_EQ(hit, buffers.body_id(u, v) >= 0);
      if (!hit) {
        EXPECT_EQ(normals(u, v).norm(), 0.0f);
        continue;
      }
      ++checked;
      EXPECT_EQ(s.body_id, 5);
      EXPECT_NEAR(s.p_in_camera.z(), buffers.depth(u, v), 1e-9 * s.p_in_camera.z());
      const Eigen::Vector3d p_model = model_from_camera * s.p_in_camera;
      const Ray ray = PixelRay(cam, Eigen::Vector2d(u, v));
      EXPECT_LT(s.normal_in_camera.dot(ray.direction), 0.0);
      const Eigen::Vector3d n_model = pose.rotation().transpose() * s.normal_in_camera;
      int axis = 0;
      EXPECT_NEAR(n_model.cwiseAbs().maxCoeff(&axis), 1.0, 1e-12);
      // On the face's plane exactly; within the face up to the 1/256 px snapping fringe
      // (1 px is about 0.6 um here).
      EXPECT_NEAR(std::abs(p_model[axis]), half, 1e-9 * half);
      EXPECT_LT(p_model.cwiseAbs().maxCoeff(), half + 0.6e-6 / 256);
      EXPECT_LT((normals(u, v).cast<double>() - s.normal_in_camera).norm(), 1e-6);
    }
  }
  EXPECT_GT(checked, 5000);
}

TEST(RasterTest, IsVisibleAgreesWithRayCastingOnEdgeSamples) {
  const Camera cam = MakePerspective();
  const TriangleMesh box = MakeBox(Eigen::Vector3d(30e-6, 25e-6, 20e-6), 3);
  const TriangleMesh plate = MakeBox(Eigen::Vector3d(12e-6, 40e-6, 3e-6));
  const std::vector<RenderBody> bodies = {
      {&box, Pose(Eigen::Vector3d(0.4, -0.5, 0.2), Eigen::Vector3d(0, 0, 0.42e-3)), 0},
      {&plate, Pose(Eigen::Vector3d(0.1, 0.2, 0.0), Eigen::Vector3d(-5e-6, 2e-6, 0.38e-3)), 1}};
  RenderBuffers buffers;
  Rasterize(cam, bodies, {}, &buffers);
  RayCaster caster;
  caster.SetBodies(bodies);
  const double tolerance = 0.3e-6;
  int agree = 0, total = 0, visible = 0, hidden = 0, not_at_outline = 0;
  for (const RenderBody& body : bodies) {
    const std::vector<MeshEdge> edges = ClassifyEdges(*body.mesh);
    for (const MeshEdge& e : edges) {
      if (e.edge_class == EdgeClass::kInvisible) continue;
      const Eigen::Vector3d a = body.camera_from_model * body.mesh->vertices[e.v0];
      const Eigen::Vector3d b = body.camera_from_model * body.mesh->vertices[e.v1];
      for (int k = 1; k < 20; ++k) {
        const Eigen::Vector3d p = a + (b - a) * (k / 20.0);
        const bool z_buffer = IsVisible(cam, buffers, p, tolerance);
        const bool exact = IsVisibleRayCast(cam, caster, p, tolerance);
        agree += z_buffer == exact;
        if (z_buffer != exact) {
          // Only where an outline passes within a pixel of the sample.
          const Eigen::Vector2d q = Project(cam, p);
          const int u = static_cast<int>(std::lround(q.x()));
          const int v = static_cast<int>(std::lround(q.y()));
          bool at_outline = false;
          for (int dv = -1; dv <= 1; ++dv) {
            for (int du = -1; du <= 1; ++du) {
              at_outline |= buffers.body_id(u + du, v + dv) != buffers.body_id(u, v);
            }
          }
          not_at_outline += !at_outline;
        }
        visible += exact;
        hidden += !exact;
        ++total;
      }
    }
  }
  EXPECT_GT(visible, 200);
  EXPECT_GT(hidden, 200);
  EXPECT_EQ(not_at_outline, 0);
  // Measured 871 of 912 (95.5%); this scene is mostly outline (a thin plate seen obliquely).
  EXPECT_GT(static_cast<double>(agree) / total, 0.95) << agree << " of " << total;
  // Points off the image or behind the camera.
  EXPECT_FALSE(IsVisible(cam, buffers, Eigen::Vector3d(1.0, 0, 0.42e-3), tolerance));
  EXPECT_FALSE(IsVisible(cam, buffers, Eigen::Vector3d(0, 0, -1e-3), tolerance));
}

// Reference: squared distance to the nearest seed by brute force.
ImageF32 BruteForceOutline(const RenderBuffers& b, double max_d, double depth_jump) {
  const int w = b.width(), h = b.height();
  std::vector<Eigen::Vector2i> seeds;
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const int du[4] = {1, -1, 0, 0}, dv[4] = {0, 0, 1, -1};
      for (int k = 0; k < 4; ++k) {
        const int un = u + du[k], vn = v + dv[k];
        if (!b.body_id.Contains(un, vn)) continue;
        const bool diff = b.body_id(u, v) != b.body_id(un, vn) ||
                          (depth_jump > 0 && b.body_id(u, v) >= 0 &&
                           std::abs(b.depth(u, v) - b.depth(un, vn)) > depth_jump);
        if (diff) {
          seeds.emplace_back(u, v);
          break;
        }
      }
    }
  }
  ImageF32 out(w, h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      double best = max_d * max_d;
      for (const Eigen::Vector2i& s : seeds) {
        best = std::min(best, double(s.x() - u) * (s.x() - u) + double(s.y() - v) * (s.y() - v));
      }
      out(u, v) = static_cast<float>(std::sqrt(best));
    }
  }
  return out;
}

TEST(RasterTest, OutlineDistanceIsExactEuclidean) {
  const ParallelCamera cam{1.0e6, 0.0, 47.3, 39.6, 96, 80};
  const TriangleMesh box = MakeBox(Eigen::Vector3d(20e-6, 14e-6, 5e-6));
  const std::vector<RenderBody> bodies = {
      {&box, Pose(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d(-8e-6, -3e-6, 1e-3)), 0},
      {&box, Pose(Eigen::Vector3d(0, 0, -0.3), Eigen::Vector3d(12e-6, 10e-6, 1.1e-3)), 0}};
  RenderBuffers buffers;
  Rasterize(cam, bodies, {}, &buffers);
  for (double jump : {-1.0, 20e-6}) {
    OutlineOptions options;
    options.max_distance_px = 12.0;
    options.depth_jump_m = jump;
    ImageF32 full;
    OutlineDistance(buffers, 0, buffers.height(), options, &full);
    const ImageF32 reference = BruteForceOutline(buffers, options.max_distance_px, jump);
    double worst = 0;
    int zeros = 0;
    for (int v = 0; v < 80; ++v) {
      for (int u = 0; u < 96; ++u) {
        worst = std::max(worst, double(std::abs(full(u, v) - reference(u, v))));
        zeros += full(u, v) == 0.0f;
      }
    }
    EXPECT_LT(worst, 1e-5) << "depth_jump " << jump;
    EXPECT_GT(zeros, 100);
    // A band reads only rows within max_distance_px and gives the same values.
    ImageF32 band(96, 80, -7.0f);
    OutlineDistance(buffers, 30, 47, options, &band);
    for (int v = 0; v < 80; ++v) {
      for (int u = 0; u < 96; ++u) {
        if (v >= 30 && v < 47) {
          ASSERT_EQ(band(u, v), full(u, v)) << u << "," << v;
        } else {
          ASSERT_EQ(band(u, v), -7.0f);
        }
      }
    }
  }
}

// The camera whose pixel (u, v) is the point (u, v) + offset of `camera`.
Camera ShiftedCamera(const Camera& camera, const Eigen::Vector2d& offset) {
  return std::visit(
      [&](auto c) -> Camera {
        c.u0 -= offset.x();
        c.v0 -= offset.y();
        return c;
      },
      camera);
}

TEST_P(RasterCameraTest, SubsamplesAreRasterizeAtTheSamplePositions) {
  const Camera cam = camera();
  const TriangleMesh sphere = MakeLatLongSphere(35e-6, 24, 48);
  const TriangleMesh box = MakeBox(Eigen::Vector3d(20e-6, 14e-6, 9e-6));
  const std::vector<RenderBody> bodies = {
      {&sphere, Pose(Eigen::Vector3d(0.3, 0.1, 0), Eigen::Vector3d(0, 0, distance())), 1},
      {&box, Pose(Eigen::Vector3d(0.2, -0.4, 0.3), Eigen::Vector3d(8e-6, -6e-6, 0.97 * distance())), 2}};
  RenderBuffers centre;
  Rasterize(cam, bodies, {}, &centre);
  SubsampleBuffers sub;
  sub.Reset(centre.width(), centre.height());
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> pick_u(100, 220), pick_v(60, 180);
  for (int i = 0; i < 60; ++i) sub.Select(pick_u(rng), pick_v(rng));
  sub.Select(1, 1);  // background
  EXPECT_EQ(sub.Select(1, 1), sub.size() - 1);  // idempotent
  RasterizeSubsamples(cam, bodies, {}, &sub);
  int hits = 0, mixed = 0;
  for (int slot = 0; slot < sub.size(); ++slot) {
    const Eigen::Vector2i p = sub.pixels[slot];
    std::set<int> seen;
    for (int k = 0; k < kSubsamplesPerPixel; ++k) {
      RenderBuffers at;
      RasterOptions one;
      one.row_begin = p.y();
      one.row_end = p.y() + 1;
      one.col_begin = p.x();
      one.col_end = p.x() + 1;
      Rasterize(ShiftedCamera(cam, SubsampleOffset(p.x(), p.y(), k)), bodies, one, &at);
      const std::size_t i = static_cast<std::size_t>(slot) * kSubsamplesPerPixel + k;
      ASSERT_EQ(sub.body_id[i], at.body_id(p.x(), p.y())) << p.transpose() << " sample " << k;
      ASSERT_EQ(sub.triangle_id[i], at.triangle_id(p.x(), p.y())) << p.transpose() << " sample " << k;
      if (sub.body_id[i] >= 0) {
        ASSERT_NEAR(sub.depth[i], at.depth(p.x(), p.y()), 1e-12 * distance());
        ++hits;
      } else {
        ASSERT_TRUE(std::isinf(sub.depth[i]));
      }
      seen.insert(sub.body_id[i] * 100000 + sub.triangle_id[i]);
    }
    mixed += seen.size() > 1;
  }
  EXPECT_GT(hits, 300);
  EXPECT_GT(mixed, 5);  // some pixels straddle triangle edges or outlines
  // Reset deselects (in O(selected)); a second pass over the same pixels is identical.
  sub.Reset(centre.width(), centre.height());
  EXPECT_EQ(sub.size(), 0);
  EXPECT_EQ(sub.slot(1, 1), -1);
}

TEST(RasterTest, SubsamplePatternIsStratifiedInEveryPixel) {
  for (const auto& [u, v] : {std::pair{0, 0}, std::pair{7, 3}, std::pair{511, 200}, std::pair{33, 34}}) {
    std::set<int> columns, rows, cells;
    for (int k = 0; k < kSubsamplesPerPixel; ++k) {
      const Eigen::Vector2d o = SubsampleOffset(u, v, k);
      ASSERT_GE(o.minCoeff(), -0.5);
      ASSERT_LT(o.maxCoeff(), 0.5);
      EXPECT_EQ(std::fmod(o.x() * 256, 1.0), 0.0);
      columns.insert(static_cast<int>(std::floor((o.x() + 0.5) * 16)));
      rows.insert(static_cast<int>(std::floor((o.y() + 0.5) * 16)));
      cells.insert(static_cast<int>(std::floor((o.x() + 0.5) * 4)) +
                   4 * static_cast<int>(std::floor((o.y() + 0.5) * 4)));
    }
    EXPECT_EQ(columns.size(), 16u) << u << "," << v;
    EXPECT_EQ(rows.size(), 16u) << u << "," << v;
    EXPECT_EQ(cells.size(), 16u) << u << "," << v;
  }
  EXPECT_NE(SubsampleOffset(0, 0, 0), SubsampleOffset(1, 0, 0));  // shifts differ per pixel
}

// Fraction of the square of pixel (u, v) left of the line through a and b (v down).
double SquareFractionLeftOf(int u, int v, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  constexpr int kFine = 200;
  int n = 0;
  for (int i = 0; i < kFine; ++i) {
    for (int j = 0; j < kFine; ++j) {
      const Eigen::Vector2d q(u - 0.5 + (i + 0.5) / kFine, v - 0.5 + (j + 0.5) / kFine);
      n += (b - a).x() * (q - a).y() - (b - a).y() * (q - a).x() > 0;
    }
  }
  return static_cast<double>(n) / (kFine * kFine);
}

TEST(RasterTest, SubsampleCoverageOfAnOutlineIsItsAreaAndAlongAnEdgeTheErrorAveragesOut) {
  // A large parallel-projected quad whose left side is the edge, once slanted, once exactly
  // along a column (the case a regular grid quantises most).
  const ParallelCamera cam{1.0e6, 0.0, 0.0, 0.0, 96, 64};
  for (const double slope : {0.0, 0.23}) {
    for (const double x0 : {40.13, 40.5, 40.87}) {
      // Image coordinates (px) are model metres times 1e6.
      const Eigen::Vector2d a(x0, -10), b(x0 + slope * 90, 80);
      const TriangleMesh quad = MakeQuad(Eigen::Vector3d(a.x(), a.y(), 0) * 1e-6,
                                         Eigen::Vector3d(b.x(), b.y(), 0) * 1e-6,
                                         Eigen::Vector3d(200, 80, 0) * 1e-6,
                                         Eigen::Vector3d(200, -10, 0) * 1e-6);
      const std::vector<RenderBody> bodies = {{&quad, SE3(SO3(), Eigen::Vector3d(0, 0, 1e-3)), 0}};
      SubsampleBuffers sub;
      sub.Reset(cam.width, cam.height);
      for (int v = 0; v < cam.height; ++v) {
        const int u = static_cast<int>(std::lround(x0 + slope * (v + 10)));
        for (int du = -1; du <= 1; ++du) sub.Select(u + du, v);
      }
      RasterizeSubsamples(cam, bodies, {}, &sub);
      double sum_error = 0, max_error = 0;
      for (int slot = 0; slot < sub.size(); ++slot) {
        const Eigen::Vector2i p = sub.pixels[slot];
        int covered = 0;
        for (int k = 0; k < kSubsamplesPerPixel; ++k) {
          covered += sub.body_id[static_cast<std::size_t>(slot) * kSubsamplesPerPixel + k] == 0;
        }
        // Inside is to the right of a -> b here (v down, quad to the right of its left side).
        const double exact = 1.0 - SquareFractionLeftOf(p.x(), p.y(), a, b);
        const double error = covered / 16.0 - exact;
        sum_error += error;
        max_error = std::max(max_error, std::abs(error));
      }
      // One pixel: within two samples (a half-plane's discrepancy for 16 points); the mean
      // over 64 rows: unbiased to a tenth of a sample.
      EXPECT_LT(max_error, 0.125) << "slope " << slope << " x0 " << x0;
      EXPECT_LT(std::abs(sum_error / cam.height), 0.006) << "slope " << slope << " x0 " << x0;
    }
  }
}

TEST(RasterTest, ThinTrianglesSelectThePixelsTheyOverlap) {
  const ParallelCamera cam{1.0e6, 0.0, 0.0, 0.0, 64, 48};
  // A sliver 0.3 px wide and 30 px long, slanted, and a wide triangle.
  const Eigen::Vector2d a(10.2, 5.1), b(30.7, 27.4);
  const Eigen::Vector2d n = Eigen::Vector2d(-(b - a).y(), (b - a).x()).normalized();
  const Eigen::Vector2d c = 0.5 * (a + b) + 0.3 * n;  // width 2 area / |ab| = 0.3 px
  TriangleMesh sliver;
  sliver.vertices = {Eigen::Vector3d(a.x(), a.y(), 0) * 1e-6, Eigen::Vector3d(b.x(), b.y(), 0) * 1e-6,
                     Eigen::Vector3d(c.x(), c.y(), 0) * 1e-6};
  sliver.triangles = {Eigen::Vector3i(0, 1, 2)};
  TriangleMesh wide = MakeQuad(Eigen::Vector3d(40, 5, 0) * 1e-6, Eigen::Vector3d(60, 5, 0) * 1e-6,
                               Eigen::Vector3d(60, 40, 0) * 1e-6, Eigen::Vector3d(40, 40, 0) * 1e-6);
  const SE3 pose(SO3(), Eigen::Vector3d(0, 0, 1e-3));
  SubsampleBuffers sub;
  sub.Reset(cam.width, cam.height);
  SelectThinTrianglePixels(cam, {{&sliver, pose, 0}, {&wide, pose, 1}}, {}, 1.0, &sub);
  // Every pixel whose square the sliver overlaps (fine grid) is selected; the wide quad
  // selects nothing; the conservative test adds at most a one-pixel fringe.
  int overlapped = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      bool overlaps = false;
      for (int i = 0; i < 40 && !overlaps; ++i) {
        for (int j = 0; j < 40 && !overlaps; ++j) {
          const Eigen::Vector2d q(u - 0.5 + (i + 0.5) / 40, v - 0.5 + (j + 0.5) / 40);
          auto side = [&](const Eigen::Vector2d& p0, const Eigen::Vector2d& p1) {
            return (p1 - p0).x() * (q - p0).y() - (p1 - p0).y() * (q - p0).x();
          };
          const double s0 = side(a, b), s1 = side(b, c), s2 = side(c, a);
          overlaps = (s0 >= 0 && s1 >= 0 && s2 >= 0) || (s0 <= 0 && s1 <= 0 && s2 <= 0);
        }
      }
      overlapped += overlaps;
      if (overlaps) {
        EXPECT_GE(sub.slot(u, v), 0) << u << "," << v;
      }
      if (u >= 38) {
        EXPECT_EQ(sub.slot(u, v), -1) << u << "," << v;
      }
    }
  }
  EXPECT_GT(overlapped, 25);
  EXPECT_LE(sub.size(), 2 * overlapped);
}

TEST(RasterTest, BadInputThrows) {
  const Camera cam = MakePerspective();
  RenderBuffers buffers;
  const TriangleMesh box = MakeBox(Eigen::Vector3d::Constant(1e-6));
  RasterOptions rows;
  rows.row_end = 10000;
  EXPECT_THROW(Rasterize(cam, {{&box, SE3(), 0}}, rows, &buffers), InvalidArgument);
  RasterOptions near;
  near.near_plane_m = 0.0;
  EXPECT_FALSE(near.Check());
  EXPECT_THROW(Rasterize(cam, {{&box, SE3(), 0}}, near, &buffers), InvalidArgument);
  EXPECT_THROW(Rasterize(cam, {{nullptr, SE3(), 0}}, {}, &buffers), InvalidArgument);
  TriangleMesh broken = box;
  broken.triangles[3] = Eigen::Vector3i(0, 1, 99);
  EXPECT_THROW(Rasterize(cam, {{&broken, SE3(), 0}}, {}, &buffers), InvalidArgument);
  EXPECT_THROW(Rasterize(PerspectiveCamera{}, {}, {}, &buffers), InvalidArgument);
}

TEST(RasterTest, ResizeKeepsBuffersWhenTheSizeIsUnchanged) {
  RenderBuffers buffers;
  buffers.Resize(64, 32);
  const double* depth = buffers.depth.data();
  buffers.depth(3, 4) = 1.0;
  buffers.Resize(64, 32);
  EXPECT_EQ(buffers.depth.data(), depth);
  EXPECT_EQ(buffers.depth(3, 4), 1.0);
  buffers.Clear(4, 5);
  EXPECT_TRUE(std::isinf(buffers.depth(3, 4)));
  EXPECT_EQ(buffers.body_id(3, 4), -1);
}

}  // namespace
}  // namespace semvis
