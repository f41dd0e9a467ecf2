#include "semvis/dense/dense_io.h"

#include <Eigen/LU>
#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/sfm/export.h"

namespace semvis {

namespace {

double Number(const nlohmann::json& j, const char* key, const std::string& where) {
  SEMVIS_CHECK(j.contains(key) && j.at(key).is_number(), where << ": \"" << key << "\" must be a number");
  return j.at(key).get<double>();
}

template <int N>
Eigen::Matrix<double, N, 1> Vector(const nlohmann::json& j, const char* key, const std::string& where) {
  SEMVIS_CHECK(j.contains(key) && j.at(key).is_array() && j.at(key).size() == N,
               where << ": \"" << key << "\" must be an array of " << N << " numbers");
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) {
    SEMVIS_CHECK(j.at(key)[i].is_number(), where << ": \"" << key << "\" must hold numbers");
    v[i] = j.at(key)[i].get<double>();
  }
  return v;
}

ReconstructedFrame ReadFrame(const nlohmann::json& j, bool perspective, const std::string& where) {
  ReconstructedFrame f;
  const double index = Number(j, "image", where);
  SEMVIS_CHECK(index >= 0 && index < 1e6 && index == static_cast<int>(index),
               where << ": \"image\" must be an index, got " << index);
  f.image_index = static_cast<int>(index);
  SEMVIS_CHECK(j.contains("rotation") && j.at("rotation").is_array() && j.at("rotation").size() == 3,
               where << ": \"rotation\" must be 3 rows of 3 numbers");
  for (int r = 0; r < 3; ++r) {
    const nlohmann::json& row = j.at("rotation")[r];
    SEMVIS_CHECK(row.is_array() && row.size() == 3, where << ": \"rotation\" must be 3 rows of 3 numbers");
    for (int c = 0; c < 3; ++c) {
      SEMVIS_CHECK(row[c].is_number(), where << ": \"rotation\" must hold numbers");
      f.camera_from_world(r, c) = row[c].get<double>();
    }
  }
  SEMVIS_CHECK((f.camera_from_world * f.camera_from_world.transpose() - Eigen::Matrix3d::Identity())
                       .norm() < 1e-6 &&
                   f.camera_from_world.determinant() > 0,
               where << ": \"rotation\" is not a rotation");
  f.translation_px = Vector<2>(j, "translation_px", where);
  f.scale = Number(j, "scale", where);
  SEMVIS_CHECK(f.scale > 0 && std::isfinite(f.scale), where << ": \"scale\" must be > 0, got " << f.scale);
  if (perspective) f.translation = Vector<3>(j, "translation", where);
  if (j.contains("angle_deg") && j.at("angle_deg").is_number())
    f.angle_rad = j.at("angle_deg").get<double>() * 3.14159265358979323846 / 180.0;
  return f;
}

}  // namespace

SparseInput ReadSparseResult(const std::filesystem::path& dir) {
  const std::filesystem::path cameras_path = dir / "cameras.json";
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(cameras_path),
                  cameras_path.string() << ": not found (is " << dir.string()
                                        << " a `semvis reconstruct` output folder?)");
  const std::string text = ReadFile(cameras_path, 1ull << 28);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    SEMVIS_CHECK(false, cameras_path.string() << ": not JSON (" << e.what() << ")");
  }
  const std::string where = cameras_path.string();
  SEMVIS_CHECK(j.is_object() && j.contains("frames") && j.at("frames").is_array(),
               where << ": \"frames\" must be an array");
  SparseInput in;
  Reconstruction& rec = in.reconstruction;
  rec.camera_model = j.value("camera_model", std::string("scaled orthographic"));
  SEMVIS_CHECK(rec.camera_model == "scaled orthographic" || rec.camera_model == "perspective",
               where << ": unknown \"camera_model\" " << rec.camera_model);
  const bool perspective = rec.camera_model == "perspective";
  if (perspective) {
    rec.focal_length_px = Number(j, "focal_length_px", where);
    SEMVIS_CHECK(rec.focal_length_px > 0, where << ": \"focal_length_px\" must be > 0");
  }
  rec.units = j.value("units", std::string("px"));
  rec.world_unit_m = j.contains("world_unit_m") ? Number(j, "world_unit_m", where) : 0.0;
  if (j.contains("axis")) rec.axis = Vector<3>(j, "axis", where);
  for (std::size_t k = 0; k < j.at("frames").size(); ++k) {
    const nlohmann::json& fj = j.at("frames")[k];
    const std::string fw = where + ": frames[" + std::to_string(k) + "]";
    SEMVIS_CHECK(fj.is_object(), fw << " must be an object");
    rec.frames.push_back(ReadFrame(fj, perspective, fw));
    const int index = rec.frames.back().image_index;
    if (static_cast<int>(in.image_files.size()) <= index) in.image_files.resize(index + 1);
    if (fj.contains("file") && fj.at("file").is_string()) in.image_files[index] = fj.at("file").get<std::string>();
  }
  const std::filesystem::path points_path = dir / "points.ply";
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(points_path), points_path.string() << ": not found");
  const TriangleMesh cloud = ParseMeshPly(ReadFile(points_path), points_path.string());
  for (const Eigen::Vector3d& v : cloud.vertices) {
    ReconstructedPoint p;
    p.position = v;
    rec.points.push_back(p);
  }
  rec.ok = true;
  return in;
}

std::filesystem::path ResolveImagePath(const std::filesystem::path& dir, const std::string& file) {
  if (file.empty()) return {};
  const std::filesystem::path given(file);
  if (std::filesystem::is_regular_file(given)) return given;
  if (given.is_relative() && std::filesystem::is_regular_file(dir / given)) return dir / given;
  return {};
}

std::string DensePlyBytes(const DenseResult& result, const std::string& units) {
  std::string out =
      "ply\nformat binary_little_endian 1.0\ncomment semvis dense: fused SGBM points\ncomment units " +
      units + "\nelement vertex " + std::to_string(result.points.size()) +
      "\nproperty double x\nproperty double y\nproperty double z\nproperty float nx\nproperty float "
      "ny\nproperty float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property float sigma\nproperty uchar views\nproperty uchar pairs\nend_header\n";
  out.reserve(out.size() + result.points.size() * 45);
  for (const DensePoint& p : result.points) {
    for (int k = 0; k < 3; ++k) AppendLittleEndian(out, p.position[k]);
    for (int k = 0; k < 3; ++k) AppendLittleEndian(out, p.normal[k]);
    for (int k = 0; k < 3; ++k) AppendLittleEndian(out, p.grey);
    AppendLittleEndian(out, p.sigma);
    AppendLittleEndian(out, p.views);
    AppendLittleEndian(out, p.pairs);
  }
  return out;
}

void WriteDensePly(const std::filesystem::path& path, const DenseResult& result,
                   const std::string& units) {
  WriteFileAtomic(path, DensePlyBytes(result, units));
}

}  // namespace semvis
