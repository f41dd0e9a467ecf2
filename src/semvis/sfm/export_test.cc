#include "semvis/sfm/export.h"

#include <filesystem>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "semvis/core/file.h"

namespace semvis {
namespace {

Reconstruction TwoPointReconstruction() {
  Reconstruction rec;
  rec.ok = true;
  rec.units = "m";
  rec.world_unit_m = 40e-9;
  rec.rms_px = 0.25;
  ReconstructedPoint a;
  a.position = Eigen::Vector3d(1e-6, -2e-6, 3.5e-7);
  a.colour = Rgb8{10, 10, 10};
  a.reprojection_error_px = 0.125;
  a.track_length = 4;
  ReconstructedPoint b = a;
  b.position = Eigen::Vector3d(0, 0, 0);
  b.colour = Rgb8{200, 201, 202};
  b.track_length = 2;
  rec.points = {a, b};
  for (int f = 0; f < 3; ++f) {
    ReconstructedFrame frame;
    frame.image_index = f + 1;
    frame.angle_rad = f * 0.1;
    frame.scale = 2.5e7;
    frame.translation_px = Eigen::Vector2d(f, -f);
    rec.frames.push_back(frame);
  }
  return rec;
}

TEST(Export, PlyHasHeaderAndOneLinePerPoint) {
  const std::string ply = PointsPlyText(TwoPointReconstruction());
  std::istringstream in(ply);
  std::string line;
  std::vector<std::string> lines;
  while (std::getline(in, line)) lines.push_back(line);
  ASSERT_GE(lines.size(), 3u);
  EXPECT_EQ(lines[0], "ply");
  EXPECT_EQ(lines[1], "format ascii 1.0");
  EXPECT_NE(ply.find("element vertex 2\n"), std::string::npos);
  EXPECT_NE(ply.find("property float reprojection_error\nproperty int track_length\nend_header\n"),
            std::string::npos);
  ASSERT_EQ(lines.back(), "0 0 0 200 201 202 0.125 2");
  std::istringstream first(lines[lines.size() - 2]);
  double x, y, z;
  int r, g, b, length;
  float error;
  first >> x >> y >> z >> r >> g >> b >> error >> length;
  EXPECT_DOUBLE_EQ(x, 1e-6);
  EXPECT_DOUBLE_EQ(y, -2e-6);
  EXPECT_DOUBLE_EQ(z, 3.5e-7);
  EXPECT_EQ(r, 10);
  EXPECT_FLOAT_EQ(error, 0.125f);
  EXPECT_EQ(length, 4);
}

TEST(Export, CamerasJsonRoundTrips) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_export_test";
  std::filesystem::create_directories(dir);
  const Reconstruction rec = TwoPointReconstruction();
  WriteCamerasJson(dir / "cameras.json", rec, {"a.tif", "b.tif", "c.tif", "d.tif"});
  WritePointsPly(dir / "points.ply", rec);
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir / "cameras.json"));
  EXPECT_EQ(j["units"], "m");
  EXPECT_DOUBLE_EQ(j["world_unit_m"].get<double>(), 40e-9);
  ASSERT_EQ(j["frames"].size(), 3u);
  EXPECT_EQ(j["frames"][0]["image"], 1);
  EXPECT_EQ(j["frames"][0]["file"], "b.tif");
  EXPECT_NEAR(j["frames"][2]["angle_deg"].get<double>(), 0.2 * 180 / 3.14159265358979323846, 1e-12);
  EXPECT_DOUBLE_EQ(j["frames"][1]["rotation"][1][1].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(j["frames"][2]["translation_px"][1].get<double>(), -2.0);
  EXPECT_EQ(ReadFile(dir / "points.ply"), PointsPlyText(rec));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace semvis
