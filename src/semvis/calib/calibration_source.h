// `--calibration FILE` for the commands that need a camera or SemOptics (track, reconstruct,
// simulate, live): FILE is either
//   optics.json (semvis optics-fit; calib/optics_fit.h): lambda and d_o of eq. 3.7, good at any
//     magnification, working distance and image size; the camera then comes from SemOptics at
//     the image's (M, d_w), or
//   calib.json (semvis calibrate; calib/calibration.h): the camera of one setting and one image
//     size; images of another size are an error naming both sizes.
// The kind is told by the keys: "lambda_per_m" (optics) or "f_px" (calibration).
#pragma once

#include <filesystem>
#include <optional>
#include <string>

#include "semvis/calib/calibration.h"
#include "semvis/camera/camera.h"
#include "semvis/camera/sem_optics.h"

namespace semvis {

struct Scenario;

enum class CalibrationSourceKind { kOptics, kCalibration };

struct CalibrationSource {
  CalibrationSourceKind kind = CalibrationSourceKind::kOptics;
  std::string path;                        // names the file in messages
  std::optional<SemOptics> optics;         // kOptics: lambda, d_o (aperture: SemOptics' default)
  std::optional<Calibration> calibration;  // kCalibration

  // The SemOptics to use: kOptics, `base` with the file's lambda and d_o; kCalibration, `base`
  // (one calibration does not separate lambda from d_o).
  SemOptics Optics(const SemOptics& base = {}) const;
  // The camera for width x height images. kCalibration: the calibration's camera (its regime);
  // InvalidArgument naming the file and both sizes when they differ. kOptics: SemOptics at
  // (magnification, working distance): perspective, or parallel when `parallel`; both must be
  // known (InvalidArgument otherwise).
  Camera CameraFor(int width, int height, std::optional<double> magnification,
                   std::optional<double> working_distance_m, bool parallel = false) const;
};

// What a series of width x height images at (magnification, working distance) gets from a
// file: the perspective focal length (none from a parallel calibration, or from an optics file
// without both settings) and the pixel size at the working plane (when known). A calibration of
// another size is an InvalidArgument naming both sizes.
struct SeriesCalibration {
  std::optional<double> focal_length_px;
  std::optional<double> pixel_size_m;
};
SeriesCalibration CalibrationForSeries(const CalibrationSource& source, int width, int height,
                                       std::optional<double> magnification,
                                       std::optional<double> working_distance_m);

// Reads either file. IoError when unreadable; InvalidArgument naming the file and the key when
// it is neither kind or a needed value is missing, not a number, or not positive.
CalibrationSource ReadCalibrationSource(const std::filesystem::path& path);

// A scenario seen through a calibration: kOptics rebuilds its camera and world placement from
// the file's lambda and d_o (the scenario's own optics replaced; its projection kept);
// kCalibration puts the calibration's camera in place of the scenario's (sizes must match; the
// world stays at the scenario's depth) and sets the pixel size at the working plane.
void ApplyCalibration(const CalibrationSource& source, Scenario* scenario);

}  // namespace semvis
