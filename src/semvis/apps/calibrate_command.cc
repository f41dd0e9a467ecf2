// `semvis calibrate IMAGES... -o calib.json`: target-free calibration from one tilt series
// (calib/tilt_calibration.h). Tilts from --tilts, else from the SEM metadata of every image,
// else estimated; magnification and working distance from the flags or the first image's
// metadata. Writes calib.json atomically (calib/calibration.h) and prints one JSON line.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/tilt_calibration.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/log.h"
#include "semvis/features/features.h"
#include "semvis/microscope/sem_tiff.h"

namespace semvis::apps {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;

struct TiltSeriesFiles {
  std::vector<ImageU8> images;
  std::vector<SemMetadata> metadata;
};

TiltSeriesFiles ReadTiltSeries(const std::vector<std::string>& paths) {
  TiltSeriesFiles files;
  for (const std::string& path : paths) {
    SemImage image = ReadSemImage(path);
    if (!files.images.empty()) {
      const ImageU8& first = files.images.front();
      SEMVIS_CHECK(image.pixels.width() == first.width() && image.pixels.height() == first.height(),
                   path << ": " << image.pixels.width() << "x" << image.pixels.height()
                        << " differs from " << paths.front() << " (" << first.width() << "x"
                        << first.height() << ")");
    }
    files.images.push_back(StretchToU8(image.pixels));
    files.metadata.push_back(std::move(image.metadata));
  }
  return files;
}

// Every image's stage tilt when all have one and they are not all equal; else empty.
std::vector<double> MetadataTilts(const std::vector<SemMetadata>& metadata) {
  std::vector<double> tilts;
  for (const SemMetadata& m : metadata) {
    if (!std::isfinite(m.stage_tilt_rad)) return {};
    tilts.push_back(m.stage_tilt_rad * kDegPerRad);
  }
  for (double t : tilts) {
    if (t != tilts.front()) return tilts;
  }
  return {};
}

std::optional<double> Known(double value) {
  return std::isfinite(value) && value > 0 ? std::optional<double>(value) : std::nullopt;
}

nlohmann::ordered_json Summary(const std::string& output, const TiltCalibrationResult& r) {
  const Calibration& c = r.calibration;
  nlohmann::json tilts = nlohmann::json::array();
  for (const CalibrationFrame& f : c.frames) tilts.push_back(std::round(f.tilt_deg * 1e4) / 1e4);
  return {{"output", output},
          {"regime", RegimeName(c.regime)},
          {"f_px", c.f_px},
          {"f_sigma_px", c.f_sigma_px},
          {"reprojection_rms_px", c.reprojection_rms_px},
          {"tilt_source", TiltSourceName(c.tilt_source)},
          {"tilts_deg", tilts},
          {"points", c.points},
          {"observations", r.observations},
          {"distortion", c.distortion.model == DistortionModel::kNone ? "none" : "radial_tangential"},
          {"distortion_max_corner_px", c.distortion.max_corner_px}};
}

}  // namespace

int RunCalibrate(int argc, char** argv) {
  CLI::App app(
      "Target-free SEM calibration from one tilt series of a textured, roughly planar specimen "
      "(thesis sec. 3.4): Harris corners, NCC matching, RANSAC, bundle adjustment of f, the "
      "principal point (and optionally distortion) with the stage tilt as a prior. Writes "
      "calib.json (f, its sigma, regime, residual map, per-frame tilts and poses); prints one "
      "JSON summary line.",
      "semvis calibrate");
  std::vector<std::string> paths;
  std::vector<double> tilts;
  double magnification = 0, working_distance_mm = 0, pixel_size_nm = 0;
  std::string output;
  TiltCalibrationOptions options;
  app.add_option("images", paths, "the tilt series (TIFF with SEM metadata, PNG, JPEG), in order")
      ->required();
  app.add_option("-o,--output", output, "calib.json to write")->required();
  app.add_option("--tilts", tilts, "stage tilt of each image, degrees (a,b,c,...)")->delimiter(',');
  app.add_option("--magnification", magnification, "magnification (else from the metadata)");
  app.add_option("--working-distance-mm", working_distance_mm,
                 "working distance in mm (else from the metadata)");
  app.add_option("--pixel-size-nm", pixel_size_nm,
                 "pixel size at the working plane, nm (else from the metadata)");
  app.add_flag("--distortion", options.distortion,
               "fit radial + tangential distortion (reported only when significant)");
  app.add_option("--tilt-axis-deg", options.matching.tilt_axis_deg,
                 "tilt axis in the image, from +u toward +v (default 0: image x)");
  app.add_option("--tilt-sigma-deg", options.tilt_prior_sigma_deg,
                 "standard deviation of the stage tilt prior (default 0.1)");
  app.add_option("--threads", options.threads, "Ceres threads");
  if (const auto code = Parse(app, argc, argv)) return *code;
  CheckOutputFile(output);

  SEMVIS_CHECK(paths.size() >= 3,
               "a tilt series needs at least 3 images, got " << paths.size());
  SEMVIS_CHECK(tilts.empty() || tilts.size() == paths.size(),
               "--tilts: " << tilts.size() << " values for " << paths.size() << " images");
  SEMVIS_CHECK(magnification >= 0 && working_distance_mm >= 0 && pixel_size_nm >= 0,
               "--magnification, --working-distance-mm and --pixel-size-nm must be positive");
  const TiltSeriesFiles files = ReadTiltSeries(paths);
  const SemMetadata& first = files.metadata.front();
  TiltSource source = TiltSource::kGiven;
  if (tilts.empty()) {
    tilts = MetadataTilts(files.metadata);
    source = tilts.empty() ? TiltSource::kEstimated : TiltSource::kMetadata;
  }
  const std::optional<double> m = magnification > 0 ? magnification : Known(first.magnification);
  const std::optional<double> wd =
      working_distance_mm > 0 ? working_distance_mm * 1e-3 : Known(first.working_distance_m);
  const std::optional<double> pixel =
      pixel_size_nm > 0 ? pixel_size_nm * 1e-9 : Known(first.pixel_size_m);
  if (m && wd) {
    options.initial_f_px = SemOptics().FocalLengthPx(*m, *wd, files.images[0].width());
  }
  TiltCalibrationResult result = CalibrateTiltSeries(files.images, tilts, options, paths);
  SEMVIS_CHECK_RUNTIME(result.status == CalibrationStatus::kOk, result.reason);
  Calibration& c = result.calibration;
  c.tilt_source = source;
  c.magnification = m;
  c.working_distance_m = wd;
  c.pixel_size_m = pixel;
  if (source == TiltSource::kEstimated) {
    LogInfo("no stage tilts in the metadata and no --tilts: the tilts were estimated");
  }
  WriteCalibrationFile(output, c);
  std::printf("%s\n", Summary(output, result).dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
