// Small dense constrained least squares for the pose update (thesis sec. 4.4, eq. 4.15):
//
//   minimise 0.5 x^T H x - g^T x   subject to   E x = e   and   C x <= c
//
// with H = J^T W J and g = J^T W d (eq. 4.13), E the equality rows (planar motion eq. 4.17,
// optical axis eq. 4.22, linked bodies eq. 4.25, kinematics eq. 4.29) and C the inequality rows
// (direction of motion, eq. 4.30). n unknowns (3, 5 or 6 per body, several bodies stacked, so a
// few dozen at most), s equalities, q inequalities. Debian 12 ships no QP library, so this is
// written here; it is meant for these small dense problems, not for large or sparse ones.
//
// Method. Unknowns are scaled to unit Hessian diagonal first (u = D^-1 x, D_ii = H_ii^-1/2; an
// unknown H does not see at all is scaled by the constraint rows it appears in, see
// unknown_scale()): translations in metres and rotations in radians differ by orders of
// magnitude, and every tolerance below is then relative. Constraint rows are
// normalised to unit length in u. The equalities are eliminated by a column-pivoted Householder
// QR of E^T (rank-revealing: redundant rows are dropped, inconsistent ones reported): u = u_p +
// Z y with u_p the least-norm solution of E u = e and Z an orthonormal basis of null(E). The
// inequalities are handled by a primal active-set method on y (Nocedal & Wright, Numerical
// Optimization, sec. 16.5): a phase 1 (minimise the largest violation t, 0.5 t^2 over (y, t))
// finds a feasible start or proves there is none; then blocking constraints are added and the
// one with the most negative multiplier dropped, each step solving the equality-constrained
// subproblem in the null space of the working set by an eigen-decomposition with a relative
// cut-off (the idea of PseudoInverse in pseudo_inverse.h). A singular H (e.g. motion along the
// optical axis under parallel projection, eq. 4.11 remark) gives the minimum-norm solution: when
// the optimum is not unique, a last small QP picks the point of the optimal set with the least
// ||u|| = ||D^-1 x||, so x moves in unobservable directions only as far as the constraints force.
//
// Preconditions: H symmetric positive semi-definite (read as (H + H^T)/2), and g in the range
// of H plus the span of the equality rows, which holds for g = J^T W d. A component of g outside
// it is ignored (as a pseudo-inverse ignores it), even where an inequality would bound it,
// instead of being reported as an unbounded problem.
//
// Solve throws nothing (but std::bad_alloc while growing) and, after Reserve covers the problem's
// sizes, allocates nothing: the decompositions are written out on preallocated storage because
// Eigen's reallocate whenever the size changes (ColPivHouseholderQR sized 12 x 7, then given a
// 10 x 5 block: 7 allocations; SelfAdjointEigenSolver: 1 even at its own size, 5 on a smaller
// block); constrained_lsq_alloc_test.cc counts. A problem larger than the reservation grows the
// workspace once.
#pragma once

#include <Eigen/Core>
#include <string_view>

namespace semvis {

// Views of the caller's matrices; they must outlive Solve. An empty constraint set is a matrix
// with 0 rows (any number of columns) and a vector of size 0.
struct ConstrainedLsqProblem {
  Eigen::Ref<const Eigen::MatrixXd> hessian;         // n x n, symmetric PSD
  Eigen::Ref<const Eigen::VectorXd> gradient;        // n (g = J^T W d)
  Eigen::Ref<const Eigen::MatrixXd> equality;        // s x n
  Eigen::Ref<const Eigen::VectorXd> equality_rhs;    // s
  Eigen::Ref<const Eigen::MatrixXd> inequality;      // q x n
  Eigen::Ref<const Eigen::VectorXd> inequality_rhs;  // q
};

enum class LsqStatus {
  kOk,              // x is the (minimum-norm) optimum
  kNoFreedom,       // the equalities fix x: x is their unique solution, the data play no part
  kInfeasible,      // the constraints contradict each other; x = 0
  kIterationLimit,  // x is feasible but the active set did not settle (x = 0 if in phase 1)
  kInvalid,         // mismatched sizes, non-finite values or an indefinite H; x = 0
};

const char* LsqStatusName(LsqStatus status);

struct ConstrainedLsqResult {
  LsqStatus status = LsqStatus::kInvalid;
  std::string_view reason;   // static text; empty when kOk
  int free_dimensions = 0;   // dim null([E; C_active]): what the data estimate
  int reduced_rank = 0;      // rank of H on that subspace (< free_dimensions: unobservable)
  int active_inequalities = 0;
  int iterations = 0;        // active-set iterations, all phases
};

struct ConstrainedLsqOptions {
  // Eigenvalues of the reduced, unit-diagonal Hessian at or below this are taken as zero (the
  // same 1e-9 as PseudoInverse in pseudo_inverse.h).
  double relative_cutoff = 1e-9;
  // Per phase; 0 = 10 (n + q) + 20. Reaching it gives kIterationLimit (a guard against cycling).
  int max_iterations = 0;
  bool Check() const;
};

class ConstrainedLsqSolver {
 public:
  // Throws InvalidArgument naming the field when `options` fail Check().
  explicit ConstrainedLsqSolver(const ConstrainedLsqOptions& options = {});

  // Sizes the workspace for problems up to these sizes (the only allocating call).
  void Reserve(int max_unknowns, int max_equalities, int max_inequalities);

  // Writes the solution into x (size n). Never throws.
  ConstrainedLsqResult Solve(const ConstrainedLsqProblem& problem, Eigen::Ref<Eigen::VectorXd> x);

  // KKT multipliers of the last solve, for H x - g + E^T l + C^T mu = 0: l (size s; one choice
  // when equality rows are redundant) and mu >= 0 (size q, zero for inactive rows).
  Eigen::Ref<const Eigen::VectorXd> equality_multipliers() const { return lambda_.head(s_); }
  Eigen::Ref<const Eigen::VectorXd> inequality_multipliers() const { return mu_.head(q_); }

  // D of the last solve (x = D u): the minimum norm is that of D^-1 x. D_ii = H_ii^-1/2, and for
  // H_ii = 0 the largest scale at which the unknown's entry in each constraint row it appears in
  // is at most the length of that row's observed part (1 / its largest entry, or 1, if none).
  Eigen::Ref<const Eigen::VectorXd> unknown_scale() const { return d_.head(n_); }

  // For the covariance on the free subspace: an n x k basis Z of null([E; C_active]) (x = D u
  // with u orthonormal in the scaled unknowns, so Z^T H Z is well scaled for a pseudo-inverse),
  // k = free_dimensions. The covariance is then sigma^2 Z (Z^T H Z)^+ Z^T.
  Eigen::Ref<const Eigen::MatrixXd> free_basis() const { return free_basis_.topLeftCorner(n_, free_dim_); }

 private:
  struct EngineOutcome {
    bool converged = false;
    int iterations = 0;
    int reduced_rank = 0;   // rank of the working set's reduced Hessian at the end
    int reduced_dim = 0;    // its dimension
    bool indefinite = false;
    bool zero_multiplier = false;  // an active row with (numerically) zero multiplier
  };

  void EnsureCapacity(int n, int s, int q);
  ConstrainedLsqResult Fail(LsqStatus status, std::string_view reason, Eigen::Ref<Eigen::VectorXd> x);
  // Primal active-set method on the engine problem held in e_h_ ... e_cv_ (dim unknowns, rows
  // constraints), from the feasible e_y_, with an empty working set.
  EngineOutcome RunActiveSet(int dim, int rows, int max_iterations);
  // l from the stationarity residual of u_ given mu_u_ (least squares on E_u^T).
  void EqualityMultipliers(int n, int s, int q);

  ConstrainedLsqOptions options_;
  int n_cap_ = 0, s_cap_ = 0, q_cap_ = 0;
  int n_ = 0, s_ = 0, q_ = 0, free_dim_ = 0;

  // Scaled problem.
  Eigen::VectorXd d_;              // x = D u
  Eigen::MatrixXd hu_;             // D H D
  Eigen::VectorXd gu_;             // D g
  Eigen::MatrixXd eu_rows_;        // E_u (s x n)
  Eigen::VectorXd eu_;             // e_u
  Eigen::VectorXd e_inv_norm_;     // E row i in u is (E_i D) * e_inv_norm_(i)
  Eigen::VectorXd c_inv_norm_;
  Eigen::MatrixXd cu_;             // normalised inequality rows in u (q x n)
  Eigen::VectorXd cuv_;            // their right-hand sides
  // Column-pivoted QR of E_u^T (n x s): factors, Householder scalars, permutation, Q (n x n).
  Eigen::MatrixXd qe_a_;
  Eigen::VectorXd qe_tau_;
  Eigen::VectorXi qe_perm_;
  Eigen::MatrixXd qe_q_;
  int rank_e_ = 0;
  Eigen::VectorXd up_;             // least-norm solution of E_u u = e_u
  // Reduced problem in y (u = u_p + Z y).
  Eigen::MatrixXd hr_;             // Z^T H_u Z
  Eigen::VectorXd gr_;             // Z^T (g_u - H_u u_p)
  Eigen::MatrixXd cr_;             // C_u Z, rows normalised (engine rows only)
  Eigen::VectorXd crv_;
  Eigen::VectorXd cr_inv_norm_;
  Eigen::VectorXi cr_row_;         // engine row -> inequality index
  Eigen::VectorXd y_;              // phase-2 optimum, then the minimum-norm one
  Eigen::VectorXd mu_y_;           // phase-2 multipliers per engine row
  Eigen::MatrixXd v0_;             // basis of null(hr_) for the minimum-norm phase
  Eigen::VectorXd u_, mu_u_;

  // Active-set engine: problem, working set, factorisations.
  Eigen::MatrixXd e_h_, e_c_, e_t_, e_m_, e_v_, w_a_, w_q_;
  Eigen::VectorXd e_g_, e_cv_, e_y_, e_p_, e_grad_, e_z_, e_s_, e_lam_, e_mu_, e_rho_, w_tau_;
  Eigen::VectorXi ws_, in_ws_, w_perm_;
  int ws_size_ = 0;

  // Outputs.
  Eigen::VectorXd lambda_, mu_, r_;
  Eigen::MatrixXd free_basis_;
};

}  // namespace semvis
