#include "semvis/sfm/factorization.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// Observed entries column by column (rows ascending), the layout every per-point solve reads.
struct SparseColumns {
  int rows = 0;
  int cols = 0;
  int max_count = 0;
  std::vector<int> start;  // cols + 1
  std::vector<int> row;
  std::vector<double> value;
};

SparseColumns Compress(const MeasurementMatrix& data) {
  SparseColumns sc;
  sc.rows = data.Rows();
  sc.cols = data.Cols();
  sc.start.assign(sc.cols + 1, 0);
  sc.row.reserve(static_cast<std::size_t>(data.Observed()));
  sc.value.reserve(sc.row.capacity());
  for (int j = 0; j < sc.cols; ++j) {
    sc.start[j] = static_cast<int>(sc.row.size());
    for (int i = 0; i < sc.rows; ++i) {
      if (data.w(i, j) != 0.0) {
        sc.row.push_back(i);
        sc.value.push_back(data.m(i, j));
      }
    }
    sc.max_count = std::max(sc.max_count, static_cast<int>(sc.row.size()) - sc.start[j]);
  }
  sc.start[sc.cols] = static_cast<int>(sc.row.size());
  return sc;
}

void CheckRank(const MeasurementMatrix& data, const FactorizationOptions& options) {
  SEMVIS_CHECK(options.Check(), "invalid FactorizationOptions (rank " << options.rank
                                    << ", max_iterations " << options.max_iterations
                                    << ", tolerance " << options.tolerance << ", restarts "
                                    << options.restarts << ")");
  CheckMeasurementMatrix(data, /*require_frame_pairs=*/false);
  SEMVIS_CHECK(options.rank <= data.Rows() && options.rank <= data.Cols(),
               "rank " << options.rank << " exceeds the " << data.Rows() << " x " << data.Cols()
                       << " measurement matrix");
}

// B = argmin ||W .* (M - A B^T)|| column by column, using only rows with row_usable (all when
// null). Returns in `counts` the usable observed rows of each point.
// Columns [first, last) of SolveStructureRows.
void SolveStructureRange(const MeasurementMatrix& data, const Eigen::MatrixXd& a, bool affine,
                         const std::vector<char>* row_usable, std::vector<int>* counts, int first,
                         int last, Eigen::MatrixXd& b) {
  const int rank = static_cast<int>(a.cols());
  const int num_free = rank - (affine ? 1 : 0);
  std::vector<int> rows;
  Eigen::MatrixXd g(num_free, num_free);
  Eigen::VectorXd y(num_free);
  for (int j = first; j < last; ++j) {
    rows.clear();
    for (int i = 0; i < data.Rows(); ++i) {
      if (data.w(i, j) != 0.0 && (!row_usable || (*row_usable)[i])) rows.push_back(i);
    }
    if (counts) (*counts)[j] = static_cast<int>(rows.size());
    if (rows.empty() || num_free == 0) continue;
    g.setZero();
    y.setZero();
    for (int i : rows) {
      const auto af = a.row(i).head(num_free).transpose();
      const double z = data.m(i, j) - (affine ? a(i, rank - 1) : 0.0);
      g.noalias() += af * af.transpose();
      y.noalias() += af * z;
    }
    Eigen::LLT<Eigen::MatrixXd> llt(g);
    const double trace = g.trace();
    bool good = static_cast<int>(rows.size()) >= num_free && llt.info() == Eigen::Success &&
                trace > 0.0;
    if (good) {
      const double min_pivot = llt.matrixLLT().diagonal().minCoeff();
      good = min_pivot * min_pivot > 1e-12 * trace;
    }
    if (good) {
      b.row(j).head(num_free) = llt.solve(y).transpose();
      continue;
    }
    Eigen::MatrixXd as(rows.size(), num_free);
    Eigen::VectorXd zs(rows.size());
    for (std::size_t k = 0; k < rows.size(); ++k) {
      as.row(k) = a.row(rows[k]).head(num_free);
      zs(k) = data.m(rows[k], j) - (affine ? a(rows[k], rank - 1) : 0.0);
    }
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(as);
    cod.setThreshold(1e-10);
    b.row(j).head(num_free) = cod.solve(zs).transpose();
  }
}

// Runs fn(c) for c in [0, chunks) on up to hardware-concurrency threads; the caller combines
// per-chunk results in chunk order, so results do not depend on the thread count.
template <class Fn>
void RunChunks(int chunks, Fn&& fn) {
  const int threads = std::max(
      1, std::min<int>(chunks, static_cast<int>(std::thread::hardware_concurrency())));
  if (threads == 1) {
    for (int c = 0; c < chunks; ++c) fn(c);
    return;
  }
  std::atomic<int> next{0};
  const auto work = [&] {
    for (int c = next++; c < chunks; c = next++) fn(c);
  };
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
}

Eigen::MatrixXd SolveStructureRows(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                                   bool affine, const std::vector<char>* row_usable,
                                   std::vector<int>* counts) {
  const int rank = static_cast<int>(a.cols());
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(data.Cols(), rank);
  if (affine) b.col(rank - 1).setOnes();
  if (counts) counts->assign(data.Cols(), 0);
  // Columns are independent: fixed ranges on threads, each writing only its own rows of b.
  constexpr int kChunks = 4;
  const int chunks = std::max(1, std::min(kChunks, data.Cols() / 256));
  RunChunks(chunks, [&](int chunk) {
    SolveStructureRange(data, a, affine, row_usable, counts,
                        static_cast<int>(static_cast<long>(data.Cols()) * chunk / chunks),
                        static_cast<int>(static_cast<long>(data.Cols()) * (chunk + 1) / chunks),
                        b);
  });
  return b;
}

// Cameras with orthonormal free columns; the translation (affine) has no component in their
// span. Both are gauge moves: the variable-projection cost does not change.
void Retract(Eigen::MatrixXd* a, bool affine) {
  const int rank = static_cast<int>(a->cols());
  const int num_free = rank - (affine ? 1 : 0);
  if (num_free == 0) return;
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a->leftCols(num_free));
  const Eigen::MatrixXd q =
      qr.householderQ() * Eigen::MatrixXd::Identity(a->rows(), num_free);
  a->leftCols(num_free) = q;
  if (affine) {
    const Eigen::VectorXd coefficients = q.transpose() * a->col(rank - 1);
    a->col(rank - 1) -= q * coefficients;
  }
}

// Variable projection for min_A min_B ||W .* (M - A B^T)||^2: the cost with B eliminated
// column by column, its gradient and the Ruhe-Wedin (RW2) Gauss-Newton matrix
// H = sum_j (I (x) b_j) Q_j (I (x) b_j^T), with Q_j the projector onto the complement of the
// span of the observed rows of A's free columns. Parameters: A's rows stacked, R per row.
template <int kR, bool kAffine>
class VarProblem {
 public:
  static constexpr int kFree = kR == Eigen::Dynamic ? Eigen::Dynamic : kR - (kAffine ? 1 : 0);
  using VecR = Eigen::Matrix<double, kR, 1>;
  using MatR = Eigen::Matrix<double, kR, kR>;
  using VecF = Eigen::Matrix<double, kFree, 1>;
  using MatF = Eigen::Matrix<double, kFree, kFree>;

  VarProblem(const SparseColumns& sc, int rank)
      : sc_(sc), rank_(rank), free_(rank - (kAffine ? 1 : 0)) {
    // Fixed column ranges, summed in order: the result does not depend on the thread count.
    const int chunks = std::max(1, std::min(kChunks, sc.cols));
    for (int c = 0; c <= chunks; ++c) {
      bounds_.push_back(static_cast<int>(static_cast<long>(sc.cols) * c / chunks));
    }
    partial_.resize(chunks);
    for (Partial& part : partial_) {
      part.z.resize(sc.max_count);
      part.e.resize(sc.max_count);
      part.ut.resize(free_, sc.max_count);
    }
  }

  // Cost at A given as at = A^T (R x rows). With g and h: gradient of cost/2 and the upper
  // triangle of H (rows*R square). Column ranges run on up to kChunks threads.
  double Evaluate(const Eigen::MatrixXd& at, Eigen::VectorXd* g, Eigen::MatrixXd* h) {
    const int chunks = static_cast<int>(partial_.size());
    const auto run = [&](int c) {
      Partial& part = partial_[c];
      part.cost = EvaluateRange(at, bounds_[c], bounds_[c + 1], part, g != nullptr);
    };
    RunChunks(chunks, run);
    double cost = 0.0;
    for (const Partial& part : partial_) cost += part.cost;
    if (g) {
      *g = partial_[0].g;
      *h = partial_[0].h;
      for (int c = 1; c < chunks; ++c) {
        *g += partial_[c].g;
        *h += partial_[c].h;
      }
    }
    return cost;
  }

 private:
  static constexpr int kChunks = 4;

  // One column range's share of the cost, gradient and Gauss-Newton matrix, with its scratch.
  struct Partial {
    double cost = 0.0;
    Eigen::VectorXd g;
    Eigen::MatrixXd h;
    std::vector<double> z;
    std::vector<double> e;
    Eigen::Matrix<double, kFree, Eigen::Dynamic> ut;
  };

  double EvaluateRange(const Eigen::MatrixXd& at, int first, int last, Partial& part,
                       bool derivatives) const {
    const int num_params = sc_.rows * rank_;
    Eigen::VectorXd* g = derivatives ? &part.g : nullptr;
    Eigen::MatrixXd* h = derivatives ? &part.h : nullptr;
    std::vector<double>& z = part.z;
    std::vector<double>& e = part.e;
    auto& ut = part.ut;
    if (g) {
      g->setZero(num_params);
      h->setZero(num_params, num_params);
    }
    double cost = 0.0;
    MatF gram;
    gram.resize(free_, free_);
    VecF y;
    y.resize(free_);
    VecR b;
    b.resize(rank_);
    MatR bb;
    bb.resize(rank_, rank_);
    for (int j = first; j < last; ++j) {
      const int begin = sc_.start[j];
      const int n = sc_.start[j + 1] - begin;
      // n <= free: the point fits its rows exactly whatever A is; it constrains nothing.
      if (n <= free_) continue;
      const int* rows = &sc_.row[begin];
      const double* values = &sc_.value[begin];
      gram.setZero();
      y.setZero();
      for (int k = 0; k < n; ++k) {
        const double* a = at.data() + static_cast<Eigen::Index>(rows[k]) * rank_;
        const Eigen::Map<const VecF> af(a, free_);
        z[k] = values[k] - (kAffine ? a[rank_ - 1] : 0.0);
        gram.noalias() += af * af.transpose();
        y.noalias() += af * z[k];
      }
      Eigen::LLT<MatF> llt(gram);
      const double trace = gram.trace();
      bool good = llt.info() == Eigen::Success && trace > 0.0;
      if (good) {
        const double min_pivot = llt.matrixLLT().diagonal().minCoeff();
        good = min_pivot * min_pivot > 1e-12 * trace;
      }
      if (!good) {
        cost += DegenerateColumnCost(at, rows, n, z);
        continue;
      }
      const VecF bf = llt.solve(y);
      for (int k = 0; k < n; ++k) {
        const Eigen::Map<const VecF> af(at.data() + static_cast<Eigen::Index>(rows[k]) * rank_,
                                        free_);
        e[k] = z[k] - af.dot(bf);
        cost += e[k] * e[k];
      }
      if (!g) continue;
      b.head(free_) = bf;
      if (kAffine) b(rank_ - 1) = 1.0;
      bb.noalias() = b * b.transpose();
      for (int k = 0; k < n; ++k) {
        g->segment(static_cast<Eigen::Index>(rows[k]) * rank_, rank_).noalias() -= e[k] * b;
        const Eigen::Map<const VecF> af(at.data() + static_cast<Eigen::Index>(rows[k]) * rank_,
                                        free_);
        ut.col(k) = llt.matrixL().solve(af);
      }
      // Block (i1, i2) += Q_j(i1, i2) b b^T for i1 <= i2: the upper triangle.
      for (int k1 = 0; k1 < n; ++k1) {
        const Eigen::Index r1 = static_cast<Eigen::Index>(rows[k1]) * rank_;
        for (int k2 = k1; k2 < n; ++k2) {
          const double q = (k1 == k2 ? 1.0 : 0.0) - ut.col(k1).dot(ut.col(k2));
          const Eigen::Index r2 = static_cast<Eigen::Index>(rows[k2]) * rank_;
          h->template block<kR, kR>(r1, r2, rank_, rank_) += q * bb;
        }
      }
    }
    return cost;
  }

  // A point whose observed rows of A are (nearly) rank deficient: minimum-norm solution; it
  // adds to the cost but not to the derivatives (it is a measure-zero corner of the cost).
  double DegenerateColumnCost(const Eigen::MatrixXd& at, const int* rows, int n,
                              const std::vector<double>& z) const {
    Eigen::MatrixXd as(n, free_);
    Eigen::VectorXd zs(n);
    for (int k = 0; k < n; ++k) {
      as.row(k) = at.col(rows[k]).head(free_).transpose();
      zs(k) = z[k];
    }
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(as);
    cod.setThreshold(1e-10);
    return (zs - as * cod.solve(zs)).squaredNorm();
  }

  const SparseColumns& sc_;
  int rank_;
  int free_;
  std::vector<int> bounds_;
  std::vector<Partial> partial_;
};

template <int kR, bool kAffine>
FactorizationResult RefineImpl(const MeasurementMatrix& data, const SparseColumns& sc,
                               const Eigen::MatrixXd& a_start,
                               const FactorizationOptions& options) {
  const int rank = options.rank;
  const int num_free = rank - (kAffine ? 1 : 0);
  const int rows = data.Rows();
  const int num_params = rows * rank;
  VarProblem<kR, kAffine> problem(sc, rank);

  double data_norm2 = 0.0;
  for (double v : sc.value) data_norm2 += v * v;
  // Below this the fit is exact to rounding (relative residual 1e-14).
  const double cost_floor = 1e-28 * data_norm2;

  Eigen::MatrixXd a = a_start;
  Retract(&a, kAffine);
  Eigen::MatrixXd at = a.transpose();
  Eigen::VectorXd g;
  Eigen::MatrixXd h;
  double cost = problem.Evaluate(at, &g, &h);

  FactorizationResult result;
  double lambda = 1e-4;
  Eigen::MatrixXd damped(num_params, num_params);
  Eigen::MatrixXd gauged;
  Eigen::MatrixXd a_new(rows, rank);
  Eigen::MatrixXd at_new;
  std::string reason = "reached max_iterations";
  bool converged = cost <= cost_floor;
  if (converged) reason = "start is exact";
  int iteration = 0;
  bool fresh = true;
  while (!converged && iteration < options.max_iterations) {
    if (fresh) {
      // Penalise the gauge directions dA = A_free * Omega (H is zero there), so that small
      // damping stays well conditioned; the step is unchanged because g and H are orthogonal
      // to the gauge.
      gauged = h;
      const double mean_diagonal = std::max(h.diagonal().mean(), 1e-300);
      const Eigen::MatrixXd overlap = a.leftCols(num_free) * a.leftCols(num_free).transpose();
      for (int k = 0; k < rows; ++k) {
        for (int i = 0; i <= k; ++i) {
          const double c = mean_diagonal * overlap(i, k);
          for (int r = 0; r < rank; ++r) gauged(i * rank + r, k * rank + r) += c;
        }
      }
      fresh = false;
    }
    const double scale = std::max(gauged.diagonal().mean(), 1e-300);
    damped = gauged;
    damped.diagonal().array() += lambda * scale;
    Eigen::LLT<Eigen::MatrixXd, Eigen::Upper> llt(damped);
    ++iteration;
    if (llt.info() != Eigen::Success) {
      lambda *= 10.0;
      continue;
    }
    const Eigen::VectorXd step = -llt.solve(g);
    for (int i = 0; i < rows; ++i) {
      for (int r = 0; r < rank; ++r) a_new(i, r) = a(i, r) + step(i * rank + r);
    }
    Retract(&a_new, kAffine);
    at_new = a_new.transpose();
    const double cost_new = problem.Evaluate(at_new, nullptr, nullptr);
    if (cost_new < cost) {
      const double old_cost = cost;
      a.swap(a_new);
      at.swap(at_new);
      a_new.resize(rows, rank);
      cost = cost_new;
      lambda = std::max(lambda * 0.1, 1e-12);
      if (cost <= cost_floor) {
        converged = true;
        reason = "exact fit";
      } else if (old_cost - cost <= options.tolerance * old_cost) {
        converged = true;
        reason = "relative decrease below tolerance";
      } else {
        cost = problem.Evaluate(at, &g, &h);
        fresh = true;
      }
    } else {
      lambda *= 10.0;
      if (lambda > 1e10) {
        // No descent even along a tiny gradient step: stationary to rounding.
        converged = true;
        reason = "no further decrease";
      }
    }
  }
  result.a = a;
  result.b = SolveStructureRows(data, a, kAffine, nullptr, nullptr);
  result.rms = FactorizationRms(data, result.a, result.b);
  result.iterations = iteration;
  result.total_iterations = iteration;
  result.converged = converged;
  std::ostringstream message;
  message << "refinement: " << reason << " after " << iteration << " iterations";
  result.message = message.str();
  return result;
}

// Rank-R cameras for restart k: the batch start perturbed by growing amounts, and every
// fourth start fully random.
Eigen::MatrixXd PerturbedStart(const MeasurementMatrix& data, const Eigen::MatrixXd& a_batch,
                               bool affine, int k, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const int rows = static_cast<int>(a_batch.rows());
  const int rank = static_cast<int>(a_batch.cols());
  const int num_free = rank - (affine ? 1 : 0);
  Eigen::MatrixXd a = a_batch;
  Retract(&a, affine);
  Eigen::MatrixXd noise(rows, rank);
  for (Eigen::Index i = 0; i < noise.size(); ++i) noise.data()[i] = normal(rng);
  static constexpr double kSigma[] = {0.05, 0.2, 1.0};
  if (k % 4 == 0) {
    a.leftCols(num_free) = noise.leftCols(num_free);
    if (affine) {
      // Row means of the observed entries: a start for the translation.
      for (int i = 0; i < rows; ++i) {
        const double count = data.w.row(i).sum();
        a(i, rank - 1) = count > 0 ? data.w.row(i).cwiseProduct(data.m.row(i)).sum() / count : 0;
      }
    }
  } else {
    const double sigma = kSigma[(k % 4) - 1];
    a.leftCols(num_free) += sigma / std::sqrt(static_cast<double>(rows)) * noise.leftCols(num_free);
    if (affine) {
      const double t_scale = a.col(rank - 1).norm() / std::sqrt(static_cast<double>(rows));
      a.col(rank - 1) += sigma * t_scale * noise.col(rank - 1);
    }
  }
  Retract(&a, affine);
  return a;
}

Eigen::MatrixXd RandomStart(const MeasurementMatrix& data, int rank, bool affine,
                            std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  return PerturbedStart(data, Eigen::MatrixXd::Zero(data.Rows(), rank), affine, 4, rng);
}

// One complete sub-block of the CBC: consecutive frames [first_frame, first_frame + frames)
// and the points seen in all of them.
struct Block {
  int first_frame = 0;
  int frames = 0;
  Eigen::MatrixXd basis;  // 2 frames x r, orthonormal columns (eq. 5.11)
  Eigen::VectorXd mean;   // 2 frames, row means (eq. 5.17); zero when not affine
};

// Gauge rows chosen by column-pivoted QR of basis^T: the rows that are most independent.
std::vector<int> PickGaugeRows(const Eigen::MatrixXd& basis, int r) {
  Eigen::MatrixXd normalized = basis;
  for (Eigen::Index i = 0; i < normalized.rows(); ++i) {
    const double norm = normalized.row(i).norm();
    if (norm > 0) normalized.row(i) /= norm;
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(normalized.transpose());
  std::vector<int> picked;
  for (int k = 0; k < r; ++k) picked.push_back(qr.colsPermutation().indices()(k));
  return picked;
}

struct Alignment {
  bool ok = false;
  std::string message;
  Eigen::MatrixXd r;  // covered rows x r, in the order of `covered`
  Eigen::VectorXd t;  // covered rows (affine)
};

// Minimises sum_k ||(I - U_k U_k^T) Pi_k R||^2 (eq. 5.13 with the Z_k eliminated, which is eq.
// 5.14) over the joint cameras R with the rows `gauge` fixed to `target` (eqs. 5.15-5.16); then,
// with the same matrix, the joint translation of eq. 5.18 with t fixed to 0 on the gauge rows.
Alignment AlignBases(const std::vector<Eigen::Triplet<double>>& n_triplets,
                     const Eigen::VectorXd& rhs_t, int covered, const std::vector<int>& gauge,
                     const Eigen::MatrixXd& target, bool affine) {
  Alignment out;
  const int r = static_cast<int>(gauge.size());
  std::vector<int> slot(covered, -1);  // free index, or -(g+2) for gauge row g
  for (int g = 0; g < r; ++g) slot[gauge[g]] = -(g + 2);
  int num_free = 0;
  for (int i = 0; i < covered; ++i) {
    if (slot[i] == -1) slot[i] = num_free++;
  }
  std::vector<Eigen::Triplet<double>> ff;
  ff.reserve(n_triplets.size());
  Eigen::MatrixXd fg = Eigen::MatrixXd::Zero(num_free, r);
  for (const auto& t : n_triplets) {
    const int si = slot[t.row()];
    const int sj = slot[t.col()];
    if (si >= 0 && sj >= 0) {
      ff.emplace_back(si, sj, t.value());
    } else if (si >= 0) {
      fg(si, -sj - 2) += t.value();
    }
  }
  Eigen::SparseMatrix<double> nff(num_free, num_free);
  nff.setFromTriplets(ff.begin(), ff.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(nff);
  if (ldlt.info() != Eigen::Success) {
    out.message = "CBC alignment system is singular (blocks do not overlap enough)";
    return out;
  }
  const Eigen::VectorXd d = ldlt.vectorD();
  const double d_max = d.cwiseAbs().maxCoeff();
  if (!(d.minCoeff() > 1e-12 * d_max)) {
    out.message = "CBC alignment system is rank deficient (the blocks form disconnected groups)";
    return out;
  }
  const Eigen::MatrixXd x_free = ldlt.solve(-fg * target);
  out.r.resize(covered, r);
  out.t = Eigen::VectorXd::Zero(covered);
  Eigen::VectorXd t_free;
  if (affine) {
    Eigen::VectorXd rhs_free(num_free);
    for (int i = 0; i < covered; ++i) {
      if (slot[i] >= 0) rhs_free(slot[i]) = rhs_t(i);
    }
    t_free = ldlt.solve(rhs_free);
  }
  for (int i = 0; i < covered; ++i) {
    if (slot[i] >= 0) {
      out.r.row(i) = x_free.row(slot[i]);
      if (affine) out.t(i) = t_free(slot[i]);
    } else {
      out.r.row(i) = target.row(-slot[i] - 2);
    }
  }
  out.ok = out.r.allFinite() && out.t.allFinite();
  if (!out.ok) out.message = "CBC alignment produced non-finite cameras";
  return out;
}

}  // namespace

bool FactorizationOptions::Check() const {
  return rank >= (affine ? 2 : 1) && max_iterations >= 0 && std::isfinite(tolerance) &&
         tolerance >= 0.0 && restarts >= 0 && block_frames >= 1 && min_block_points >= 0;
}

double FactorizationRms(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                        const Eigen::MatrixXd& b) {
  SEMVIS_CHECK(a.rows() == data.Rows() && b.rows() == data.Cols() && a.cols() == b.cols(),
               "factor shapes " << a.rows() << " x " << a.cols() << " and " << b.rows() << " x "
                                << b.cols() << " do not fit a " << data.Rows() << " x "
                                << data.Cols() << " measurement matrix");
  double sum = 0.0;
  long count = 0;
  for (int j = 0; j < data.Cols(); ++j) {
    for (int i = 0; i < data.Rows(); ++i) {
      if (data.w(i, j) == 0.0) continue;
      const double e = data.m(i, j) - a.row(i).dot(b.row(j));
      sum += e * e;
      ++count;
    }
  }
  return count ? std::sqrt(sum / static_cast<double>(count)) : 0.0;
}

Eigen::MatrixXd SolveStructure(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                               bool affine) {
  SEMVIS_CHECK(a.rows() == data.Rows() && a.cols() >= (affine ? 2 : 1),
               "cameras are " << a.rows() << " x " << a.cols() << " for " << data.Rows()
                              << " rows");
  return SolveStructureRows(data, a, affine, nullptr, nullptr);
}

FactorizationResult TomasiKanade(const MeasurementMatrix& data,
                                 const FactorizationOptions& options) {
  CheckRank(data, options);
  SEMVIS_CHECK(data.Complete(), "Tomasi-Kanade needs complete data, but "
                                    << data.Rows() * static_cast<long>(data.Cols()) -
                                           data.Observed()
                                    << " entries are missing");
  const int rank = options.rank;
  const int num_free = rank - (options.affine ? 1 : 0);
  Eigen::VectorXd t = Eigen::VectorXd::Zero(data.Rows());
  if (options.affine) t = data.m.rowwise().mean();
  const Eigen::MatrixXd centred = data.m.colwise() - t;
  Eigen::BDCSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd root = svd.singularValues().head(num_free).cwiseSqrt();
  FactorizationResult result;
  result.a.resize(data.Rows(), rank);
  result.b.resize(data.Cols(), rank);
  result.a.leftCols(num_free) = svd.matrixU().leftCols(num_free) * root.asDiagonal();
  result.b.leftCols(num_free) = svd.matrixV().leftCols(num_free) * root.asDiagonal();
  if (options.affine) {
    result.a.col(rank - 1) = t;
    result.b.col(rank - 1).setOnes();
  }
  result.rms = FactorizationRms(data, result.a, result.b);
  result.start_rms = result.rms;
  result.converged = true;
  result.message = "Tomasi-Kanade (complete data)";
  return result;
}

FactorizationResult CameraBasisConstraints(const MeasurementMatrix& data,
                                           const FactorizationOptions& options) {
  CheckRank(data, options);
  SEMVIS_CHECK(data.Rows() % 2 == 0, "Camera Basis Constraints need two rows per frame, got "
                                         << data.Rows() << " rows");
  const bool affine = options.affine;
  const int rank = options.rank;
  const int r = rank - (affine ? 1 : 0);
  const int num_frames = data.Frames();
  const int num_points = data.Cols();
  // A centred block of n points has rank <= n - 1; it needs 2 * frames > r rows to constrain.
  const int min_points = std::max(options.min_block_points > 0 ? options.min_block_points
                                                               : 2 * rank,
                                  r + (affine ? 1 : 0));
  // Blocks of consecutive frames chain only if each new frame (2r unknowns) meets at least
  // 2r equations: (2 len - r) r >= 2r.
  const int min_frames = (r + 3) / 2;
  const int fewest_points = r + 1 + (affine ? 1 : 0);

  FactorizationResult result;
  auto fail = [&](const std::string& why) {
    result.converged = false;
    result.message = "CBC: " + why;
    return result;
  };

  // runs[f][p]: frames in a row from frame f in which point p is seen (both rows).
  std::vector<std::vector<int>> runs(num_frames, std::vector<int>(num_points, 0));
  for (int f = num_frames - 1; f >= 0; --f) {
    for (int p = 0; p < num_points; ++p) {
      const bool seen = data.w(2 * f, p) != 0.0 && data.w(2 * f + 1, p) != 0.0;
      runs[f][p] = seen ? 1 + (f + 1 < num_frames ? runs[f + 1][p] : 0) : 0;
    }
  }

  std::vector<Block> blocks;
  int covered_end = 0;
  std::vector<int> points;
  for (int f0 = 0; f0 < num_frames; ++f0) {
    // The longest block with min_points points; failing that, one with the fewest that still
    // give a basis, rather than a gap in the chain.
    int frames = 0;
    for (int need : {min_points, fewest_points}) {
      for (int len = std::min(std::max(options.block_frames, min_frames), num_frames - f0);
           len >= min_frames; --len) {
        int count = 0;
        for (int p = 0; p < num_points; ++p) count += runs[f0][p] >= len;
        if (count >= need) {
          frames = len;
          break;
        }
      }
      if (frames) break;
    }
    if (frames == 0 || f0 + frames <= covered_end) continue;
    points.clear();
    for (int p = 0; p < num_points; ++p) {
      if (runs[f0][p] >= frames) points.push_back(p);
    }
    const int n = static_cast<int>(points.size());
    Eigen::MatrixXd block(2 * frames, n);  // eq. 5.7
    for (int k = 0; k < n; ++k) {
      block.col(k) = data.m.col(points[k]).segment(2 * f0, 2 * frames);
    }
    Block b;
    b.first_frame = f0;
    b.frames = frames;
    b.mean = Eigen::VectorXd::Zero(2 * frames);
    if (affine) {
      b.mean = block.rowwise().mean();  // eq. 5.17
      block.colwise() -= b.mean;         // eq. 5.10
    }
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(block, Eigen::ComputeThinU);
    const Eigen::VectorXd& sigma = svd.singularValues();
    if (sigma.size() < r || !(sigma(r - 1) > 1e-9 * sigma(0))) continue;  // degenerate block
    b.basis = svd.matrixU().leftCols(r);
    blocks.push_back(std::move(b));
    covered_end = f0 + frames;
  }
  if (blocks.empty()) {
    return fail("no complete sub-block of " + std::to_string(min_frames) + "+ frames with " +
                std::to_string(min_points) + " points");
  }

  // Rows covered by some block, numbered in order.
  std::vector<int> slot(data.Rows(), -1);
  std::vector<int> covered;
  for (const Block& b : blocks) {
    for (int i = 2 * b.first_frame; i < 2 * (b.first_frame + b.frames); ++i) {
      if (slot[i] < 0) {
        slot[i] = 0;
      }
    }
  }
  for (int i = 0; i < data.Rows(); ++i) {
    if (slot[i] == 0) {
      slot[i] = static_cast<int>(covered.size());
      covered.push_back(i);
    }
  }
  const int num_covered = static_cast<int>(covered.size());

  // N = sum_k Pi_k^T (I - U_k U_k^T) Pi_k and the translation right-hand side of eq. 5.18.
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd rhs_t = Eigen::VectorXd::Zero(num_covered);
  for (const Block& b : blocks) {
    const int size = 2 * b.frames;
    const Eigen::MatrixXd complement =
        Eigen::MatrixXd::Identity(size, size) - b.basis * b.basis.transpose();
    const int base = 2 * b.first_frame;
    for (int k = 0; k < size; ++k) {
      for (int i = 0; i < size; ++i) {
        triplets.emplace_back(slot[base + i], slot[base + k], complement(i, k));
      }
    }
    if (affine) {
      const Eigen::VectorXd projected = complement * b.mean;
      for (int i = 0; i < size; ++i) rhs_t(slot[base + i]) += projected(i);
    }
  }

  // Pass 1: gauge on the most independent rows of the first block, fixed to that block's basis.
  std::vector<int> gauge;
  {
    const Block& first = blocks.front();
    for (int row : PickGaugeRows(first.basis, r)) {
      gauge.push_back(slot[2 * first.first_frame + row]);
    }
  }
  Eigen::MatrixXd target(r, r);
  for (int g = 0; g < r; ++g) {
    const Block& first = blocks.front();
    target.row(g) = first.basis.row(covered[gauge[g]] - 2 * first.first_frame);
  }
  Alignment alignment = AlignBases(triplets, rhs_t, num_covered, gauge, target, affine);
  if (!alignment.ok) return fail(alignment.message);
  // Pass 2: the first block spans a small rotation, so its rows pin the gauge poorly; re-fix it
  // on the most independent rows of the whole series.
  gauge = PickGaugeRows(alignment.r, r);
  for (int g = 0; g < r; ++g) target.row(g) = alignment.r.row(gauge[g]);
  alignment = AlignBases(triplets, rhs_t, num_covered, gauge, target, affine);
  if (!alignment.ok) return fail(alignment.message);

  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(data.Rows(), rank);
  std::vector<char> usable(data.Rows(), 0);
  for (int c = 0; c < num_covered; ++c) {
    a.row(covered[c]).head(r) = alignment.r.row(c);
    if (affine) a(covered[c], rank - 1) = alignment.t(c);
    usable[covered[c]] = 1;
  }

  // Frames no block covers: resect from the points the usable rows triangulate, and repeat
  // while that adds rows.
  int resected = 0;
  int unresolved = data.Rows() - num_covered;
  while (unresolved > 0) {
    std::vector<int> counts;
    const Eigen::MatrixXd b = SolveStructureRows(data, a, affine, &usable, &counts);
    std::vector<char> added(data.Rows(), 0);
    for (int i = 0; i < data.Rows(); ++i) {
      if (usable[i]) continue;
      std::vector<int> seen;
      for (int j = 0; j < num_points; ++j) {
        if (data.w(i, j) != 0.0 && counts[j] > r) seen.push_back(j);
      }
      if (static_cast<int>(seen.size()) < rank) continue;
      Eigen::MatrixXd bs(seen.size(), rank);
      Eigen::VectorXd ms(seen.size());
      for (std::size_t k = 0; k < seen.size(); ++k) {
        bs.row(k) = b.row(seen[k]);
        ms(k) = data.m(i, seen[k]);
      }
      a.row(i) = bs.colPivHouseholderQr().solve(ms).transpose();
      added[i] = 1;
    }
    int progress = 0;
    for (int i = 0; i < data.Rows(); ++i) {
      if (added[i]) usable[i] = 1, ++progress;
    }
    if (progress == 0) break;
    resected += progress;
    unresolved -= progress;
  }
  result.a = a;
  result.b = SolveStructureRows(data, a, affine, nullptr, nullptr);
  result.rms = FactorizationRms(data, result.a, result.b);
  result.start_rms = result.rms;
  result.converged = unresolved == 0;
  std::ostringstream message;
  message << "CBC: " << blocks.size() << " blocks over " << num_covered / 2 << " of "
          << num_frames << " frames";
  if (resected) message << ", " << resected << " rows resected";
  if (unresolved) message << ", " << unresolved << " rows left undetermined";
  result.message = message.str();
  return result;
}

FactorizationResult RefineFactorization(const MeasurementMatrix& data,
                                        const Eigen::MatrixXd& a_start,
                                        const FactorizationOptions& options) {
  CheckRank(data, options);
  SEMVIS_CHECK(a_start.rows() == data.Rows() && a_start.cols() == options.rank,
               "start cameras are " << a_start.rows() << " x " << a_start.cols()
                                    << ", expected " << data.Rows() << " x " << options.rank);
  SEMVIS_CHECK(a_start.allFinite(), "start cameras are not finite");
  const SparseColumns sc = Compress(data);
  constexpr int kDyn = Eigen::Dynamic;
  if (options.affine) {
    switch (options.rank) {
      case 3: return RefineImpl<3, true>(data, sc, a_start, options);
      case 4: return RefineImpl<4, true>(data, sc, a_start, options);
      case 5: return RefineImpl<5, true>(data, sc, a_start, options);
      default: return RefineImpl<kDyn, true>(data, sc, a_start, options);
    }
  }
  switch (options.rank) {
    case 2: return RefineImpl<2, false>(data, sc, a_start, options);
    case 3: return RefineImpl<3, false>(data, sc, a_start, options);
    case 4: return RefineImpl<4, false>(data, sc, a_start, options);
    case 5: return RefineImpl<5, false>(data, sc, a_start, options);
    default: return RefineImpl<kDyn, false>(data, sc, a_start, options);
  }
}

FactorizationResult Factorize(const MeasurementMatrix& data, const FactorizationOptions& options) {
  CheckRank(data, options);
  FactorizationResult start;
  if (data.Complete()) {
    start = TomasiKanade(data, options);
  } else if (data.Rows() % 2 == 0) {
    start = CameraBasisConstraints(data, options);
  } else {
    start.message = "CBC skipped: odd row count";
  }
  std::string start_message = start.message;
  if (start.a.size() == 0 || !start.a.allFinite()) {
    start.a = RandomStart(data, options.rank, options.affine, options.seed);
    start.b = SolveStructure(data, start.a, options.affine);
    start.rms = FactorizationRms(data, start.a, start.b);
    start_message += "; random start";
  }
  FactorizationResult best = RefineFactorization(data, start.a, options);
  int total = best.total_iterations;
  std::mt19937_64 rng(options.seed);
  for (int k = 1; k <= options.restarts; ++k) {
    const Eigen::MatrixXd a0 = PerturbedStart(data, start.a, options.affine, k, rng);
    FactorizationResult run = RefineFactorization(data, a0, options);
    total += run.total_iterations;
    if (run.rms < best.rms * (1.0 - 1e-12)) {
      best = std::move(run);
      best.best_start = k;
    }
  }
  best.total_iterations = total;
  best.start_rms = start.rms;
  std::ostringstream message;
  message << start_message << "; " << best.message;
  if (options.restarts > 0) {
    message << "; best of " << options.restarts + 1 << " starts: "
            << (best.best_start == 0 ? std::string("batch start")
                                     : "restart " + std::to_string(best.best_start));
  }
  best.message = message.str();
  return best;
}

}  // namespace semvis
