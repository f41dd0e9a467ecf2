#include "semvis/calib/drift.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/microscope/scene.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Series {
  std::vector<ImageU16> images;
  std::vector<double> times_s;
  double pixel_size_m = 0;
};

// A textured substrate at 10,000x (22.3 nm pixels over 512 px, parallel projection), imaged
// every minute for `frames` minutes with shot noise, drifting by `drift`.
Series Simulate(const DriftModel& drift, int frames = 10, std::uint64_t seed = 3) {
  Scene scene = MakeEmptyScene(SemOptics{}, 10000, 10e-3, 512, 512, Projection::kParallel);
  scene.substrate.texture_amplitude = 0.4;
  scene.substrate.grain_size_m = 6 * scene.pixel_size_m;
  scene.drift = drift;
  SimulatedSemOptions options;
  options.seed = seed;
  SimulatedSem sem(scene, options);
  const ScanRequest request = sem.FullFrameRequest(500e-9);
  Series s;
  s.pixel_size_m = scene.pixel_size_m;
  for (int k = 0; k < frames; ++k) {
    sem.AdvanceTo(60.0 * k);
    const ScanResult scan = sem.Scan(request);
    s.images.push_back(scan.image);
    s.times_s.push_back(scan.MidTime());
  }
  return s;
}

DriftModel Linear(const Eigen::Vector2d& velocity_nm_per_min) {
  DriftModel d;
  d.velocity_m_per_s = velocity_nm_per_min * 1e-9 / 60.0;
  return d;
}

// The thesis's DSM 962 drifted ~10 nm/min, uniformly (sec. 3.5); here at 36.9 degrees.
TEST(Drift, TenNanometresPerMinuteAreMeasuredWithinFivePercentAndUniform) {
  const Eigen::Vector2d truth_nm(8.0, 6.0);
  const Series s = Simulate(Linear(truth_nm));
  DriftOptions options;
  options.pixel_size_m = s.pixel_size_m;
  const DriftResult r = MeasureDrift(s.images, s.times_s, options);
  ASSERT_TRUE(r.rate_nm_per_min.has_value());
  std::printf("10 nm/min: measured (%.3f, %.3f) nm/min +- (%.3f, %.3f) px/min, line rms %.4f px, "
              "tile deviation %.4f px/min (tolerance %.4f)\n",
              r.rate_nm_per_min->x(), r.rate_nm_per_min->y(), r.rate_sigma_px_per_min.x(),
              r.rate_sigma_px_per_min.y(), r.line_residual_rms_px, r.max_deviation_px_per_min,
              r.uniformity_tolerance_px_per_min);
  EXPECT_LT((*r.rate_nm_per_min - truth_nm).norm(), 0.05 * truth_nm.norm());
  EXPECT_NEAR(*r.speed_nm_per_min, 10.0, 0.5);
  EXPECT_TRUE(r.uniform);
  EXPECT_TRUE(r.linear);
  EXPECT_LT(r.line_residual_rms_px, 0.1);
  ASSERT_EQ(r.tiles.size(), 16u);
  for (const DriftTile& t : r.tiles) {
    EXPECT_LT((t.rate_px_per_min - r.rate_px_per_min).norm(), 0.05 * r.speed_px_per_min)
        << "tile at " << t.centre_px.transpose() << " rms " << t.residual_rms_px << " resp " << t.min_response
        << [&] { std::string o; for (auto& x : t.shifts_px) o += " (" + std::to_string(x.x()) + "," + std::to_string(x.y()) + ")"; return o; }();
  }
  // Frame to frame, each step is one minute's drift.
  const Eigen::Vector2d step_truth = truth_nm * 1e-9 / s.pixel_size_m;
  for (std::size_t k = 1; k < r.frames.size(); ++k) {
    const double dt_min = (r.frames[k].time_s - r.frames[k - 1].time_s) / 60.0;
    EXPECT_LT((r.frames[k].step_px - step_truth * dt_min).norm(), 0.1) << "frame " << k;
  }
}

// Fig. 3.13: at 10,000x the drift is ~1 px/min.
TEST(Drift, OnePixelPerMinuteAtTenThousandTimesIsMeasuredWithinFivePercent) {
  Series probe = Simulate(DriftModel{}, 3);
  const double pixel_nm = probe.pixel_size_m * 1e9;
  const Series s = Simulate(Linear(Eigen::Vector2d(0.0, -pixel_nm)));
  const DriftResult r = MeasureDrift(s.images, s.times_s);
  std::printf("1 px/min: measured (%.4f, %.4f) px/min, uniform %d, deviation %.4f px/min\n",
              r.rate_px_per_min.x(), r.rate_px_per_min.y(), r.uniform, r.max_deviation_px_per_min);
  EXPECT_LT((r.rate_px_per_min - Eigen::Vector2d(0.0, -1.0)).norm(), 0.05);
  EXPECT_FALSE(r.rate_nm_per_min.has_value());
  EXPECT_TRUE(r.uniform);
  EXPECT_TRUE(r.linear);
}

// A field turning about the optical axis is not one translation: reported non-uniform, with
// its rotation rate.
TEST(Drift, RotationalDriftIsReportedNonUniformWithItsRate) {
  DriftModel d = Linear(Eigen::Vector2d(10.0, 0.0));
  d.rotation_rad_per_s = 0.2 * kPi / 180 / 60;  // 0.2 deg/min: ~1 px/min at the corner tiles
  const Series s = Simulate(d);
  const DriftResult r = MeasureDrift(s.images, s.times_s);
  std::printf("rotational: rotation %.5f rad/min (truth %.5f), scale %.2e /min, deviation %.3f px/min "
              "(tolerance %.3f), translation-only rms %.3f, affine rms %.4f px/min\n",
              r.rotation_rad_per_min, 0.2 * kPi / 180, r.scale_per_min, r.max_deviation_px_per_min,
              r.uniformity_tolerance_px_per_min, r.translation_only_rms_px_per_min, r.affine_rms_px_per_min);
  EXPECT_FALSE(r.uniform);
  EXPECT_NEAR(r.rotation_rad_per_min, 0.2 * kPi / 180, 0.05 * 0.2 * kPi / 180);
  EXPECT_LT(std::abs(r.scale_per_min), 1e-4);
  EXPECT_GT(r.max_deviation_px_per_min, 5 * r.uniformity_tolerance_px_per_min);
  EXPECT_LT(r.affine_rms_px_per_min, 0.1 * r.translation_only_rms_px_per_min);
}

// No drift: a rate of a few thousandths of a pixel per minute, uniform, linear.
TEST(Drift, NoDriftMeasuresNearZeroAndUniform) {
  DriftModel d;
  d.velocity_m_per_s.setZero();
  const Series s = Simulate(d);
  const DriftResult r = MeasureDrift(s.images, s.times_s);
  EXPECT_LT(r.speed_px_per_min, 0.005);
  EXPECT_TRUE(r.uniform);
  EXPECT_TRUE(r.linear);
}

// Charging changes gain and offset from frame to frame (Fig. 4.13); the photometric terms of
// the refinement absorb it and the rate stays within 5%.
TEST(Drift, ChargingDoesNotBiasTheRate) {
  const Eigen::Vector2d truth_nm(8.0, 6.0);
  Scene scene = MakeEmptyScene(SemOptics{}, 10000, 10e-3, 512, 512, Projection::kParallel);
  scene.substrate.texture_amplitude = 0.4;
  scene.substrate.grain_size_m = 6 * scene.pixel_size_m;
  scene.drift = Linear(truth_nm);
  scene.charging.enabled = true;
  scene.charging.gain_amplitude = 0.2;
  scene.charging.offset_amplitude = 0.05;
  scene.charging.time_scale_s = 100;
  SimulatedSem sem(scene);
  std::vector<ImageU16> images;
  std::vector<double> times;
  for (int k = 0; k < 10; ++k) {
    sem.AdvanceTo(60.0 * k);
    const ScanResult scan = sem.Scan(sem.FullFrameRequest(500e-9));
    images.push_back(scan.image);
    times.push_back(scan.MidTime());
  }
  DriftOptions options;
  options.pixel_size_m = scene.pixel_size_m;
  const DriftResult r = MeasureDrift(images, times, options);
  double gain_lo = 10, gain_hi = 0;
  for (const DriftFrame& f : r.frames) {
    gain_lo = std::min(gain_lo, f.gain);
    gain_hi = std::max(gain_hi, f.gain);
  }
  std::printf("charging: measured (%.3f, %.3f) nm/min, fitted gain %.3f..%.3f\n", r.rate_nm_per_min->x(),
              r.rate_nm_per_min->y(), gain_lo, gain_hi);
  EXPECT_GT(gain_hi - gain_lo, 0.05);  // the brightness did change
  EXPECT_LT((*r.rate_nm_per_min - truth_nm).norm(), 0.05 * truth_nm.norm());
  EXPECT_TRUE(r.uniform);
}

// A slow vibration (1.5 px amplitude, 10 min period) on top of the rate: not linear.
TEST(Drift, OscillatingDriftIsReportedNotLinear) {
  DriftModel d = Linear(Eigen::Vector2d(10.0, 0.0));
  d.vibration_amplitude_m = Eigen::Vector2d(0.0, 33e-9);
  d.vibration_frequency_hz = 1.0 / 600.0;
  const Series s = Simulate(d);
  const DriftResult r = MeasureDrift(s.images, s.times_s);
  EXPECT_FALSE(r.linear);
  EXPECT_GT(r.line_residual_rms_px, 0.5);
  EXPECT_TRUE(r.uniform);
}

ImageU16 Crop(const ImageU16& image, int margin) {
  ImageU16 out(image.width() - 2 * margin, image.height() - 2 * margin);
  for (int v = 0; v < out.height(); ++v) {
    for (int u = 0; u < out.width(); ++u) out(u, v) = image(u + margin, v + margin);
  }
  return out;
}

// Corrected frames line up with the first: their residual drift is a few hundredths of a pixel.
TEST(Drift, CorrectionAlignsTheSequenceWithTheFirstFrame) {
  for (const bool rotating : {false, true}) {
    DriftModel d = Linear(Eigen::Vector2d(20.0, -15.0));
    if (rotating) d.rotation_rad_per_s = 0.2 * kPi / 180 / 60;
    const Series s = Simulate(d, 6);
    const DriftResult r = MeasureDrift(s.images, s.times_s);
    EXPECT_EQ(r.uniform, !rotating);
    std::vector<ImageU16> corrected;
    // Pixels that came from outside frame k are 0; only the interior is compared.
    for (int k = 0; k < 6; ++k) corrected.push_back(Crop(CorrectDrift(s.images[k], r, k), 24));
    const DriftResult after = MeasureDrift(corrected, s.times_s);
    for (const DriftFrame& f : after.frames) {
      EXPECT_LT(f.shift_px.norm(), 0.05) << "rotating " << rotating << " frame at " << f.time_s << " s";
    }
    std::printf("corrected (rotating %d): residual field deviation %.4f px/min (before %.4f), last shift %.4f px\n", rotating,
                after.max_deviation_px_per_min, r.max_deviation_px_per_min, after.frames.back().shift_px.norm());
    EXPECT_LT(after.max_deviation_px_per_min, 0.03) << "rotating " << rotating;
  }
}

TEST(Drift, ResultJsonHoldsTheRatesAndTheVerdicts) {
  const Series s = Simulate(Linear(Eigen::Vector2d(10.0, 0.0)), 4);
  DriftOptions options;
  options.pixel_size_m = s.pixel_size_m;
  const DriftResult r = MeasureDrift(s.images, s.times_s, options);
  const nlohmann::json j = nlohmann::json::parse(DriftResultToJson(r));
  EXPECT_EQ(j["frames"].size(), 4u);
  EXPECT_EQ(j["tiles"].size(), 16u);
  EXPECT_NEAR(j["speed_nm_per_min"].get<double>(), *r.speed_nm_per_min, 1e-9);
  EXPECT_EQ(j["uniform"].get<bool>(), r.uniform);
  EXPECT_NEAR(j["frames"][3]["shift_px"][0].get<double>(), r.frames[3].shift_px.x(), 1e-9);
}

// The Zeiss sample in shared/data/real: "Date :8 Mar 2016", "Time :10:44:48".
TEST(Drift, AcquisitionTimeComesFromZeissMetadata) {
  const SemImage sample = ReadSemImage(std::string(SEMVIS_SHARED_DIR) + "/data/real/zeiss-metadata-sample.tif");
  const std::optional<double> t = AcquisitionTimeS(sample.metadata);
  ASSERT_TRUE(t.has_value());
  EXPECT_DOUBLE_EQ(*t, 1457433888.0);  // 2016-03-08 10:44:48 UTC
  SemMetadata other = sample.metadata;
  other.raw["AP_TIME"] = "Time :noon";
  EXPECT_FALSE(AcquisitionTimeS(other).has_value());
  EXPECT_FALSE(AcquisitionTimeS(SemMetadata{}).has_value());
}

TEST(Drift, BadInputsAreCallerErrorsNamingTheProblem) {
  const Series s = Simulate(Linear(Eigen::Vector2d(10.0, 0.0)), 3);
  auto message = [](const std::vector<ImageU16>& images, const std::vector<double>& times,
                    const DriftOptions& options = {}) -> std::string {
    try {
      MeasureDrift(images, times, options);
    } catch (const InvalidArgument& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message({s.images[0], s.images[1]}, {0, 1}).find("at least 3 images"), std::string::npos);
  EXPECT_NE(message(s.images, {0, 1}).find("one time per image"), std::string::npos);
  EXPECT_NE(message(s.images, {0, 2, 1}).find("times must increase"), std::string::npos);
  std::vector<ImageU16> mixed = s.images;
  mixed[2] = ImageU16(256, 512, 100);
  EXPECT_NE(message(mixed, {0, 1, 2}).find("image 2 is 256x512"), std::string::npos);
  std::vector<ImageU16> flat = s.images;
  flat[1] = ImageU16(512, 512, 1000);
  EXPECT_NE(message(flat, {0, 1, 2}).find("image 1 has no texture"), std::string::npos);
  DriftOptions bad;
  bad.tiles_x = 1;
  EXPECT_NE(message(s.images, {0, 1, 2}, bad).find("tiles_x must be in [2, 64], got 1"), std::string::npos);
  DriftOptions fine_grid;
  fine_grid.tiles_x = 32;
  EXPECT_NE(message(s.images, {0, 1, 2}, fine_grid).find("too small for a 32x4 tile grid"), std::string::npos);
  // Unrelated fields do not correlate: a run-time failure naming the frame.
  Series other = Simulate(Linear(Eigen::Vector2d(10.0, 0.0)), 3);
  std::vector<ImageU16> swapped = s.images;
  Scene elsewhere = MakeEmptyScene(SemOptics{}, 10000, 10e-3, 512, 512, Projection::kParallel);
  elsewhere.substrate.texture_amplitude = 0.4;
  elsewhere.substrate.grain_size_m = 6 * s.pixel_size_m;
  elsewhere.substrate.seed = 99;
  SimulatedSem sem(elsewhere);
  swapped[2] = sem.Scan(sem.FullFrameRequest(500e-9)).image;
  EXPECT_THROW(MeasureDrift(swapped, {0, 60, 120}), RuntimeError);
}

}  // namespace
}  // namespace semvis
