#include "semvis/sfm/export.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {

std::string PointsPlyText(const Reconstruction& reconstruction) {
  std::string out;
  out.reserve(64 + reconstruction.points.size() * 80);
  out += "ply\nformat ascii 1.0\ncomment semvis reconstruct, units: " + reconstruction.units + "\n";
  out += "element vertex " + std::to_string(reconstruction.points.size()) + "\n";
  out +=
      "property double x\nproperty double y\nproperty double z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property float reprojection_error\nproperty int track_length\nend_header\n";
  char line[256];
  for (const ReconstructedPoint& p : reconstruction.points) {
    std::snprintf(line, sizeof(line), "%.9g %.9g %.9g %d %d %d %.4g %d\n", p.position.x(),
                  p.position.y(), p.position.z(), p.colour.r, p.colour.g, p.colour.b,
                  p.reprojection_error_px, p.track_length);
    out += line;
  }
  return out;
}

void WritePointsPly(const std::filesystem::path& path, const Reconstruction& reconstruction) {
  WriteFileAtomic(path, PointsPlyText(reconstruction));
}

std::string CamerasJsonText(const Reconstruction& rec,
                            const std::vector<std::string>& image_names) {
  constexpr double kDeg = 180.0 / std::numbers::pi;
  nlohmann::json j;
  j["units"] = rec.units;
  j["world_unit_m"] = rec.world_unit_m;
  j["camera_model"] = rec.camera_model;
  if (rec.camera_model == "perspective") j["focal_length_px"] = rec.focal_length_px;
  j["rms_px"] = rec.rms_px;
  j["affine_rms_px"] = rec.affine_rms_px;
  j["orthonormality_rms"] = rec.orthonormality_rms;
  j["points"] = rec.points.size();
  j["axis"] = {rec.axis.x(), rec.axis.y(), rec.axis.z()};
  j["axis_rms_deg"] = rec.axis_rms_rad * kDeg;
  j["note"] = rec.message;
  nlohmann::json frames = nlohmann::json::array();
  for (const ReconstructedFrame& f : rec.frames) {
    nlohmann::json frame;
    frame["image"] = f.image_index;
    if (f.image_index >= 0 && f.image_index < static_cast<int>(image_names.size())) {
      frame["file"] = image_names[f.image_index];
    }
    nlohmann::json r = nlohmann::json::array();
    for (int row = 0; row < 3; ++row) {
      r.push_back(
          {f.camera_from_world(row, 0), f.camera_from_world(row, 1), f.camera_from_world(row, 2)});
    }
    frame["rotation"] = r;
    frame["translation_px"] = {f.translation_px.x(), f.translation_px.y()};
    if (rec.camera_model == "perspective")
      frame["translation"] = {f.translation.x(), f.translation.y(), f.translation.z()};
    frame["scale"] = f.scale;
    frame["angle_deg"] = f.angle_rad * kDeg;
    frame["observations"] = f.observations;
    frame["rms_px"] = f.rms_px;
    frames.push_back(frame);
  }
  j["frames"] = frames;
  j["left_out_images"] = rec.left_out_frames;
  nlohmann::json rounds = nlohmann::json::array();
  for (const OutlierRound& r : rec.rounds) {
    rounds.push_back({{"threshold_px", r.threshold_px},
                      {"observations_removed", r.observations_removed},
                      {"points_removed", r.points_removed},
                      {"rms_px", r.rms_px}});
  }
  j["outlier_rounds"] = rounds;
  nlohmann::json pairs = nlohmann::json::array();
  for (const PairMatches& p : rec.pairs) {
    pairs.push_back({{"a", p.frame_a},
                     {"b", p.frame_b},
                     {"putative", p.putative},
                     {"after_ransac", p.after_ransac},
                     {"after_distance", p.after_distance},
                     {"ok", p.ok}});
  }
  j["pairs"] = pairs;
  j["keypoints_per_image"] = rec.keypoints_per_frame;
  j["tracks"] = rec.tracks;
  j["tracks_rejected_conflicting"] = rec.tracks_rejected_conflicting;
  j["missing_fraction"] = rec.missing_fraction;
  return j.dump(2) + "\n";
}

void WriteCamerasJson(const std::filesystem::path& path, const Reconstruction& reconstruction,
                      const std::vector<std::string>& image_names) {
  WriteFileAtomic(path, CamerasJsonText(reconstruction, image_names));
}

namespace {

std::string FileName(const std::vector<std::string>& image_names, int index) {
  if (index >= 0 && index < static_cast<int>(image_names.size())) {
    const std::string name = std::filesystem::path(image_names[index]).filename().string();
    if (!name.empty()) return name;
  }
  return "frame_" + std::to_string(index);
}

}  // namespace

std::string MeshPlyBytes(const TriangleMesh& mesh, PlyFormat format) {
  std::string out = "ply\nformat ";
  out += format == PlyFormat::kBinary ? "binary_little_endian" : "ascii";
  out += " 1.0\ncomment semvis reconstruct: Poisson surface\nelement vertex " +
         std::to_string(mesh.vertices.size()) +
         "\nproperty double x\nproperty double y\nproperty double z\nelement face " +
         std::to_string(mesh.triangles.size()) +
         "\nproperty list uchar int vertex_indices\nend_header\n";
  char line[128];
  for (const Eigen::Vector3d& v : mesh.vertices) {
    if (format == PlyFormat::kBinary) {
      for (int k = 0; k < 3; ++k) AppendLittleEndian(out, v[k]);
    } else {
      // Shortest text that reads back to the same double (%.9g would not: 1.79769313e308
      // overflows), so that ParseMeshPly returns the mesh bit for bit.
      for (int k = 0; k < 3; ++k) {
        const auto [end, ec] = std::to_chars(line, line + sizeof(line), v[k]);
        out.append(line, end);
        out += k < 2 ? ' ' : '\n';
      }
    }
  }
  for (const Eigen::Vector3i& t : mesh.triangles) {
    if (format == PlyFormat::kBinary) {
      AppendLittleEndian(out, static_cast<std::uint8_t>(3));
      for (int k = 0; k < 3; ++k) AppendLittleEndian(out, static_cast<std::int32_t>(t[k]));
    } else {
      std::snprintf(line, sizeof(line), "3 %d %d %d\n", t.x(), t.y(), t.z());
      out += line;
    }
  }
  return out;
}

void WriteMeshPly(const std::filesystem::path& path, const TriangleMesh& mesh, PlyFormat format) {
  WriteFileAtomic(path, MeshPlyBytes(mesh, format));
}

bool ColmapExportOptions::Check() const {
  return image_width > 0 && image_height > 0 && max_perspective_error_px > 0 &&
         std::isfinite(max_perspective_error_px);
}

ColmapModel MakeColmapModel(const Reconstruction& rec, const MeasurementMatrix* observations,
                            const std::vector<std::string>& image_names,
                            const ColmapExportOptions& options) {
  SEMVIS_CHECK(options.Check(), "COLMAP export: invalid options (image size "
                                    << options.image_width << "x" << options.image_height
                                    << ", error bound " << options.max_perspective_error_px
                                    << " px)");
  const int frames = static_cast<int>(rec.frames.size());
  const int points = static_cast<int>(rec.points.size());
  SEMVIS_CHECK(frames > 0 && points > 0, "COLMAP export: the reconstruction has "
                                             << frames << " frames and " << points << " points");
  if (observations != nullptr) {
    SEMVIS_CHECK(observations->m.rows() == 2 * frames && observations->m.cols() == points &&
                     observations->w.rows() == 2 * frames && observations->w.cols() == points,
                 "COLMAP export: observations are " << observations->m.rows() << "x"
                     << observations->m.cols() << ", need " << 2 * frames << "x" << points);
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const ReconstructedPoint& p : rec.points) centre += p.position;
  centre /= points;
  double radius = 0;
  for (const ReconstructedPoint& p : rec.points) radius = std::max(radius, (p.position - centre).norm());
  radius = std::max(radius, 1e-12 * std::max(1.0, centre.norm()));

  const bool perspective = rec.camera_model == "perspective";
  SEMVIS_CHECK(!perspective || (rec.focal_length_px > 0 && std::isfinite(rec.focal_length_px)),
               "COLMAP export: perspective reconstruction with focal length "
                   << rec.focal_length_px << " px");
  ColmapModel model;
  std::ostringstream cameras, images, points3d;
  cameras.precision(17);
  images.precision(17);
  points3d.precision(17);
  cameras << "# Camera list with one line of data per camera:\n"
             "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
             "# semvis: scaled-orthographic frames as PINHOLE cameras far away (bound "
          << options.max_perspective_error_px << " px)\n# Number of cameras: " << frames << "\n";
  images << "# Image list with two lines of data per image:\n"
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
            "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: " << frames << "\n";
  // track[p]: (image id, index in that image's POINTS2D) of every observation of point p.
  std::vector<std::vector<std::pair<int, int>>> track(points);
  for (int f = 0; f < frames; ++f) {
    const ReconstructedFrame& frame = rec.frames[f];
    const Eigen::Matrix3d& r = frame.camera_from_world;
    SEMVIS_CHECK(r.allFinite() && std::abs(r.determinant() - 1.0) < 1e-6 &&
                     (r * r.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-6,
                 "COLMAP export: frame " << f << " has no proper rotation");
    SEMVIS_CHECK(perspective || (frame.scale > 0 && std::isfinite(frame.scale)),
                 "COLMAP export: frame " << f << " has scale " << frame.scale);
    const double s = frame.scale;
    double focal_px = rec.focal_length_px;
    // Perspective frames are COLMAP's model already: principal point at the image centre.
    Eigen::Vector2d principal(0.5 * options.image_width, 0.5 * options.image_height);
    Eigen::Vector3d translation = frame.translation;
    if (!perspective) {
      const double distance = radius + s * radius * radius / (2 * options.max_perspective_error_px);
      model.camera_distance.push_back(distance);
      model.max_error_bound_px =
          std::max(model.max_error_bound_px, s * radius * radius / (2 * (distance - radius)));
      principal = frame.Project(centre) + Eigen::Vector2d(0.5, 0.5);
      translation = -r * centre + Eigen::Vector3d(0, 0, distance);
      focal_px = s * distance;
    }
    const int id = f + 1;
    cameras << id << " PINHOLE " << options.image_width << " " << options.image_height << " "
            << focal_px << " " << focal_px << " " << principal.x() << " " << principal.y()
            << "\n";
    Eigen::Quaterniond q(r);
    q.normalize();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    images << id << " " << q.w() << " " << q.x() << " " << q.y() << " " << q.z() << " "
           << translation.x() << " " << translation.y() << " " << translation.z() << " " << id
           << " " << FileName(image_names, frame.image_index) << "\n";
    int index = 0;
    if (observations != nullptr) {
      for (int p = 0; p < points; ++p) {
        if (observations->w(2 * f, p) == 0) continue;
        images << (index ? " " : "") << observations->m(2 * f, p) + 0.5 << " "
               << observations->m(2 * f + 1, p) + 0.5 << " " << p + 1;
        track[p].emplace_back(id, index++);
      }
    }
    images << "\n";
  }
  points3d << "# 3D point list with one line of data per point:\n"
              "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
              "# Number of points: " << points << "\n";
  for (int p = 0; p < points; ++p) {
    const ReconstructedPoint& point = rec.points[p];
    points3d << p + 1 << " " << point.position.x() << " " << point.position.y() << " "
             << point.position.z() << " " << int{point.colour.r} << " " << int{point.colour.g}
             << " " << int{point.colour.b} << " " << point.reprojection_error_px;
    for (const auto& [image, index] : track[p]) points3d << " " << image << " " << index;
    points3d << "\n";
  }
  model.cameras_txt = cameras.str();
  model.images_txt = images.str();
  model.points3d_txt = points3d.str();
  return model;
}

void WriteColmapModel(const std::filesystem::path& dir, const ColmapModel& model) {
  CreateDirectories(dir);
  WriteFileAtomic(dir / "cameras.txt", model.cameras_txt);
  WriteFileAtomic(dir / "images.txt", model.images_txt);
  WriteFileAtomic(dir / "points3D.txt", model.points3d_txt);
}


// ---- PLY reader -------------------------------------------------------------------------

std::string PlyReadOptions::Problem() const {
  if (max_vertices < 1) return "max_vertices " + std::to_string(max_vertices) + " (expected >= 1)";
  if (max_faces < 1) return "max_faces " + std::to_string(max_faces) + " (expected >= 1)";
  return "";
}

void PlyReadOptions::Check() const {
  const std::string problem = Problem();
  SEMVIS_CHECK(problem.empty(), "PlyReadOptions: " << problem);
}

namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

std::optional<PlyType> ParsePlyType(std::string_view name) {
  static const std::pair<const char*, PlyType> kTypes[] = {
      {"char", PlyType::kInt8},     {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},   {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16}, {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},   {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32}, {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [spelling, type] : kTypes) {
    if (name == spelling) return type;
  }
  return std::nullopt;
}

std::size_t PlyTypeBytes(PlyType type) {
  switch (type) {
    case PlyType::kInt8: case PlyType::kUint8: return 1;
    case PlyType::kInt16: case PlyType::kUint16: return 2;
    case PlyType::kInt32: case PlyType::kUint32: case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 8;
}

bool IsIntegerType(PlyType type) { return type != PlyType::kFloat32 && type != PlyType::kFloat64; }

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat64;
  std::optional<PlyType> list_count;  // set for "property list COUNT TYPE name"
};

struct PlyElement {
  std::string name;
  std::size_t count = 0;
  std::vector<PlyProperty> properties;
};

struct PlyHeader {
  bool binary = false;
  std::vector<PlyElement> elements;
  std::size_t body = 0;  // offset of the first byte after "end_header\n"
};

std::vector<std::string_view> Words(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) words.push_back(line.substr(i, j - i));
    i = j;
  }
  return words;
}

PlyHeader ParsePlyHeader(std::string_view bytes, std::string_view source,
                         const PlyReadOptions& options) {
  SEMVIS_CHECK(bytes.substr(0, 4) == "ply\n" || bytes.substr(0, 5) == "ply\r\n",
               source << ": not a PLY file (no \"ply\" line)");
  PlyHeader header;
  bool format_seen = false;
  std::size_t pos = bytes.find('\n') + 1;
  for (int line_number = 2;; ++line_number) {
    const std::size_t end = bytes.find('\n', pos);
    SEMVIS_CHECK(end != std::string_view::npos, source << ": PLY header without end_header");
    const std::vector<std::string_view> w = Words(bytes.substr(pos, end - pos));
    pos = end + 1;
    const auto bad = [&](const char* what) {
      SEMVIS_CHECK(false, source << ":" << line_number << ": PLY header: " << what);
    };
    if (w.empty() || w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "end_header") break;
    if (w[0] == "format") {
      if (w.size() != 3 || w[2] != "1.0") bad("expected \"format ascii|binary_little_endian 1.0\"");
      if (w[1] != "ascii" && w[1] != "binary_little_endian") {
        bad("only ascii and binary_little_endian are read");
      }
      header.binary = w[1] == "binary_little_endian";
      format_seen = true;
    } else if (w[0] == "element") {
      if (w.size() != 3) bad("expected \"element NAME COUNT\"");
      PlyElement element;
      element.name = std::string(w[1]);
      const auto [ptr, ec] = std::from_chars(w[2].data(), w[2].data() + w[2].size(), element.count);
      if (ec != std::errc() || ptr != w[2].data() + w[2].size()) bad("bad element count");
      const std::size_t limit = element.name == "face" ? options.max_faces : options.max_vertices;
      if (element.count > limit) {
        SEMVIS_CHECK(false, source << ":" << line_number << ": " << element.count << " "
                                   << element.name << " elements, more than the limit of " << limit);
      }
      header.elements.push_back(std::move(element));
    } else if (w[0] == "property") {
      if (header.elements.empty()) bad("property before any element");
      PlyProperty property;
      if (w.size() == 5 && w[1] == "list") {
        property.list_count = ParsePlyType(w[2]);
        const std::optional<PlyType> type = ParsePlyType(w[3]);
        if (!property.list_count || !type || !IsIntegerType(*property.list_count)) {
          bad("bad list property types");
        }
        property.type = *type;
        property.name = std::string(w[4]);
      } else if (w.size() == 3) {
        const std::optional<PlyType> type = ParsePlyType(w[1]);
        if (!type) bad("unknown property type");
        property.type = *type;
        property.name = std::string(w[2]);
      } else {
        bad("expected \"property TYPE NAME\" or \"property list COUNT TYPE NAME\"");
      }
      header.elements.back().properties.push_back(std::move(property));
    } else {
      bad("unknown keyword");
    }
  }
  SEMVIS_CHECK(format_seen, source << ": PLY header without a format line");
  header.body = pos;
  return header;
}

// Reads values one after another from the body, ASCII or little-endian binary.
class PlyValues {
 public:
  PlyValues(std::string_view body, bool binary, std::string_view source)
      : body_(body), binary_(binary), source_(source) {}

  double Next(PlyType type) {
    return binary_ ? NextBinary(type) : NextAscii(type);
  }
  std::size_t Remaining() const { return body_.size() - pos_; }

 private:
  template <typename T>
  double Load() {
    SEMVIS_CHECK(Remaining() >= sizeof(T), source_ << ": PLY data truncated");
    T value;
    std::memcpy(&value, body_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return static_cast<double>(value);
  }
  double NextBinary(PlyType type) {
    static_assert(std::endian::native == std::endian::little, "PLY reader assumes little endian");
    switch (type) {
      case PlyType::kInt8: return Load<std::int8_t>();
      case PlyType::kUint8: return Load<std::uint8_t>();
      case PlyType::kInt16: return Load<std::int16_t>();
      case PlyType::kUint16: return Load<std::uint16_t>();
      case PlyType::kInt32: return Load<std::int32_t>();
      case PlyType::kUint32: return Load<std::uint32_t>();
      case PlyType::kFloat32: return Load<float>();
      case PlyType::kFloat64: return Load<double>();
    }
    return 0;
  }
  double NextAscii(PlyType type) {
    while (pos_ < body_.size() && std::isspace(static_cast<unsigned char>(body_[pos_]))) ++pos_;
    std::size_t end = pos_;
    while (end < body_.size() && !std::isspace(static_cast<unsigned char>(body_[end]))) ++end;
    SEMVIS_CHECK(end > pos_, source_ << ": PLY data truncated");
    SEMVIS_CHECK(end - pos_ <= 64, source_ << ": PLY data: not a number");
    const std::string token(body_.substr(pos_, end - pos_));
    pos_ = end;
    char* stop = nullptr;
    const double value = std::strtod(token.c_str(), &stop);
    SEMVIS_CHECK(stop == token.c_str() + token.size(), source_ << ": PLY data: not a number");
    SEMVIS_CHECK(!IsIntegerType(type) || value == std::floor(value),
                 source_ << ": PLY data: expected an integer");
    return value;
  }

  std::string_view body_;
  bool binary_;
  std::string_view source_;
  std::size_t pos_ = 0;
};

// The smallest number of body bytes `count` elements can take: a bound for allocations.
std::size_t MinElementBytes(const PlyElement& element, bool binary) {
  std::size_t bytes = 0;
  for (const PlyProperty& p : element.properties) {
    bytes += binary ? PlyTypeBytes(p.list_count.value_or(p.type)) : 2;
  }
  return std::max<std::size_t>(bytes, 1);
}

// A list property's values, read and dropped; each takes at least one byte, so a count
// beyond the bytes left is an error before any loop.
void SkipList(PlyValues& values, const PlyProperty& p, std::string_view where) {
  const double n = values.Next(*p.list_count);
  SEMVIS_CHECK(n >= 0 && n <= static_cast<double>(values.Remaining()),
               where << ": list length " << n << " does not fit the data");
  for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) values.Next(p.type);
}

void SkipElement(PlyValues& values, const PlyElement& element, std::string_view source) {
  for (const PlyProperty& p : element.properties) {
    if (p.list_count) {
      SkipList(values, p, std::string(source) + ": " + element.name);
    } else {
      values.Next(p.type);
    }
  }
}

Eigen::Vector3d ReadVertex(PlyValues& values, const PlyElement& element, std::size_t index,
                           std::string_view source) {
  Eigen::Vector3d v = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  for (const PlyProperty& p : element.properties) {
    if (p.list_count) {
      SkipList(values, p, std::string(source) + ": vertex " + std::to_string(index));
      continue;
    }
    const double x = values.Next(p.type);
    const int axis = p.name == "x" ? 0 : p.name == "y" ? 1 : p.name == "z" ? 2 : -1;
    if (axis >= 0) v[axis] = x;
  }
  SEMVIS_CHECK(v.allFinite(), source << ": vertex " << index << ": x, y, z must be finite numbers");
  return v;
}

Eigen::Vector3i ReadFace(PlyValues& values, const PlyElement& element, std::size_t index,
                         std::size_t vertices, std::string_view source) {
  Eigen::Vector3i t(-1, -1, -1);
  bool seen = false;
  for (const PlyProperty& p : element.properties) {
    const bool indices = p.name == "vertex_indices" || p.name == "vertex_index";
    if (!p.list_count) {
      values.Next(p.type);
      continue;
    }
    const double n = values.Next(*p.list_count);
    if (indices) {
      SEMVIS_CHECK(n == 3, source << ": face " << index << ": " << n
                                  << " vertices (only triangles are read)");
      for (int k = 0; k < 3; ++k) {
        const double i = values.Next(p.type);
        SEMVIS_CHECK(i >= 0 && i < static_cast<double>(vertices) && i == std::floor(i),
                     source << ": face " << index << ": vertex index " << i << " not in 0.."
                            << vertices);
        t[k] = static_cast<int>(i);
      }
      seen = true;
    } else {
      SEMVIS_CHECK(n >= 0 && n <= static_cast<double>(values.Remaining()),
                   source << ": face " << index << ": list length " << n
                          << " does not fit the data");
      for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) values.Next(p.type);
    }
  }
  SEMVIS_CHECK(seen, source << ": face element without a vertex_indices list");
  return t;
}

}  // namespace

TriangleMesh ParseMeshPly(std::string_view bytes, std::string_view source,
                          const PlyReadOptions& options) {
  options.Check();
  const PlyHeader header = ParsePlyHeader(bytes, source, options);
  PlyValues values(bytes.substr(header.body), header.binary, source);
  TriangleMesh mesh;
  bool vertices_read = false;
  for (const PlyElement& element : header.elements) {
    SEMVIS_CHECK(element.count <= values.Remaining() / MinElementBytes(element, header.binary),
                 source << ": " << element.count << " " << element.name
                        << " elements do not fit the " << values.Remaining() << " bytes left");
    const bool vertex = element.name == "vertex", face = element.name == "face";
    SEMVIS_CHECK(!face || vertices_read, source << ": face element before the vertex element");
    if (vertex) mesh.vertices.reserve(element.count);
    if (face) mesh.triangles.reserve(element.count);
    for (std::size_t i = 0; i < element.count; ++i) {
      if (vertex) {
        mesh.vertices.push_back(ReadVertex(values, element, i, source));
      } else if (face) {
        mesh.triangles.push_back(ReadFace(values, element, i, mesh.vertices.size(), source));
      } else {
        SkipElement(values, element, source);
      }
    }
    vertices_read = vertices_read || vertex;
  }
  return mesh;
}

}  // namespace semvis
