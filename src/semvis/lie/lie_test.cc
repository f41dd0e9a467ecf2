// Generic invariant suite over SO2, SE2, SO3, SE3 (Sophus/manif style), plus SO(3) Jacobians
// and SE(3) interpolation. Fixed seeds; tolerances are absolute on O(1) quantities
// (translations in [-1, 1], angles up to pi).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "semvis/core/check.h"
#include "semvis/lie/lie_test_util.h"

namespace semvis {
namespace {

using test::AngleRegime;
using test::LieTraits;
using test::MatrixNear;
using test::MatrixNearRelative;
using test::RandomElement;
using test::RandomTangent;
using test::SampleAngle;

constexpr int kRoundTripSamples = 10000;
constexpr int kIdentitySamples = 1000;

template <typename G>
class LieGroupTest : public ::testing::Test {
 protected:
  using T = LieTraits<G>;
  using Tangent = typename T::Tangent;
  using Matrix = typename T::Matrix;

  // Returns the largest |Log(Exp(x)) - x| and the largest |Exp(Log(g)) - g| (matrix entries)
  // over kRoundTripSamples tangents of the given angle regime.
  std::pair<double, double> RoundTripErrors(AngleRegime regime) {
    double tangent_error = 0, matrix_error = 0;
    for (int n = 0; n < kRoundTripSamples; ++n) {
      const Tangent x = RandomTangent<G>(rng_, SampleAngle(rng_, regime));
      const G g = T::Exp(x);
      const Tangent y = T::Log(g);
      matrix_error = std::max(
          matrix_error, (T::MatrixOf(T::Exp(y)) - T::MatrixOf(g)).cwiseAbs().maxCoeff());
      if (regime != AngleRegime::kPi) {
        tangent_error = std::max(tangent_error, (y - x).cwiseAbs().maxCoeff());
      } else {
        // At exactly pi, x and -x name the same rotation; only the angle is fixed.
        tangent_error = std::max(tangent_error,
                                 std::abs(test::RotationAngle<G>(y) - std::numbers::pi));
      }
    }
    std::printf("%s regime %d: max |Log(Exp(x)) - x| %.3g, max |Exp(Log(g)) - g| %.3g\n",
                T::Name(), static_cast<int>(regime), tangent_error, matrix_error);
    return {tangent_error, matrix_error};
  }

  std::mt19937_64 rng_{20240611};
};

class GroupNames {
 public:
  template <typename G>
  static std::string GetName(int) {
    return LieTraits<G>::Name();
  }
};

using Groups = ::testing::Types<SO2, SE2, SO3, SE3>;
TYPED_TEST_SUITE(LieGroupTest, Groups, GroupNames);

TYPED_TEST(LieGroupTest, ExpLogRoundTripGenericAngles) {
  const auto [tangent_error, matrix_error] = this->RoundTripErrors(AngleRegime::kGeneric);
  EXPECT_LE(tangent_error, 1e-13);
  EXPECT_LE(matrix_error, 1e-14);
}

TYPED_TEST(LieGroupTest, ExpLogRoundTripNearZero) {
  const auto [tangent_error, matrix_error] = this->RoundTripErrors(AngleRegime::kNearZero);
  EXPECT_LE(tangent_error, 1e-15);
  EXPECT_LE(matrix_error, 1e-15);
}

TYPED_TEST(LieGroupTest, ExpLogRoundTripNearPi) {
  // Angles pi - [1e-10, 1e-4]: the rotation axis must still come back with its sign.
  const auto [tangent_error, matrix_error] = this->RoundTripErrors(AngleRegime::kNearPi);
  EXPECT_LE(tangent_error, 1e-13);
  EXPECT_LE(matrix_error, 1e-14);
}

TYPED_TEST(LieGroupTest, ExpLogRoundTripExactlyPi) {
  const auto [angle_error, matrix_error] = this->RoundTripErrors(AngleRegime::kPi);
  EXPECT_LE(angle_error, 1e-14);
  EXPECT_LE(matrix_error, 1e-14);
}

TYPED_TEST(LieGroupTest, ExpMatchesMatrixExponentialOfHat) {
  using T = typename TestFixture::T;
  for (int n = 0; n < kIdentitySamples; ++n) {
    const AngleRegime regime = n % 2 ? AngleRegime::kGeneric : AngleRegime::kNearZero;
    const auto x = RandomTangent<TypeParam>(this->rng_, SampleAngle(this->rng_, regime));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(T::Exp(x)), test::MatrixExponential(T::Hat(x)), 1e-13))
        << "x = " << x.transpose();
  }
}

TYPED_TEST(LieGroupTest, HatVeeAndGenerators) {
  using T = typename TestFixture::T;
  using Tangent = typename TestFixture::Tangent;
  using Matrix = typename TestFixture::Matrix;
  for (int n = 0; n < kIdentitySamples; ++n) {
    const Tangent x = RandomTangent<TypeParam>(this->rng_, SampleAngle(this->rng_, AngleRegime::kGeneric));
    EXPECT_TRUE(MatrixNear(T::Vee(T::Hat(x)), x, 0.0));
    Matrix sum = Matrix::Zero();
    for (int i = 0; i < T::kDoF; ++i) sum += x(i) * T::Generator(i);
    EXPECT_TRUE(MatrixNear(sum, T::Hat(x), 1e-15));
  }
  // Each generator is the derivative of t -> Exp(t e_i) at the identity.
  const double h = 1e-6;
  for (int i = 0; i < T::kDoF; ++i) {
    const Tangent e = Tangent::Unit(i);
    EXPECT_TRUE(MatrixNear(T::Generator(i), T::Hat(e), 0.0));
    const Matrix derivative = (T::MatrixOf(T::Exp(h * e)) - T::MatrixOf(T::Exp(-h * e))) / (2 * h);
    EXPECT_TRUE(MatrixNear(derivative, T::Generator(i), 1e-9)) << "generator " << i;
  }
}

TYPED_TEST(LieGroupTest, AdjointMatchesConjugation) {
  using T = typename TestFixture::T;
  for (int n = 0; n < kIdentitySamples; ++n) {
    const TypeParam m = RandomElement<TypeParam>(this->rng_);
    const auto xi = RandomTangent<TypeParam>(this->rng_, SampleAngle(this->rng_, AngleRegime::kGeneric));
    const auto expected = T::Vee(T::MatrixOf(m) * T::Hat(xi) * T::MatrixOf(m.Inverse()));
    ASSERT_TRUE(MatrixNear(T::Adjoint(m) * xi, expected, 1e-13));
    // The adjoint carries an exponential across: M Exp(xi) M^-1 = Exp(Ad(M) xi).
    const TypeParam conjugated = m * T::Exp(xi) * m.Inverse();
    ASSERT_TRUE(MatrixNear(T::MatrixOf(conjugated), T::MatrixOf(T::Exp(T::Adjoint(m) * xi)), 1e-12));
  }
}

TYPED_TEST(LieGroupTest, AdjointInverseIsInverseOfAdjoint) {
  using T = typename TestFixture::T;
  using Ad = typename T::AdjointMatrix;
  for (int n = 0; n < kIdentitySamples; ++n) {
    const TypeParam m = RandomElement<TypeParam>(this->rng_);
    ASSERT_TRUE(MatrixNear(T::AdjointInverse(m) * T::Adjoint(m), Ad::Identity(), 1e-14));
    ASSERT_TRUE(MatrixNear(T::AdjointInverse(m), T::Adjoint(m.Inverse()), 1e-14));
  }
}

TYPED_TEST(LieGroupTest, InverseAndComposition) {
  using T = typename TestFixture::T;
  using Matrix = typename TestFixture::Matrix;
  for (int n = 0; n < kIdentitySamples; ++n) {
    const TypeParam a = RandomElement<TypeParam>(this->rng_);
    const TypeParam b = RandomElement<TypeParam>(this->rng_);
    const TypeParam c = RandomElement<TypeParam>(this->rng_);
    ASSERT_TRUE(MatrixNear(T::MatrixOf(a * a.Inverse()), Matrix::Identity(), 4e-15));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(a.Inverse() * a), Matrix::Identity(), 4e-15));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(a.Inverse()), T::MatrixOf(a).inverse(), 1e-14));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(a * b), T::MatrixOf(a) * T::MatrixOf(b), 1e-15));
    ASSERT_TRUE(MatrixNear(T::MatrixOf((a * b).Inverse()), T::MatrixOf(b.Inverse() * a.Inverse()), 1e-14));
    ASSERT_TRUE(MatrixNear(T::MatrixOf((a * b) * c), T::MatrixOf(a * (b * c)), 1e-14));
    // Exp of a sum of commuting (parallel) tangents is the product.
    const auto x = RandomTangent<TypeParam>(this->rng_, SampleAngle(this->rng_, AngleRegime::kGeneric));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(T::Exp(0.3 * x) * T::Exp(0.7 * x)), T::MatrixOf(T::Exp(x)), 1e-14));
    ASSERT_TRUE(MatrixNear(T::MatrixOf(T::Exp(-x)), T::MatrixOf(T::Exp(x).Inverse()), 1e-14));
  }
}

TYPED_TEST(LieGroupTest, FromMatrixAcceptsGroupElementsAndRejectsOthers) {
  using T = typename TestFixture::T;
  using Matrix = typename TestFixture::Matrix;
  for (int n = 0; n < 100; ++n) {
    const TypeParam a = RandomElement<TypeParam>(this->rng_);
    ASSERT_TRUE(MatrixNear(T::MatrixOf(T::FromMatrix(T::MatrixOf(a))), T::MatrixOf(a), 1e-14));
    Matrix bad = T::MatrixOf(a);
    bad(0, 1) += 1e-3;
    EXPECT_THROW(T::FromMatrix(bad), InvalidArgument);
  }
  Matrix nan = Matrix::Identity();
  nan(0, 0) = std::nan("");
  EXPECT_THROW(T::FromMatrix(nan), InvalidArgument);
  Matrix reflection = Matrix::Identity();
  reflection(0, 0) = -1.0;
  EXPECT_THROW(T::FromMatrix(reflection), InvalidArgument);
}

TEST(SO3, LogAtExactlyPiAboutCanonicalAxes) {
  const Eigen::Vector3d axes[] = {Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                                  Eigen::Vector3d::UnitZ(), Eigen::Vector3d(1, 1, 0).normalized(),
                                  Eigen::Vector3d(1, -2, 3).normalized()};
  for (const Eigen::Vector3d& axis : axes) {
    Eigen::Matrix3d r = 2.0 * axis * axis.transpose() - Eigen::Matrix3d::Identity();  // exact pi
    const Eigen::Vector3d w = SO3::FromMatrix(r).Log();
    EXPECT_NEAR(w.norm(), std::numbers::pi, 1e-15);
    EXPECT_NEAR(std::abs(w.normalized().dot(axis)), 1.0, 1e-15);
    EXPECT_TRUE(MatrixNear(SO3::Exp(w).matrix(), r, 1e-15));
  }
}

TEST(SO3, RightJacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(7);
  for (const AngleRegime regime : {AngleRegime::kGeneric, AngleRegime::kNearZero}) {
    for (int n = 0; n < 200; ++n) {
      const Eigen::Vector3d w = RandomTangent<SO3>(rng, SampleAngle(rng, regime));
      const SO3 r_inv = SO3::Exp(w).Inverse();
      // Jr(w) dw = Log(Exp(w)^-1 Exp(w + dw)) to first order.
      const auto f = [&](const Eigen::Vector3d& v) { return (r_inv * SO3::Exp(v)).Log(); };
      const Eigen::Matrix3d numerical = test::NumericalJacobian<3, 3>(f, w, 1e-6);
      const Eigen::Matrix3d jr = SO3::RightJacobian(w);
      ASSERT_TRUE(MatrixNearRelative(jr, numerical, 1e-6)) << "w = " << w.transpose();
      ASSERT_TRUE(MatrixNear(SO3::RightJacobianInverse(w) * jr, Eigen::Matrix3d::Identity(), 1e-12))
          << "w = " << w.transpose();
    }
  }
}

TEST(SO3, RightJacobianInverseIsStableNearPi) {
  std::mt19937_64 rng(11);
  for (int n = 0; n < 200; ++n) {
    const Eigen::Vector3d w = RandomTangent<SO3>(rng, SampleAngle(rng, AngleRegime::kNearPi));
    EXPECT_TRUE(MatrixNear(SO3::RightJacobianInverse(w) * SO3::RightJacobian(w),
                           Eigen::Matrix3d::Identity(), 1e-12));
  }
}

TEST(SE3, InterpolateFollowsTheGeodesic) {
  std::mt19937_64 rng(3);
  for (int n = 0; n < 100; ++n) {
    const SE3 a = RandomElement<SE3>(rng);
    const SE3 b = RandomElement<SE3>(rng);
    EXPECT_TRUE(MatrixNear(SE3::Interpolate(a, b, 0.0).matrix(), a.matrix(), 1e-14));
    EXPECT_TRUE(MatrixNear(SE3::Interpolate(a, b, 1.0).matrix(), b.matrix(), 1e-12));
    // Half way twice is the whole way: mid = a Exp(x/2), mid (a^-1 mid) = a Exp(x) = b.
    const SE3 mid = SE3::Interpolate(a, b, 0.5);
    EXPECT_TRUE(MatrixNear((mid * (a.Inverse() * mid)).matrix(), b.matrix(), 1e-12));
  }
}

TEST(SE3, ActionOnPointsMatchesHomogeneousMatrix) {
  std::mt19937_64 rng(5);
  for (int n = 0; n < 100; ++n) {
    const SE3 h = RandomElement<SE3>(rng);
    const Eigen::Vector3d p = test::RandomUnitVector(rng) * 0.37;
    EXPECT_TRUE(MatrixNear(h * p, (h.matrix() * p.homogeneous()).head<3>(), 1e-15));
    const SE2 g = RandomElement<SE2>(rng);
    const Eigen::Vector2d q = p.head<2>();
    EXPECT_TRUE(MatrixNear(g * q, (g.matrix() * q.homogeneous()).head<2>(), 1e-15));
  }
}

}  // namespace
}  // namespace semvis
