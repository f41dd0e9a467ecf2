#include "cao_model.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <algorithm>

#include "semvis/mesh/generators.h"

namespace semvis::visp_bench {
namespace {

// ViSP's normal from the first three points, (p1 - p0) x (p2 - p1), normalised.
Eigen::Vector3d VispNormal(const CaoModel& cao, const std::vector<int>& face) {
  const Eigen::Vector3d& p0 = cao.points[face[0]];
  const Eigen::Vector3d& p1 = cao.points[face[1]];
  const Eigen::Vector3d& p2 = cao.points[face[2]];
  return (p1 - p0).cross(p2 - p1).normalized();
}

Eigen::Vector3d FaceCentroid(const CaoModel& cao, const std::vector<int>& face) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i : face) c += cao.points[i];
  return c / static_cast<double>(face.size());
}

// An L-shaped (concave) prism: two caps with 6 corners each and 6 side quads; every face's
// ViSP normal is the outward one, even where the first corner is the reflex one.
TEST(CaoModel, ConcavePrismGivesPolygonFacesWithOutwardViSPNormals) {
  const std::vector<Eigen::Vector2d> l = {{0, 0}, {2, 0}, {2, 1}, {1, 1}, {1, 2}, {0, 2}};
  for (int start = 0; start < 6; ++start) {
    std::vector<Eigen::Vector2d> poly(l);
    std::rotate(poly.begin(), poly.begin() + start, poly.end());
    const CaoModel cao = MeshToCao(MakePrism(poly, 0.5));
    ASSERT_EQ(cao.faces.size(), 8u) << "start " << start;
    int caps = 0;
    for (const std::vector<int>& f : cao.faces) {
      const Eigen::Vector3d n = VispNormal(cao, f);
      const Eigen::Vector3d c = FaceCentroid(cao, f);
      if (f.size() == 6) {
        ++caps;
        EXPECT_NEAR(std::abs(n.z()), 1.0, 1e-12);
        EXPECT_GT(n.z() * c.z(), 0) << "cap normal points inward, start " << start;
      } else {
        ASSERT_EQ(f.size(), 4u);
        EXPECT_NEAR(n.z(), 0.0, 1e-12);
        // Side faces lie on the L's outline; outward means away from the L's interior, which
        // the point half a unit inside along -n must be in.
        const Eigen::Vector2d inside = (c - 0.25 * n).head<2>();
        const Eigen::Vector2d outside = (c + 0.25 * n).head<2>();
        auto in_l = [](const Eigen::Vector2d& p) {
          return p.x() > 0 && p.y() > 0 && p.x() < 2 && p.y() < 2 && !(p.x() > 1 && p.y() > 1);
        };
        EXPECT_TRUE(in_l(inside)) << "start " << start;
        EXPECT_FALSE(in_l(outside)) << "start " << start;
      }
    }
    EXPECT_EQ(caps, 2);
  }
}

TEST(CaoModel, TextHasViSPSections) {
  const CaoModel cao = MeshToCao(MakePrism({{0, 0}, {1, 0}, {1, 1}, {0, 1}}, 1.0));
  EXPECT_EQ(cao.faces.size(), 6u);
  const std::string text = CaoText(cao);
  EXPECT_EQ(text.rfind("V1\n# 3D points\n8\n", 0), 0u);
  EXPECT_NE(text.find("# Faces from 3D points\n6\n4 "), std::string::npos);
  EXPECT_NE(text.find("# 3D cylinders\n0\n# 3D circles\n0\n"), std::string::npos);
}

}  // namespace
}  // namespace semvis::visp_bench
