#include "semvis/sfm/factorization.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

double RelativeResidual(const MeasurementMatrix& data, const FactorizationResult& result) {
  const Eigen::MatrixXd residual = data.m - result.a * result.b.transpose();
  return data.w.cwiseProduct(residual).norm() / data.w.cwiseProduct(data.m).norm();
}

SyntheticSeries Series(int frames, int points, double missing, double noise_px,
                       std::uint64_t seed) {
  SyntheticSeriesOptions options;
  options.frames = frames;
  options.points = points;
  options.missing_fraction = missing;
  options.noise_px = noise_px;
  options.seed = seed;
  options.shape = seed % 2 ? SyntheticSeriesOptions::Shape::kSphere
                           : SyntheticSeriesOptions::Shape::kBox;
  return MakeSyntheticRotationSeries(options);
}

FactorizationOptions AffineRank4() {
  FactorizationOptions options;
  options.rank = 4;
  options.affine = true;
  return options;
}

TEST(TomasiKanade, ExactOnCompleteNoiseFreeData) {
  SyntheticSeries s = Series(12, 80, 0.0, 0.0, 1);
  s.data.w.setOnes();
  s.data.m = s.m_true;
  const FactorizationResult affine = TomasiKanade(s.data, AffineRank4());
  EXPECT_LT(RelativeResidual(s.data, affine), 1e-12);
  EXPECT_TRUE((affine.b.col(3).array() == 1.0).all());
  // Translations are the row means of the complete data (eq. 5.8).
  EXPECT_NEAR((affine.a.col(3) - s.m_true.rowwise().mean()).norm(), 0.0, 1e-9);
  FactorizationOptions plain;
  plain.rank = 4;
  plain.affine = false;
  EXPECT_LT(RelativeResidual(s.data, TomasiKanade(s.data, plain)), 1e-12);
  // Rank 3 without translation cannot fit translated cameras.
  plain.rank = 3;
  EXPECT_GT(RelativeResidual(s.data, TomasiKanade(s.data, plain)), 1e-4);
}

TEST(TomasiKanade, IsTheOptimumOnCompleteNoisyData) {
  SyntheticSeries s = Series(10, 60, 0.0, 0.0, 2);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal(0.0, 0.5);
  s.data.w.setOnes();
  s.data.m = s.m_true;
  for (Eigen::Index i = 0; i < s.data.m.size(); ++i) s.data.m.data()[i] += normal(rng);
  const FactorizationResult start = TomasiKanade(s.data, AffineRank4());
  const FactorizationResult refined = RefineFactorization(s.data, start.a, AffineRank4());
  EXPECT_NEAR(refined.rms, start.rms, 1e-9 * start.rms);
  EXPECT_GT(start.rms, 0.3);
}

TEST(TomasiKanade, RejectsMissingData) {
  const SyntheticSeries s = Series(10, 60, 0.5, 0.0, 1);
  EXPECT_THROW(TomasiKanade(s.data, AffineRank4()), InvalidArgument);
}

TEST(CameraBasisConstraints, ExactOnCompleteNoiseFreeData) {
  SyntheticSeries s = Series(10, 60, 0.0, 0.0, 3);
  s.data.w.setOnes();
  s.data.m = s.m_true;
  const FactorizationResult cbc = CameraBasisConstraints(s.data, AffineRank4());
  EXPECT_TRUE(cbc.converged) << cbc.message;
  EXPECT_LT(RelativeResidual(s.data, cbc), 1e-10) << cbc.message;
}

TEST(CameraBasisConstraints, ExactOnIncompleteNoiseFreeData) {
  for (double missing : {0.6, 0.75, 0.9}) {
    const SyntheticSeries s = Series(40, 300, missing, 0.0, 4);
    const FactorizationResult cbc = CameraBasisConstraints(s.data, AffineRank4());
    EXPECT_TRUE(cbc.converged) << cbc.message;
    EXPECT_LT(RelativeResidual(s.data, cbc), 1e-9) << missing << " " << cbc.message;
  }
}

TEST(CameraBasisConstraints, StartsNearTheNoiseLevel) {
  const SyntheticSeries s = Series(30, 400, 0.8, 0.5, 5);
  const FactorizationResult cbc = CameraBasisConstraints(s.data, AffineRank4());
  EXPECT_TRUE(cbc.converged) << cbc.message;
  EXPECT_LT(cbc.rms, 1.0) << cbc.message;
  const FactorizationResult refined = RefineFactorization(s.data, cbc.a, AffineRank4());
  EXPECT_LE(refined.rms, cbc.rms);
  // Residual degrees of freedom leave about sqrt(1 - params/observations) of the noise.
  EXPECT_GT(refined.rms, 0.3);
  EXPECT_LT(refined.rms, 0.5);
}

TEST(CameraBasisConstraints, ReportsDataWithoutCompleteBlocks) {
  MeasurementMatrix data;
  data.m = Eigen::MatrixXd::Random(8, 20);
  data.w = Eigen::MatrixXd::Zero(8, 20);
  for (int j = 0; j < 20; ++j) data.w.block(2 * (j % 4), j, 2, 1).setOnes();
  const FactorizationResult cbc = CameraBasisConstraints(data, AffineRank4());
  EXPECT_FALSE(cbc.converged);
  EXPECT_NE(cbc.message.find("no complete sub-block"), std::string::npos) << cbc.message;
}

// Acceptance: rank-4 affine, band pattern of a rotation series, 60-90% missing, no noise.
TEST(Factorize, AcceptanceNoiseFreeRecoveredTo1e9) {
  int problem = 0;
  for (double missing : {0.6, 0.7, 0.8, 0.9}) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed, ++problem) {
      const SyntheticSeries s = Series(40, 300, missing, 0.0, seed);
      ASSERT_GE(s.data.MissingFraction(), 0.57);
      ASSERT_LE(s.data.MissingFraction(), 0.92);
      const FactorizationResult result = Factorize(s.data, AffineRank4());
      EXPECT_LT(RelativeResidual(s.data, result), 1e-9)
          << "missing " << missing << " seed " << seed << ": " << result.message;
      EXPECT_TRUE(result.converged) << result.message;
    }
  }
}

// Acceptance: with 0.5 px noise the refinement from the CBC start reaches the best optimum
// found from many starts (within 1e-6 relative) in at least 19 of 20 problems.
TEST(Factorize, AcceptanceNoisyReachesTheBestOptimumFromCbc) {
  int reached = 0;
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const double missing = 0.6 + 0.3 * static_cast<double>(seed - 1) / 19.0;
    const SyntheticSeries s = Series(30, 240, missing, 0.5, seed);
    FactorizationOptions options = AffineRank4();
    const FactorizationResult from_cbc = Factorize(s.data, options);
    options.restarts = 10;
    options.seed = 100 + seed;
    const FactorizationResult best = Factorize(s.data, options);
    const bool same = from_cbc.rms <= best.rms * (1.0 + 1e-6);
    reached += same;
    EXPECT_LE(best.rms, from_cbc.rms * (1.0 + 1e-12));
    if (!same) {
      ADD_FAILURE() << "seed " << seed << " (missing " << s.data.MissingFraction()
                    << "): CBC start ends at rms " << from_cbc.rms << ", best " << best.rms
                    << " (" << best.message << ")";
    }
  }
  RecordProperty("reached_of_20", reached);
  std::printf("CBC start reached the best optimum in %d of 20 problems\n", reached);
  EXPECT_GE(reached, 19);
}

TEST(Factorize, UnconstrainedRankRWithRandomMask) {
  // Literature-style problem: generic rank-3 matrix, per-entry mask, odd row count.
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const int rows = 31;
  const int cols = 120;
  Eigen::MatrixXd a(rows, 3), b(cols, 3);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = normal(rng);
  for (Eigen::Index i = 0; i < b.size(); ++i) b.data()[i] = normal(rng);
  MeasurementMatrix data;
  data.m = a * b.transpose();
  data.w = Eigen::MatrixXd::Zero(rows, cols);
  for (Eigen::Index i = 0; i < data.w.size(); ++i) data.w.data()[i] = uniform(rng) < 0.5;
  FactorizationOptions options;
  options.rank = 3;
  options.affine = false;
  options.restarts = 3;
  const FactorizationResult result = Factorize(data, options);
  EXPECT_LT(RelativeResidual(data, result), 1e-9) << result.message;
  EXPECT_TRUE(result.converged);
  EXPECT_NE(result.message.find("random start"), std::string::npos) << result.message;
}

TEST(Factorize, RefinementFromRandomStartOnBandData) {
  const SyntheticSeries s = Series(20, 200, 0.7, 0.0, 6);
  FactorizationOptions options = AffineRank4();
  options.restarts = 0;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd a0(s.data.Rows(), 4);
  for (Eigen::Index i = 0; i < a0.size(); ++i) a0.data()[i] = normal(rng);
  const FactorizationResult refined = RefineFactorization(s.data, a0, options);
  EXPECT_LT(refined.rms, 1e-6) << refined.message;
}

TEST(Factorize, StructureSolveAndRmsAgree) {
  const SyntheticSeries s = Series(10, 50, 0.5, 0.3, 8);
  const Eigen::MatrixXd b = SolveStructure(s.data, s.a_true, true);
  EXPECT_TRUE((b.col(3).array() == 1.0).all());
  const double rms = FactorizationRms(s.data, s.a_true, b);
  EXPECT_GT(rms, 0.1);
  EXPECT_LT(rms, FactorizationRms(s.data, s.a_true, s.b_true));
}

TEST(Factorize, RejectsBadOptionsAndShapes) {
  const SyntheticSeries s = Series(10, 50, 0.5, 0.0, 1);
  FactorizationOptions options = AffineRank4();
  options.rank = 1;
  EXPECT_THROW(Factorize(s.data, options), InvalidArgument);
  options.rank = 4;
  options.tolerance = -1;
  EXPECT_THROW(Factorize(s.data, options), InvalidArgument);
  options.tolerance = 1e-12;
  EXPECT_THROW(RefineFactorization(s.data, Eigen::MatrixXd::Zero(3, 4), options),
               InvalidArgument);
  options.rank = 60;
  EXPECT_THROW(Factorize(s.data, options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
