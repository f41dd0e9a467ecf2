#include "semvis/features/matching.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// Two scaled-orthographic views of random 3D points: x_k = s_k R_k[0:2] X + t_k.
struct AffinePair {
  std::vector<Eigen::Vector2d> x1, x2;
};

AffinePair MakeAffinePair(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> coord(-100.0, 100.0);
  const Eigen::Matrix3d r1 =
      Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.1, 1, 0).normalized()).toRotationMatrix();
  const Eigen::Matrix3d r2 =
      Eigen::AngleAxisd(-0.12, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  AffinePair pair;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d x(coord(rng), coord(rng), coord(rng));
    pair.x1.push_back(1.0 * (r1 * x).head<2>() + Eigen::Vector2d(256, 250));
    pair.x2.push_back(1.01 * (r2 * x).head<2>() + Eigen::Vector2d(261, 244));
  }
  return pair;
}

TEST(AffineFundamental, ExactCorrespondencesHaveZeroResidual) {
  const AffinePair pair = MakeAffinePair(50, 3);
  const Eigen::Matrix3d f = FitAffineFundamental(pair.x1, pair.x2);
  EXPECT_EQ(f(0, 0), 0.0);
  EXPECT_EQ(f(1, 1), 0.0);
  EXPECT_NEAR(Eigen::Vector4d(f(0, 2), f(1, 2), f(2, 0), f(2, 1)).norm(), 1.0, 1e-12);
  for (int i = 0; i < 50; ++i) {
    EXPECT_LT(AffineEpipolarDistance(f, pair.x1[i], pair.x2[i]), 1e-9);
    EXPECT_LT(std::abs(pair.x2[i].homogeneous().dot(f * pair.x1[i].homogeneous())), 1e-9);
  }
  // Minimal case: four points are fitted exactly as well.
  const std::vector<Eigen::Vector2d> a(pair.x1.begin(), pair.x1.begin() + 4);
  const std::vector<Eigen::Vector2d> b(pair.x2.begin(), pair.x2.begin() + 4);
  const Eigen::Matrix3d f4 = FitAffineFundamental(a, b);
  for (int i = 0; i < 50; ++i) EXPECT_LT(AffineEpipolarDistance(f4, pair.x1[i], pair.x2[i]), 1e-6);
}

TEST(AffineFundamental, DistanceIsOrthogonalDistanceInJointSpace) {
  const AffinePair pair = MakeAffinePair(20, 5);
  const Eigen::Matrix3d f = FitAffineFundamental(pair.x1, pair.x2);
  const Eigen::Vector4d normal(f(0, 2), f(1, 2), f(2, 0), f(2, 1));
  // Moving the joint point 2.5 px along the plane normal gives distance 2.5 exactly.
  const Eigen::Vector2d x2 = pair.x2[0] + 2.5 * normal.head<2>();
  const Eigen::Vector2d x1 = pair.x1[0] + 2.5 * normal.tail<2>();
  EXPECT_NEAR(AffineEpipolarDistance(f, x1, x2), 2.5, 1e-9);
}

TEST(AffineFundamental, RejectsTooFewPoints) {
  const AffinePair pair = MakeAffinePair(3, 1);
  EXPECT_THROW(FitAffineFundamental(pair.x1, pair.x2), InvalidArgument);
}

TEST(AffineFundamental, RansacRejectsPlantedOutliers) {
  AffinePair pair = MakeAffinePair(300, 7);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, 0.2);
  std::uniform_real_distribution<double> shift(-60.0, 60.0);
  std::vector<char> planted(300, 0);
  for (int i = 0; i < 300; ++i) {
    pair.x2[i] += Eigen::Vector2d(noise(rng), noise(rng));
    if (i % 3 == 0) {  // 100 outliers, far from their epipolar lines
      Eigen::Vector2d d(shift(rng), shift(rng));
      if (d.norm() < 20) d *= 20 / d.norm();
      pair.x2[i] += d;
      planted[i] = 1;
    }
  }
  const RobustFitResult fit = RansacAffineFundamental(pair.x1, pair.x2, 1.5, 0.999, 5000, 1);
  ASSERT_TRUE(fit.ok);
  int false_inliers = 0, lost_inliers = 0;
  for (int i = 0; i < 300; ++i) {
    const double d = AffineEpipolarDistance(fit.f, pair.x1[i], pair.x2[i]);
    if (planted[i] && fit.inliers[i]) ++false_inliers;
    if (!planted[i] && !fit.inliers[i]) ++lost_inliers;
    if (!planted[i]) {
      EXPECT_LT(d, 1.5);
    }
  }
  // An outlier moved along its epipolar line by chance can pass; a few at most.
  EXPECT_LE(false_inliers, 4);
  EXPECT_EQ(lost_inliers, 0);
  EXPECT_GE(fit.num_inliers, 200);
  EXPECT_LE(fit.num_inliers, 204);
}

TEST(Fundamental, PerspectiveRansacKeepsInliersOfAnAffinePair) {
  // An affine pair also satisfies a general fundamental matrix (the affine one, rank 2).
  AffinePair pair = MakeAffinePair(200, 9);
  for (int i = 0; i < 200; i += 4) pair.x2[i] += Eigen::Vector2d(35, -28);
  const RobustFitResult fit = RansacFundamental(pair.x1, pair.x2, 1.0, 0.999, 2000);
  ASSERT_TRUE(fit.ok);
  int outliers_kept = 0;
  for (int i = 0; i < 200; i += 4) outliers_kept += fit.inliers[i];
  EXPECT_LE(outliers_kept, 3);
  EXPECT_GE(fit.num_inliers, 145);
}

TEST(DistanceFilter, RejectsDisplacementsFarFromTheMedian) {
  std::vector<Eigen::Vector2d> x1, x2;
  std::mt19937_64 rng(2);
  std::normal_distribution<double> noise(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    x1.emplace_back(i, 2 * i);
    x2.push_back(x1.back() + Eigen::Vector2d(10 + noise(rng), -4 + noise(rng)));
  }
  x2[17] = x1[17] + Eigen::Vector2d(40, -4);  // 30 px off the median displacement
  x2[90] = x1[90] + Eigen::Vector2d(10, 25);
  const std::vector<char> keep = DistanceFilter(x1, x2, 2.5, 1.0);
  EXPECT_EQ(keep[17], 0);
  EXPECT_EQ(keep[90], 0);
  int kept = 0;
  for (char k : keep) kept += k;
  // sigma ~ 1.414 * sqrt(1 + outlier share) ~ 3.1 px: only the two planted ones and the
  // noise tail beyond ~7.8 px (none at 2 dof with 200 draws, seed 2) go.
  EXPECT_EQ(kept, 198);
  // k = 0 rejected as a caller mistake.
  EXPECT_THROW(DistanceFilter(x1, x2, 0.0, 1.0), InvalidArgument);
}

TEST(DistanceFilter, SigmaFloorKeepsExactTranslations) {
  std::vector<Eigen::Vector2d> x1, x2;
  for (int i = 0; i < 50; ++i) {
    x1.emplace_back(i, i);
    x2.emplace_back(i + 3.0 + (i % 2 ? 1e-3 : -1e-3), i);
  }
  const std::vector<char> keep = DistanceFilter(x1, x2, 2.5, 1.0);
  for (char k : keep) EXPECT_EQ(k, 1);
}

TEST(Sampson, EqualsTheAffineDistanceForAnAffineF) {
  const AffinePair pair = MakeAffinePair(30, 5);
  const Eigen::Matrix3d f = FitAffineFundamental(pair.x1, pair.x2);
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector2d off = pair.x2[i] + Eigen::Vector2d(0.3 * i, -0.2 * i);
    EXPECT_NEAR(SampsonDistance(f, pair.x1[i], off), AffineEpipolarDistance(f, pair.x1[i], off),
                1e-9);
  }
}

// Frames with SIFT-like random descriptors: frame b holds a's keypoints moved by the affine
// pair's motion (descriptors slightly perturbed), plus for every fourth keypoint a decoy with
// almost its partner's descriptor 40 px along the epipolar line (ambiguous: must not match),
// and keypoints with fresh descriptors.
struct GuidedFrames {
  FrameFeatures a, b;
  std::vector<int> partner;  // of a's keypoint k in b
  std::vector<char> ambiguous;
};

GuidedFrames MakeGuidedFrames(std::uint64_t seed) {
  const AffinePair pair = MakeAffinePair(400, seed);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> value(0.0f, 1.0f);
  GuidedFrames g;
  for (FrameFeatures* f : {&g.a, &g.b}) f->width = f->height = 512;
  const auto add = [](FrameFeatures& f, const Eigen::Vector2d& xy, const std::vector<float>& d) {
    Keypoint k;
    k.xy = xy;
    k.response = 1.0f;
    f.keypoints.push_back(k);
    f.sift_descriptors.insert(f.sift_descriptors.end(), d.begin(), d.end());
    ++f.num_sift;
  };
  const Eigen::Matrix3d f = FitAffineFundamental(pair.x1, pair.x2);
  const Eigen::Vector2d along = Eigen::Vector2d(f(0, 2), f(1, 2)).unitOrthogonal();
  for (int i = 0; i < 400; ++i) {
    std::vector<float> d(FrameFeatures::kSiftDims), moved(d.size());
    for (float& v : d) v = value(rng);
    for (std::size_t k = 0; k < d.size(); ++k) moved[k] = d[k] + 0.05f * value(rng);
    add(g.a, pair.x1[i], d);
    g.partner.push_back(g.b.size());
    add(g.b, pair.x2[i], moved);
    g.ambiguous.push_back(i % 4 == 0);
    if (g.ambiguous.back()) {
      std::vector<float> decoy(d.size());
      for (std::size_t k = 0; k < d.size(); ++k) decoy[k] = moved[k] + 0.002f * value(rng);
      add(g.b, pair.x2[i] + 40.0 * along, decoy);
    }
  }
  for (int i = 0; i < 200; ++i) {
    std::vector<float> d(FrameFeatures::kSiftDims);
    for (float& v : d) v = value(rng);
    add(g.b, Eigen::Vector2d(256 + 100 * value(rng), 256 + 100 * value(rng)), d);
  }
  return g;
}

TEST(GuidedMatching, FindsTheTrueMatchesAndRejectsDecoysInTheWindow) {
  const GuidedFrames g = MakeGuidedFrames(11);
  MatchGuide guide;
  const AffinePair pair = MakeAffinePair(400, 11);
  guide.f = FitAffineFundamental(pair.x1, pair.x2);
  guide.displacement = pair.x2[0] - pair.x1[0];
  double radius = 0;
  for (int i = 0; i < 400; ++i) {
    radius = std::max(radius, (pair.x2[i] - pair.x1[i] - guide.displacement).norm());
  }
  guide.radius_px = radius + 50;  // wide enough that every decoy lies in the window
  guide.band_px = 3.0;
  const auto matches = MatchDescriptorsGuided(g.a, g.b, guide, 0.8, true);
  int right = 0, wrong = 0;
  for (const auto& [i, j] : matches) (g.partner[i] == j && !g.ambiguous[i] ? right : wrong)++;
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(right, 300);  // every keypoint without a decoy
  // A window too small to hold the partner finds nothing for it.
  guide.radius_px = 1e-3;
  guide.displacement = Eigen::Vector2d(1000, 1000);
  EXPECT_TRUE(MatchDescriptorsGuided(g.a, g.b, guide, 0.8, true).empty());
}

TEST(GuidedMatching, MatchPairAgreesWithExhaustiveOnAnEasyPair) {
  GuidedFrames g = MakeGuidedFrames(12);
  MatchOptions options;
  options.guide_features = 150;
  options.guide_min_keypoints = 0;
  const PairMatches guided = MatchPair(g.a, g.b, options);
  options.guided = false;
  const PairMatches exhaustive = MatchPair(g.a, g.b, options);
  ASSERT_TRUE(guided.ok) << guided.message;
  ASSERT_TRUE(exhaustive.ok) << exhaustive.message;
  int right = 0;
  for (const auto& [i, j] : guided.matches) right += g.partner[i] == j && !g.ambiguous[i];
  EXPECT_EQ(right, static_cast<int>(guided.matches.size()));
  EXPECT_GE(right, 290);
  EXPECT_NEAR(static_cast<double>(guided.matches.size()),
              static_cast<double>(exhaustive.matches.size()), 5.0);
}

// Blurred random texture (3 box passes over uniform noise), the second view shifted by a few
// pixels: thousands of SIFT and AKAZE keypoints with real descriptors.
std::vector<FrameFeatures> TexturedPair() {
  constexpr int kSize = 224;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> noise(0.0, 255.0);
  std::vector<double> v(kSize * kSize);
  for (double& x : v) x = noise(rng);
  for (int pass = 0; pass < 3; ++pass) {
    std::vector<double> w(v.size(), 0.0);
    for (int y = 2; y < kSize - 2; ++y) {
      for (int x = 2; x < kSize - 2; ++x) {
        for (int d = -2; d <= 2; ++d) w[y * kSize + x] += (v[(y + d) * kSize + x] + v[y * kSize + x + d]) / 10;
      }
    }
    v = w;
  }
  std::vector<FrameFeatures> out;
  for (int shift : {0, 3}) {
    ImageU8 image(kSize - 8, kSize - 8);
    for (int y = 0; y < image.height(); ++y) {
      for (int x = 0; x < image.width(); ++x) {
        image.data()[y * image.width() + x] = static_cast<std::uint8_t>(
            std::clamp((v[(y + 4) * kSize + x + shift + 2] - 127.0) * 6 + 127, 0.0, 255.0));
      }
    }
    out.push_back(DetectFeatures(image, FeatureOptions()));
  }
  return out;
}

// Reference: every distance in double, two nearest per row of a, nearest per row of b.
template <class Distance>
void BruteForce(int begin_a, int end_a, int begin_b, int end_b, Distance&& dist, double ratio,
                std::vector<std::pair<int, int>>& out) {
  for (int i = begin_a; i < end_a; ++i) {
    double d1 = std::numeric_limits<double>::infinity(), d2 = d1;
    int best = -1;
    for (int j = begin_b; j < end_b; ++j) {
      const double d = dist(i, j);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        best = j;
      } else if (d < d2) {
        d2 = d;
      }
    }
    if (!(d1 < ratio * d2)) continue;
    int back = -1;
    double back_d = std::numeric_limits<double>::infinity();
    for (int k = begin_a; k < end_a; ++k) {
      const double d = dist(k, best);
      if (d < back_d) {
        back_d = d;
        back = k;
      }
    }
    if (back == i) out.emplace_back(i, best);
  }
}

TEST(ExhaustiveMatching, EqualsBruteForceOverAllDescriptors) {
  const std::vector<FrameFeatures> f = TexturedPair();
  const FrameFeatures& a = f[0];
  const FrameFeatures& b = f[1];
  ASSERT_GT(a.num_sift, 300);
  ASSERT_GT(a.num_akaze, 100);
  constexpr int kS = FrameFeatures::kSiftDims, kA = FrameFeatures::kAkazeBytes;
  std::vector<std::pair<int, int>> expected;
  BruteForce(0, a.num_sift, 0, b.num_sift,
             [&](int i, int j) {
               double sum = 0;
               for (int k = 0; k < kS; ++k) {
                 const double d = a.sift_descriptors[i * kS + k] - b.sift_descriptors[j * kS + k];
                 sum += d * d;
               }
               return std::sqrt(sum);
             },
             0.8, expected);
  const int sift_matches = static_cast<int>(expected.size());
  BruteForce(a.num_sift, a.size(), b.num_sift, b.size(),
             [&](int i, int j) {
               int bits = 0;
               for (int k = 0; k < kA; ++k) {
                 bits += std::popcount(static_cast<unsigned>(
                     a.akaze_descriptors[(i - a.num_sift) * kA + k] ^
                     b.akaze_descriptors[(j - b.num_sift) * kA + k]));
               }
               return static_cast<double>(bits);
             },
             0.8, expected);
  EXPECT_GT(sift_matches, 100);
  EXPECT_GT(static_cast<int>(expected.size()) - sift_matches, 50);
  EXPECT_EQ(MatchDescriptors(a, b, 0.8, true), expected);
}

}  // namespace
}  // namespace semvis
