#include "semvis/calib/optics_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kLambda = 1.0 / 0.1143;  // SemOptics' default (a 114.3 mm reference display)
constexpr double kOffset = 0.040;

// 4 magnifications x 3 working distances (the thesis's twelve calibrations), 1000 px images,
// f measured with a relative sigma `relative_sigma` and Gaussian noise of that sigma.
std::vector<OpticsSample> Campaign(std::uint64_t seed, double relative_sigma) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<OpticsSample> samples;
  for (double m : {100.0, 200.0, 400.0, 800.0}) {
    for (double wd_mm : {5.0, 10.0, 15.0}) {
      OpticsSample s;
      s.magnification = m;
      s.working_distance_m = wd_mm * 1e-3;
      s.width = 1000;
      const double f = kLambda * m * (s.working_distance_m + kOffset) * s.width;
      s.f_sigma_px = relative_sigma * f;
      s.f_px = f + s.f_sigma_px * noise(rng);
      s.source = "calib_" + std::to_string(static_cast<int>(m)) + "x_wd" + std::to_string(static_cast<int>(wd_mm)) + ".json";
      samples.push_back(s);
    }
  }
  return samples;
}

TEST(OpticsFit, NoiseFreeCalibrationsGiveTheModelExactly) {
  std::vector<OpticsSample> samples = Campaign(1, 1e-3);
  for (OpticsSample& s : samples) s.f_px = kLambda * s.magnification * (s.working_distance_m + kOffset) * s.width;
  const OpticsFitResult r = FitOptics(samples);
  EXPECT_NEAR(r.lambda_per_m / kLambda, 1.0, 1e-12);
  EXPECT_NEAR(r.offset_m, kOffset, 1e-12);
  EXPECT_EQ(r.inliers, 12);
  EXPECT_EQ(r.outliers, 0);
  EXPECT_EQ(r.dof, 10);
  EXPECT_NEAR(r.t_quantile, 2.2281, 1e-4);
  for (const OpticsResidual& e : r.residuals) EXPECT_NEAR(e.residual_px, 0.0, 1e-8 * e.f_px);
}

// Over 400 noise seeds: the reported sigmas match the scatter of the estimates, and the 95%
// intervals hold the truth about 95% of the time.
TEST(OpticsFit, UncertaintiesMatchTheScatterAndIntervalsCoverTheTruth) {
  const int runs = 400;
  double sum_l = 0, sum_l2 = 0, sum_o = 0, sum_o2 = 0, reported_l = 0, reported_o = 0;
  int covered_l = 0, covered_o = 0, flagged = 0;
  for (int seed = 0; seed < runs; ++seed) {
    const OpticsFitResult r = FitOptics(Campaign(100 + seed, 1e-3));
    sum_l += r.lambda_per_m;
    sum_l2 += r.lambda_per_m * r.lambda_per_m;
    sum_o += r.offset_m;
    sum_o2 += r.offset_m * r.offset_m;
    reported_l += r.lambda_sigma_per_m / runs;
    reported_o += r.offset_sigma_m / runs;
    covered_l += r.lambda_lo_per_m <= kLambda && kLambda <= r.lambda_hi_per_m;
    covered_o += r.offset_lo_m <= kOffset && kOffset <= r.offset_hi_m;
    flagged += r.outliers;
  }
  const double sd_l = std::sqrt(sum_l2 / runs - std::pow(sum_l / runs, 2));
  const double sd_o = std::sqrt(sum_o2 / runs - std::pow(sum_o / runs, 2));
  std::printf("f sigma 0.1%%: lambda sd %.3e (reported %.3e, %.3f%% of lambda), d_o sd %.3e m (reported %.3e), "
              "coverage %d / %d and %d / %d, %d flagged\n",
              sd_l, reported_l, 100 * sd_l / kLambda, sd_o, reported_o, covered_l, runs, covered_o, runs, flagged);
  EXPECT_NEAR(sum_l / runs / kLambda, 1.0, 3 * sd_l / kLambda / std::sqrt(runs));
  EXPECT_NEAR(sum_o / runs / kOffset, 1.0, 3 * sd_o / kOffset / std::sqrt(runs));
  // Scaling by the reduced chi-square when above 1 makes the reported sigma a little larger.
  EXPECT_GT(reported_l / sd_l, 0.9);
  EXPECT_LT(reported_l / sd_l, 1.3);
  EXPECT_GT(reported_o / sd_o, 0.9);
  EXPECT_LT(reported_o / sd_o, 1.3);
  EXPECT_GE(covered_l, 0.93 * runs);
  EXPECT_GE(covered_o, 0.93 * runs);
  // Three sigma on 12 Gaussian residuals: rarely an outlier.
  EXPECT_LT(flagged, 0.06 * runs);
}

TEST(OpticsFit, AnOutlierIsFlaggedAndLeftOut) {
  std::vector<OpticsSample> samples = Campaign(7, 1e-3);
  samples[5].f_px *= 1.05;  // 50 sigma off: a calibration gone wrong
  const OpticsFitResult r = FitOptics(samples);
  const OpticsFitResult clean = FitOptics(Campaign(7, 1e-3));
  EXPECT_EQ(r.outliers, 1);
  EXPECT_TRUE(r.residuals[5].outlier);
  EXPECT_GT(r.residuals[5].normalised, 40);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(r.residuals[i].outlier, i == 5) << i;
  }
  EXPECT_EQ(r.dof, 9);
  // Without it the fit is close to the one on clean data (one calibration fewer).
  EXPECT_NEAR(r.lambda_per_m, clean.lambda_per_m, 2 * clean.lambda_sigma_per_m);
  EXPECT_NEAR(r.offset_m, clean.offset_m, 2 * clean.offset_sigma_m);
  EXPECT_LT(std::abs(r.lambda_per_m / kLambda - 1), 0.01);
  EXPECT_LT(std::abs(r.offset_m / kOffset - 1), 0.02);
  // Plain least squares with it in would be pulled away by many sigmas.
  OpticsFitOptions no_rejection;
  no_rejection.outlier_threshold = 1e9;
  const OpticsFitResult pulled = FitOptics(samples, no_rejection);
  EXPECT_GT(std::abs(pulled.offset_m - kOffset), 5 * clean.offset_sigma_m);
  const nlohmann::json j = nlohmann::json::parse(OpticsFitToJson(r));
  EXPECT_EQ(j["outliers"].get<int>(), 1);
  EXPECT_TRUE(j["calibrations"][5]["outlier"].get<bool>());
  EXPECT_NEAR(j["lambda_per_m"].get<double>(), r.lambda_per_m, 1e-12);
  EXPECT_NEAR(j["offset_ci_m"][1].get<double>(), r.offset_hi_m, 1e-15);
  EXPECT_NEAR(r.Optics().FocalLengthPx(400, 10e-3, 1000), r.residuals[7].f_model_px, 1e-6);
}

TEST(OpticsFit, BadInputsNameTheProblem) {
  auto message = [](const std::vector<OpticsSample>& samples) -> std::string {
    try {
      FitOptics(samples);
    } catch (const InvalidArgument& e) {
      return e.what();
    }
    return "(no error)";
  };
  std::vector<OpticsSample> samples = Campaign(3, 1e-3);
  EXPECT_NE(message({samples.begin(), samples.begin() + 11}).find("at least 12 calibrations, got 11"), std::string::npos);
  std::vector<OpticsSample> bad = samples;
  bad[2].f_sigma_px = 0;
  EXPECT_NE(message(bad).find("calib_100x_wd15.json: f_sigma_px must be > 0"), std::string::npos);
  bad = samples;
  for (OpticsSample& s : bad) s.working_distance_m = 10e-3;
  EXPECT_NE(message(bad).find("at least two working distances"), std::string::npos);
  OpticsFitOptions options;
  options.confidence = 1.5;
  EXPECT_THROW(FitOptics(samples, options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
