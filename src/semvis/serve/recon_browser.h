// A `semvis reconstruct` output folder for the viewer's reconstruction browser (issue 18):
// points.ply (ASCII: x y z red green blue ...; sfm/export.h), mesh.ply (optional, any PLY that
// sfm's ParseMeshPly reads), cameras.json ("units", "frames"), and colmap/images.txt
// (optional) for each point's observations. Points3D ids are the points' 1-based order in
// points.ply (sfm/export.h writes both from one list).
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace semvis {

struct ReconObservation {
  int frame = 0;       // image index (COLMAP IMAGE_ID - 1)
  std::string image;   // the image's name in images.txt
  double u = 0, v = 0; // our pixels ((0, 0) the top-left pixel's centre; COLMAP's less 0.5)
};

class ReconFolder {
 public:
  // Throws IoError naming the file for a missing folder, points.ply or cameras.json, and
  // InvalidArgument naming the file and line for a malformed one.
  explicit ReconFolder(const std::filesystem::path& dir);

  const std::filesystem::path& dir() const { return dir_; }
  int point_count() const { return static_cast<int>(xyz_.size()); }
  bool has_mesh() const { return !triangles_.empty(); }
  bool has_tracks() const { return has_tracks_; }
  // {"points", "has_mesh", "vertices", "triangles", "units", "centre", "radius", "has_tracks",
  //  "cameras": [{"image", "file", "rotation", "translation_px", "scale", "angle_deg",
  //               "direction"}]}
  std::string SummaryJson() const;
  // Little-endian float32: x y z r g b (0..1) per point.
  std::string PointsBinary() const;
  // Little-endian float32 x y z per vertex, then uint32 a b c per triangle.
  std::string MeshBinary() const;
  // {"point", "xyz", "observations": [{"frame", "image", "u", "v"}]}; throws InvalidArgument
  // for an index out of range.
  std::string TrackJson(int point) const;

 private:
  void ReadPoints(const std::filesystem::path& file);
  void ReadTracks(const std::filesystem::path& file);

  std::filesystem::path dir_;
  std::vector<Eigen::Vector3f> xyz_, rgb_;
  std::vector<Eigen::Vector3f> vertices_;
  std::vector<Eigen::Matrix<std::uint32_t, 3, 1>> triangles_;
  std::string cameras_json_;  // the "cameras" array, serialised
  std::string units_ = "px";
  std::vector<std::vector<ReconObservation>> tracks_;
  bool has_tracks_ = false;
};

}  // namespace semvis
