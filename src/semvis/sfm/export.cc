#include "semvis/sfm/export.h"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <sstream>

#include <nlohmann/json.hpp>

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

}  // namespace semvis
