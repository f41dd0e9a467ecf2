#include "semvis/dense/dense_io.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/sfm/export.h"

namespace semvis {
namespace {

std::filesystem::path TempDir(const std::string& name) {
  std::string leaf = "semvis_dense_io_";
  leaf.append(name);
  const auto dir = std::filesystem::temp_directory_path() / leaf;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

Reconstruction Sample(bool perspective) {
  Reconstruction rec;
  rec.ok = true;
  // Moved-in strings: GCC 12 warns (-Wrestrict, a false positive) on assigning the literals.
  rec.units = std::string(1, 'm');
  rec.world_unit_m = 1.0;
  if (perspective) rec.camera_model = std::string("perspective");
  rec.focal_length_px = perspective ? 5e4 : 0.0;
  for (int f = 0; f < 3; ++f) {
    ReconstructedFrame frame;
    frame.image_index = f;
    frame.camera_from_world =
        Eigen::AngleAxisd(0.05 * f, Eigen::Vector3d::UnitX()).toRotationMatrix();
    frame.scale = 1e7 + f;
    frame.translation_px = Eigen::Vector2d(100 + f, 200 - f);
    frame.translation = Eigen::Vector3d(1e-6 * f, 2e-6, 5e-3);
    rec.frames.push_back(frame);
  }
  for (int k = 0; k < 4; ++k) {
    ReconstructedPoint p;
    p.position = Eigen::Vector3d(1e-6 * k, -2e-6 * k, 3e-7);
    p.track_length = 3;
    rec.points.push_back(p);
  }
  return rec;
}

TEST(DenseIo, ReadsWhatReconstructWrites) {
  for (const char* model : {"scaled orthographic", "perspective"}) {
    const auto dir = TempDir("roundtrip");
    const Reconstruction rec = Sample(std::string(model) == "perspective");
    WriteCamerasJson(dir / "cameras.json", rec, {"a.tif", "b.tif", "c.tif"});
    WritePointsPly(dir / "points.ply", rec);
    const SparseInput in = ReadSparseResult(dir);
    EXPECT_EQ(in.reconstruction.camera_model, std::string(model));
    EXPECT_EQ(in.reconstruction.units, "m");
    ASSERT_EQ(in.reconstruction.frames.size(), 3u);
    ASSERT_EQ(in.reconstruction.points.size(), 4u);
    EXPECT_EQ(in.image_files, (std::vector<std::string>{"a.tif", "b.tif", "c.tif"}));
    for (int f = 0; f < 3; ++f) {
      const ReconstructedFrame& a = rec.frames[f];
      const ReconstructedFrame& b = in.reconstruction.frames[f];
      EXPECT_LT((a.camera_from_world - b.camera_from_world).norm(), 1e-12);
      EXPECT_NEAR(a.scale, b.scale, 1e-6);
      EXPECT_LT((a.translation_px - b.translation_px).norm(), 1e-9);
      if (std::string(model) == "perspective") {
        EXPECT_LT((a.translation - b.translation).norm(), 1e-15);
      }
    }
    EXPECT_NEAR(in.reconstruction.focal_length_px, rec.focal_length_px, 1e-9);
    EXPECT_LT((in.reconstruction.points[3].position - rec.points[3].position).norm(), 1e-12);
  }
}

TEST(DenseIo, OlderFilesWithoutACameraModelAreScaledOrthographic) {
  const auto dir = TempDir("old");
  WriteFileAtomic(dir / "cameras.json",
                  R"({"units": "px", "frames": [{"image": 0, "rotation": [[1,0,0],[0,1,0],[0,0,1]],
                      "translation_px": [1, 2], "scale": 1.0}]})");
  WritePointsPly(dir / "points.ply", Sample(false));
  const SparseInput in = ReadSparseResult(dir);
  EXPECT_EQ(in.reconstruction.camera_model, "scaled orthographic");
  EXPECT_EQ(in.image_files, std::vector<std::string>{""});
}

TEST(DenseIo, BadInputNamesTheFile) {
  const auto dir = TempDir("bad");
  EXPECT_THROW(ReadSparseResult(dir), IoError);
  WriteFileAtomic(dir / "cameras.json", R"({"frames": [{"image": 0, "rotation": [[2,0,0],[0,1,0],[0,0,1]],
                      "translation_px": [1, 2], "scale": 1.0}]})");
  WritePointsPly(dir / "points.ply", Sample(false));
  try {
    ReadSparseResult(dir);
    FAIL();
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("cameras.json: frames[0]: \"rotation\" is not a rotation"),
              std::string::npos);
  }
  WriteFileAtomic(dir / "cameras.json", "{");
  EXPECT_THROW(ReadSparseResult(dir), InvalidArgument);
}

TEST(DenseIo, DensePlyReadsBack) {
  DenseResult r;
  for (int k = 0; k < 5; ++k) {
    DensePoint p;
    p.position = Eigen::Vector3d(k, 2.0 * k, -1e-7 * k);
    p.normal = Eigen::Vector3f(0, 0, -1);
    p.grey = static_cast<std::uint8_t>(10 * k);
    r.points.push_back(p);
  }
  const std::string bytes = DensePlyBytes(r, "m");
  const TriangleMesh cloud = ParseMeshPly(bytes, "dense.ply");
  ASSERT_EQ(cloud.vertices.size(), 5u);
  EXPECT_EQ(cloud.vertices[4], r.points[4].position);
  EXPECT_NE(bytes.find("comment units m"), std::string::npos);
  EXPECT_EQ(bytes.size(), bytes.find("end_header\n") + 11 + 5 * (24 + 12 + 3 + 4 + 2));
}

}  // namespace
}  // namespace semvis
