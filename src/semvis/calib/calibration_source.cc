#include "semvis/calib/calibration_source.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/scenario.h"

namespace semvis {
namespace {

// The keys OpticsFitToJson writes (optics_fit.h); any other is a typo or another file.
const std::set<std::string> kOpticsKeys = {
    "lambda_per_m", "lambda_sigma_per_m", "lambda_ci_per_m", "offset_m", "offset_sigma_m",
    "offset_ci_m", "covariance", "correlation", "confidence", "t_quantile", "dof",
    "reduced_chi2", "robust_scale", "inliers", "outliers", "calibrations", "tool"};

SemOptics ParseOptics(const nlohmann::json& j, const std::string& source) {
  for (const auto& [key, value] : j.items()) {
    SEMVIS_CHECK(kOpticsKeys.count(key), source << ": unknown key \"" << key << "\" in an optics file");
  }
  auto number = [&](const char* key) {
    SEMVIS_CHECK(j.contains(key) && j[key].is_number(), source << ": " << key << ": expected a number");
    const double x = j[key].get<double>();
    SEMVIS_CHECK(std::isfinite(x), source << ": " << key << ": expected a finite number");
    return x;
  };
  SemOptics optics;
  optics.lambda_per_m = number("lambda_per_m");
  optics.offset_m = number("offset_m");
  SEMVIS_CHECK(optics.lambda_per_m > 0, source << ": lambda_per_m must be > 0, got " << optics.lambda_per_m);
  return optics;
}

void CheckSize(const CalibrationSource& s, int width, int height) {
  const Calibration& c = *s.calibration;
  SEMVIS_CHECK(c.width == width && c.height == height,
               s.path << " is a calibration of " << c.width << "x" << c.height << " images, but the images are "
                      << width << "x" << height << ": calibrate at this size, or use an optics.json from "
                      << "semvis optics-fit");
}

}  // namespace

SemOptics CalibrationSource::Optics(const SemOptics& base) const {
  if (kind == CalibrationSourceKind::kCalibration) return base;
  SemOptics o = base;
  o.lambda_per_m = optics->lambda_per_m;
  o.offset_m = optics->offset_m;
  return o;
}

Camera CalibrationSource::CameraFor(int width, int height, std::optional<double> magnification,
                                    std::optional<double> working_distance_m, bool parallel) const {
  if (kind == CalibrationSourceKind::kCalibration) {
    CheckSize(*this, width, height);
    return calibration->ToCamera();
  }
  SEMVIS_CHECK(magnification && std::isfinite(*magnification) && *magnification > 0,
               path << ": an optics file needs the images' magnification (none in the metadata)");
  SEMVIS_CHECK(working_distance_m && std::isfinite(*working_distance_m) && *working_distance_m > 0,
               path << ": an optics file needs the images' working distance (none in the metadata)");
  if (parallel) return optics->Parallel(*magnification, *working_distance_m, width, height);
  return optics->Perspective(*magnification, *working_distance_m, width, height);
}

SeriesCalibration CalibrationForSeries(const CalibrationSource& source, int width, int height,
                                       std::optional<double> magnification,
                                       std::optional<double> working_distance_m) {
  SeriesCalibration out;
  if (source.kind == CalibrationSourceKind::kCalibration) {
    CheckSize(source, width, height);
    const Calibration& c = *source.calibration;
    if (c.regime == Regime::kPerspective) out.focal_length_px = c.f_px;
    out.pixel_size_m = c.pixel_size_m;
    return out;
  }
  if (magnification && working_distance_m) {
    out.focal_length_px = source.optics->FocalLengthPx(*magnification, *working_distance_m, width);
  }
  if (magnification) out.pixel_size_m = source.optics->PixelSizeM(*magnification, width);
  return out;
}

CalibrationSource ReadCalibrationSource(const std::filesystem::path& path) {
  const std::string text = ReadFile(path, 1u << 26);
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  SEMVIS_CHECK(!j.is_discarded() && j.is_object(), path.string() << ": not a JSON object");
  CalibrationSource s;
  s.path = path.string();
  if (j.contains("lambda_per_m")) {
    s.kind = CalibrationSourceKind::kOptics;
    s.optics = ParseOptics(j, s.path);
  } else if (j.contains("f_px")) {
    s.kind = CalibrationSourceKind::kCalibration;
    s.calibration = CalibrationFromJson(text, s.path);
  } else {
    SEMVIS_CHECK(false, s.path << ": neither an optics file (lambda_per_m, from semvis optics-fit) nor a "
                               << "calibration (f_px, from semvis calibrate)");
  }
  return s;
}

void ApplyCalibration(const CalibrationSource& source, Scenario* scenario) {
  Scene& old = scenario->scene;
  const int width = Width(old.camera), height = Height(old.camera);
  if (source.kind == CalibrationSourceKind::kOptics) {
    scenario->optics = source.Optics(scenario->optics);
    SEMVIS_CHECK(old.working_distance_m + scenario->optics.offset_m > 0,
                 source.path << ": working distance + d_o must be > 0, got "
                             << old.working_distance_m + scenario->optics.offset_m << " m");
    Scene fresh = MakeEmptyScene(scenario->optics, old.magnification, old.working_distance_m, width, height,
                                 IsParallel(old.camera) ? Projection::kParallel : Projection::kPerspective);
    fresh.bodies = std::move(old.bodies);
    fresh.substrate = old.substrate;
    fresh.drift = old.drift;
    fresh.charging = old.charging;
    scenario->scene = std::move(fresh);
    return;
  }
  CheckSize(source, width, height);
  old.camera = source.calibration->ToCamera();
  old.pixel_size_m = PixelSizeAt(old.camera, old.camera_from_world.translation());
}

}  // namespace semvis
