#include "semvis/mesh/model_from_mask.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"

namespace semvis {
namespace {

// L: a bar u 10..59, v 10..29 and a leg u 10..29, v 30..69 (inclusive pixel indices);
// its true outline runs along pixel edges, half a pixel outside those centres.
ImageU8 LMask() {
  ImageU8 mask(100, 80, 0);
  for (int v = 0; v < 80; ++v) {
    for (int u = 0; u < 100; ++u) {
      if ((u >= 10 && u <= 59 && v >= 10 && v <= 29) || (u >= 10 && u <= 29 && v >= 30 && v <= 69)) {
        mask(u, v) = 255;
      }
    }
  }
  return mask;
}

const std::vector<Eigen::Vector2d> kCorners = {{9.5, 9.5},   {59.5, 9.5},  {59.5, 29.5},
                                               {29.5, 29.5}, {29.5, 69.5}, {9.5, 69.5}};

ModelFromMaskOptions Options() {
  ModelFromMaskOptions o;
  o.pixel_size_m = 1e-6;
  o.thickness_m = 5e-6;
  o.tolerance_px = 1.0;
  return o;
}

TEST(ModelFromMask, LShapeRecoversItsCorners) {
  const ModelFromMaskResult r = ModelFromMask(LMask(), Options());
  ASSERT_EQ(r.polygon_px.size(), 6u);
  EXPECT_EQ(r.components, 1);
  EXPECT_GT(r.contour_points, 100);
  for (const Eigen::Vector2d& corner : kCorners) {
    double nearest = 1e9;
    for (const Eigen::Vector2d& p : r.polygon_px) nearest = std::min(nearest, (p - corner).norm());
    EXPECT_LT(nearest, 1e-9) << corner.transpose();  // exact: traced along pixel edges
  }
  EXPECT_NEAR(r.area_px, 50 * 20 + 20 * 40, 1e-9);
  EXPECT_TRUE(IsWatertight(r.mesh));
  EXPECT_NEAR(SignedVolume(r.mesh), r.area_px * 1e-12 * 5e-6, 1e-20);
  const BoundingBox box = ComputeBoundingBox(r.mesh);
  EXPECT_NEAR(box.min.x(), 9.5e-6, 1e-15);
  EXPECT_NEAR(box.max.y(), 69.5e-6, 1e-15);
  EXPECT_NEAR(box.max.z(), 2.5e-6, 1e-15);
}

TEST(ModelFromMask, CentroidOriginAndLargestComponent) {
  ImageU8 mask = LMask();
  for (int v = 70; v < 75; ++v)
    for (int u = 80; u < 85; ++u) mask(u, v) = 1;  // a small second blob
  ModelFromMaskOptions o = Options();
  o.centre_on_centroid = true;
  const ModelFromMaskResult r = ModelFromMask(mask, o);
  EXPECT_EQ(r.components, 2);
  ASSERT_EQ(r.polygon_px.size(), 6u);
  // Centroid of the L: (1000 * (34.5, 19.5) + 800 * (19.5, 49.5)) / 1800.
  EXPECT_NEAR(r.origin_px.x(), (1000 * 34.5 + 800 * 19.5) / 1800, 1e-9);
  EXPECT_NEAR(r.origin_px.y(), (1000 * 19.5 + 800 * 49.5) / 1800, 1e-9);
  // The model polygon's own area centroid is the origin.
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  const auto& poly = r.polygon_m;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d& p = poly[i];
    const Eigen::Vector2d& q = poly[(i + 1) % poly.size()];
    c += (p + q) * (p.x() * q.y() - p.y() * q.x());
  }
  EXPECT_LT(c.norm(), 1e-24);
}

TEST(ModelFromMask, StaircaseSimplifiesToATriangle) {
  // Right triangle with legs of 60 px: pixel (u, v) is object for v >= u.
  ImageU8 mask(80, 80, 0);
  for (int v = 10; v < 70; ++v)
    for (int u = 10; u <= v; ++u) mask(u, v) = 1;
  ModelFromMaskOptions o = Options();
  o.tolerance_px = 1.0;
  const ModelFromMaskResult r = ModelFromMask(mask, o);
  EXPECT_EQ(r.polygon_px.size(), 3u);
  EXPECT_NEAR(r.area_px, 60 * 61 / 2.0, 40);  // the staircase holds 1830 px
  EXPECT_TRUE(IsWatertight(r.mesh));
  o.tolerance_px = 0;  // every step kept: 60 + 59 staircase corners and 3 more
  EXPECT_EQ(ModelFromMask(mask, o).polygon_px.size(), 122u);
  EXPECT_NEAR(ModelFromMask(mask, o).area_px, 1830, 1e-9);
}

TEST(ModelFromMask, PixelsTouchingAtACornerAreRejected) {
  // Two squares that touch only diagonally: their outline meets itself at one corner,
  // which cannot be extruded as a simple polygon.
  ImageU8 mask(40, 40, 0);
  for (int v = 5; v < 15; ++v)
    for (int u = 5; u < 15; ++u) mask(u, v) = mask(u + 10, v + 10) = 1;
  EXPECT_THROW(ModelFromMask(mask, Options()), InvalidArgument);
}

TEST(ModelFromMask, FileAndBadInput) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_mask_test";
  CreateDirectories(dir);
  WriteImage(dir / "l.png", LMask());
  const ModelFromMaskResult r = ModelFromMaskFile(dir / "l.png", Options());
  EXPECT_EQ(r.polygon_px.size(), 6u);
  WriteImage(dir / "empty.png", ImageU8(20, 20, 0));
  try {
    ModelFromMaskFile(dir / "empty.png", Options());
    ADD_FAILURE() << "no exception";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("empty.png: the mask has no object"), std::string::npos);
  }
  std::filesystem::remove_all(dir);
  ModelFromMaskOptions bad = Options();
  bad.pixel_size_m = 0;
  EXPECT_FALSE(bad.Check());
  EXPECT_THROW(ModelFromMask(LMask(), bad), InvalidArgument);
}

}  // namespace
}  // namespace semvis
