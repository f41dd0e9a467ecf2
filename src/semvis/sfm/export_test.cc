#include "semvis/sfm/export.h"

#include <Eigen/Geometry>
#include <cstring>
#include <filesystem>
#include <map>
#include <random>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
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

TriangleMesh Tetrahedron() {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1e-6, 0, 0}, {0, 1e-6, 0}, {0, 0, 1e-6}};
  mesh.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  return mesh;
}

TEST(Export, MeshPlyAsciiAndBinaryCarryTheSameMesh) {
  const TriangleMesh mesh = Tetrahedron();
  const std::string ascii = MeshPlyBytes(mesh, PlyFormat::kAscii);
  EXPECT_NE(ascii.find("format ascii 1.0\n"), std::string::npos);
  EXPECT_NE(ascii.find("element vertex 4\n"), std::string::npos);
  EXPECT_NE(ascii.find("end_header\n0 0 0\n1e-06 0 0\n0 1e-06 0\n0 0 1e-06\n3 0 2 1\n"),
            std::string::npos);
  const std::string binary = MeshPlyBytes(mesh, PlyFormat::kBinary);
  const std::size_t body = binary.find("end_header\n") + 11;
  ASSERT_EQ(binary.size() - body, 4 * 3 * sizeof(double) + 4 * (1 + 3 * sizeof(std::int32_t)));
  double y1;
  std::memcpy(&y1, binary.data() + body + 3 * sizeof(double) + sizeof(double), sizeof(double));
  EXPECT_EQ(y1, 0.0);
  double x1;
  std::memcpy(&x1, binary.data() + body + 3 * sizeof(double), sizeof(double));
  EXPECT_EQ(x1, 1e-6);
  const char* faces = binary.data() + body + 12 * sizeof(double);
  std::int32_t last[3];
  EXPECT_EQ(faces[3 * 13], 3);
  std::memcpy(last, faces + 3 * 13 + 1, sizeof(last));
  EXPECT_EQ(last[0], 1);
  EXPECT_EQ(last[1], 2);
  EXPECT_EQ(last[2], 3);
}

std::string PlyError(const std::string& bytes, const PlyReadOptions& options = {}) {
  try {
    ParseMeshPly(bytes, "m.ply", options);
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "";
}

TEST(Export, MeshPlyReadsBackBitForBitInBothFormats) {
  TriangleMesh mesh = Tetrahedron();
  mesh.vertices[1] = {0.1 + 0.2, -1.7976931348623157e308, 4.9e-324};  // no 9-digit round trip
  for (const PlyFormat format : {PlyFormat::kBinary, PlyFormat::kAscii}) {
    const TriangleMesh back = ParseMeshPly(MeshPlyBytes(mesh, format), "m.ply");
    EXPECT_EQ(back.vertices, mesh.vertices);
    EXPECT_EQ(back.triangles, mesh.triangles);
  }
}

TEST(Export, PointsPlyReadsAsVerticesWithoutFaces) {
  const TriangleMesh points = ParseMeshPly(PointsPlyText(TwoPointReconstruction()), "points.ply");
  ASSERT_EQ(points.vertices.size(), 2u);
  EXPECT_NEAR(points.vertices[0].y(), -2e-6, 1e-15);
  EXPECT_TRUE(points.triangles.empty());
}

// Counts are checked against the limits and the bytes left before anything is allocated
// (fuzz/ply_fuzzer runs with 4096 vertices), and bad data is named.
TEST(Export, MeshPlyErrorsNameTheProblem) {
  const std::string head = "ply\nformat binary_little_endian 1.0\nelement vertex ";
  const std::string props = "\nproperty float x\nproperty float y\nproperty float z\n";
  EXPECT_THAT(PlyError(head + "4000000000" + props + "end_header\n"),
              testing::HasSubstr("m.ply:3: 4000000000 vertex elements, more than the limit of 16777216"));
  EXPECT_THAT(PlyError(head + "1000" + props + "end_header\n" + std::string(12, '\0')),
              testing::HasSubstr("m.ply: 1000 vertex elements do not fit the 12 bytes left"));
  EXPECT_THAT(PlyError("ply\nformat ascii 1.0\nelement vertex 1" + props + "end_header\n0 nan 0\n"),
              testing::HasSubstr("m.ply: vertex 0: x, y, z must be finite numbers"));
  EXPECT_THAT(PlyError("ply\nformat ascii 1.0\nelement vertex 1" + props +
                       "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n4 0 0 0 0\n"),
              testing::HasSubstr("m.ply: face 0: 4 vertices (only triangles are read)"));
  EXPECT_THAT(PlyError("ply\nformat ascii 1.0\nelement vertex 1" + props +
                       "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 1\n"),
              testing::HasSubstr("m.ply: face 0: vertex index 1 not in 0..1"));
  EXPECT_THAT(PlyError("ply\nformat binary_big_endian 1.0\nend_header\n"),
              testing::HasSubstr("m.ply:2: PLY header: only ascii and binary_little_endian are read"));
  EXPECT_THAT(PlyError("solid x\n"), testing::HasSubstr("m.ply: not a PLY file"));
  PlyReadOptions bad;
  bad.max_faces = 0;
  EXPECT_THAT(PlyError("ply\n", bad), testing::HasSubstr("PlyReadOptions: max_faces 0 (expected >= 1)"));
}

// A parallel-projection series: rotations about a tilted axis, per-frame scales and
// translations, points in a ball of radius 150 (world units = pixels) off the origin.
struct Series {
  Reconstruction rec;
  MeasurementMatrix observations;
};

Series MakeSeries() {
  Series series;
  Reconstruction& rec = series.rec;
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.1, 1.0, 0.05).normalized();
  const int frames = 5, points = 300;
  for (int f = 0; f < frames; ++f) {
    ReconstructedFrame frame;
    frame.image_index = f;
    frame.camera_from_world = Eigen::AngleAxisd(0.2 * f, axis).toRotationMatrix();
    frame.scale = 1.0 + 0.01 * f;
    frame.translation_px = Eigen::Vector2d(512 + 3 * f, 500 - 2 * f);
    rec.frames.push_back(frame);
  }
  for (int p = 0; p < points; ++p) {
    ReconstructedPoint point;
    point.position = Eigen::Vector3d(40, -25, 60) +
                     150 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    point.colour = Rgb8{static_cast<std::uint8_t>(p % 256), 0, 0};
    point.reprojection_error_px = 0.25;
    rec.points.push_back(point);
  }
  series.observations.m = Eigen::MatrixXd::Zero(2 * frames, points);
  series.observations.w = Eigen::MatrixXd::Zero(2 * frames, points);
  for (int f = 0; f < frames; ++f) {
    for (int p = 0; p < points; ++p) {
      if ((p + f) % 3 == 0) continue;  // a third missing
      const ReconstructedFrame& frame = rec.frames[f];
      const Eigen::Vector2d uv = frame.scale * frame.camera_from_world.topRows<2>() *
                                     rec.points[p].position + frame.translation_px;
      series.observations.m.block<2, 1>(2 * f, p) =
          uv + 0.3 * Eigen::Vector2d(normal(rng), normal(rng));
      series.observations.w.block<2, 1>(2 * f, p).setOnes();
    }
  }
  return series;
}

struct ColmapCamera {
  double fx, fy, cx, cy;
};
struct ColmapImage {
  Eigen::Quaterniond q;
  Eigen::Vector3d t;
  int camera;
  std::string name;
  std::vector<Eigen::Vector3d> points2d;  // x, y, point id
};

std::vector<std::string> DataLines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '#') continue;
    lines.push_back(line);
  }
  return lines;
}

std::map<int, ColmapCamera> ParseCameras(const std::string& text) {
  std::map<int, ColmapCamera> cameras;
  for (const std::string& line : DataLines(text)) {
    std::istringstream in(line);
    int id, width, height;
    std::string model;
    ColmapCamera c;
    in >> id >> model >> width >> height >> c.fx >> c.fy >> c.cx >> c.cy;
    EXPECT_EQ(model, "PINHOLE");
    EXPECT_EQ(width, 1024);
    EXPECT_EQ(height, 1000);
    cameras[id] = c;
  }
  return cameras;
}

std::map<int, ColmapImage> ParseImages(const std::string& text) {
  std::map<int, ColmapImage> images;
  const std::vector<std::string> lines = DataLines(text);
  for (std::size_t i = 0; i + 1 < lines.size(); i += 2) {
    std::istringstream in(lines[i]);
    int id;
    ColmapImage image;
    double qw, qx, qy, qz;
    in >> id >> qw >> qx >> qy >> qz >> image.t.x() >> image.t.y() >> image.t.z() >>
        image.camera >> image.name;
    image.q = Eigen::Quaterniond(qw, qx, qy, qz);
    std::istringstream points(lines[i + 1]);
    Eigen::Vector3d xy_id;
    while (points >> xy_id.x() >> xy_id.y() >> xy_id.z()) image.points2d.push_back(xy_id);
    images[id] = image;
  }
  return images;
}

// COLMAP's PINHOLE projection of a world point, in COLMAP pixels.
Eigen::Vector2d ColmapProject(const ColmapCamera& c, const ColmapImage& image,
                              const Eigen::Vector3d& x) {
  const Eigen::Vector3d p = image.q.normalized().toRotationMatrix() * x + image.t;
  return Eigen::Vector2d(c.fx * p.x() / p.z() + c.cx, c.fy * p.y() / p.z() + c.cy);
}

// Largest |COLMAP projection - (our projection + 0.5)| over all frames and points.
double WorstDifference(const Series& series, const ColmapModel& model) {
  const std::map<int, ColmapCamera> cameras = ParseCameras(model.cameras_txt);
  const std::map<int, ColmapImage> images = ParseImages(model.images_txt);
  EXPECT_EQ(images.size(), series.rec.frames.size());
  double worst = 0;
  for (std::size_t f = 0; f < series.rec.frames.size(); ++f) {
    const ReconstructedFrame& frame = series.rec.frames[f];
    const ColmapImage& image = images.at(static_cast<int>(f) + 1);
    for (const ReconstructedPoint& point : series.rec.points) {
      const Eigen::Vector2d ours = frame.scale * frame.camera_from_world.topRows<2>() *
                                       point.position + frame.translation_px;
      const Eigen::Vector2d theirs = ColmapProject(cameras.at(image.camera), image, point.position);
      worst = std::max(worst, (theirs - ours - Eigen::Vector2d(0.5, 0.5)).norm());
    }
  }
  return worst;
}

TEST(Export, ColmapPinholeReprojectsLikeOurParallelCameras) {
  const Series series = MakeSeries();
  ColmapExportOptions options;
  options.image_width = 1024;
  options.image_height = 1000;
  const ColmapModel model = MakeColmapModel(series.rec, &series.observations,
                                            {"a/v0.tif", "a/v1.tif", "a/v2.tif"}, options);
  EXPECT_LE(model.max_error_bound_px, 0.001 + 1e-12);
  EXPECT_LT(WorstDifference(series, model), 0.01);
  EXPECT_LT(WorstDifference(series, model), model.max_error_bound_px + 1e-6);

  // The bound is real: a camera allowed 2 px of perspective error shows it.
  ColmapExportOptions loose = options;
  loose.max_perspective_error_px = 2.0;
  const ColmapModel near = MakeColmapModel(series.rec, &series.observations, {}, loose);
  const double near_worst = WorstDifference(series, near);
  EXPECT_GT(near_worst, 0.2);
  EXPECT_LT(near_worst, 2.0);
}

TEST(Export, ColmapPerspectiveFramesAreWrittenAsTheyAre) {
  Series series = MakeSeries();
  series.rec.camera_model = "perspective";
  series.rec.focal_length_px = 3000;
  for (ReconstructedFrame& frame : series.rec.frames) {
    frame.translation = Eigen::Vector3d(5, -3, 4000);
  }
  ColmapExportOptions options;
  options.image_width = 1024;
  options.image_height = 1000;
  const ColmapModel model = MakeColmapModel(series.rec, nullptr, {}, options);
  EXPECT_EQ(model.max_error_bound_px, 0.0);
  const std::map<int, ColmapCamera> cameras = ParseCameras(model.cameras_txt);
  const std::map<int, ColmapImage> images = ParseImages(model.images_txt);
  double worst = 0;
  for (std::size_t f = 0; f < series.rec.frames.size(); ++f) {
    const ReconstructedFrame& frame = series.rec.frames[f];
    const ColmapImage& image = images.at(static_cast<int>(f) + 1);
    for (const ReconstructedPoint& point : series.rec.points) {
      const Eigen::Vector3d p = frame.camera_from_world * point.position + frame.translation;
      const Eigen::Vector2d ours =
          3000 * p.head<2>() / p.z() + Eigen::Vector2d(0.5 * 1023, 0.5 * 999);
      const Eigen::Vector2d theirs = ColmapProject(cameras.at(image.camera), image, point.position);
      worst = std::max(worst, (theirs - ours - Eigen::Vector2d(0.5, 0.5)).norm());
    }
  }
  EXPECT_LT(worst, 1e-9);
}

TEST(Export, ColmapObservationsAndTracksAgree) {
  const Series series = MakeSeries();
  ColmapExportOptions options;
  options.image_width = 1024;
  options.image_height = 1000;
  const ColmapModel model =
      MakeColmapModel(series.rec, &series.observations, {"a/v0.tif", "a/v1.tif"}, options);
  const std::map<int, ColmapImage> images = ParseImages(model.images_txt);
  EXPECT_EQ(images.at(1).name, "v0.tif");
  EXPECT_EQ(images.at(3).name, "frame_2");
  EXPECT_EQ(images.at(2).points2d.size(), static_cast<std::size_t>((series.observations.w.row(2).array() != 0).count()));
  const std::vector<std::string> lines = DataLines(model.points3d_txt);
  ASSERT_EQ(lines.size(), series.rec.points.size());
  for (const std::string& line : lines) {
    std::istringstream in(line);
    int id, r, g, b;
    double x, y, z, error;
    in >> id >> x >> y >> z >> r >> g >> b >> error;
    EXPECT_NEAR(x, series.rec.points[id - 1].position.x(), 1e-9);
    EXPECT_EQ(r, (id - 1) % 256);
    EXPECT_DOUBLE_EQ(error, 0.25);
    int image_id, index, length = 0;
    while (in >> image_id >> index) {
      const Eigen::Vector3d& xy_id = images.at(image_id).points2d.at(index);
      EXPECT_EQ(static_cast<int>(xy_id.z()), id);
      const int f = image_id - 1;
      EXPECT_DOUBLE_EQ(xy_id.x(), series.observations.m(2 * f, id - 1) + 0.5);
      ++length;
    }
    EXPECT_EQ(length, (series.observations.w.col(id - 1).array() != 0).count() / 2);
  }
}

TEST(Export, ColmapBadInputIsAnError) {
  Series series = MakeSeries();
  ColmapExportOptions options;
  EXPECT_THROW(MakeColmapModel(series.rec, nullptr, {}, options), InvalidArgument);  // no size
  options.image_width = options.image_height = 100;
  MeasurementMatrix wrong;
  wrong.m = wrong.w = Eigen::MatrixXd::Zero(4, 3);
  EXPECT_THROW(MakeColmapModel(series.rec, &wrong, {}, options), InvalidArgument);
  series.rec.frames[1].camera_from_world.row(2) *= -1;  // a reflection
  try {
    MakeColmapModel(series.rec, nullptr, {}, options);
    ADD_FAILURE() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("frame 1 has no proper rotation"));
  }
}

}  // namespace
}  // namespace semvis
