#include "semvis/track/leverage.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

double SquaredNorm(const double* x, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += x[i] * x[i];
  return s;
}

}  // namespace

int LeverageQr::Compute(std::span<const JacobianRow> rows, std::span<const double> weights,
                        const Eigen::Ref<const Eigen::MatrixXd>& basis, std::span<double> leverage,
                        double relative_tolerance) {
  SEMVIS_CHECK(rows.size() == weights.size() && rows.size() == leverage.size(),
               "rows, weights and leverage differ in size");
  SEMVIS_CHECK(basis.rows() == 6 && basis.cols() >= 1 && basis.cols() <= 6,
               "the basis must be 6 x k with 1 <= k <= 6, not " << basis.rows() << " x " << basis.cols());
  const int m = static_cast<int>(rows.size());
  const int k = static_cast<int>(basis.cols());
  std::fill(leverage.begin(), leverage.end(), 0.0);
  if (m == 0) return 0;
  if (a_.size() < static_cast<std::size_t>(m) * 6) a_.resize(static_cast<std::size_t>(m) * 6);
  if (q_.size() < static_cast<std::size_t>(m) * 6) q_.resize(static_cast<std::size_t>(m) * 6);
  double* a = a_.data();

  for (int i = 0; i < m; ++i) {
    const double s = weights[i] > 0.0 ? std::sqrt(weights[i]) : 0.0;
    for (int c = 0; c < k; ++c) a[c * m + i] = s * rows[i].dot(basis.col(c));
  }
  // Unit columns (h is invariant to column scaling; the rank tolerance is not).
  std::array<double, 6> norm{};
  for (int c = 0; c < k; ++c) {
    const double n = std::sqrt(SquaredNorm(a + c * m, m));
    if (n > 0.0) {
      for (int i = 0; i < m; ++i) a[c * m + i] /= n;
    }
  }

  // Householder QR with column pivoting; reflector s is I - beta_s v v^T with v stored in
  // column s below (and on) the diagonal, v[s] = 1 implied by storing it explicitly.
  std::array<double, 6> beta{};
  int rank = 0;
  double largest = 0.0;
  for (int s = 0; s < k && s < m; ++s) {
    for (int c = s; c < k; ++c) norm[c] = SquaredNorm(a + c * m + s, m - s);
    const int p = static_cast<int>(std::max_element(norm.begin() + s, norm.begin() + k) - norm.begin());
    const double pivot_norm = std::sqrt(norm[p]);
    if (s == 0) largest = pivot_norm;
    if (!(pivot_norm > relative_tolerance * largest) || pivot_norm == 0.0) break;
    if (p != s) std::swap_ranges(a + p * m, a + p * m + m, a + s * m);
    double* v = a + s * m + s;
    const int len = m - s;
    // v = x + sign(x0) |x| e1, normalised so that v^T v = 2 / beta.
    const double alpha = v[0] >= 0.0 ? -pivot_norm : pivot_norm;
    v[0] -= alpha;
    const double vtv = SquaredNorm(v, len);
    beta[s] = vtv > 0.0 ? 2.0 / vtv : 0.0;
    for (int c = s + 1; c < k; ++c) {
      double* x = a + c * m + s;
      double dot = 0.0;
      for (int i = 0; i < len; ++i) dot += v[i] * x[i];
      const double f = beta[s] * dot;
      for (int i = 0; i < len; ++i) x[i] -= f * v[i];
    }
    ++rank;
  }

  // Thin Q = H_0 H_1 ... H_{r-1} [I_r; 0], column by column, applying the last reflector first.
  double* q = q_.data();
  for (int c = 0; c < rank; ++c) {
    double* qc = q + c * m;
    std::fill(qc, qc + m, 0.0);
    qc[c] = 1.0;
    for (int s = c; s >= 0; --s) {  // H_s for s > c leaves e_c unchanged
      const double* v = a + s * m + s;
      double* x = qc + s;
      const int len = m - s;
      double dot = 0.0;
      for (int i = 0; i < len; ++i) dot += v[i] * x[i];
      const double f = beta[s] * dot;
      for (int i = 0; i < len; ++i) x[i] -= f * v[i];
    }
  }
  for (int c = 0; c < rank; ++c) {
    const double* qc = q + c * m;
    for (int i = 0; i < m; ++i) leverage[i] += qc[i] * qc[i];
  }
  // A row of zeros has h = 0 exactly; round-off in Q would leave ~1e-32 there.
  for (int i = 0; i < m; ++i) {
    if (!(weights[i] > 0.0)) leverage[i] = 0.0;
  }
  return rank;
}

}  // namespace semvis
