#include "semvis/sfm/metric_upgrade.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <random>

#include "semvis/core/check.h"
#include "semvis/sfm/factorization.h"
#include "semvis/sfm/measurement_matrix.h"

namespace semvis {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

SyntheticSeries Series(int frames, int points, double missing, std::uint64_t seed) {
  SyntheticSeriesOptions options;
  options.frames = frames;
  options.points = points;
  options.missing_fraction = missing;
  options.scale_jitter = 0.01;
  options.seed = seed;
  return MakeSyntheticRotationSeries(options);
}

// A random affine gauge: A -> A G, B -> B G^-T with B's last column kept at ones.
void ApplyAffineGauge(std::uint64_t seed, Eigen::MatrixXd* a, Eigen::MatrixXd* b) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Matrix4d k = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) k(i, j) = (i == j ? 2.0 : 0.0) + normal(rng);
    k(3, i) = 10.0 * normal(rng);
  }
  // B_new = B K keeps the ones when K's last column is e4; A_new = A K^-T.
  *b = *b * k;
  *a = *a * k.inverse().transpose();
}

void ExpectMatchesTruth(const SyntheticSeries& s, const MetricUpgradeResult& up,
                        double angle_tol_deg) {
  ASSERT_TRUE(up.ok) << up.message;
  const int frames = static_cast<int>(s.scales.size());
  ASSERT_EQ(static_cast<int>(up.camera_from_world.size()), frames);
  for (int f = 0; f < frames; ++f) {
    const Eigen::Matrix3d& r = up.camera_from_world[f];
    EXPECT_NEAR((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-9);
    EXPECT_NEAR(r.determinant(), 1.0, 1e-9);
    for (int g = 0; g < f; ++g) {
      const double truth =
          RelativeRotationAngle(s.camera_from_world[f], s.camera_from_world[g]) * kDeg;
      const double got = RelativeRotationAngle(up.camera_from_world[f], up.camera_from_world[g]) *
                         kDeg;
      EXPECT_NEAR(got, truth, angle_tol_deg) << "frames " << f << ", " << g;
    }
  }
  EXPECT_NEAR((up.camera_from_world[0] - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-9);
  // Scales are known up to one global factor; structure up to a similarity (and a mirror).
  double mean_true = 0.0;
  for (double v : s.scales) mean_true += v / frames;
  for (int f = 0; f < frames; ++f) {
    EXPECT_NEAR(up.scales[f], s.scales[f] / mean_true, 1e-8) << f;
  }
  const Eigen::Index points = s.b_true.rows();
  for (Eigen::Index p = 1; p < points; p += 7) {
    const double d_true = (s.b_true.row(p).head<3>() - s.b_true.row(0).head<3>()).norm();
    const double d_got = (up.points.col(p) - up.points.col(0)).norm();
    EXPECT_NEAR(d_got, d_true * mean_true, 1e-6 * d_true) << p;
  }
}

TEST(MetricUpgrade, ExactAffineCamerasGiveOrthonormalRotationsAndTrueAngles) {
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const SyntheticSeries s = Series(12, 60, 0.0, seed);
    Eigen::MatrixXd a = s.a_true;
    Eigen::MatrixXd b = s.b_true;
    ApplyAffineGauge(seed + 10, &a, &b);
    const MetricUpgradeResult up = MetricUpgrade(a, b);
    EXPECT_LT(up.orthonormality_rms, 1e-9) << up.message;
    ExpectMatchesTruth(s, up, 1e-6);
    // Translations depend on the (free) world origin; the metric cameras reproduce the data.
    for (int f = 0; f < 12; ++f) {
      const Eigen::Matrix<double, 2, 3> rows =
          up.scales[f] * up.camera_from_world[f].topRows<2>();
      EXPECT_NEAR((rows * up.points.col(5) + up.translations[f] -
                   s.m_true.block<2, 1>(2 * f, 5)).norm(), 0.0, 1e-8);
    }
  }
}

TEST(MetricUpgrade, AfterMissingDataFactorization) {
  const SyntheticSeries s = Series(36, 400, 0.8, 21);
  FactorizationOptions options;
  const FactorizationResult f = Factorize(s.data, options);
  ASSERT_LT(f.rms, 1e-9) << f.message;
  const MetricUpgradeResult up = MetricUpgrade(f.a, f.b);
  EXPECT_LT(up.orthonormality_rms, 1e-9);
  ExpectMatchesTruth(s, up, 1e-6);
}

TEST(MetricUpgrade, TooFewViewsAreAmbiguous) {
  const SyntheticSeries s = Series(2, 20, 0.0, 1);
  const MetricUpgradeResult up = MetricUpgrade(s.a_true, s.b_true);
  EXPECT_FALSE(up.ok);
  EXPECT_NE(up.message.find("ambiguous"), std::string::npos) << up.message;
}

TEST(MetricUpgrade, RejectsWrongShapes) {
  EXPECT_THROW(MetricUpgrade(Eigen::MatrixXd::Zero(6, 3), Eigen::MatrixXd::Zero(5, 4)),
               InvalidArgument);
  EXPECT_THROW(MetricUpgrade(Eigen::MatrixXd::Zero(5, 4), Eigen::MatrixXd::Zero(5, 4)),
               InvalidArgument);
  EXPECT_THROW(MetricUpgrade(Eigen::MatrixXd::Zero(6, 4), Eigen::MatrixXd::Zero(5, 3)),
               InvalidArgument);
}

TEST(MetricUpgrade, RelativeRotationAngleIsAccurateForSmallAndLargeAngles) {
  for (double angle : {1e-9, 1e-4, 0.5, 3.0, 3.14159}) {
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(angle, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    EXPECT_NEAR(RelativeRotationAngle(r, Eigen::Matrix3d::Identity()), angle, 1e-12 + 1e-12 * angle);
  }
}

}  // namespace
}  // namespace semvis
