#include "semvis/microscope/contrast.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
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

TEST(Contrast, EdgePointDistanceIsToTheEdgeThroughThePoint) {
  EdgePoint e;
  EXPECT_TRUE(std::isinf(EdgePointDistance(e, 0, 0)));  // invalid: no edge
  e.valid = true;
  e.x = 10.25f, e.y = 4.0f, e.nx = 1.0f, e.ny = 0.0f;  // an edge along v through u = 10.25
  EXPECT_NEAR(EdgePointDistance(e, 12.0, 4.0), 1.75, 1e-6);
  EXPECT_NEAR(EdgePointDistance(e, 12.0, 4.5), 1.75, 1e-6);  // within half a pixel along it
  EXPECT_NEAR(EdgePointDistance(e, 8.0, 3.6), 2.25, 1e-6);   // either side
  EXPECT_NEAR(EdgePointDistance(e, 12.0, 7.0), std::hypot(1.75, 2.5), 1e-6);  // past its end
}

TEST(Contrast, PropagatedEdgePointsGiveTheDistanceToAStraightEdge) {
  // Seeds on both sides of the line n . (p - c) = 0 (30 deg), as the simulator sets them:
  // each pixel beside the line holds the foot of its centre on the line.
  const double angle = 30.0 * 3.14159265358979323846 / 180.0;
  const Eigen::Vector2d n(std::cos(angle), std::sin(angle)), c(20.3, 15.1);
  Image<EdgePoint> points(48, 32);
  for (int v = 0; v < 32; ++v) {
    for (int u = 0; u < 48; ++u) {
      const double d = n.dot(Eigen::Vector2d(u, v) - c);
      if (std::abs(d) > 0.75) continue;
      const Eigen::Vector2d foot = Eigen::Vector2d(u, v) - d * n;
      EdgePoint& e = points(u, v);
      e = {static_cast<float>(foot.x()), static_cast<float>(foot.y()), static_cast<float>(n.x()),
           static_cast<float>(n.y()), true};
    }
  }
  const EdgePoint untouched = points(1, 1);
  PropagateEdgePoints(2, 2, 46, 30, 6.0, &points);
  int checked = 0;
  double worst = 0;
  for (int v = 2; v < 30; ++v) {
    for (int u = 2; u < 46; ++u) {
      const double d = std::abs(n.dot(Eigen::Vector2d(u, v) - c));
      // Away from the rectangle's border (the simulator keeps its shaded pixels 7 px from it).
      const bool inner = u >= 9 && u < 39 && v >= 9 && v < 23;
      if (d < 5.5) {
        ASSERT_TRUE(points(u, v).valid) << u << "," << v;
        if (inner) {
          worst = std::max(worst, std::abs(EdgePointDistance(points(u, v), u, v) - d));
          ++checked;
        }
      } else if (d > 7.0) {
        EXPECT_FALSE(points(u, v).valid) << u << "," << v;  // beyond max_px: not propagated
      }
    }
  }
  EXPECT_GT(checked, 150);
  std::printf("propagated edge distance: worst error %.4f px over %d pixels\n", worst, checked);
  // Two-pass propagation is not exact: a pixel may inherit a seed whose foot lies a little
  // more than half a pixel along the line from its own (measured: 0.013 px).
  EXPECT_LT(worst, 0.02);
  EXPECT_EQ(points(1, 1).valid, untouched.valid);  // outside the rectangle: not touched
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
