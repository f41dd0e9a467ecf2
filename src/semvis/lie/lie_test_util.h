// Reusable test helpers for the Lie groups (Ceres ships its manifold invariant checks; so do
// we): uniform traits over SO2/SE2/SO3/SE3, random tangents with a chosen rotation angle
// (generic, near 0, near pi, exactly pi), a reference matrix exponential, central-difference
// Jacobians and matrix comparisons returning gtest AssertionResults. Test code only.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>
#include <sstream>

#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"
#include "semvis/lie/so2.h"
#include "semvis/lie/so3.h"

namespace semvis::test {

// Uniform view of a group: tangent as a fixed-size vector, N x N matrices.
template <typename G>
struct LieTraits;

template <>
struct LieTraits<SO2> {
  static constexpr int kDoF = 1, kN = 2;
  static constexpr int kRotationDoF = 1;  // the trailing kRotationDoF tangent entries rotate
  using Tangent = Eigen::Matrix<double, 1, 1>;
  using Matrix = Eigen::Matrix2d;
  using AdjointMatrix = Eigen::Matrix<double, 1, 1>;
  static const char* Name() { return "SO2"; }
  static SO2 Exp(const Tangent& x) { return SO2::Exp(x(0)); }
  static Tangent Log(const SO2& g) { return Tangent(g.Log()); }
  static Matrix Hat(const Tangent& x) { return SO2::Hat(x(0)); }
  static Tangent Vee(const Matrix& m) { return Tangent(SO2::Vee(m)); }
  static Matrix Generator(int) { return SO2::Generator(); }
  static Matrix MatrixOf(const SO2& g) { return g.matrix(); }
  static SO2 FromMatrix(const Matrix& m) { return SO2::FromMatrix(m); }
  static AdjointMatrix Adjoint(const SO2& g) { return AdjointMatrix(g.Adjoint()); }
  static AdjointMatrix AdjointInverse(const SO2& g) { return AdjointMatrix(g.Inverse().Adjoint()); }
};

template <>
struct LieTraits<SE2> {
  static constexpr int kDoF = 3, kN = 3;
  static constexpr int kRotationDoF = 1;
  using Tangent = Eigen::Vector3d;
  using Matrix = Eigen::Matrix3d;
  using AdjointMatrix = Eigen::Matrix3d;
  static const char* Name() { return "SE2"; }
  static SE2 Exp(const Tangent& x) { return SE2::Exp(x); }
  static Tangent Log(const SE2& g) { return g.Log(); }
  static Matrix Hat(const Tangent& x) { return SE2::Hat(x); }
  static Tangent Vee(const Matrix& m) { return SE2::Vee(m); }
  static Matrix Generator(int i) { return SE2::Generator(i); }
  static Matrix MatrixOf(const SE2& g) { return g.matrix(); }
  static SE2 FromMatrix(const Matrix& m) { return SE2::FromMatrix(m); }
  static AdjointMatrix Adjoint(const SE2& g) { return g.Adjoint(); }
  static AdjointMatrix AdjointInverse(const SE2& g) { return g.AdjointInverse(); }
};

template <>
struct LieTraits<SO3> {
  static constexpr int kDoF = 3, kN = 3;
  static constexpr int kRotationDoF = 3;
  using Tangent = Eigen::Vector3d;
  using Matrix = Eigen::Matrix3d;
  using AdjointMatrix = Eigen::Matrix3d;
  static const char* Name() { return "SO3"; }
  static SO3 Exp(const Tangent& x) { return SO3::Exp(x); }
  static Tangent Log(const SO3& g) { return g.Log(); }
  static Matrix Hat(const Tangent& x) { return SO3::Hat(x); }
  static Tangent Vee(const Matrix& m) { return SO3::Vee(m); }
  static Matrix Generator(int i) { return SO3::Generator(i); }
  static Matrix MatrixOf(const SO3& g) { return g.matrix(); }
  static SO3 FromMatrix(const Matrix& m) { return SO3::FromMatrix(m); }
  static AdjointMatrix Adjoint(const SO3& g) { return g.Adjoint(); }
  static AdjointMatrix AdjointInverse(const SO3& g) { return g.Inverse().Adjoint(); }
};

template <>
struct LieTraits<SE3> {
  static constexpr int kDoF = 6, kN = 4;
  static constexpr int kRotationDoF = 3;
  using Tangent = Eigen::Matrix<double, 6, 1>;
  using Matrix = Eigen::Matrix4d;
  using AdjointMatrix = Eigen::Matrix<double, 6, 6>;
  static const char* Name() { return "SE3"; }
  static SE3 Exp(const Tangent& x) { return SE3::Exp(x); }
  static Tangent Log(const SE3& g) { return g.Log(); }
  static Matrix Hat(const Tangent& x) { return SE3::Hat(x); }
  static Tangent Vee(const Matrix& m) { return SE3::Vee(m); }
  static Matrix Generator(int i) { return SE3::Generator(i); }
  static Matrix MatrixOf(const SE3& g) { return g.matrix(); }
  static SE3 FromMatrix(const Matrix& m) { return SE3::FromMatrix(m); }
  static AdjointMatrix Adjoint(const SE3& g) { return g.Adjoint(); }
  static AdjointMatrix AdjointInverse(const SE3& g) { return g.AdjointInverse(); }
};

// Where a sampled rotation angle lies: the regimes where exp/log implementations break.
enum class AngleRegime { kGeneric, kNearZero, kNearPi, kPi };

// kGeneric: uniform in [0, pi - 1e-6); kNearZero: log-uniform in [1e-12, 1e-5];
// kNearPi: pi - d, d log-uniform in [1e-10, 1e-4]; kPi: exactly pi (as a double).
inline double SampleAngle(std::mt19937_64& rng, AngleRegime regime) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  switch (regime) {
    case AngleRegime::kGeneric:
      return unit(rng) * (std::numbers::pi - 1e-6);
    case AngleRegime::kNearZero:
      return std::pow(10.0, -12.0 + 7.0 * unit(rng));
    case AngleRegime::kNearPi:
      return std::numbers::pi - std::pow(10.0, -10.0 + 6.0 * unit(rng));
    case AngleRegime::kPi:
      return std::numbers::pi;
  }
  return 0.0;
}

inline Eigen::Vector3d RandomUnitVector(std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  Eigen::Vector3d v;
  do {
    v = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  } while (v.norm() < 1e-3);
  return v.normalized();
}

// A tangent whose rotation part has norm |angle| (random axis / sign) and whose translation
// part (if any) is uniform in [-translation_scale, translation_scale].
template <typename G>
typename LieTraits<G>::Tangent RandomTangent(std::mt19937_64& rng, double angle,
                                             double translation_scale = 1.0) {
  using T = LieTraits<G>;
  typename T::Tangent x;
  std::uniform_real_distribution<double> uniform(-translation_scale, translation_scale);
  for (int i = 0; i < T::kDoF - T::kRotationDoF; ++i) x(i) = uniform(rng);
  if constexpr (T::kRotationDoF == 1) {
    x(T::kDoF - 1) = (rng() & 1) ? angle : -angle;
  } else {
    x.template tail<3>() = angle * RandomUnitVector(rng);
  }
  return x;
}

template <typename G>
double RotationAngle(const typename LieTraits<G>::Tangent& x) {
  return x.template tail<LieTraits<G>::kRotationDoF>().norm();
}

template <typename G>
G RandomElement(std::mt19937_64& rng, double translation_scale = 1.0) {
  return LieTraits<G>::Exp(
      RandomTangent<G>(rng, SampleAngle(rng, AngleRegime::kGeneric), translation_scale));
}

// Reference exp of a square matrix: scaling and squaring with a 20-term Taylor series.
template <typename M>
M MatrixExponential(const M& a) {
  const double norm = a.cwiseAbs().rowwise().sum().maxCoeff();
  int squarings = 0;
  while (norm / std::ldexp(1.0, squarings) > 0.5) ++squarings;
  const M scaled = a / std::ldexp(1.0, squarings);
  M result = M::Identity();
  M term = M::Identity();
  for (int k = 1; k <= 20; ++k) {
    term = term * scaled / k;
    result += term;
  }
  for (int i = 0; i < squarings; ++i) result = result * result;
  return result;
}

// Central differences: J(:, i) = (f(x + h e_i) - f(x - h e_i)) / 2h.
template <int kOut, int kIn, typename F>
Eigen::Matrix<double, kOut, kIn> NumericalJacobian(const F& f, const Eigen::Matrix<double, kIn, 1>& x,
                                                   double h) {
  Eigen::Matrix<double, kOut, kIn> j;
  for (int i = 0; i < kIn; ++i) {
    Eigen::Matrix<double, kIn, 1> plus = x, minus = x;
    plus(i) += h;
    minus(i) -= h;
    j.col(i) = (f(plus) - f(minus)) / (2.0 * h);
  }
  return j;
}

// |a - b|_max <= abs_tol.
template <typename A, typename B>
::testing::AssertionResult MatrixNear(const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b,
                                      double abs_tol) {
  const double error = (a - b).cwiseAbs().maxCoeff();
  if (error <= abs_tol) return ::testing::AssertionSuccess();
  Eigen::IOFormat fmt(Eigen::FullPrecision, 0, " ", "; ", "", "", "[", "]");
  std::ostringstream s;
  s << "max abs difference " << error << " > " << abs_tol << "\n  a = " << a.format(fmt)
    << "\n  b = " << b.format(fmt);
  return ::testing::AssertionFailure() << s.str();
}

// |a - b|_max <= rel_tol * max(|b|_max, floor): relative, with an absolute floor for
// entries that should vanish.
template <typename A, typename B>
::testing::AssertionResult MatrixNearRelative(const Eigen::MatrixBase<A>& a,
                                              const Eigen::MatrixBase<B>& b, double rel_tol,
                                              double floor = 1e-300) {
  const double scale = std::max(b.cwiseAbs().maxCoeff(), floor);
  return MatrixNear(a, b, rel_tol * scale);
}

}  // namespace semvis::test
