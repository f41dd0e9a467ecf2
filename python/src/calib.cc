// calib: target-free calibration from a tilt series, the lambda / d_o fit of eq. 3.7, drift
// measurement and calib.json (calib/*.h). Results
// come back as the dicts of the library's own JSON (optics.json, drift.json, calib.json).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <set>

#include "convert.h"
#include "semvis/calib/calibration.h"
#include "semvis/calib/drift.h"
#include "semvis/calib/optics_fit.h"
#include "semvis/calib/tilt_calibration.h"
#include "semvis/features/features.h"

namespace semvis::python {
namespace {

py::object JsonText(const std::string& text) { return FromJson(nlohmann::json::parse(text)); }

// Every item of a list or tuple argument through convert(item, "name[i]"); a TypeError naming
// the argument for anything else.
template <typename T, typename Convert>
std::vector<T> ListArg(py::handle list, const std::string& name, const std::string& expected, Convert convert) {
  if (!py::isinstance<py::list>(list) && !py::isinstance<py::tuple>(list)) ThrowTypeError(name + ": expected " + expected);
  std::vector<T> out;
  int i = 0;
  for (auto item : list) out.push_back(convert(item, name + "[" + std::to_string(i++) + "]"));
  return out;
}

// One OpticsSample from {source, f_px, f_sigma_px, magnification, working_distance_m, width}.
OpticsSample SampleArg(py::handle sample, const std::string& where) {
  if (!py::isinstance<py::dict>(sample)) ThrowTypeError(where + ": expected a dict");
  const nlohmann::json j = ToJson(sample, where);
  OpticsSample s;
  const std::set<std::string> keys = {"source", "f_px", "f_sigma_px", "magnification", "working_distance_m", "width"};
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!keys.count(it.key())) ThrowValueError(where + ": " + it.key() + ": unknown key");
  }
  const auto number = [&](const char* key, double* value) {
    if (!j.contains(key)) ThrowValueError(where + ": " + key + ": missing");
    if (!j[key].is_number()) ThrowValueError(where + ": " + key + ": expected a number");
    *value = j[key].get<double>();
  };
  number("f_px", &s.f_px);
  number("f_sigma_px", &s.f_sigma_px);
  number("magnification", &s.magnification);
  number("working_distance_m", &s.working_distance_m);
  if (!j.contains("width") || !j["width"].is_number_integer()) ThrowValueError(where + ": width: expected an integer (px)");
  s.width = j["width"].get<int>();
  s.source = j.contains("source") && j["source"].is_string() ? j["source"].get<std::string>() : where;
  return s;
}

void BindOpticsFit(py::module_& m) {
  m.def(
      "fit_optics",
      [](py::handle samples, int min_samples, double confidence, double outlier_threshold) {
        const std::vector<OpticsSample> list = ListArg<OpticsSample>(samples, "samples", "a list of dicts", SampleArg);
        OpticsFitOptions options;
        options.min_samples = min_samples;
        options.confidence = confidence;
        options.outlier_threshold = outlier_threshold;
        if (const std::string problem = options.Problem(); !problem.empty()) ThrowValueError(problem);
        return JsonText(OpticsFitToJson(FitOptics(list, options)));
      },
      py::arg("samples"), py::arg("min_samples") = OpticsFitOptions{}.min_samples,
      py::arg("confidence") = OpticsFitOptions{}.confidence,
      py::arg("outlier_threshold") = OpticsFitOptions{}.outlier_threshold,
      "Fits lambda (1/m) and d_o (m) of eq. 3.7, f = lambda M (d_w + d_o) w, to calibrations at "
      "several settings (sec. 3.5, Fig. 3.14): weighted least squares with a robust outlier "
      "test. samples: dicts of f_px, f_sigma_px (px), magnification, working_distance_m (m), "
      "width (px) and an optional source name. Returns the optics.json dict (lambda_per_m, "
      "offset_m, sigmas, confidence intervals, covariance, per-calibration residuals). "
      "ValueError for too few samples, bad values (named by source) or alike working distances.");
}

void BindDrift(py::module_& m) {
  m.def(
      "measure_drift",
      [](py::handle images, py::handle times_s, std::optional<double> pixel_size_m, int tiles_x, int tiles_y) {
        const std::vector<ImageU16> frames = ListArg<ImageU16>(
            images, "images", "a list of (height, width) uint16 arrays",
            [](py::handle image, const std::string& name) { return ImageCopy<std::uint16_t>(image, name); });
        const py::array_t<double> t = RealArray(times_s, "times_s");
        if (t.ndim() != 1) ThrowValueError("times_s: expected an (N,) array, got shape " + ShapeText(t));
        const std::vector<double> times(t.data(), t.data() + t.shape(0));
        DriftOptions options;
        options.pixel_size_m = pixel_size_m;
        options.tiles_x = tiles_x;
        options.tiles_y = tiles_y;
        if (const std::string problem = options.Problem(); !problem.empty()) ThrowValueError(problem);
        const std::string json = [&] {
          py::gil_scoped_release release;
          return DriftResultToJson(MeasureDrift(frames, times, options));
        }();
        return JsonText(json);
      },
      py::arg("images"), py::arg("times_s"), py::arg("pixel_size_m") = py::none(), py::arg("tiles_x") = 4,
      py::arg("tiles_y") = 4,
      "Drift of one field over a series (sec. 3.6): sub-pixel shifts of every frame against the "
      "first (phase correlation, then Gauss-Newton), the rate by a line fit, its linearity, and "
      "uniformity over tiles_x x tiles_y tiles (an affine field). images: >= 3 (height, width) "
      "uint16 arrays of one size; times_s: one strictly increasing time (s) per image; "
      "pixel_size_m: rates in nm/min too. Returns the drift.json dict (rate_px_per_min, "
      "frames, tiles, uniform, linear, ...). Runs without the GIL.");
}

void BindCalibration(py::module_& m) {
  m.def("read_calibration", [](const std::filesystem::path& path) { return JsonText(CalibrationToJson(ReadCalibrationFile(path))); },
        py::arg("path"),
        "Reads a calib.json (semvis calibrate) as a dict: regime, f_px, f_sigma_px, principal "
        "point (px), pixel size (m), residuals, per-frame tilts and poses. OSError when unreadable, "
        "ValueError naming the key of a bad field.");
  m.def("write_calibration",
        [](const std::filesystem::path& path, py::handle calibration) {
          WriteCalibrationFile(path, CalibrationFromJson(ToJson(calibration, "calibration").dump(), "calibration"));
        },
        py::arg("path"), py::arg("calibration"),
        "Writes a calibration dict (as read_calibration returns it) to calib.json, atomically, after "
        "checking every field (ValueError naming the key).");
  m.def("calibration_camera",
        [](py::handle calibration) {
          return CalibrationFromJson(ToJson(calibration, "calibration").dump(), "calibration").ToCamera();
        },
        py::arg("calibration"),
        "The camera of a calibration dict's regime: perspective (fu = fv = f_px, the principal "
        "point) or parallel (k = 1 / pixel size). ValueError for a parallel one without a pixel size.");
}

// A tilt series' frame as the calibration reads it: uint8 as it is, uint16 stretched to 8 bits
// as `semvis calibrate` does (features.h StretchToU8).
ImageU8 TiltFrame(py::handle image, const std::string& name) {
  if (py::isinstance<py::array_t<std::uint16_t>>(image)) return StretchToU8(ImageCopy<std::uint16_t>(image, name));
  return ImageCopy<std::uint8_t>(image, name);
}

void BindTiltCalibration(py::module_& m) {
  m.def(
      "calibrate_tilt_series",
      [](py::handle images, std::optional<std::vector<double>> tilts_deg, bool distortion,
         std::optional<double> initial_f_px, std::optional<std::vector<std::string>> names) {
        const std::vector<ImageU8> frames =
            ListArg<ImageU8>(images, "images", "a list of (height, width) uint8 or uint16 arrays", TiltFrame);
        TiltCalibrationOptions options;
        options.distortion = distortion;
        options.initial_f_px = initial_f_px;
        options.Check();
        const std::vector<double> tilts = tilts_deg.value_or(std::vector<double>{});
        const std::vector<std::string> labels = names.value_or(std::vector<std::string>{});
        const TiltCalibrationResult r = [&] {
          py::gil_scoped_release release;
          return CalibrateTiltSeries(frames, tilts, options, labels);
        }();
        py::dict out;
        out["ok"] = r.status == CalibrationStatus::kOk;
        out["reason"] = r.reason;
        out["calibration"] = r.status == CalibrationStatus::kOk ? JsonText(CalibrationToJson(r.calibration)) : py::none();
        out["corners_per_frame"] = r.corners_per_frame;
        out["links_per_pair"] = r.links_per_pair;
        out["tracks"] = r.tracks;
        out["observations"] = r.observations;
        out["outliers_removed"] = r.outliers_removed;
        return out;
      },
      py::arg("images"), py::arg("tilts_deg") = py::none(), py::arg("distortion") = false,
      py::arg("initial_f_px") = py::none(), py::arg("names") = py::none(),
      "Target-free calibration from one tilt series (thesis sec. 3.4), the library of `semvis "
      "calibrate`: Harris corners, NCC matches in windows predicted from the tilts, RANSAC on "
      "the epipolar geometry, and a bundle adjustment of f (px), the principal point (px), "
      "optional radial-tangential distortion, the poses and the points with the stage tilts as "
      "a prior. images: >= 3 (height, width) uint8 or uint16 arrays of one size (uint16 is "
      "stretched to 8 bits); tilts_deg: the stage tilt of each image (deg), or None to estimate "
      "them; distortion: fit k1, k2, p1, p2; initial_f_px: a starting focal length (px), e.g. "
      "eq. 3.7 from the metadata; names: one label per image for the frames and messages. "
      "Returns a dict: ok, reason (why it failed), calibration (the calib.json dict: regime, "
      "f_px, f_sigma_px, principal_point_px, reprojection_rms_px, distortion, frames with "
      "tilt_deg, ...; None when it failed), corners_per_frame, links_per_pair, tracks, "
      "observations, outliers_removed. ValueError for fewer than 3 images, different sizes, a "
      "flat image or a tilt count that does not match. Runs without the GIL.");
}

}  // namespace

void BindCalib(py::module_& m) {
  BindTiltCalibration(m);
  BindOpticsFit(m);
  BindDrift(m);
  BindCalibration(m);
}

}  // namespace semvis::python
