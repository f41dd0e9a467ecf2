#include "semvis/mesh/mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "semvis/core/check.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

// Unit cube [0,1]^3, 12 triangles wound outward.
TriangleMesh UnitCube() {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) m.vertices.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m.triangles.emplace_back(q[0], q[1], q[2]);
    m.triangles.emplace_back(q[0], q[2], q[3]);
  }
  return m;
}

std::vector<Eigen::Vector2d> RegularPolygon(int n, double radius) {
  std::vector<Eigen::Vector2d> p;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * std::numbers::pi * i / n;
    p.emplace_back(radius * std::cos(a), radius * std::sin(a));
  }
  return p;
}

TEST(Mesh, CubeHasTwelveSharpAndSixInvisibleEdges) {
  const TriangleMesh cube = UnitCube();
  EXPECT_TRUE(IsWatertight(cube));
  EXPECT_NEAR(SignedVolume(cube), 1.0, 1e-12);
  EXPECT_NEAR(SurfaceArea(cube), 6.0, 1e-12);
  const std::vector<MeshEdge> edges = ClassifyEdges(cube);
  ASSERT_EQ(edges.size(), 18u);
  const EdgeClassCounts c = CountEdgeClasses(edges);
  EXPECT_EQ(c.sharp, 12);
  EXPECT_EQ(c.invisible, 6);
  EXPECT_EQ(c.silhouette, 0);
  EXPECT_EQ(c.boundary, 0);
  for (const MeshEdge& e : edges) {
    EXPECT_LT(e.v0, e.v1);
    EXPECT_GE(e.t1, 0);
    EXPECT_NEAR(e.angle_rad, e.edge_class == EdgeClass::kSharp ? std::numbers::pi / 2 : 0, 1e-12);
  }
}

TEST(Mesh, TessellatedCylinderHasSilhouetteSidesAndSharpRims) {
  const int n = 64;
  const TriangleMesh cylinder = MakePrism(RegularPolygon(n, 1e-3), 2e-3);
  ASSERT_EQ(cylinder.vertices.size(), 2u * n);
  ASSERT_EQ(cylinder.triangles.size(), 2u * (n - 2) + 2u * n);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(cylinder));
  EXPECT_EQ(c.silhouette, n);              // vertical side edges, 5.625 deg folds
  EXPECT_EQ(c.sharp, 2 * n);               // the rims of both caps, 90 deg
  EXPECT_EQ(c.invisible, n + 2 * (n - 3));  // side diagonals and cap diagonals
  EXPECT_EQ(c.boundary, 0);
  EXPECT_EQ(c.total(), 3 * static_cast<int>(cylinder.triangles.size()) / 2);

  EdgeClassOptions tight;
  tight.sharp_angle_rad = 3.0 * std::numbers::pi / 180;
  const EdgeClassCounts t = CountEdgeClasses(ClassifyEdges(cylinder, tight));
  EXPECT_EQ(t.sharp, 3 * n);
  EXPECT_EQ(t.silhouette, 0);
}

TEST(Mesh, NormalsBoundingBoxTransformMerge) {
  TriangleMesh cube = UnitCube();
  EXPECT_TRUE(TriangleNormal(cube, 0).isApprox(Eigen::Vector3d(0, 0, -1), 1e-12));
  EXPECT_NEAR(TriangleArea(cube, 0), 0.5, 1e-15);
  const BoundingBox box = ComputeBoundingBox(cube);
  EXPECT_TRUE(box.min.isZero());
  EXPECT_TRUE(box.max.isApprox(Eigen::Vector3d::Ones()));

  const SE3 moved(SO3::Exp(Eigen::Vector3d(0.3, -0.2, 0.9)), Eigen::Vector3d(1, 2, 3));
  TriangleMesh copy = cube;
  Transform(moved, &copy);
  EXPECT_NEAR(SignedVolume(copy), 1.0, 1e-12);
  EXPECT_TRUE(copy.vertices[7].isApprox(moved * cube.vertices[7], 1e-12));

  const TriangleMesh both = Merge({cube, copy});
  EXPECT_EQ(both.vertices.size(), 16u);
  EXPECT_EQ(both.triangles.size(), 24u);
  EXPECT_EQ(both.triangles[12], cube.triangles[0] + Eigen::Vector3i::Constant(8));
  EXPECT_NEAR(SignedVolume(both), 2.0, 1e-12);
  EXPECT_TRUE(IsWatertight(both));

  EXPECT_THROW(ComputeBoundingBox(TriangleMesh{}), InvalidArgument);
  TriangleMesh bad = cube;
  bad.triangles[0][1] = 99;
  EXPECT_THROW(ClassifyEdges(bad), InvalidArgument);
}

// Triangle soup of the cube (36 vertices), optionally jittered.
TriangleMesh Soup(const TriangleMesh& mesh, double jitter) {
  TriangleMesh soup;
  int k = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    for (int i = 0; i < 3; ++i, ++k) {
      soup.vertices.push_back(mesh.vertices[t[i]] + jitter * Eigen::Vector3d(std::sin(k), std::cos(3 * k), std::sin(7 * k)));
    }
    soup.triangles.emplace_back(k - 3, k - 2, k - 1);
  }
  return soup;
}

TEST(Mesh, WeldVerticesExactAndWithTolerance) {
  TriangleMesh exact = Soup(UnitCube(), 0);
  EXPECT_FALSE(IsWatertight(exact));
  EXPECT_EQ(WeldVertices(0, &exact), 36 - 8);
  EXPECT_EQ(exact.vertices.size(), 8u);
  EXPECT_TRUE(IsWatertight(exact));

  TriangleMesh jittered = Soup(UnitCube(), 1e-9);
  TriangleMesh not_welded = jittered;
  EXPECT_EQ(WeldVertices(0, &not_welded), 0);
  EXPECT_EQ(WeldVertices(1e-6, &jittered), 28);
  EXPECT_TRUE(IsWatertight(jittered));
  EXPECT_EQ(CountEdgeClasses(ClassifyEdges(jittered)).sharp, 12);

  // -0 and +0 are the same position.
  TriangleMesh zeros;
  zeros.vertices = {{0, 0, 0}, {-0.0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  zeros.triangles = {{0, 2, 3}, {1, 3, 2}};
  EXPECT_EQ(WeldVertices(0, &zeros), 1);
  EXPECT_THROW(WeldVertices(-1, &zeros), InvalidArgument);
}

TEST(Mesh, NeighboursAreSymmetric) {
  const TriangleMesh cube = UnitCube();
  const auto nb = TriangleNeighbours(cube);
  for (int t = 0; t < 12; ++t) {
    for (int e = 0; e < 3; ++e) {
      const int o = nb[t][e];
      ASSERT_GE(o, 0);
      EXPECT_NE(o, t);
      EXPECT_TRUE(nb[o][0] == t || nb[o][1] == t || nb[o][2] == t);
    }
  }
  EXPECT_EQ(nb[0][2], 1);  // the diagonal 0-3 of the first quad
}

TEST(Mesh, BoundaryNonManifoldAndBadWinding) {
  TriangleMesh single;
  single.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  single.triangles = {{0, 1, 2}};
  EXPECT_EQ(CountEdgeClasses(ClassifyEdges(single)).boundary, 3);
  EXPECT_FALSE(IsWatertight(single));

  // Three fins on one edge: non-manifold, classified sharp.
  TriangleMesh fins;
  fins.vertices = {{0, 0, 0}, {0, 0, 1}, {1, 0, 0.5}, {-1, 0.1, 0.5}, {0, 1, 0.5}};
  fins.triangles = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  const std::vector<MeshEdge> edges = ClassifyEdges(fins);
  const EdgeClassCounts c = CountEdgeClasses(edges);
  EXPECT_EQ(c.non_manifold, 1);
  EXPECT_EQ(edges[0].num_triangles, 3);
  EXPECT_EQ(edges[0].edge_class, EdgeClass::kSharp);
  EXPECT_EQ(c.boundary, 6);

  TriangleMesh flipped = UnitCube();
  std::swap(flipped.triangles[3][1], flipped.triangles[3][2]);
  EXPECT_FALSE(IsWatertight(flipped));
  const EdgeClassCounts f = CountEdgeClasses(ClassifyEdges(flipped));
  EXPECT_EQ(f.sharp, 12);
  EXPECT_EQ(f.invisible, 6);
}

TEST(Mesh, EdgeClassOptionsAreChecked) {
  EXPECT_TRUE(EdgeClassOptions{}.Check());
  EdgeClassOptions bad;
  bad.coplanar_angle_rad = 1.0;
  bad.sharp_angle_rad = 0.5;
  EXPECT_FALSE(bad.Check());
  EXPECT_THROW(ClassifyEdges(UnitCube(), bad), InvalidArgument);
  EXPECT_STREQ(EdgeClassName(EdgeClass::kSilhouette), "silhouette");
  EXPECT_STREQ(EdgeClassName(EdgeClass::kInvisible), "invisible");
}

}  // namespace
}  // namespace semvis
