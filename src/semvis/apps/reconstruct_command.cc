// `semvis reconstruct [--camera parallel|perspective|auto] [--pixel-size M] [--focal-length PX]
// [--window W] [--threads N] [--no-mesh] [--mesh-points N] [--mesh-cpu-s S] [--mesh-memory-mb
// MB] [--no-report] [--ascii-mesh] -o DIR IMAGES...`: structure from motion of an SEM series
// (thesis secs. 5.1, 5.3; sfm/pipeline.h).
// Writes, each file atomically and as soon as it is ready, in this order:
//   DIR/points.ply, DIR/cameras.json         (sfm/export.h)
//   DIR/colmap/{cameras,images,points3D}.txt  COLMAP text model (sfm/export.h)
//   DIR/mesh.ply                              Poisson surface (sfm/surface_mesh.h), unless --no-mesh
//   DIR/report/*.png, DIR/report/report.md    figures and summary (sfm/report.h), unless --no-report
// (the first three again after the mesh when the depth order it settles mirrors the cloud),
// and one JSON summary line to stdout; progress and notes go to stderr. The same images and
// options give the same files, byte for byte, for any --threads. When the surface cannot be
// made (or its budget is spent), mesh.ply is absent and the summary's "mesh" says why.
// Scale: --pixel-size, else the pixel size in the first image's SEM metadata, else pixels.
// perspective: the affine result refined as pinhole cameras (sfm/pipeline.h), focal
// length from --focal-length, else from the first image's magnification and working distance.
// Bad input (fewer than 3 images, unreadable file, different sizes, bad option): one line,
// exit 2; a reconstruction that fails at run time: exit 1. A failed mesh is a warning.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/apps/python_plots.h"
#include "semvis/calib/calibration_source.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/log.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/features/features.h"
#include "semvis/sfm/export.h"
#include "semvis/sfm/pipeline.h"
#include "semvis/sfm/report.h"
#include "semvis/sfm/surface_mesh.h"

namespace semvis::apps {

namespace {

struct Series {
  std::vector<ImageU8> images;
  SemMetadata first_metadata;
};

// The images as 8-bit grey (StretchToU8), all of one size, and the first one's SEM metadata.
Series ReadSeries(const std::vector<std::string>& paths) {
  Series series;
  std::vector<ImageU8>& images = series.images;
  for (std::size_t i = 0; i < paths.size(); ++i) {
    const SemImage image = ReadSemImage(paths[i]);
    if (!images.empty()) {
      SEMVIS_CHECK(
          image.pixels.width() == images[0].width() && image.pixels.height() == images[0].height(),
          paths[i] << ": image is " << image.pixels.width() << "x" << image.pixels.height()
                   << ", but " << paths[0] << " is " << images[0].width() << "x"
                   << images[0].height());
    }
    if (i == 0) series.first_metadata = image.metadata;
    images.push_back(StretchToU8(image.pixels));
    LogProgress("reading", static_cast<long>(i + 1), static_cast<long>(paths.size()));
  }
  EndProgress();
  return series;
}

// What to write besides points.ply, cameras.json and colmap/.
struct Outputs {
  bool ascii_mesh = false;
  bool mesh = true;    // mesh.ply (when the mesh succeeded), and the mesh in the report
  bool report = true;  // report/
};

// points.ply, cameras.json and colmap/, each atomically.
void WriteSparseOutputs(const std::filesystem::path& dir, const Reconstruction& rec,
                        const std::vector<std::string>& paths, int width, int height) {
  CreateDirectories(dir);
  WritePointsPly(dir / "points.ply", rec);
  WriteCamerasJson(dir / "cameras.json", rec, paths);
  ColmapExportOptions colmap_options;
  colmap_options.image_width = width;
  colmap_options.image_height = height;
  const ColmapModel colmap = MakeColmapModel(rec, &rec.observations, paths, colmap_options);
  WriteColmapModel(dir / "colmap", colmap);
}

void WriteReportOutputs(const std::filesystem::path& dir, const Reconstruction& rec,
                        const std::vector<std::string>& paths, const SurfaceMeshResult& mesh,
                        const DepthOrder& depth_order, const Outputs& outputs) {
  LogInfo("drawing the report");
  ReportExtras extras;
  extras.observations = &rec.observations;
  extras.image_names = paths;
  // Figs. 5.14 and 5.15 by matplotlib (python_plots.h); the raster figures without Python.
  extras.draw_figure = [](const std::string& kind, const std::filesystem::path& data,
                          const std::filesystem::path& png) {
    PythonPlotRequest figure;
    figure.kind = kind;
    figure.inputs = {data};
    figure.output = png;
    return DrawWithPython(figure);
  };
  if (outputs.mesh) {
    extras.mesh = &mesh;
    extras.depth_order = &depth_order;
  }
  WriteReport(dir / "report", rec, ReportOptions{}, extras);
}

// The one JSON line on stdout.
nlohmann::ordered_json Summary(const std::filesystem::path& dir, const Reconstruction& rec,
                               std::size_t images, const SurfaceMeshResult& mesh,
                               const DepthOrder& depth_order, const Outputs& outputs) {
  constexpr double kDeg = 180.0 / std::numbers::pi;
  nlohmann::json angles = nlohmann::json::array();
  for (const ReconstructedFrame& f : rec.frames)
    angles.push_back(std::round(f.angle_rad * kDeg * 1e4) / 1e4);
  nlohmann::ordered_json summary = {{"images", images},
                                    {"frames", rec.frames.size()},
                                    {"left_out", rec.left_out_frames},
                                    {"points", rec.points.size()},
                                    {"rms_px", rec.rms_px},
                                    {"affine_rms_px", rec.affine_rms_px},
                                    {"units", rec.units},
                                    {"angles_deg", angles},
                                    {"axis_rms_deg", rec.axis_rms_rad * kDeg},
                                    {"output", dir.string()}};
  if (outputs.mesh) {
    summary["mesh"] = {{"ok", mesh.ok},
                       {"triangles", mesh.triangles},
                       {"closed", mesh.watertight},
                       {"area", mesh.area},
                       {"message", mesh.message}};
    if (depth_order.tested > 0) {
      summary["mesh"]["front_fraction"] = depth_order.Fraction();
      summary["mesh"]["mirror_front_fraction"] = depth_order.mirror_fraction;
      summary["mesh"]["depth_order_decided"] = depth_order.Decided();
    }
  }
  summary["report"] = outputs.report;
  return summary;
}

}  // namespace

// The entries the outputs will take must not be in the way: a folder where a file goes, or a
// file where a folder goes, is found before any work.
static void CheckNoClash(const std::filesystem::path& dir) {
  std::error_code ec;
  for (const char* file : {"points.ply", "cameras.json", "mesh.ply"}) {
    SEMVIS_CHECK_IO(!std::filesystem::is_directory(dir / file, ec),
                    (dir / file).string() << ": is a folder, where the reconstruction writes a file");
  }
  for (const char* folder : {"colmap", "report"}) {
    const std::filesystem::path path = dir / folder;
    SEMVIS_CHECK_IO(!std::filesystem::exists(path, ec) || std::filesystem::is_directory(path, ec),
                    path.string() << ": is a file, where the reconstruction writes a folder");
  }
}

int RunReconstruct(int argc, char** argv) {
  CLI::App app(
      "3D reconstruction from an SEM tilt or rotation series (affine cameras): SIFT + AKAZE "
      "features, windowed matching, RANSAC on the (affine) fundamental matrix, distance filter, "
      "tracks, CBC factorization with the 8 -> 1 px outlier loop, metric upgrade. Writes "
      "DIR/points.ply, DIR/cameras.json, DIR/colmap/ (COLMAP text model), DIR/mesh.ply "
      "(Poisson surface) and DIR/report/ (figures, report.md); prints one JSON summary line.",
      "semvis reconstruct");
  std::string camera = "parallel";
  double pixel_size_m = 0;
  double focal_length_px = 0;
  int window = 3;
  FeatureOptions features;
  std::string decimate_sift = "auto", decimate_akaze = "auto";
  bool no_mesh = false, no_report = false, ascii_mesh = false;
  SurfaceMeshOptions mesh_options;
  std::string out_dir;
  std::vector<std::string> paths;
  app.add_option("--camera", camera,
                 "parallel: affine fundamental-matrix filter, scaled-orthographic cameras; auto: "
                 "general fundamental matrix, scaled-orthographic cameras; perspective: general "
                 "fundamental matrix, the affine result refined as pinhole cameras")
      ->check(CLI::IsMember({"parallel", "perspective", "auto"}))
      ->capture_default_str();
  app.add_option("--pixel-size", pixel_size_m,
                 "metres per pixel on the specimen (default: from the SEM metadata; otherwise "
                 "the result is in pixels)");
  app.add_option("--focal-length", focal_length_px,
                 "perspective: focal length in pixels (default: from the SEM metadata's "
                 "magnification and working distance)");
  app.add_option("--window", window, "match each image with the next W images")
      ->capture_default_str();
  const auto add_decimate = [&](const char* flag, std::string& value, const char* detector) {
    app.add_option(flag, value,
                   std::string("detect ") + detector +
                       " on the 2x decimated image (auto: when the shorter side has >= " +
                       std::to_string(features.decimate_min_side_px) + " px)")
        ->check(CLI::IsMember({"auto", "on", "off"}))
        ->capture_default_str();
  };
  add_decimate("--decimate-sift", decimate_sift, "SIFT");
  add_decimate("--decimate-akaze", decimate_akaze, "AKAZE");
  app.add_option("--sift-contrast", features.sift_contrast_threshold,
                 "SIFT contrast threshold (OpenCV's contrastThreshold)")
      ->capture_default_str();
  app.add_option("--akaze-threshold", features.akaze_threshold, "AKAZE detector threshold")
      ->capture_default_str();
  app.add_option("--max-sift", features.max_sift, "strongest SIFT keypoints kept per image (0: all)")
      ->capture_default_str();
  app.add_option("--max-akaze", features.max_akaze,
                 "strongest AKAZE keypoints kept per image (0: all)")
      ->capture_default_str();
  int threads = 0;
  app.add_option("--threads", threads,
                 "worker threads for features, matching and least-squares matching (0: all "
                 "cores); the result does not depend on it. Bundle adjustment runs on 1 thread "
                 "(Ceres' parallel sums are not reproducible)")
      ->capture_default_str();
  app.add_flag("--no-mesh", no_mesh, "do not compute DIR/mesh.ply");
  app.add_option("--mesh-points", mesh_options.max_points,
                 "thin the cloud to at most N points (grid) before the Poisson surface; 0: all")
      ->capture_default_str();
  app.add_option("--mesh-cpu-s", mesh_options.budget_seconds,
                 "CPU seconds the Poisson stage may take; past them there is no mesh.ply and the "
                 "summary says why (0 with --mesh-memory-mb 0: no budget)")
      ->capture_default_str();
  app.add_option("--mesh-memory-mb", mesh_options.budget_memory_mb,
                 "megabytes of memory the Poisson stage may add (as --mesh-cpu-s)")
      ->capture_default_str();
  app.add_flag("--no-report", no_report, "do not write DIR/report/");
  app.add_flag("--ascii-mesh", ascii_mesh, "write mesh.ply as ASCII (default: binary)");
  std::string calibration_file;
  app.add_option("--calibration", calibration_file,
                 "optics.json (semvis optics-fit) or calib.json (semvis calibrate): the focal length "
                 "for --camera perspective and the pixel size, instead of --focal-length / the metadata");
  app.add_option("-o,--output", out_dir, "output folder")->required();
  app.add_option("images", paths, "image files of the series, in order")->required();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  CheckOutputFolder(out_dir);  // before any work
  CheckNoClash(out_dir);

  SEMVIS_CHECK(window >= 1, "--window must be >= 1, got " << window);
  SEMVIS_CHECK(threads >= 0, "--threads must be >= 0, got " << threads);
  SEMVIS_CHECK(mesh_options.max_points == 0 || mesh_options.max_points >= mesh_options.min_points,
               "--mesh-points must be 0 or at least " << mesh_options.min_points << ", got "
                                                      << mesh_options.max_points);
  SEMVIS_CHECK(mesh_options.budget_seconds >= 0 && mesh_options.budget_memory_mb >= 0,
               "--mesh-cpu-s and --mesh-memory-mb must be >= 0, got "
                   << mesh_options.budget_seconds << ", " << mesh_options.budget_memory_mb);
  SEMVIS_CHECK(pixel_size_m >= 0 && std::isfinite(pixel_size_m),
               "--pixel-size must be a positive number of metres, got " << pixel_size_m);
  SEMVIS_CHECK(paths.size() >= 3, "need at least 3 images, got " << paths.size());
  SEMVIS_CHECK(focal_length_px == 0 || camera == "perspective",
               "--focal-length needs --camera perspective");

  const Series series = ReadSeries(paths);
  const std::vector<ImageU8>& images = series.images;
  constexpr int kMinSidePx = 32;  // below this no detector finds a keypoint
  SEMVIS_CHECK(images[0].width() >= kMinSidePx && images[0].height() >= kMinSidePx,
               paths[0] << ": an image of " << images[0].width() << "x" << images[0].height()
                        << " px is too small to reconstruct (at least " << kMinSidePx << " px a side)");
  const SemMetadata& first_metadata = series.first_metadata;

  ReconstructionOptions options;
  const auto decimate = [](const std::string& v) { return v == "auto" ? 0 : v == "on" ? 2 : 1; };
  features.sift_decimate = decimate(decimate_sift);
  features.akaze_decimate = decimate(decimate_akaze);
  SEMVIS_CHECK(features.sift_contrast_threshold > 0 && features.akaze_threshold > 0,
               "--sift-contrast and --akaze-threshold must be > 0, got "
                   << features.sift_contrast_threshold << ", " << features.akaze_threshold);
  SEMVIS_CHECK(features.max_sift >= 0 && features.max_akaze >= 0,
               "--max-sift and --max-akaze must be >= 0, got " << features.max_sift << ", "
                                                               << features.max_akaze);
  options.features = features;
  if (threads > 0) {
    options.features.threads = threads;
    options.matching.threads = threads;
    options.refinement.threads = threads;
  }
  const double metadata_pixel_size_m = first_metadata.pixel_size_m;
  options.camera = camera == "auto"          ? CameraChoice::kAuto
                   : camera == "perspective" ? CameraChoice::kPerspective
                                             : CameraChoice::kParallel;
  if (options.camera == CameraChoice::kPerspective) {
    SEMVIS_CHECK(focal_length_px >= 0 && std::isfinite(focal_length_px),
                 "--focal-length must be a positive number of pixels, got " << focal_length_px);
    options.focal_length_px = focal_length_px;
    SEMVIS_CHECK(focal_length_px > 0 || !calibration_file.empty() || (std::isfinite(first_metadata.magnification) &&
                                         std::isfinite(first_metadata.working_distance_m)),
                 "--camera perspective needs --focal-length, or SEM metadata with the "
                 "magnification and working distance in " << paths[0]);
    if (std::isfinite(first_metadata.magnification))
      options.magnification = first_metadata.magnification;
    if (std::isfinite(first_metadata.working_distance_m))
      options.working_distance_m = first_metadata.working_distance_m;
  }
  options.matching.window = window;
  if (!calibration_file.empty()) {
    SEMVIS_CHECK(focal_length_px == 0, "give --focal-length or --calibration, not both");
    auto known = [](double x) { return std::isfinite(x) ? std::optional<double>(x) : std::nullopt; };
    const SeriesCalibration c =
        CalibrationForSeries(ReadCalibrationSource(calibration_file), images[0].width(), images[0].height(),
                             known(first_metadata.magnification), known(first_metadata.working_distance_m));
    if (options.camera == CameraChoice::kPerspective) {
      SEMVIS_CHECK(c.focal_length_px, calibration_file << ": a parallel-regime calibration has no focal "
                                                       << "length for --camera perspective");
      options.focal_length_px = *c.focal_length_px;
    }
    if (pixel_size_m == 0 && c.pixel_size_m) pixel_size_m = *c.pixel_size_m;
  }
  if (pixel_size_m > 0) {
    options.pixel_size_m = pixel_size_m;
  } else if (std::isfinite(metadata_pixel_size_m) && metadata_pixel_size_m > 0) {
    options.pixel_size_m = metadata_pixel_size_m;
    LogInfo("pixel size " + std::to_string(metadata_pixel_size_m * 1e9) + " nm from " + paths[0]);
  } else {
    LogWarning("no pixel size (no --pixel-size, no SEM metadata): the point cloud is in pixels");
  }
  LogInfo("reconstructing " + std::to_string(images.size()) + " images of " +
          std::to_string(images[0].width()) + "x" + std::to_string(images[0].height()));
  Reconstruction rec = Reconstruct(images, options);
  SEMVIS_CHECK(!rec.no_overlap, rec.message);
  SEMVIS_CHECK_RUNTIME(rec.ok, "reconstruction failed: " << rec.message);

  // Outputs as each is ready, so that a stop during meshing leaves the sparse result. The
  // depth order, settled by the mesh, may mirror the reconstruction: then they are rewritten.
  const std::filesystem::path dir(out_dir);
  const int width = images[0].width(), height = images[0].height();
  WriteSparseOutputs(dir, rec, paths, width, height);
  LogInfo("wrote points.ply, cameras.json, colmap/ to " + dir.string());
  SurfaceMeshResult mesh;
  DepthOrder depth_order;
  if (!no_mesh) {
    LogInfo("meshing " + std::to_string(rec.points.size()) + " points (Poisson)");
    mesh = MeshReconstruction(rec, mesh_options);
    if (mesh.ok) {
      const Eigen::Vector3d first_point = rec.points.front().position;
      depth_order = ResolveDepthReversal(rec, mesh.mesh, width, height);
      if (rec.points.front().position != first_point) {
        WriteSparseOutputs(dir, rec, paths, width, height);
        LogInfo("rewrote points.ply, cameras.json, colmap/ with the depth order resolved");
      }
      WriteMeshPly(dir / "mesh.ply", mesh.mesh,
                   ascii_mesh ? PlyFormat::kAscii : PlyFormat::kBinary);
      LogInfo("wrote mesh.ply: " + std::to_string(mesh.triangles) + " triangles" +
              (mesh.watertight ? ", closed" : ", not closed"));
    }
  }
  const Outputs outputs{ascii_mesh, !no_mesh, !no_report};
  if (outputs.report) WriteReportOutputs(dir, rec, paths, mesh, depth_order, outputs);
  std::printf("%s\n", Summary(dir, rec, paths.size(), mesh, depth_order, outputs).dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
