#include "semvis/core/stats.h"

#include <cmath>
#include <numbers>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// P(|T| <= t) for Student's t with dof degrees of freedom, in terms of theta = atan(t / sqrt(dof))
// (closed forms for integer dof: a finite series in cos^2 theta).
double StudentTTwoSided(double theta, int dof) {
  const double s = std::sin(theta), c2 = std::cos(theta) * std::cos(theta);
  if (dof % 2 == 0) {
    double term = 1.0, sum = 1.0;
    for (int k = 1; k <= (dof - 2) / 2; ++k) {
      term *= (2.0 * k - 1.0) / (2.0 * k) * c2;
      sum += term;
    }
    return s * sum;
  }
  if (dof == 1) return 2.0 * theta / std::numbers::pi;
  const double c = std::cos(theta);
  double term = c, sum = c;
  for (int k = 1; k <= (dof - 3) / 2; ++k) {
    term *= (2.0 * k) / (2.0 * k + 1.0) * c2;
    sum += term;
  }
  return 2.0 / std::numbers::pi * (theta + s * sum);
}

}  // namespace

double StudentTQuantile(double level, int dof) {
  SEMVIS_CHECK(level > 0 && level < 1, "StudentTQuantile: level must be in (0, 1), got " << level);
  SEMVIS_CHECK(dof >= 1, "StudentTQuantile: dof must be >= 1, got " << dof);
  double lo = 0.0, hi = 0.5 * std::numbers::pi;
  for (int i = 0; i < 200 && hi - lo > 1e-15; ++i) {
    const double mid = 0.5 * (lo + hi);
    (StudentTTwoSided(mid, dof) < level ? lo : hi) = mid;
  }
  return std::sqrt(static_cast<double>(dof)) * std::tan(0.5 * (lo + hi));
}

}  // namespace semvis
