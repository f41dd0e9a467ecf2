#include "semvis/mesh/generators.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kPi = std::numbers::pi;

void ExpectClosedOutward(const TriangleMesh& mesh) {
  EXPECT_TRUE(IsWatertight(mesh));
  EXPECT_GT(SignedVolume(mesh), 0);
  EXPECT_EQ(CountEdgeClasses(ClassifyEdges(mesh)).boundary, 0);
}

void ExpectBox(const TriangleMesh& mesh, const Eigen::Vector3d& min, const Eigen::Vector3d& max,
               double tol) {
  const BoundingBox box = ComputeBoundingBox(mesh);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(box.min[k], min[k], tol) << "axis " << k;
    EXPECT_NEAR(box.max[k], max[k], tol) << "axis " << k;
  }
}

TEST(Generators, ConcavePrismInEitherOrientation) {
  // An L of area 3 (unit squares), concave at (1, 1); a collinear point on the bottom edge.
  std::vector<Eigen::Vector2d> l = {{0, 0}, {1, 0}, {2, 0}, {2, 1}, {1, 1}, {1, 2}, {0, 2}};
  for (int pass = 0; pass < 2; ++pass) {
    const TriangleMesh prism = MakePrism(l, 0.5);
    ExpectClosedOutward(prism);
    EXPECT_EQ(prism.vertices.size(), 12u);  // the collinear point is dropped
    EXPECT_EQ(prism.triangles.size(), 2u * 4 + 2u * 6);
    EXPECT_NEAR(SignedVolume(prism), 1.5, 1e-12);
    ExpectBox(prism, {0, 0, -0.25}, {2, 2, 0.25}, 1e-15);
    const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(prism));
    EXPECT_EQ(c.sharp, 18);      // 6 vertical edges and 2 x 6 rim edges
    EXPECT_EQ(c.invisible, 12);  // 6 wall diagonals and 2 x 3 cap diagonals
    EXPECT_EQ(c.silhouette, 0);
    std::reverse(l.begin(), l.end());
  }
  double area2 = 0;
  for (const Eigen::Vector3i& t : TriangulatePolygon(l)) {
    area2 += (l[t[1]] - l[t[0]]).x() * (l[t[2]] - l[t[0]]).y() -
             (l[t[1]] - l[t[0]]).y() * (l[t[2]] - l[t[0]]).x();
  }
  EXPECT_NEAR(area2, 6.0, 1e-12);  // all counter-clockwise, covering the L once
  EXPECT_NEAR(SignedArea2(l), 6.0, 1e-12);  // reversed twice: counter-clockwise again
}

TEST(Generators, PrismRejectsBadPolygons) {
  EXPECT_THROW(MakePrism({{0, 0}, {1, 1}, {1, 0}, {0, 1}}, 1.0), InvalidArgument);  // bow tie
  EXPECT_THROW(MakePrism({{0, 0}, {1, 0}, {2, 0}}, 1.0), InvalidArgument);          // a line
  EXPECT_THROW(MakePrism({{0, 0}, {1, 0}, {0, 1}}, 0.0), InvalidArgument);
  EXPECT_THROW(MakePrism({{0, 0}, {1, 0}, {0, NAN}}, 1.0), InvalidArgument);
}

TEST(Generators, GripperArms) {
  const GripperOptions o;
  const GripperModel g = MakeGripper(o);
  ExpectClosedOutward(g.left_arm);
  ExpectClosedOutward(g.right_arm);
  const double outer = o.gap_m / 2 + o.flare_m + o.base_width_m;  // 320 um
  ExpectBox(g.left_arm, {-outer, 0, -25e-6}, {-20e-6, 1e-3, 25e-6}, 1e-15);
  ExpectBox(g.right_arm, {20e-6, 0, -25e-6}, {outer, 1e-3, 25e-6}, 1e-15);
  EXPECT_NEAR(SignedVolume(g.left_arm), SignedVolume(g.right_arm), 1e-24);
  // Outline (-70,0) (-20,0) (-20,150) (-120,1000) (-320,1000) um: shoelace area 132500 um^2.
  const double area = 132500e-12;
  EXPECT_NEAR(SignedVolume(g.left_arm), area * 50e-6, 1e-20);
  GripperOptions bad;
  bad.gap_m = 0;
  EXPECT_FALSE(bad.Check());
  EXPECT_THROW(MakeGripper(bad), InvalidArgument);
}

TEST(Generators, Cantilever) {
  const CantileverOptions o;
  const TriangleMesh m = MakeCantilever(o);
  ExpectClosedOutward(m);
  ExpectBox(m, {-100e-6, -60e-6, -15e-6}, {225e-6, 60e-6, 45e-6}, 1e-15);
  const double chip = 100e-6 * 120e-6 * 50e-6, beam = 225e-6 * 30e-6 * 3e-6,
               tip = 10e-6 * 10e-6 * 15e-6 / 3;
  EXPECT_NEAR(SignedVolume(m), chip + beam + tip, 1e-9 * chip);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(m));
  EXPECT_EQ(c.silhouette, 0);
  EXPECT_EQ(c.sharp, 12 + 12 + 8);  // chip box, beam box, pyramid
}

TEST(Generators, Probe) {
  const ProbeOptions o;
  const TriangleMesh m = MakeProbe(o);
  ExpectClosedOutward(m);
  ExpectBox(m, {0, -62.5e-6, -62.5e-6}, {1e-3, 62.5e-6, 62.5e-6}, 1e-12);
  // Inscribed 32-gon: area factor sin(2 pi / 32) * 32 / (2 pi).
  const double k = std::sin(2 * kPi / 32) * 32 / (2 * kPi);
  const double r = 62.5e-6;
  const double cone_and_shank = kPi * r * r * (700e-6 + 300e-6 / 3);
  EXPECT_NEAR(SignedVolume(m) / (k * cone_and_shank), 1.0, 0.01);
  // The apex is round: nearest vertices behind it lie on the 0.5 um cap.
  double cap_radius = 0;
  for (const Eigen::Vector3d& v : m.vertices) {
    if (v.x() < 0.5e-6) cap_radius = std::max(cap_radius, (v - Eigen::Vector3d(0.5e-6, 0, 0)).norm());
  }
  EXPECT_NEAR(cap_radius, 0.5e-6, 1e-12);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(m));
  EXPECT_EQ(c.sharp, 32);  // only the rim of the back disc
}

TEST(Generators, Sphere) {
  const TriangleMesh m = MakeSphere();
  EXPECT_EQ(m.triangles.size(), 1280u);
  EXPECT_EQ(m.vertices.size(), 642u);
  ExpectClosedOutward(m);
  for (const Eigen::Vector3d& v : m.vertices) EXPECT_NEAR(v.norm(), 15e-6, 1e-18);
  ExpectBox(m, Eigen::Vector3d::Constant(-15e-6), Eigen::Vector3d::Constant(15e-6), 0.2e-6);
  EXPECT_NEAR(SignedVolume(m) / (4.0 / 3 * kPi * std::pow(15e-6, 3)), 1.0, 0.02);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(m));
  EXPECT_EQ(c.silhouette, 1920);
}

TEST(Generators, PollenHasAReticulateReliefAndIsSeeded) {
  const PollenOptions o;
  const TriangleMesh m = MakePollen(o);
  EXPECT_EQ(m.triangles.size(), 50000u);
  ExpectClosedOutward(m);
  double r_min = 1, r_max = 0;
  int on_ridge = 0;
  for (const Eigen::Vector3d& v : m.vertices) {
    r_min = std::min(r_min, v.norm());
    r_max = std::max(r_max, v.norm());
    on_ridge += v.norm() > 14e-6 + 0.5e-6;
  }
  EXPECT_NEAR(r_max, 15e-6, 0.05e-6);
  EXPECT_NEAR(r_min, 14e-6, 1e-12);
  const double ridge_fraction = double(on_ridge) / m.vertices.size();
  EXPECT_GT(ridge_fraction, 0.05);
  EXPECT_LT(ridge_fraction, 0.5);
  const BoundingBox box = ComputeBoundingBox(m);
  for (int k = 0; k < 3; ++k) {
    EXPECT_LE(box.size()[k], 30e-6 + 1e-12);
    EXPECT_GE(box.size()[k], 28e-6);
  }
  EXPECT_EQ(MakePollen(o).vertices, m.vertices);
  PollenOptions other = o;
  other.seed = 2;
  EXPECT_NE(MakePollen(other).vertices, m.vertices);
}

TEST(Generators, Specimen) {
  const SpecimenOptions o;
  const TriangleMesh m = MakeSpecimen(o);
  ExpectClosedOutward(m);
  EXPECT_EQ(m.triangles.size(), 2u * 100 * 100 + 3u * 400);
  const BoundingBox box = ComputeBoundingBox(m);
  EXPECT_NEAR(box.min.x(), -100e-6, 1e-15);
  EXPECT_NEAR(box.max.y(), 100e-6, 1e-15);
  EXPECT_NEAR(box.min.z(), -10e-6, 1e-15);
  EXPECT_GT(box.max.z(), 2e-6);
  EXPECT_LT(box.max.z(), 10e-6);
  EXPECT_EQ(MakeSpecimen(o).vertices, m.vertices);
  SpecimenOptions bad;
  bad.spacing_m = 0;
  EXPECT_THROW(MakeSpecimen(bad), InvalidArgument);
}

TEST(Generators, ReliefSteps) {
  ReliefOptions o;  // 100 um plate, 0.5 um grid, pads 0.5 / 1.0 / 1.5 um
  const TriangleMesh m = MakeRelief(o);
  ExpectClosedOutward(m);
  EXPECT_EQ(m.triangles.size(), 2u * 200 * 200 + 3u * 800);
  const std::array<ReliefPad, 3> pads = ReliefPads(o);
  EXPECT_NEAR(pads[0].x0_m, -40e-6, 1e-15);
  EXPECT_NEAR(pads[2].x1_m, 40e-6, 1e-15);
  EXPECT_NEAR(pads[1].height_m, 1.0e-6, 1e-18);
  EXPECT_DOUBLE_EQ(ReliefHeight(o, 0, 0), 1.0e-6);
  EXPECT_DOUBLE_EQ(ReliefHeight(o, 30e-6, 20e-6), 1.5e-6);
  EXPECT_DOUBLE_EQ(ReliefHeight(o, 15e-6, 0), 0.0);          // between pads
  EXPECT_NEAR(ReliefHeight(o, 10.25e-6, 0), 0.5e-6, 1e-18);  // half way down the wall
  EXPECT_DOUBLE_EQ(ReliefHeight(o, 0, 30e-6), 0.0);          // beyond |y| = 25 um
  // Every top vertex lies on the analytic surface.
  for (const Eigen::Vector3d& v : m.vertices) {
    if (v.z() > -o.thickness_m / 2) {
      EXPECT_NEAR(v.z(), ReliefHeight(o, v.x(), v.y()), 1e-15);
    }
  }
}

TEST(Generators, ReliefSphereAndGroove) {
  ReliefOptions o;
  o.kind = ReliefKind::kSphere;
  EXPECT_NEAR(ReliefHeight(o, 0, 0), 10e-6, 1e-15);  // R + c = 20 - 10 um
  EXPECT_NEAR(ReliefHeight(o, 12e-6, 9e-6), -10e-6 + std::sqrt(400e-12 - 225e-12), 1e-15);
  EXPECT_EQ(ReliefHeight(o, 18e-6, 0), 0.0);  // outside the cap's 17.3 um base radius
  const TriangleMesh sphere = MakeRelief(o);
  ExpectClosedOutward(sphere);
  // Volume: the plate plus the cap, pi h^2 (3R - h) / 3; the grid's chords lose a little.
  const double cap = kPi * 100e-12 * (60e-6 - 10e-6) / 3;
  EXPECT_NEAR(SignedVolume(sphere) - 100e-6 * 100e-6 * 20e-6, cap, 0.002 * cap);
  o.kind = ReliefKind::kGroove;
  EXPECT_NEAR(GrooveDepth(o), 10e-6 * std::sqrt(2.0), 1e-9);  // tan 54.7356 deg = sqrt 2
  EXPECT_NEAR(ReliefHeight(o, 5e-6, 0), -5e-6 * std::sqrt(2.0), 1e-9);
  EXPECT_EQ(ReliefHeight(o, 11e-6, 0), 0.0);
  const TriangleMesh groove = MakeRelief(o);
  ExpectClosedOutward(groove);
  // The groove's cross-section is width x depth / 2, over the 100 um length.
  EXPECT_NEAR(100e-6 * 100e-6 * 20e-6 - SignedVolume(groove), 20e-6 * GrooveDepth(o) / 2 * 100e-6, 1e-21);
  ReliefOptions bad;
  bad.kind = ReliefKind::kGroove;
  bad.groove_width_m = 40e-6;  // 28 um deep, the plate is 20 um thick
  EXPECT_THROW(MakeRelief(bad), InvalidArgument);
  bad = ReliefOptions();
  bad.sphere_centre_z_m = -25e-6;
  EXPECT_THROW(MakeRelief(bad), InvalidArgument);
}

}  // namespace
}  // namespace semvis
