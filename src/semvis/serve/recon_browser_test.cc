#include "semvis/serve/recon_browser.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/serve/serve_test_util.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

struct Folder {
  fs::path dir = fs::temp_directory_path() / ("semvis_recon_browser_" + std::to_string(::getpid()));
  Folder() {
    fs::remove_all(dir);
    testing::WriteTinyReconstruction(dir);
  }
  ~Folder() { fs::remove_all(dir); }
};

std::vector<float> Floats(const std::string& bytes, std::size_t n) {
  std::vector<float> out(n);
  std::memcpy(out.data(), bytes.data(), 4 * n);
  return out;
}

TEST(ReconFolder, SummaryPointsMeshAndTracks) {
  Folder f;
  const ReconFolder recon(f.dir);
  const nlohmann::json s = nlohmann::json::parse(recon.SummaryJson());
  EXPECT_EQ(s["points"], 3);
  EXPECT_TRUE(s["has_mesh"]);
  EXPECT_EQ(s["vertices"], 3);
  EXPECT_EQ(s["triangles"], 1);
  EXPECT_EQ(s["units"], "px");
  EXPECT_TRUE(s["has_tracks"]);
  ASSERT_EQ(s["cameras"].size(), 2u);
  EXPECT_EQ(s["cameras"][1]["file"], "b.png");
  EXPECT_EQ(s["cameras"][1]["direction"], nlohmann::json::parse("[1,0,0]"));
  EXPECT_NEAR(s["centre"][0].get<double>(), (1 - 4.5 + 7) / 3.0, 1e-12);

  const std::string points = recon.PointsBinary();
  ASSERT_EQ(points.size(), 3u * 6 * 4);
  const std::vector<float> p = Floats(points, 18);
  EXPECT_EQ(p[0], 1.0f);
  EXPECT_EQ(p[2], 3.0f);
  EXPECT_EQ(p[3], 1.0f);
  EXPECT_FLOAT_EQ(p[5], 51 / 255.0f);
  EXPECT_EQ(p[6], -4.5f);
  EXPECT_EQ(p[14], -9.0f);

  const std::string mesh = recon.MeshBinary();
  ASSERT_EQ(mesh.size(), 9u * 4 + 3u * 4);
  const std::vector<float> v = Floats(mesh, 9);
  EXPECT_EQ(v[3], 1.0f);
  EXPECT_EQ(v[7], 1.0f);
  std::uint32_t t[3];
  std::memcpy(t, mesh.data() + 36, 12);
  EXPECT_EQ(t[0], 0u);
  EXPECT_EQ(t[1], 1u);
  EXPECT_EQ(t[2], 2u);

  // Point 0 (POINT3D_ID 1) is seen in both images, point 2 in the first, point 1 in none.
  const nlohmann::json t0 = nlohmann::json::parse(recon.TrackJson(0));
  ASSERT_EQ(t0["observations"].size(), 2u);
  EXPECT_EQ(t0["observations"][0]["frame"], 0);
  EXPECT_DOUBLE_EQ(t0["observations"][0]["u"].get<double>(), 10.0);  // COLMAP's pixel less 0.5
  EXPECT_DOUBLE_EQ(t0["observations"][0]["v"].get<double>(), 20.0);
  EXPECT_EQ(t0["observations"][1]["image"], "b.png");
  EXPECT_EQ(nlohmann::json::parse(recon.TrackJson(1))["observations"].size(), 0u);
  const nlohmann::json t2 = nlohmann::json::parse(recon.TrackJson(2));
  ASSERT_EQ(t2["observations"].size(), 1u);
  EXPECT_DOUBLE_EQ(t2["observations"][0]["u"].get<double>(), 30.0);
  EXPECT_THROW(recon.TrackJson(3), InvalidArgument);
  EXPECT_THROW(recon.TrackJson(-1), InvalidArgument);
}

TEST(ReconFolder, BadFolders) {
  Folder f;
  EXPECT_THROW(ReconFolder(f.dir / "missing"), IoError);
  fs::remove(f.dir / "colmap" / "images.txt");
  fs::remove(f.dir / "mesh.ply");
  const ReconFolder plain(f.dir);
  EXPECT_FALSE(plain.has_mesh());
  EXPECT_FALSE(plain.has_tracks());
  WriteFileAtomic(f.dir / "points.ply", "ply\nformat ascii 1.0\nelement vertex 2\nend_header\n1 2 3 4 5 6\n");
  EXPECT_THROW(ReconFolder{f.dir}, InvalidArgument);  // 2 points announced, 1 found
  WriteFileAtomic(f.dir / "points.ply", "ply\nformat ascii 1.0\nelement vertex 1\nend_header\n1 nan 3 4 5 6\n");
  EXPECT_THROW(ReconFolder{f.dir}, InvalidArgument);
  fs::remove(f.dir / "points.ply");
  EXPECT_THROW(ReconFolder{f.dir}, IoError);
}

}  // namespace
}  // namespace semvis
