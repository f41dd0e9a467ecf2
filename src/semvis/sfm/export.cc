#include "semvis/sfm/export.h"

#include <Eigen/Geometry>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <numbers>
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

template <typename T>
void AppendLittleEndian(std::string& out, T value) {
  static_assert(std::endian::native == std::endian::little, "PLY writer assumes little endian");
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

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
      std::snprintf(line, sizeof(line), "%.9g %.9g %.9g\n", v.x(), v.y(), v.z());
      out += line;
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

}  // namespace semvis
