#include "semvis/microscope/contrast.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(Contrast, TiltYieldRisesAsOneOverCosineAndIsClamped) {
  ContrastOptions o;
  EXPECT_DOUBLE_EQ(TiltYield(0.5, 1.0, o), 0.5);
  EXPECT_NEAR(TiltYield(0.5, std::cos(60 * kPi / 180), o), 1.0, 1e-12);
  EXPECT_NEAR(TiltYield(0.5, 0.0, o), 0.5 / std::cos(80 * kPi / 180), 1e-12);  // clamped
  o.tilt_exponent = 2;
  EXPECT_NEAR(TiltYield(0.5, 0.5, o), 2.0, 1e-12);
}

TEST(Contrast, EdgeFactorDecaysToOneAtTheCutoff) {
  ContrastOptions o;
  EXPECT_NEAR(EdgeFactor(0, o), 1 + o.edge_gain, 1e-12);
  EXPECT_DOUBLE_EQ(EdgeFactor(o.edge_max_distance_px, o), 1.0);
  EXPECT_DOUBLE_EQ(EdgeFactor(100, o), 1.0);
  double previous = EdgeFactor(0, o);
  for (double d = 0.25; d < o.edge_max_distance_px; d += 0.25) {
    EXPECT_LT(EdgeFactor(d, o), previous);
    previous = EdgeFactor(d, o);
  }
  // Close to the plain exponential near the edge.
  EXPECT_NEAR(EdgeFactor(1, o), 1 + o.edge_gain * std::exp(-1.0), 2e-3);
}

TEST(Contrast, DefaultsMeetTheRoseCriterionAt500ns) {
  const NoiseOptions o;
  EXPECT_NEAR(PrimaryElectrons(o.beam_current_a, 500e-9), 99.86, 0.01);
  EXPECT_NEAR(RoseRatio(0.5, 0.25, 500e-9, o), 4.97, 0.01);
  EXPECT_NEAR(RoseRatio(0.5, 0.25, 250e-9, o), 3.50, 0.01);
  EXPECT_NEAR(RoseRatio(0.5, 0.25, 1000e-9, o), 7.05, 0.01);
}

TEST(Contrast, PoissonSamplerHasPoissonMoments) {
  for (double mean : {0.7, 3.0, 9.9, 10.0, 25.0, 100.0, 1000.0}) {
    double sum = 0, sum2 = 0;
    const int n = 200000;
    for (int i = 0; i < n; ++i) {
      PixelRng rng(PixelRng::Key(5, 0, i, 17));
      const double k = SamplePoisson(mean, &rng);
      sum += k;
      sum2 += k * k;
    }
    const double m = sum / n, var = sum2 / n - m * m;
    EXPECT_NEAR(m, mean, 4 * std::sqrt(mean / n)) << mean;
    EXPECT_NEAR(var / mean, 1.0, 0.02) << mean;
  }
  // P(0) for a small mean.
  int zeros = 0;
  for (int i = 0; i < 100000; ++i) {
    PixelRng rng(PixelRng::Key(9, 1, i, 0));
    zeros += SamplePoisson(1.0, &rng) == 0;
  }
  EXPECT_NEAR(zeros / 1e5, std::exp(-1.0), 0.005);
}

TEST(Contrast, PixelStreamsAreKeyedNotOrdered) {
  PixelRng a(PixelRng::Key(1, 2, 3, 4)), b(PixelRng::Key(1, 2, 3, 4)), c(PixelRng::Key(1, 2, 4, 3));
  EXPECT_EQ(a.Next(), b.Next());
  EXPECT_NE(PixelRng(PixelRng::Key(1, 2, 3, 4)).Next(), c.Next());
  EXPECT_NE(PixelRng::Key(1, 2, 3, 4), PixelRng::Key(1, 3, 3, 4));
  double s = 0, s2 = 0;
  for (int i = 0; i < 100000; ++i) {
    PixelRng r(PixelRng::Key(3, 0, i, 0));
    const double x = r.Normal();
    s += x;
    s2 += x * x;
  }
  EXPECT_NEAR(s / 1e5, 0, 0.015);
  EXPECT_NEAR(s2 / 1e5, 1, 0.015);
}

TEST(Contrast, GreyValuesWithoutNoiseAreTheExpectedValue) {
  NoiseOptions o;
  o.shot_noise = false;
  PixelRng rng(1);
  EXPECT_EQ(SampleGrey(0.25, 100, 1, 0, o, &rng), 14000);
  EXPECT_EQ(SampleGrey(0.25, 100, 1.1, 0.05, o, &rng), 17000);
  EXPECT_EQ(SampleGrey(10, 100, 1, 0, o, &rng), 65535);  // saturates
  o.bit_depth = 8;
  EXPECT_EQ(SampleGrey(0.25, 100, 1, 0, o, &rng), 54);  // 14000 / 257 = 54.5 -> 54
}

TEST(Contrast, ShotNoiseGivesTheDocumentedStandardDeviation) {
  const NoiseOptions o;
  const double n = PrimaryElectrons(o.beam_current_a, 500e-9);
  double s = 0, s2 = 0;
  const int count = 100000;
  for (int i = 0; i < count; ++i) {
    PixelRng rng(PixelRng::Key(2, 0, i, 0));
    const double g = SampleGrey(0.25, n, 1, 0, o, &rng);
    s += g;
    s2 += g * g;
  }
  const double mean = s / count, sd = std::sqrt(s2 / count - mean * mean);
  EXPECT_NEAR(mean, 14000, 20);
  const double expected_sd = o.gain_counts_per_yield * std::sqrt(n * 0.25 + 0.25) / n;
  EXPECT_NEAR(sd / expected_sd, 1.0, 0.01);
}

TEST(Contrast, ChamferDistanceIsExactOnAxesAndClamped) {
  ImageU8 seeds(20, 10, 0);
  seeds(5, 5) = 1;
  ImageF32 d(20, 10, -1.0f);
  ChamferDistance(seeds, 0, 0, 20, 10, 6.0f, &d);
  EXPECT_FLOAT_EQ(d(5, 5), 0);
  EXPECT_FLOAT_EQ(d(8, 5), 3);
  EXPECT_FLOAT_EQ(d(5, 2), 3);
  EXPECT_NEAR(d(7, 7), 8.0 / 3.0, 1e-6);
  EXPECT_FLOAT_EQ(d(19, 5), 6);  // clamped
  // A sub-rectangle leaves the rest untouched and agrees with the full transform inside.
  ImageF32 e(20, 10, -1.0f);
  ChamferDistance(seeds, 2, 2, 12, 9, 6.0f, &e);
  EXPECT_FLOAT_EQ(e(0, 0), -1.0f);
  EXPECT_FLOAT_EQ(e(8, 5), 3);
}

TEST(Contrast, GaussianBlurKeepsTheSumAndHasTheRightSpread) {
  ImageF32 img(41, 41, 0.0f);
  img(20, 20) = 1.0f;
  GaussianBlur(2.0, 0, 0, 41, 41, &img);
  double sum = 0, var = 0;
  for (int v = 0; v < 41; ++v) {
    for (int u = 0; u < 41; ++u) {
      sum += img(u, v);
      var += img(u, v) * (u - 20) * (u - 20);
    }
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_NEAR(var, 4.0, 0.15);  // kernel truncated at 3 sigma
  EXPECT_NEAR(img(20, 20), 1.0 / (2 * kPi * 4), 2e-3);
}

}  // namespace
}  // namespace semvis
