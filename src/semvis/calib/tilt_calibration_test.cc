#include "semvis/calib/tilt_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "semvis/calib/tilt_series_sim.h"
#include "semvis/core/check.h"
#include "semvis/render/ray_caster.h"

namespace semvis {
namespace {

const std::filesystem::path kScenarios = std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios";

// 500 px series of the rough specimen, tilts -6..+6 deg in 3 deg steps, at a slow-scan dwell
// (100 us: at the scenario's 2 us the grey noise equals the texture's contrast).
SimulatedTiltSeries Simulate(double magnification, int frames = 5,
                             const char* scenario = "specimen_tilt_100x_wd15.json") {
  TiltSeriesSimOptions o;
  o.specimen_scale = 100.0 / magnification;
  o.size_px = 500;
  o.dwell_ns = 100000;
  o.magnification = magnification;
  o.frames = frames;
  return SimulateTiltSeries(kScenarios / scenario, o);
}

const SimulatedTiltSeries& Series100x() {
  static const SimulatedTiltSeries series = Simulate(100);
  return series;
}

// Exact projections of surface points seen at a grid of frame-0 pixels, plus Gaussian noise.
std::vector<PointTrack> ExactTracks(const SimulatedTiltSeries& s, double noise_px,
                                    const Distortion& distortion = {}, std::uint64_t seed = 1) {
  RayCaster caster;
  caster.SetBodies({RenderBody{s.mesh.get(), s.camera_from_model[0], 0}});
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, noise_px);
  const int w = Width(s.camera), h = Height(s.camera);
  const double r_n = 0.5 * std::hypot(w, h);
  std::vector<PointTrack> tracks;
  for (int v = 10; v < h - 10; v += 8) {
    for (int u = 10; u < w - 10; u += 8) {
      SceneHit hit;
      if (!caster.Cast(PixelRay(s.camera, Eigen::Vector2d(u, v)), 1.0, &hit)) continue;
      const Eigen::Vector3d x_model = s.camera_from_model[0].Inverse() * hit.p_in_camera;
      PointTrack t;
      bool inside = true;
      for (const SE3& pose : s.camera_from_model) {
        const Eigen::Vector2d ideal = Project(s.camera, pose * x_model);
        const Eigen::Vector2d seen = Distort(distortion, ideal, s.principal_point_px, r_n);
        inside = inside && seen.x() >= 0 && seen.y() >= 0 && seen.x() <= w - 1 && seen.y() <= h - 1;
        t.pixels.push_back(seen + Eigen::Vector2d(noise(rng), noise(rng)));
      }
      if (inside) tracks.push_back(t);
    }
  }
  return tracks;
}

TEST(TiltCalibration, BundleAdjustmentIsUnbiasedOnExactTracks) {
  const SimulatedTiltSeries& s = Series100x();
  // 0.05 px noise: f within 3 sigma, and sigma f within a factor 2 of the scatter over seeds.
  std::vector<double> f;
  double sigma_sum = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    const TiltCalibrationResult r =
        CalibrateFromTracks(ExactTracks(s, 0.05, {}, seed), 500, 500, s.tilts_deg, {});
    ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.reason;
    EXPECT_NEAR(r.calibration.f_px, s.f_px, 3 * r.calibration.f_sigma_px);
    EXPECT_NEAR(r.calibration.reprojection_rms_px, 0.05 * std::sqrt(2.0), 0.02);
    EXPECT_EQ(r.calibration.regime, Regime::kPerspective);
    f.push_back(r.calibration.f_px);
    sigma_sum += r.calibration.f_sigma_px;
  }
  double mean = 0, var = 0;
  for (double x : f) mean += x / f.size();
  for (double x : f) var += (x - mean) * (x - mean) / (f.size() - 1);
  const double sigma_mean = sigma_sum / f.size();
  EXPECT_LT(sigma_mean / s.f_px, 0.03);
  EXPECT_GT(sigma_mean, 0.3 * std::sqrt(var));
  EXPECT_LT(sigma_mean, 5.0 * std::sqrt(var));
}

TEST(TiltCalibration, EstimatesUnknownTiltsOnExactTracks) {
  const SimulatedTiltSeries& s = Series100x();
  const TiltCalibrationResult r = CalibrateFromTracks(ExactTracks(s, 0.05), 500, 500, {}, {});
  ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.reason;
  EXPECT_EQ(r.calibration.tilt_source, TiltSource::kEstimated);
  for (std::size_t j = 0; j < s.images.size(); ++j) {
    EXPECT_NEAR(r.calibration.frames[j].tilt_deg, s.relative_tilts_deg[j], 0.05) << j;
  }
  EXPECT_NEAR(r.calibration.f_px, s.f_px, 3 * r.calibration.f_sigma_px);
}

// A series with the stage tilts and two frames moved in the specimen plane (a 20 deg in-plane
// rotation and a shift by a fifth of the field): a tilt series alone hardly sees a radial
// distortion, since the points absorb any warp common to all frames (docs/calibration_results.md).
SimulatedTiltSeries WithInPlaneMotion(SimulatedTiltSeries s) {
  const SE3 base = s.camera_from_model[2];
  const double field = 500 * s.pixel_size_m;
  s.camera_from_model.push_back(SE3(SO3::Exp(Eigen::Vector3d(0, 0, 20 * M_PI / 180)),
                                    Eigen::Vector3d::Zero()) * base);
  s.camera_from_model.push_back(SE3(SO3(), Eigen::Vector3d(0.2 * field, -0.2 * field, 0)) * base);
  s.tilts_deg.push_back(s.tilts_deg[2]);
  s.tilts_deg.push_back(s.tilts_deg[2]);
  return s;
}

TEST(TiltCalibration, RecoversRadialDistortionAndReportsNoneWithout) {
  const SimulatedTiltSeries s = WithInPlaneMotion(Series100x());
  TiltCalibrationOptions o;
  o.distortion = true;
  o.tilt_prior_sigma_deg = 1.0;
  // k1 with 0.5 px at the corner pixel.
  Distortion d;
  d.model = DistortionModel::kRadialTangential;
  d.k1 = 1.0;
  d.k1 = 0.5 / MaxCornerDisplacementPx(d, s.principal_point_px, 500, 500);
  ASSERT_NEAR(MaxCornerDisplacementPx(d, s.principal_point_px, 500, 500), 0.5, 1e-9);
  const TiltCalibrationResult with =
      CalibrateFromTracks(ExactTracks(s, 0.05, d), 500, 500, s.tilts_deg, o);
  ASSERT_EQ(with.status, CalibrationStatus::kOk) << with.reason;
  EXPECT_EQ(with.calibration.distortion.model, DistortionModel::kRadialTangential);
  EXPECT_NEAR(with.calibration.distortion.max_corner_px, 0.5, 0.05);
  const TiltCalibrationResult without =
      CalibrateFromTracks(ExactTracks(s, 0.05), 500, 500, s.tilts_deg, o);
  ASSERT_EQ(without.status, CalibrationStatus::kOk) << without.reason;
  EXPECT_EQ(without.calibration.distortion.model, DistortionModel::kNone);
  EXPECT_EQ(without.calibration.distortion.max_corner_px, 0.0);
}

TEST(TiltCalibration, SimulatedImagesAt100xArePerspective) {
  const SimulatedTiltSeries& s = Series100x();
  const TiltCalibrationResult r = CalibrateTiltSeries(s.images, s.tilts_deg, {});
  ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.reason;
  const Calibration& c = r.calibration;
  EXPECT_EQ(c.regime, Regime::kPerspective) << c.evidence.reason;
  EXPECT_GT(r.tracks, 500);
  EXPECT_LT(c.reprojection_rms_px, 0.25);
  for (std::size_t j = 0; j < s.images.size(); ++j) {
    EXPECT_NEAR(c.frames[j].tilt_deg, s.relative_tilts_deg[j], 0.05) << j;
  }
  // Measured 45,300 +- 5,200 px for 24,060 (docs/calibration_results.md: the matching's
  // shading-dependent shifts bias f upward at 500 px); bound the bias, not only the sigma.
  EXPECT_GT(c.f_px, 0.9 * s.f_px);
  EXPECT_LT(c.f_px, 2.2 * s.f_px);
  EXPECT_EQ(c.tilt_source, TiltSource::kGiven);
  EXPECT_EQ(c.residual_grid.cols * c.residual_grid.rows,
            static_cast<int>(c.residual_grid.count.size()));
}

// The specimen with its texture fixed to the surface and no tilt-dependent SE terms: the image
// features are surface points, and f comes out unbiased (seeds 1-2: 0.9965, 0.9972 of the truth,
// covariance sigma 0.31%).
TEST(TiltCalibration, SurfaceTexturedSpecimenGivesFWithinOnePercent) {
  const SimulatedTiltSeries s = Simulate(100, 5, "calib_textured_100x_wd15.json");
  const TiltCalibrationResult r = CalibrateTiltSeries(s.images, s.tilts_deg, {});
  ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.reason;
  const Calibration& c = r.calibration;
  EXPECT_EQ(c.regime, Regime::kPerspective) << c.evidence.reason;
  EXPECT_NEAR(c.f_px / s.f_px, 1.0, 0.01);
  EXPECT_NEAR(c.f_px, s.f_px, 3 * c.f_sigma_px + 0.002 * s.f_px);
  EXPECT_LT(c.f_sigma_px / c.f_px, 0.006);
  EXPECT_LT(c.reprojection_rms_px, 0.05);
  for (std::size_t j = 0; j < s.images.size(); ++j) {
    EXPECT_NEAR(c.frames[j].tilt_deg, s.relative_tilts_deg[j], 0.02) << j;
  }
}

TEST(TiltCalibration, SimulatedImagesAt2000xAreParallel) {
  const SimulatedTiltSeries s = Simulate(2000, 4);
  const TiltCalibrationResult r = CalibrateTiltSeries(s.images, s.tilts_deg, {});
  ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.reason;
  EXPECT_EQ(r.calibration.regime, Regime::kParallel) << r.calibration.evidence.reason;
  EXPECT_LT(r.calibration.reprojection_rms_px, 0.3);
}

TEST(TiltCalibration, BadInput) {
  const SimulatedTiltSeries& s = Series100x();
  const std::vector<ImageU8> two(s.images.begin(), s.images.begin() + 2);
  EXPECT_THROW(CalibrateTiltSeries(two, {}, {}), InvalidArgument);
  std::vector<ImageU8> sizes = s.images;
  sizes[2] = ImageU8(400, 500, 7);
  try {
    CalibrateTiltSeries(sizes, {}, {}, {"a.tif", "b.tif", "c.tif"});
    FAIL() << "no throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("c.tif: 400x500 differs from a.tif (500x500)"),
              std::string::npos)
        << e.what();
  }
  std::vector<ImageU8> flat(3, ImageU8(200, 200, 128));
  try {
    CalibrateTiltSeries(flat, {}, {});
    FAIL() << "no throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("flat field"), std::string::npos) << e.what();
  }
  // Noise without structure: a run-time outcome, not an exception.
  std::vector<ImageU8> noise;
  std::mt19937 rng(3);
  for (int k = 0; k < 3; ++k) {
    ImageU8 im(200, 200);
    for (std::size_t i = 0; i < im.size(); ++i) im.data()[i] = static_cast<std::uint8_t>(rng() % 256);
    noise.push_back(im);
  }
  const TiltCalibrationResult r = CalibrateTiltSeries(noise, {0, 3, 6}, {});
  EXPECT_EQ(r.status, CalibrationStatus::kFailed);
  EXPECT_NE(r.reason.find("too few point tracks"), std::string::npos) << r.reason;
  EXPECT_THROW(CalibrateTiltSeries(s.images, {0, 1}, {}), InvalidArgument);
}

}  // namespace
}  // namespace semvis
