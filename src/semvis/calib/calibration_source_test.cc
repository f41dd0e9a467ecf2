#include "semvis/calib/calibration_source.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "semvis/calib/optics_fit.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/scenario.h"

namespace semvis {
namespace {

std::filesystem::path TempDir() {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("semvis_calibration_source_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  return dir;
}

// An optics.json for lambda = 9, d_o = 30 mm, fitted from 12 exact calibrations.
std::filesystem::path WriteOptics(const std::filesystem::path& dir) {
  std::vector<OpticsSample> samples;
  for (double m : {100.0, 200.0, 400.0, 800.0}) {
    for (double wd : {5e-3, 10e-3, 15e-3}) {
      const double f = 9.0 * m * (wd + 0.030) * 1000;
      samples.push_back({"c.json", f, 1e-3 * f, m, wd, 1000});
    }
  }
  const auto path = dir / "optics.json";
  WriteOpticsFitFile(path, FitOptics(samples));
  return path;
}

std::filesystem::path WriteCalibration(const std::filesystem::path& dir) {
  Calibration c;
  c.f_px = 15000;
  c.f_sigma_px = 20;
  c.principal_point_px = Eigen::Vector2d(499.5, 380.0);
  c.width = 1000;
  c.height = 768;
  c.magnification = 100;
  c.working_distance_m = 15e-3;
  const auto path = dir / "calib.json";
  WriteCalibrationFile(path, c);
  return path;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return WithoutLocation(e.what());
  }
  return "(no error)";
}

TEST(CalibrationSource, OpticsFileGivesSemOpticsAndTheCameraAtAnySetting) {
  const auto dir = TempDir();
  const CalibrationSource s = ReadCalibrationSource(WriteOptics(dir));
  ASSERT_EQ(s.kind, CalibrationSourceKind::kOptics);
  EXPECT_NEAR(s.Optics().lambda_per_m, 9.0, 1e-9);
  EXPECT_NEAR(s.Optics().offset_m, 0.030, 1e-12);
  SemOptics base;
  base.aperture_half_angle_rad = 2e-3;
  EXPECT_DOUBLE_EQ(s.Optics(base).aperture_half_angle_rad, 2e-3);
  const Camera camera = s.CameraFor(640, 480, 250.0, 12e-3);
  const PerspectiveCamera& p = std::get<PerspectiveCamera>(camera);
  EXPECT_NEAR(p.fu, 9.0 * 250 * (12e-3 + 0.030) * 640, 1e-6);
  EXPECT_EQ(p.width, 640);
  EXPECT_TRUE(IsParallel(s.CameraFor(640, 480, 5000.0, 12e-3, true)));
  const SeriesCalibration series = CalibrationForSeries(s, 640, 480, 250.0, 12e-3);
  EXPECT_NEAR(*series.focal_length_px, p.fu, 1e-9);
  EXPECT_NEAR(*series.pixel_size_m, 1.0 / (9.0 * 250 * 640), 1e-18);
  EXPECT_FALSE(CalibrationForSeries(s, 640, 480, 250.0, std::nullopt).focal_length_px);
  EXPECT_EQ(ErrorOf([&] { s.CameraFor(640, 480, std::nullopt, 12e-3); }),
            dir.string() + "/optics.json: an optics file needs the images' magnification (none in the metadata)");
}

TEST(CalibrationSource, CalibrationFileGivesItsCameraOnlyAtItsImageSize) {
  const auto dir = TempDir();
  const CalibrationSource s = ReadCalibrationSource(WriteCalibration(dir));
  ASSERT_EQ(s.kind, CalibrationSourceKind::kCalibration);
  const Camera camera = s.CameraFor(1000, 768, std::nullopt, std::nullopt);
  const PerspectiveCamera& p = std::get<PerspectiveCamera>(camera);
  EXPECT_DOUBLE_EQ(p.fu, 15000);
  EXPECT_DOUBLE_EQ(p.v0, 380.0);
  EXPECT_EQ(ErrorOf([&] { s.CameraFor(512, 512, 100.0, 15e-3); }),
            dir.string() + "/calib.json is a calibration of 1000x768 images, but the images are 512x512: "
                           "calibrate at this size, or use an optics.json from semvis optics-fit");
  EXPECT_DOUBLE_EQ(*CalibrationForSeries(s, 1000, 768, std::nullopt, std::nullopt).focal_length_px, 15000);
  EXPECT_THROW(CalibrationForSeries(s, 1024, 768, std::nullopt, std::nullopt), InvalidArgument);
  // One calibration does not separate lambda from d_o: the base optics stay.
  EXPECT_DOUBLE_EQ(s.Optics().lambda_per_m, SemOptics{}.lambda_per_m);
}

TEST(CalibrationSource, OtherFilesAreRejectedWithOneLine) {
  const auto dir = TempDir();
  WriteFileAtomic(dir / "camera.json", R"({"model": "perspective", "fu": 100})");
  EXPECT_EQ(ErrorOf([&] { ReadCalibrationSource(dir / "camera.json"); }),
            dir.string() + "/camera.json: neither an optics file (lambda_per_m, from semvis optics-fit) nor a "
                           "calibration (f_px, from semvis calibrate)");
  WriteFileAtomic(dir / "typo.json", R"({"lambda_per_m": 9, "offset_m": 0.03, "ofset_m": 1})");
  EXPECT_EQ(ErrorOf([&] { ReadCalibrationSource(dir / "typo.json"); }),
            dir.string() + "/typo.json: unknown key \"ofset_m\" in an optics file");
  WriteFileAtomic(dir / "negative.json", R"({"lambda_per_m": -9, "offset_m": 0.03})");
  EXPECT_THROW(ReadCalibrationSource(dir / "negative.json"), InvalidArgument);
  WriteFileAtomic(dir / "text.json", "not json");
  EXPECT_THROW(ReadCalibrationSource(dir / "text.json"), InvalidArgument);
  EXPECT_THROW(ReadCalibrationSource(dir / "missing.json"), IoError);
}

TEST(CalibrationSource, AppliedToAScenarioItReplacesTheOpticsOrTheCamera) {
  const auto dir = TempDir();
  const std::string text =
      R"({"microscope": {"magnification": 500, "working_distance_mm": 10, "width": 128, "height": 96},
          "bodies": [{"name": "c", "generator": "cantilever"}]})";
  Scenario scenario = ParseScenario(text, "test.json", ".");
  ApplyCalibration(ReadCalibrationSource(WriteOptics(dir)), &scenario);
  const PerspectiveCamera& p = std::get<PerspectiveCamera>(scenario.scene.camera);
  EXPECT_NEAR(p.fu, 9.0 * 500 * (10e-3 + 0.030) * 128, 1e-6);
  EXPECT_NEAR(scenario.scene.camera_from_world.translation().z(), 10e-3 + 0.030, 1e-12);
  EXPECT_NEAR(scenario.scene.pixel_size_m, 1.0 / (9.0 * 500 * 128), 1e-15);
  EXPECT_EQ(scenario.scene.bodies.size(), 1u);
  EXPECT_NEAR(scenario.optics.lambda_per_m, 9.0, 1e-9);
  // A calib.json of another size.
  Scenario other = ParseScenario(text, "test.json", ".");
  EXPECT_THROW(ApplyCalibration(ReadCalibrationSource(WriteCalibration(dir)), &other), InvalidArgument);
  // One of the scenario's size: its camera replaces the scenario's, the world stays at its depth.
  Scenario same = ParseScenario(
      R"({"microscope": {"magnification": 100, "working_distance_mm": 15, "width": 1000, "height": 768},
          "bodies": [{"name": "c", "generator": "cantilever"}]})",
      "test.json", ".");
  const double z0 = same.scene.camera_from_world.translation().z();
  ApplyCalibration(ReadCalibrationSource(WriteCalibration(dir)), &same);
  const PerspectiveCamera& c = std::get<PerspectiveCamera>(same.scene.camera);
  EXPECT_DOUBLE_EQ(c.fu, 15000);
  EXPECT_DOUBLE_EQ(c.v0, 380.0);
  EXPECT_DOUBLE_EQ(same.scene.camera_from_world.translation().z(), z0);
  EXPECT_NEAR(same.scene.pixel_size_m, z0 / 15000, 1e-15);
}

}  // namespace
}  // namespace semvis
