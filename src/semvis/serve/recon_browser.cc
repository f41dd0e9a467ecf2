#include "semvis/serve/recon_browser.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/sfm/export.h"

namespace semvis {
namespace {

void AppendFloats(std::string* out, const float* values, std::size_t n) {
  static_assert(sizeof(float) == 4);
  const std::size_t at = out->size();
  out->resize(at + 4 * n);
  std::memcpy(out->data() + at, values, 4 * n);  // x86-64 and aarch64 are little-endian
}

}  // namespace

ReconFolder::ReconFolder(const std::filesystem::path& dir) : dir_(dir) {
  SEMVIS_CHECK_IO(std::filesystem::is_directory(dir), dir.string() << ": not a folder (a semvis reconstruct output)");
  ReadPoints(dir / "points.ply");
  const std::filesystem::path cameras_file = dir / "cameras.json";
  nlohmann::json cameras;
  try {
    cameras = nlohmann::json::parse(ReadFile(cameras_file, 1ull << 28));
  } catch (const nlohmann::json::exception& e) {
    SEMVIS_CHECK(false, cameras_file.string() << ": not JSON (" << e.what() << ")");
  }
  SEMVIS_CHECK(cameras.is_object() && cameras.contains("frames") && cameras["frames"].is_array(),
               cameras_file.string() << ": expected an object with \"frames\"");
  if (cameras.contains("units") && cameras["units"].is_string()) units_ = cameras["units"].get<std::string>();
  nlohmann::json out = nlohmann::json::array();
  for (const nlohmann::json& f : cameras["frames"]) {
    SEMVIS_CHECK(f.contains("rotation") && f["rotation"].is_array() && f["rotation"].size() == 3,
                 cameras_file.string() << ": a frame without a 3x3 \"rotation\"");
    nlohmann::json c = {{"rotation", f["rotation"]}};
    for (const char* key : {"image", "file", "translation_px", "scale", "angle_deg"}) {
      if (f.contains(key)) c[key] = f[key];
    }
    // The viewing direction in the world: the third row of camera_from_world's rotation.
    c["direction"] = f["rotation"][2];
    out.push_back(std::move(c));
  }
  cameras_json_ = out.dump();
  const std::filesystem::path mesh_file = dir / "mesh.ply";
  if (std::filesystem::exists(mesh_file)) {
    const TriangleMesh mesh = ParseMeshPly(ReadFile(mesh_file), mesh_file.string());
    for (const Eigen::Vector3d& v : mesh.vertices) vertices_.push_back(v.cast<float>());
    for (const Eigen::Vector3i& t : mesh.triangles) triangles_.push_back(t.cast<std::uint32_t>());
  }
  tracks_.resize(xyz_.size());
  const std::filesystem::path images_file = dir / "colmap" / "images.txt";
  if (std::filesystem::exists(images_file)) ReadTracks(images_file);
}

// points.ply as sfm/export.h writes it: ASCII, x y z then red green blue first.
void ReconFolder::ReadPoints(const std::filesystem::path& file) {
  std::ifstream in(file);
  SEMVIS_CHECK_IO(in.good(), file.string() << ": cannot open");
  std::string line;
  long count = -1;
  bool ascii = false;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.rfind("format ascii", 0) == 0) ascii = true;
    if (line.rfind("element vertex ", 0) == 0) count = std::atol(line.c_str() + 15);
    if (line == "end_header") break;
  }
  SEMVIS_CHECK(ascii && count >= 0 && count <= (1L << 26),
               file.string() << ": expected an ASCII PLY with an element vertex count (semvis reconstruct's points.ply)");
  xyz_.reserve(count);
  rgb_.reserve(count);
  for (long i = 0; i < count; ++i) {
    ++number;
    SEMVIS_CHECK(static_cast<bool>(std::getline(in, line)), file.string() << ": " << count << " points announced, " << i << " found");
    std::istringstream s(line);
    double x, y, z;
    int r, g, b;
    SEMVIS_CHECK(static_cast<bool>(s >> x >> y >> z >> r >> g >> b) && std::isfinite(x) && std::isfinite(y) &&
                     std::isfinite(z),
                 file.string() << ":" << number << ": expected x y z red green blue");
    xyz_.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    rgb_.emplace_back(r / 255.0f, g / 255.0f, b / 255.0f);
  }
}

// colmap/images.txt: per image a line "IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME" and a line
// of "X Y POINT3D_ID" triples (POINT3D_ID -1: no point).
void ReconFolder::ReadTracks(const std::filesystem::path& file) {
  std::ifstream in(file);
  SEMVIS_CHECK_IO(in.good(), file.string() << ": cannot open");
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream head(line);
    long id = 0, camera = 0;
    double q[7];
    std::string name;
    SEMVIS_CHECK(static_cast<bool>(head >> id >> q[0] >> q[1] >> q[2] >> q[3] >> q[4] >> q[5] >> q[6] >> camera >> name),
                 file.string() << ":" << number << ": expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME");
    ++number;
    if (!std::getline(in, line)) break;  // an image without its points line
    std::istringstream points(line);
    double x, y;
    long point;
    while (points >> x >> y >> point) {
      if (point < 1 || point > static_cast<long>(tracks_.size())) continue;
      tracks_[point - 1].push_back({static_cast<int>(id - 1), name, x - 0.5, y - 0.5});
    }
  }
  has_tracks_ = true;
}

std::string ReconFolder::SummaryJson() const {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3f& p : xyz_) centre += p.cast<double>();
  if (!xyz_.empty()) centre /= static_cast<double>(xyz_.size());
  double radius = 0;
  for (const Eigen::Vector3f& p : xyz_) radius = std::max(radius, (p.cast<double>() - centre).norm());
  nlohmann::json j = {{"points", xyz_.size()},
                      {"has_mesh", has_mesh()},
                      {"vertices", vertices_.size()},
                      {"triangles", triangles_.size()},
                      {"units", units_},
                      {"centre", {centre.x(), centre.y(), centre.z()}},
                      {"radius", radius},
                      {"has_tracks", has_tracks_},
                      {"cameras", nlohmann::json::parse(cameras_json_)}};
  return j.dump();
}

std::string ReconFolder::PointsBinary() const {
  std::string out;
  out.reserve(24 * xyz_.size());
  for (std::size_t i = 0; i < xyz_.size(); ++i) {
    AppendFloats(&out, xyz_[i].data(), 3);
    AppendFloats(&out, rgb_[i].data(), 3);
  }
  return out;
}

std::string ReconFolder::MeshBinary() const {
  std::string out;
  out.reserve(12 * (vertices_.size() + triangles_.size()));
  for (const Eigen::Vector3f& v : vertices_) AppendFloats(&out, v.data(), 3);
  for (const auto& t : triangles_) {
    const std::size_t at = out.size();
    out.resize(at + 12);
    std::memcpy(out.data() + at, t.data(), 12);
  }
  return out;
}

std::string ReconFolder::TrackJson(int point) const {
  SEMVIS_CHECK(point >= 0 && point < point_count(),
               "point " << point << " is out of range: the reconstruction has " << point_count() << " points");
  nlohmann::json observations = nlohmann::json::array();
  for (const ReconObservation& o : tracks_[point]) {
    observations.push_back({{"frame", o.frame}, {"image", o.image}, {"u", o.u}, {"v", o.v}});
  }
  const Eigen::Vector3f& p = xyz_[point];
  return nlohmann::json{{"point", point}, {"xyz", {p.x(), p.y(), p.z()}}, {"observations", observations}}.dump();
}

}  // namespace semvis
