#include "semvis/track/constrained_lsq.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// All tolerances act on the scaled problem (unit Hessian diagonal, unit-length rows).
//
// |R_jj| of the pivoted QR of the equality rows below this times |R_00| (about the sine of the
// angle between a row and the span of those before it) marks a redundant row.
constexpr double kRankTolerance = 1e-10;
// An inequality row whose part in null(E) is shorter than this lies in the span of the
// equalities: it is a fixed condition on e, checked once, and never enters the working set.
constexpr double kParallelTolerance = 1e-10;
// A row outside the working set blocks a step p only when C_i p > this * |p|. That keeps the
// working set's rows independent (its R_jj stay above this) and lets a step run along a row
// it is parallel to up to roundoff (a duplicate of an active row) without stopping.
constexpr double kBlockTolerance = 1e-12;
// Violations and inconsistencies up to this times the size of the right-hand sides (and of u_p)
// are roundoff, not infeasibility.
constexpr double kFeasibilityTolerance = 1e-9;
// Multipliers above -this times the gradient's size count as non-negative; below this times it
// (in magnitude) as zero, which makes the optimum possibly non-unique.
constexpr double kMultiplierTolerance = 1e-11;
constexpr double kZeroMultiplier = 1e-9;
// A step shorter than this relative to the iterates is roundoff: the subproblem is solved.
constexpr double kStepTolerance = 1e-13;
// An eigenvalue below -this (unit-diagonal H) means H is not positive semi-definite.
constexpr double kIndefiniteTolerance = 1e-8;

// Householder QR A P = Q R in place (LAPACK's dgeqp3 scheme, written out so that it runs on
// blocks of preallocated storage: Eigen's ColPivHouseholderQR reallocates its members whenever
// the problem's size changes). With `pivot`, the remaining column of largest norm goes next and
// the factorisation stops at the first |R_jj| <= rank_tol |R_00|; the rank is returned.
// Afterwards R is in the upper triangle of `a` (rows < rank), the Householder vectors below it,
// perm(j) is the original index of column j and `q` (m x m) holds Q explicitly.
int HouseholderQr(Eigen::Ref<Eigen::MatrixXd> a, Eigen::Ref<Eigen::VectorXd> tau,
                  Eigen::Ref<Eigen::VectorXi> perm, bool pivot, double rank_tol,
                  Eigen::Ref<Eigen::MatrixXd> q) {
  const int m = static_cast<int>(a.rows());
  const int w = static_cast<int>(a.cols());
  for (int j = 0; j < w; ++j) perm(j) = j;
  const int steps = std::min(m, w);
  int rank = steps;
  double r00 = 0.0;
  for (int j = 0; j < steps; ++j) {
    if (pivot) {
      int best = j;
      double best_norm = a.col(j).tail(m - j).squaredNorm();
      for (int c = j + 1; c < w; ++c) {
        const double norm = a.col(c).tail(m - j).squaredNorm();
        if (norm > best_norm) {
          best = c;
          best_norm = norm;
        }
      }
      if (best != j) {
        a.col(j).swap(a.col(best));
        std::swap(perm(j), perm(best));
      }
    }
    auto x = a.col(j).tail(m - j);
    const double norm = x.norm();
    if (j == 0) r00 = norm;
    if (norm == 0.0 || norm <= rank_tol * r00) {
      rank = j;
      break;
    }
    const double beta = x(0) > 0 ? -norm : norm;
    tau(j) = (beta - x(0)) / beta;
    x.tail(m - j - 1) /= x(0) - beta;
    x(0) = beta;
    for (int c = j + 1; c < w; ++c) {
      auto y = a.col(c).tail(m - j);
      const double s = tau(j) * (y(0) + x.tail(m - j - 1).dot(y.tail(m - j - 1)));
      y(0) -= s;
      y.tail(m - j - 1) -= s * x.tail(m - j - 1);
    }
  }
  q.setIdentity();
  for (int j = rank - 1; j >= 0; --j) {
    const auto v = a.col(j).tail(m - j - 1);
    for (int c = j; c < m; ++c) {
      auto y = q.col(c).tail(m - j);
      const double s = tau(j) * (y(0) + v.dot(y.tail(m - j - 1)));
      y(0) -= s;
      y.tail(m - j - 1) -= s * v;
    }
  }
  return rank;
}

// Cyclic Jacobi eigen-decomposition of the symmetric `a` (m x m, overwritten): eigenvalues in
// `values`, eigenvectors as the columns of `vectors`. Hand-written for the same reason as the
// QR; Jacobi is also accurate to roundoff for the tiny eigenvalues of a rank-deficient H.
void SymmetricEigen(Eigen::Ref<Eigen::MatrixXd> a, Eigen::Ref<Eigen::MatrixXd> vectors,
                    Eigen::Ref<Eigen::VectorXd> values) {
  const int m = static_cast<int>(a.rows());
  vectors.setIdentity();
  for (int sweep = 0; sweep < 50; ++sweep) {
    double off = 0.0, total = 0.0;
    for (int j = 0; j < m; ++j) {
      total += a(j, j) * a(j, j);
      for (int i = 0; i < j; ++i) off += 2.0 * a(i, j) * a(i, j);
    }
    if (off <= 1e-30 * (total + off)) break;
    for (int p = 0; p + 1 < m; ++p) {
      for (int r = p + 1; r < m; ++r) {
        const double apr = a(p, r);
        if (apr == 0.0) continue;
        // Rotation that zeroes a(p, r) (Rutishauser's formulas: the diagonal is updated
        // directly and a(p, r) set to zero, so no roundoff is left off the diagonal).
        const double theta = (a(r, r) - a(p, p)) / (2.0 * apr);
        const double t = std::abs(theta) > 1e150
                             ? 0.5 / theta
                             : (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0);
        const double s = t * c;
        for (int k = 0; k < m; ++k) {
          if (k == p || k == r) continue;
          const double akp = a(k, p), akr = a(k, r);
          a(k, p) = a(p, k) = c * akp - s * akr;
          a(k, r) = a(r, k) = s * akp + c * akr;
        }
        a(p, p) -= t * apr;
        a(r, r) += t * apr;
        a(p, r) = a(r, p) = 0.0;
        for (int k = 0; k < m; ++k) {
          const double vkp = vectors(k, p), vkr = vectors(k, r);
          vectors(k, p) = c * vkp - s * vkr;
          vectors(k, r) = s * vkp + c * vkr;
        }
      }
    }
  }
  for (int j = 0; j < m; ++j) values(j) = a(j, j);
}

// Rows of `a` in the scaled unknowns (a D), normalised to unit length (a zero row keeps factor 1),
// with their right-hand sides; returns the largest scaled |rhs|.
double NormalizedRows(const Eigen::Ref<const Eigen::MatrixXd>& a, const Eigen::Ref<const Eigen::VectorXd>& rhs,
                      const Eigen::Ref<const Eigen::VectorXd>& d, Eigen::Ref<Eigen::MatrixXd> out,
                      Eigen::Ref<Eigen::VectorXd> out_rhs, Eigen::Ref<Eigen::VectorXd> inv_norm) {
  double largest = 0.0;
  for (Eigen::Index i = 0; i < out.rows(); ++i) {
    for (Eigen::Index j = 0; j < out.cols(); ++j) out(i, j) = a(i, j) * d(j);
    const double norm = out.row(i).norm();
    inv_norm(i) = norm > 0.0 ? 1.0 / norm : 1.0;
    out.row(i) *= inv_norm(i);
    out_rhs(i) = rhs(i) * inv_norm(i);
    largest = std::max(largest, std::abs(out_rhs(i)));
  }
  return largest;
}

void Symmetrize(Eigen::Ref<Eigen::MatrixXd> a) {
  for (Eigen::Index j = 0; j < a.cols(); ++j) {
    for (Eigen::Index i = 0; i < j; ++i) a(i, j) = a(j, i) = 0.5 * (a(i, j) + a(j, i));
  }
}

}  // namespace

const char* LsqStatusName(LsqStatus status) {
  switch (status) {
    case LsqStatus::kOk: return "ok";
    case LsqStatus::kNoFreedom: return "no freedom";
    case LsqStatus::kInfeasible: return "infeasible";
    case LsqStatus::kIterationLimit: return "iteration limit";
    case LsqStatus::kInvalid: return "invalid";
  }
  return "unknown";
}

bool ConstrainedLsqOptions::Check() const {
  return std::isfinite(relative_cutoff) && relative_cutoff > 0.0 && relative_cutoff < 1.0 &&
         max_iterations >= 0;
}

ConstrainedLsqSolver::ConstrainedLsqSolver(const ConstrainedLsqOptions& options) : options_(options) {
  SEMVIS_CHECK(std::isfinite(options.relative_cutoff) && options.relative_cutoff > 0.0 &&
                   options.relative_cutoff < 1.0,
               "ConstrainedLsqOptions::relative_cutoff must be in (0, 1), got " << options.relative_cutoff);
  SEMVIS_CHECK(options.max_iterations >= 0,
               "ConstrainedLsqOptions::max_iterations must be >= 0, got " << options.max_iterations);
}

void ConstrainedLsqSolver::Reserve(int max_unknowns, int max_equalities, int max_inequalities) {
  SEMVIS_CHECK(max_unknowns >= 0 && max_equalities >= 0 && max_inequalities >= 0,
               "ConstrainedLsqSolver::Reserve: sizes must be >= 0, got " << max_unknowns << ", "
                                                                         << max_equalities << ", "
                                                                         << max_inequalities);
  const int n = std::max(max_unknowns, n_cap_);
  const int s = std::max(max_equalities, s_cap_);
  const int q = std::max(max_inequalities, q_cap_);
  const int dim = n + 1;  // phase 1 adds the violation t
  for (Eigen::VectorXd* v : {&d_, &gu_, &up_, &gr_, &y_, &u_, &r_}) v->resize(n);
  for (Eigen::MatrixXd* m : {&hu_, &qe_q_, &hr_, &v0_, &free_basis_}) m->resize(n, n);
  qe_a_.resize(n, s);
  eu_rows_.resize(s, n);
  for (Eigen::VectorXd* v : {&qe_tau_, &eu_, &e_inv_norm_, &lambda_}) v->resize(s);
  qe_perm_.resize(s);
  cu_.resize(q, n);
  cr_.resize(q, n);
  for (Eigen::VectorXd* v : {&cuv_, &c_inv_norm_, &crv_, &cr_inv_norm_, &mu_y_, &mu_u_, &mu_}) v->resize(q);
  cr_row_.resize(q);
  for (Eigen::MatrixXd* m : {&e_h_, &e_t_, &e_m_, &e_v_, &w_a_, &w_q_}) m->resize(dim, dim);
  e_c_.resize(q, dim);
  for (Eigen::VectorXd* v : {&e_g_, &e_y_, &e_p_, &e_grad_, &e_z_, &e_s_, &e_lam_, &w_tau_}) v->resize(dim);
  for (Eigen::VectorXd* v : {&e_cv_, &e_mu_, &e_rho_}) v->resize(q);
  ws_.resize(dim);
  w_perm_.resize(dim);
  in_ws_.resize(q);
  n_cap_ = n;
  s_cap_ = s;
  q_cap_ = q;
}

void ConstrainedLsqSolver::EnsureCapacity(int n, int s, int q) {
  if (n > n_cap_ || s > s_cap_ || q > q_cap_) Reserve(n, s, q);
}

ConstrainedLsqResult ConstrainedLsqSolver::Fail(LsqStatus status, std::string_view reason,
                                                Eigen::Ref<Eigen::VectorXd> x) {
  if (x.size() == n_) x.setZero();
  lambda_.head(s_).setZero();
  mu_.head(q_).setZero();
  free_dim_ = 0;
  ConstrainedLsqResult result;
  result.status = status;
  result.reason = reason;
  return result;
}

ConstrainedLsqSolver::EngineOutcome ConstrainedLsqSolver::RunActiveSet(int dim, int rows,
                                                                       int max_iterations) {
  EngineOutcome out;
  const double cutoff = options_.relative_cutoff;
  for (int i = 0; i < rows; ++i) {
    const double norm = e_c_.row(i).head(dim).norm();
    e_rho_(i) = norm > 0.0 ? norm : 1.0;
    e_c_.row(i).head(dim) /= e_rho_(i);
    e_cv_(i) /= e_rho_(i);
    in_ws_(i) = norm > kParallelTolerance ? 0 : -1;  // -1: the row cannot change here
    e_mu_(i) = 0.0;
  }
  ws_size_ = 0;
  bool factored = false;
  bool at_minimum = false;
  int zero_steps = 0;
  int w = 0;
  auto y = e_y_.head(dim);
  auto grad = e_grad_.head(dim);
  const auto h = e_h_.topLeftCorner(dim, dim);
  double y_ref = y.norm();
  for (int iteration = 0;; ++iteration) {
    if (iteration >= max_iterations) {
      out.iterations = iteration;
      return out;
    }
    if (!factored) {
      w = ws_size_;
      for (int j = 0; j < w; ++j) w_a_.col(j).head(dim) = e_c_.row(ws_(j)).head(dim).transpose();
      HouseholderQr(w_a_.topLeftCorner(dim, w), w_tau_.head(w), w_perm_.head(w), false, 0.0,
                    w_q_.topLeftCorner(dim, dim));
      factored = true;
    }
    grad.noalias() = h * y;
    grad -= e_g_.head(dim);
    if (!at_minimum) {
      // Step to the minimiser of the objective on {y + p : C_W p = 0}: p = Z z with
      // (Z^T H Z) z = -Z^T grad, the minimum-norm z for a singular reduced Hessian.
      const int mz = dim - w;
      const auto z_basis = w_q_.block(0, w, dim, mz);
      auto gz = e_z_.head(mz);
      gz.noalias() = z_basis.transpose() * grad;
      e_t_.topLeftCorner(dim, mz).noalias() = h * z_basis;
      e_m_.topLeftCorner(mz, mz).noalias() = z_basis.transpose() * e_t_.topLeftCorner(dim, mz);
      Symmetrize(e_m_.topLeftCorner(mz, mz));
      SymmetricEigen(e_m_.topLeftCorner(mz, mz), e_v_.topLeftCorner(mz, mz), e_lam_.head(mz));
      int rank = 0;
      for (int i = 0; i < mz; ++i) {
        const double lambda = e_lam_(i);
        if (lambda < -kIndefiniteTolerance) {
          out.indefinite = true;
          out.iterations = iteration + 1;
          return out;
        }
        if (lambda > cutoff) {
          e_s_(i) = -e_v_.col(i).head(mz).dot(gz) / lambda;
          ++rank;
        } else {
          e_s_(i) = 0.0;
        }
      }
      out.reduced_rank = rank;
      out.reduced_dim = mz;
      auto p = e_p_.head(dim);
      gz.noalias() = e_v_.topLeftCorner(mz, mz) * e_s_.head(mz);
      p.noalias() = z_basis * gz;
      const double p_norm = p.norm();
      y_ref = std::max(y_ref, (y + p).norm());
      if (p_norm <= kStepTolerance * y_ref) {
        at_minimum = true;
      } else {
        // Ratio test; ties go to the lowest index (Bland's rule for the entering row).
        double alpha = 1.0;
        int block = -1;
        for (int i = 0; i < rows; ++i) {
          if (in_ws_(i) != 0) continue;
          const double cp = e_c_.row(i).head(dim).dot(p);
          if (cp <= kBlockTolerance * p_norm) continue;
          const double slack = std::max(0.0, e_cv_(i) - e_c_.row(i).head(dim).dot(y));
          const double a = slack / cp;
          if (a < alpha) {
            alpha = a;
            block = i;
          }
        }
        y += alpha * p;
        zero_steps = alpha == 0.0 ? zero_steps + 1 : 0;
        if (block >= 0) {
          ws_(ws_size_++) = block;
          in_ws_(block) = 1;
          factored = false;
        } else {
          at_minimum = true;
        }
        continue;
      }
    }
    // y minimises the objective on the working set: C_W^T mu = -grad, i.e. R mu = -Q_1^T grad.
    auto mu = e_s_.head(w);
    for (int j = 0; j < w; ++j) mu(j) = -w_q_.col(j).head(dim).dot(grad);
    for (int j = w - 1; j >= 0; --j) {
      for (int k = j + 1; k < w; ++k) mu(j) -= w_a_(j, k) * mu(k);
      mu(j) = w_a_(j, j) != 0.0 ? mu(j) / w_a_(j, j) : 0.0;
    }
    double mu_scale = e_g_.head(dim).lpNorm<Eigen::Infinity>();
    for (int i = 0; i < dim; ++i) mu_scale = std::max(mu_scale, std::abs(grad(i) + e_g_(i)));
    // After a few steps of length zero (a degenerate vertex), Bland's rule for the leaving row
    // too, so that the active set cannot cycle.
    const bool bland = zero_steps > 3;
    int drop = -1;
    for (int j = 0; j < w; ++j) {
      if (mu(j) >= -kMultiplierTolerance * mu_scale) continue;
      if (drop < 0 || (bland ? ws_(j) < ws_(drop) : mu(j) < mu(drop))) drop = j;
    }
    if (drop < 0) {
      for (int j = 0; j < w; ++j) {
        e_mu_(ws_(j)) = mu(j) / e_rho_(ws_(j));
        if (mu(j) <= kZeroMultiplier * mu_scale) out.zero_multiplier = true;
      }
      out.converged = true;
      out.iterations = iteration + 1;
      return out;
    }
    in_ws_(ws_(drop)) = 0;
    for (int j = drop; j + 1 < ws_size_; ++j) ws_(j) = ws_(j + 1);
    --ws_size_;
    factored = false;
    at_minimum = false;
  }
}

void ConstrainedLsqSolver::EqualityMultipliers(int n, int s, int q) {
  lambda_.head(s).setZero();
  // H_u u - g_u + C_u^T mu_u + E_u^T l_u = 0, solved for l_u by the QR of E_u^T: R (P^T l) = Q^T r
  // on the independent rows, zero on the redundant ones.
  auto r = r_.head(n);
  r.noalias() = hu_.topLeftCorner(n, n) * u_.head(n);
  r = gu_.head(n) - r;
  for (int i = 0; i < q; ++i) {
    if (mu_u_(i) != 0.0) r -= mu_u_(i) * cu_.row(i).head(n).transpose();
  }
  const int rank = rank_e_;
  auto z = e_z_.head(rank);
  for (int i = 0; i < rank; ++i) z(i) = qe_q_.col(i).head(n).dot(r);
  for (int i = rank - 1; i >= 0; --i) {
    for (int k = i + 1; k < rank; ++k) z(i) -= qe_a_(i, k) * z(k);
    z(i) /= qe_a_(i, i);
  }
  for (int i = 0; i < rank; ++i) lambda_(qe_perm_(i)) = z(i) * e_inv_norm_(qe_perm_(i));
}

ConstrainedLsqResult ConstrainedLsqSolver::Solve(const ConstrainedLsqProblem& problem,
                                                 Eigen::Ref<Eigen::VectorXd> x) {
  const auto& hessian = problem.hessian;
  const auto& gradient = problem.gradient;
  const auto& eq = problem.equality;
  const auto& eq_rhs = problem.equality_rhs;
  const auto& in = problem.inequality;
  const auto& in_rhs = problem.inequality_rhs;
  n_ = s_ = q_ = free_dim_ = 0;
  const int n = static_cast<int>(hessian.rows());
  if (n == 0 || hessian.cols() != n || gradient.size() != n || x.size() != n) {
    return Fail(LsqStatus::kInvalid, "the hessian must be n x n (n > 0), the gradient and x of size n", x);
  }
  const int s = static_cast<int>(eq.rows());
  const int q = static_cast<int>(in.rows());
  if ((s > 0 && eq.cols() != n) || eq_rhs.size() != s) {
    return Fail(LsqStatus::kInvalid, "the equality rows must be s x n with a right-hand side of size s", x);
  }
  if ((q > 0 && in.cols() != n) || in_rhs.size() != q) {
    return Fail(LsqStatus::kInvalid, "the inequality rows must be q x n with a right-hand side of size q", x);
  }
  EnsureCapacity(n, s, q);
  n_ = n;
  s_ = s;
  q_ = q;
  if (!hessian.allFinite() || !gradient.allFinite() || !eq.allFinite() || !eq_rhs.allFinite() ||
      !in.allFinite() || !in_rhs.allFinite()) {
    return Fail(LsqStatus::kInvalid, "the problem holds a non-finite value", x);
  }
  const int max_iterations_of = options_.max_iterations;
  auto iteration_cap = [max_iterations_of](int dim, int rows) {
    return max_iterations_of > 0 ? max_iterations_of : 10 * (dim + rows) + 20;
  };

  // Unit diagonal: u = D^-1 x.
  for (int i = 0; i < n; ++i) {
    const double hii = hessian(i, i);
    if (hii < 0.0) {
      return Fail(LsqStatus::kInvalid, "the hessian has a negative diagonal entry (not positive semi-definite)", x);
    }
    d_(i) = hii > 0.0 ? 1.0 / std::sqrt(hii) : 0.0;
  }
  // An unknown H does not see at all takes its scale from the constraint rows instead: as large
  // as keeps its entry, in every row it appears in, at most the length of the row's observed
  // part (so that it does not swamp the other columns of a row); else unit largest entry.
  for (int i = 0; i < n; ++i) {
    if (d_(i) > 0.0) continue;
    double best = std::numeric_limits<double>::infinity(), largest = 0.0;
    auto visit = [&](const auto& rows) {
      for (Eigen::Index r = 0; r < rows.rows(); ++r) {
        const double a = std::abs(rows(r, i));
        if (a == 0.0) continue;
        largest = std::max(largest, a);
        double observed = 0.0;
        for (int j = 0; j < n; ++j) {
          if (hessian(j, j) > 0.0) observed += (rows(r, j) * d_(j)) * (rows(r, j) * d_(j));
        }
        if (observed > 0.0) best = std::min(best, std::sqrt(observed) / a);
      }
    };
    visit(eq);
    visit(in);
    d_(i) = std::isfinite(best) ? best : (largest > 0.0 ? 1.0 / largest : 1.0);
  }
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) hu_(i, j) = 0.5 * (hessian(i, j) + hessian(j, i)) * d_(i) * d_(j);
    gu_(j) = gradient(j) * d_(j);
  }

  // Equalities: unit rows in u, column-pivoted QR of E_u^T.
  double rhs_scale = NormalizedRows(eq, eq_rhs, d_.head(n), eu_rows_.topLeftCorner(s, n), eu_.head(s),
                                    e_inv_norm_.head(s));
  qe_a_.topLeftCorner(n, s) = eu_rows_.topLeftCorner(s, n).transpose();
  rank_e_ = HouseholderQr(qe_a_.topLeftCorner(n, s), qe_tau_.head(s), qe_perm_.head(s), true,
                          kRankTolerance, qe_q_.topLeftCorner(n, n));
  const int rank = rank_e_;
  // Least-norm u_p = Q_1 z with R_11^T z = (P^T e_u) on the independent rows.
  auto z = r_.head(rank);
  for (int i = 0; i < rank; ++i) {
    double v = eu_(qe_perm_(i));
    for (int k = 0; k < i; ++k) v -= qe_a_(k, i) * z(k);
    z(i) = v / qe_a_(i, i);
  }
  double eq_residual = 0.0;
  for (int j = rank; j < s; ++j) {
    double v = eu_(qe_perm_(j));
    for (int k = 0; k < rank; ++k) v -= qe_a_(k, j) * z(k);
    eq_residual = std::max(eq_residual, std::abs(v));
  }
  up_.head(n).noalias() = qe_q_.topLeftCorner(n, rank) * z;
  const double up_norm = up_.head(n).norm();

  rhs_scale = std::max(rhs_scale, NormalizedRows(in, in_rhs, d_.head(n), cu_.topLeftCorner(q, n),
                                                  cuv_.head(q), c_inv_norm_.head(q)));
  const double feasibility_tol = kFeasibilityTolerance * std::max(rhs_scale, up_norm);
  if (eq_residual > feasibility_tol) {
    return Fail(LsqStatus::kInfeasible, "the equalities contradict each other", x);
  }

  const int k = n - rank;
  ConstrainedLsqResult result;
  result.status = LsqStatus::kOk;
  mu_u_.head(q).setZero();
  if (k == 0) {
    u_.head(n) = up_.head(n);
    for (int i = 0; i < q; ++i) {
      if (cu_.row(i).head(n).dot(u_.head(n)) > cuv_(i) + feasibility_tol) {
        return Fail(LsqStatus::kInfeasible, "the equalities fix every unknown and that point violates an inequality", x);
      }
    }
    x = d_.head(n).cwiseProduct(u_.head(n));
    mu_.head(q).setZero();
    EqualityMultipliers(n, s, q);
    result.status = LsqStatus::kNoFreedom;
    result.reason = "the equalities fix every unknown: the data cannot move the solution";
    return result;
  }

  // Reduced problem in y, u = u_p + Z y.
  const auto z_basis = qe_q_.block(0, rank, n, k);
  e_t_.topLeftCorner(n, k).noalias() = hu_.topLeftCorner(n, n) * z_basis;
  hr_.topLeftCorner(k, k).noalias() = z_basis.transpose() * e_t_.topLeftCorner(n, k);
  Symmetrize(hr_.topLeftCorner(k, k));
  r_.head(n).noalias() = hu_.topLeftCorner(n, n) * up_.head(n);
  r_.head(n) = gu_.head(n) - r_.head(n);
  gr_.head(k).noalias() = z_basis.transpose() * r_.head(n);
  int rows = 0;
  for (int i = 0; i < q; ++i) {
    double norm2 = 0.0;
    for (int j = 0; j < k; ++j) {
      const double v = cu_.row(i).head(n).dot(z_basis.col(j));
      cr_(rows, j) = v;
      norm2 += v * v;
    }
    const double offset = cuv_(i) - cu_.row(i).head(n).dot(up_.head(n));
    const double norm = std::sqrt(norm2);
    if (norm <= kParallelTolerance) {
      if (offset < -feasibility_tol) {
        return Fail(LsqStatus::kInfeasible, "an inequality in the span of the equalities cannot hold", x);
      }
      continue;
    }
    cr_.row(rows).head(k) /= norm;
    crv_(rows) = offset / norm;
    cr_inv_norm_(rows) = 1.0 / norm;
    cr_row_(rows) = i;
    ++rows;
  }

  // Phase 1: a feasible start, minimising the largest violation t over (y, t) from y = 0.
  y_.head(k).setZero();
  if (rows > 0) {
    double t0 = 0.0;
    for (int j = 0; j < rows; ++j) t0 = std::max(t0, -crv_(j));
    if (t0 > feasibility_tol) {
      const int dim = k + 1;
      e_h_.topLeftCorner(dim, dim).setZero();
      e_h_(k, k) = 1.0;
      e_g_.head(dim).setZero();
      for (int j = 0; j < rows; ++j) {
        e_c_.row(j).head(k) = cr_.row(j).head(k);
        e_c_(j, k) = -1.0;
        e_cv_(j) = crv_(j);
      }
      e_y_.head(k).setZero();
      e_y_(k) = t0;
      const EngineOutcome phase1 = RunActiveSet(dim, rows, iteration_cap(dim, rows));
      result.iterations += phase1.iterations;
      if (!phase1.converged) {
        ConstrainedLsqResult failed = Fail(LsqStatus::kIterationLimit, "finding a feasible point reached the iteration limit", x);
        failed.iterations = result.iterations;
        return failed;
      }
      if (e_y_(k) > feasibility_tol) {
        ConstrainedLsqResult failed = Fail(LsqStatus::kInfeasible, "the inequalities contradict each other or the equalities", x);
        failed.iterations = result.iterations;
        return failed;
      }
      y_.head(k) = e_y_.head(k);
    }
  }

  // Phase 2: the active-set method on the objective.
  e_h_.topLeftCorner(k, k) = hr_.topLeftCorner(k, k);
  e_g_.head(k) = gr_.head(k);
  for (int j = 0; j < rows; ++j) {
    e_c_.row(j).head(k) = cr_.row(j).head(k);
    e_cv_(j) = crv_(j);
  }
  e_y_.head(k) = y_.head(k);
  const EngineOutcome phase2 = RunActiveSet(k, rows, iteration_cap(k, rows));
  result.iterations += phase2.iterations;
  if (phase2.indefinite) {
    ConstrainedLsqResult failed = Fail(LsqStatus::kInvalid, "the hessian is not positive semi-definite", x);
    failed.iterations = result.iterations;
    return failed;
  }
  y_.head(k) = e_y_.head(k);
  mu_y_.head(rows) = e_mu_.head(rows);
  if (phase2.converged) {
    const int w = ws_size_;
    free_dim_ = k - w;
    result.active_inequalities = w;
    result.reduced_rank = phase2.reduced_rank;
    // Free basis in x: D Z Z_W, Z_W from the working set's QR (columns w.. of Q).
    e_t_.topLeftCorner(n, free_dim_).noalias() = z_basis * w_q_.block(0, w, k, free_dim_);
    free_basis_.topLeftCorner(n, free_dim_) = d_.head(n).asDiagonal() * e_t_.topLeftCorner(n, free_dim_);
  } else {
    result.status = LsqStatus::kIterationLimit;
    result.reason = "the active set did not settle within the iteration limit; x is feasible, not optimal";
  }
  result.free_dimensions = free_dim_;

  // Phase 3: when the optimum may not be unique (a singular reduced Hessian, or an active row
  // with zero multiplier), the point of least |y| on the optimal set y* + null(H_r) w.
  if (phase2.converged && rows > 0 &&
      (phase2.reduced_rank < phase2.reduced_dim || phase2.zero_multiplier)) {
    e_m_.topLeftCorner(k, k) = hr_.topLeftCorner(k, k);
    SymmetricEigen(e_m_.topLeftCorner(k, k), e_v_.topLeftCorner(k, k), e_lam_.head(k));
    int k0 = 0;
    for (int j = 0; j < k; ++j) {
      if (e_lam_(j) <= options_.relative_cutoff) v0_.col(k0++).head(k) = e_v_.col(j).head(k);
    }
    if (k0 > 0) {
      const auto v0 = v0_.topLeftCorner(k, k0);
      e_h_.topLeftCorner(k0, k0).setIdentity();
      e_g_.head(k0).noalias() = v0.transpose() * y_.head(k);
      e_g_.head(k0) = -e_g_.head(k0);
      for (int j = 0; j < rows; ++j) {
        for (int c = 0; c < k0; ++c) e_c_(j, c) = cr_.row(j).head(k).dot(v0.col(c));
        e_cv_(j) = crv_(j) - cr_.row(j).head(k).dot(y_.head(k));
      }
      e_y_.head(k0).setZero();
      const EngineOutcome phase3 = RunActiveSet(k0, rows, iteration_cap(k0, rows));
      result.iterations += phase3.iterations;
      if (phase3.converged) {
        y_.head(k).noalias() += v0 * e_y_.head(k0);
      } else {
        result.status = LsqStatus::kIterationLimit;
        result.reason = "the minimum-norm refinement did not settle; x is optimal but perhaps not of least norm";
      }
    }
  }

  u_.head(n) = up_.head(n);
  u_.head(n).noalias() += z_basis * y_.head(k);
  x = d_.head(n).cwiseProduct(u_.head(n));
  mu_.head(q).setZero();
  for (int j = 0; j < rows; ++j) {
    const int i = cr_row_(j);
    mu_u_(i) = mu_y_(j) * cr_inv_norm_(j);
    mu_(i) = mu_u_(i) * c_inv_norm_(i);
  }
  EqualityMultipliers(n, s, q);
  return result;
}

}  // namespace semvis
