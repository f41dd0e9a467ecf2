// `semvis dense DIR [options]`: dense reconstruction (issue 17; dense/dense.h) from a
// `semvis reconstruct` output folder DIR: its cameras.json (cameras, the image files) and
// points.ply (the disparity search ranges). Writes, atomically:
//   DIR/dense.ply                                  (dense/dense_io.h), or --output
//   DIR/height.tif, DIR/height.png                 the height map (metrology/), unless
//                                                  --no-height-map; metric reconstructions only
//   DIR/dense_mesh.ply                             the dense surface, unless --no-mesh
//   DIR/report/dense_view_*.png, DIR/report/dense.md  unless --no-report
// and one JSON summary line with "dense_points" to stdout; progress goes to stderr.
// Bad input (no such folder, a missing image, fewer than 2 frames, no pair with a baseline in the
// window, bad option): one line, exit 2. No point confirmed by two pairs: exit 1.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/core/log.h"
#include "semvis/dense/dense.h"
#include "semvis/dense/dense_io.h"
#include "semvis/dense/dense_report.h"
#include "semvis/features/features.h"
#include "semvis/metrology/height_map.h"
#include "semvis/metrology/height_map_io.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/sfm/export.h"
#include "semvis/sfm/surface_mesh.h"

namespace semvis::apps {

namespace {

// The images of the frames, by image index, as 8-bit grey (as reconstruct reads them).
std::vector<ImageU8> ReadFrameImages(const std::filesystem::path& dir, const SparseInput& in,
                                     const std::vector<std::string>& override_paths) {
  const Reconstruction& rec = in.reconstruction;
  std::vector<ImageU8> images(in.image_files.size());
  if (!override_paths.empty()) {
    SEMVIS_CHECK(override_paths.size() >= in.image_files.size(),
                 "--images: " << override_paths.size() << " given, but cameras.json uses "
                              << in.image_files.size());
    images.resize(override_paths.size());
  }
  for (const ReconstructedFrame& f : rec.frames) {
    std::filesystem::path path;
    if (!override_paths.empty()) {
      path = override_paths[f.image_index];
    } else {
      const std::string& file = in.image_files[f.image_index];
      SEMVIS_CHECK(!file.empty(), (dir / "cameras.json").string()
                                      << ": frame of image " << f.image_index
                                      << " names no file (give --images)");
      path = ResolveImagePath(dir, file);
      SEMVIS_CHECK_IO(!path.empty(), file << ": image not found (also not under " << dir.string()
                                          << "; give --images)");
    }
    images[f.image_index] = StretchToU8(ReadSemImage(path).pixels);
  }
  return images;
}

nlohmann::ordered_json Summary(const DenseResult& r, const std::filesystem::path& output,
                               double seconds) {
  nlohmann::json pairs = nlohmann::json::array();
  for (const DensePairStats& p : r.pairs) {
    pairs.push_back({{"frames", {p.frame_a, p.frame_b}},
                     {"baseline_deg", p.baseline_deg},
                     {"disparities", {p.min_disparity, p.min_disparity + p.num_disparities}},
                     {"pixels", p.pixels},
                     {"sgbm_valid", p.sgbm_valid},
                     {"lr_consistent", p.lr_consistent},
                     {"refined", p.refined},
                     {"median_sigma_px", p.median_sigma_px},
                     {"fused", p.fused},
                     {"consistency_px", p.consistency_px},
                     {"seconds", p.seconds}});
  }
  return {{"dense_points", r.points.size()},
          {"mean_consistency_px", r.mean_consistency_px},
          {"measurements", r.measurements},
          {"inconsistent", r.inconsistent},
          {"redundant", r.redundant},
          {"pairs", pairs},
          {"fusion_seconds", r.fusion_seconds},
          {"seconds", seconds},
          {"output", output.string()}};
}

// The height map on the specimen plane (metrology/), seen from the middle frame's side:
// DIR/height.tif (32-bit float metres, the pixel size in its metadata) and DIR/height.png.
// Only for a metric reconstruction: in pixels a height map has no scale.
nlohmann::ordered_json WriteHeightMap(const std::filesystem::path& dir, const Reconstruction& rec,
                                      const DenseResult& result) {
  if (rec.units != "m") {
    LogWarning("no height map: the reconstruction is in pixels (give reconstruct --pixel-size)");
    return {{"written", false}, {"reason", "the reconstruction is in pixels"}};
  }
  std::vector<Eigen::Vector3d> points;
  points.reserve(result.points.size());
  for (const DensePoint& p : result.points) points.push_back(p.position);
  HeightMapOptions options;
  options.toward_viewer = -rec.frames[rec.frames.size() / 2].camera_from_world.row(2).transpose();
  const HeightMapResult map = BuildHeightMap(points, options);
  if (!map.plane.warning.empty()) LogWarning("height map: " + map.plane.warning);
  WriteHeightTiff(dir / "height.tif", map.map);
  WriteHeightPng(dir / "height.png", map.map);
  return {{"written", true},
          {"file", (dir / "height.tif").string()},
          {"width", map.map.height_m.width()},
          {"height", map.map.height_m.height()},
          {"pixel_size_m", map.map.pixel_size_m},
          {"filled_pixels", map.filled_pixels},
          {"empty_pixels", map.empty_pixels},
          {"plane_warning", map.plane.warning}};
}

// The surface of the dense cloud (sfm/surface_mesh.h: bounded Poisson), the points' normals as
// their view directions: DIR/dense_mesh.ply. reconstruct's mesh.ply (of the sparse points) is
// left as it is. A surface that cannot be made is a note in the summary, not an error.
nlohmann::ordered_json WriteDenseMesh(const std::filesystem::path& dir, const DenseResult& result) {
  std::vector<Eigen::Vector3d> points, toward_viewer;
  for (const DensePoint& p : result.points) {
    points.push_back(p.position);
    toward_viewer.push_back(p.normal.cast<double>());
  }
  const SurfaceMeshResult mesh = ReconstructSurfaceMesh(points, toward_viewer, SurfaceMeshOptions{});
  if (!mesh.ok) {
    LogWarning("dense mesh: " + mesh.message);
    return {{"written", false}, {"reason", mesh.message}};
  }
  WriteMeshPly(dir / "dense_mesh.ply", mesh.mesh, PlyFormat::kBinary);
  return {{"written", true},
          {"file", (dir / "dense_mesh.ply").string()},
          {"triangles", mesh.triangles},
          {"watertight", mesh.watertight}};
}

}  // namespace

int RunDense(int argc, char** argv) {
  CLI::App app(
      "Dense reconstruction from a `semvis reconstruct` result: stereo pairs from the sparse "
      "cameras, affine (or stereoRectify) rectification, pre-filter + OpenCV SGBM, left-right "
      "check, sub-pixel refinement, triangulation with sigmas, multi-view fusion (>= 2 pairs "
      "agree). Writes DIR/dense.ply, the height map DIR/height.tif (+ .png), the surface "
      "DIR/dense_mesh.ply and DIR/report/dense_*; prints one JSON summary line.",
      "semvis dense");
  std::string dir_arg, output;
  std::vector<std::string> image_paths;
  DenseOptions o;
  std::string prefilter = ToString(o.prefilter);
  bool no_report = false;
  app.add_option("dir", dir_arg, "output folder of semvis reconstruct")->required();
  app.add_option("-o,--output", output, "dense PLY (default DIR/dense.ply)");
  app.add_option("--images", image_paths,
                 "the series' images, in the order given to reconstruct (default: cameras.json's files)");
  app.add_option("--prefilter", prefilter, "before SGBM: local normalisation, rank transform or none")
      ->check(CLI::IsMember({"normalize", "rank", "none"}))
      ->capture_default_str();
  app.add_option("--min-baseline", o.min_baseline_deg, "smallest pair angle, degrees")->capture_default_str();
  app.add_option("--max-baseline", o.max_baseline_deg, "largest pair angle, degrees")->capture_default_str();
  app.add_option("--max-gap", o.max_frame_gap, "pair frames at most N apart in the series")->capture_default_str();
  app.add_option("--pairs-per-frame", o.max_pairs_per_frame, "pairs with each frame as the left image")
      ->capture_default_str();
  app.add_option("--block-size", o.block_size, "SGBM block size (odd)")->capture_default_str();
  app.add_option("--min-pairs", o.min_agreeing_pairs, "pairs that must agree on a point")->capture_default_str();
  app.add_option("--threads", o.threads, "worker threads (0: all cores)")->capture_default_str();
  app.add_flag("--no-report", no_report, "do not write DIR/report/dense_*");
  bool no_height_map = false, no_mesh = false;
  app.add_flag("--no-height-map", no_height_map, "do not write DIR/height.tif and DIR/height.png");
  app.add_flag("--no-mesh", no_mesh, "do not write DIR/dense_mesh.ply");
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  o.prefilter = prefilter == "rank"   ? DensePrefilter::kRank
                : prefilter == "none" ? DensePrefilter::kNone
                                      : DensePrefilter::kLocalNormalization;
  SEMVIS_CHECK(o.Check(), o.Problem());
  const std::filesystem::path dir(dir_arg);
  SEMVIS_CHECK_IO(std::filesystem::is_directory(dir), dir_arg << ": not a folder");
  const std::filesystem::path out_path = output.empty() ? dir / "dense.ply" : std::filesystem::path(output);

  const auto start = std::chrono::steady_clock::now();
  const SparseInput in = ReadSparseResult(dir);
  SEMVIS_CHECK(in.reconstruction.frames.size() >= 2,
               (dir / "cameras.json").string() << ": " << in.reconstruction.frames.size()
                                               << " usable frame(s); dense matching needs 2");
  const std::vector<ImageU8> images = ReadFrameImages(dir, in, image_paths);
  const DenseResult result = RunDense(in.reconstruction, images, o);
  SEMVIS_CHECK(result.status != DenseStatus::kTooFewFrames && result.status != DenseStatus::kNoBaseline,
               dir_arg << ": " << result.reason);
  SEMVIS_CHECK_RUNTIME(result.ok(), dir_arg << ": dense reconstruction failed: " << result.reason);
  WriteDensePly(out_path, result, in.reconstruction.units);
  const nlohmann::ordered_json height =
      no_height_map ? nlohmann::ordered_json{{"written", false}, {"reason", "--no-height-map"}}
                    : WriteHeightMap(dir, in.reconstruction, result);
  const nlohmann::ordered_json mesh = no_mesh
                                          ? nlohmann::ordered_json{{"written", false}, {"reason", "--no-mesh"}}
                                          : WriteDenseMesh(dir, result);
  if (!no_report) WriteDenseReport(dir / "report", in.reconstruction, result);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const ImageU8& first = images[in.reconstruction.frames[0].image_index];
  LogInfo("dense: " + std::to_string(in.reconstruction.frames.size()) + " frames of " +
          std::to_string(first.width()) + "x" + std::to_string(first.height()) + ", prefilter " +
          prefilter + ": wrote " + std::to_string(result.points.size()) + " points to " +
          out_path.string());
  nlohmann::ordered_json summary = Summary(result, out_path, seconds);
  summary["height_map"] = height;
  summary["mesh"] = mesh;
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
