#include "semvis/features/matching.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <iomanip>
#include <limits>
#include <mutex>
#include <numeric>
#include <random>
#include <sstream>
#include <thread>

#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/hal/hal.hpp>
#include <opencv2/features2d.hpp>

#include "semvis/core/check.h"
#include "semvis/core/log.h"

namespace semvis {

bool MatchOptions::Check() const {
  return window >= 1 && ratio > 0 && ratio <= 1 && ransac_threshold_px > 0 &&
         ransac_confidence > 0 && ransac_confidence < 1 && ransac_max_iterations >= 1 &&
         distance_filter_k >= 0 && distance_filter_min_sigma_px >= 0 && min_matches >= 4 &&
         guide_features >= min_matches && guide_min_keypoints >= 0 && guide_ratio > 0 &&
         guide_ratio <= 1 &&
         guide_band_factor >= 1 && guide_window_factor >= 1 &&
         threads >= 0;
}

Eigen::Matrix3d FitAffineFundamental(const std::vector<Eigen::Vector2d>& x1,
                                     const std::vector<Eigen::Vector2d>& x2) {
  SEMVIS_CHECK(x1.size() == x2.size(),
               "FitAffineFundamental: " << x1.size() << " and " << x2.size() << " points");
  SEMVIS_CHECK(x1.size() >= 4, "FitAffineFundamental: needs >= 4 points, got " << x1.size());
  const int n = static_cast<int>(x1.size());
  Eigen::Vector4d mean = Eigen::Vector4d::Zero();
  for (int i = 0; i < n; ++i) mean += Eigen::Vector4d(x2[i].x(), x2[i].y(), x1[i].x(), x1[i].y());
  mean /= n;
  Eigen::Matrix<double, Eigen::Dynamic, 4> a(n, 4);
  for (int i = 0; i < n; ++i) {
    a.row(i) = Eigen::Vector4d(x2[i].x(), x2[i].y(), x1[i].x(), x1[i].y()) - mean;
  }
  // The 4x4 scatter matrix's smallest eigenvector equals the smallest right singular vector;
  // solving the small symmetric problem keeps RANSAC cheap.
  const Eigen::Matrix4d scatter = a.transpose() * a;
  Eigen::JacobiSVD<Eigen::Matrix4d> svd(scatter, Eigen::ComputeFullV);
  const Eigen::Vector4d normal = svd.matrixV().col(3);
  Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
  f(0, 2) = normal(0);
  f(1, 2) = normal(1);
  f(2, 0) = normal(2);
  f(2, 1) = normal(3);
  f(2, 2) = -normal.dot(mean);
  return f;
}

double AffineEpipolarDistance(const Eigen::Matrix3d& f, const Eigen::Vector2d& x1,
                              const Eigen::Vector2d& x2) {
  const double norm =
      std::sqrt(f(0, 2) * f(0, 2) + f(1, 2) * f(1, 2) + f(2, 0) * f(2, 0) + f(2, 1) * f(2, 1));
  if (!(norm > 0)) return std::numeric_limits<double>::infinity();
  const double r =
      f(0, 2) * x2.x() + f(1, 2) * x2.y() + f(2, 0) * x1.x() + f(2, 1) * x1.y() + f(2, 2);
  return std::abs(r) / norm;
}

namespace {

int CountInliers(const Eigen::Matrix3d& f, const std::vector<Eigen::Vector2d>& x1,
                 const std::vector<Eigen::Vector2d>& x2, double threshold,
                 std::vector<char>* inliers) {
  int count = 0;
  if (inliers) inliers->assign(x1.size(), 0);
  for (std::size_t i = 0; i < x1.size(); ++i) {
    if (AffineEpipolarDistance(f, x1[i], x2[i]) <= threshold) {
      ++count;
      if (inliers) (*inliers)[i] = 1;
    }
  }
  return count;
}

int RequiredIterations(int inliers, int total, int sample, double confidence, int max_iterations) {
  const double w = static_cast<double>(inliers) / total;
  const double p_good = std::pow(w, sample);
  if (p_good >= 1.0) return 1;
  if (p_good <= 0.0) return max_iterations;
  const double k = std::log(1.0 - confidence) / std::log(1.0 - p_good);
  return static_cast<int>(std::min<double>(max_iterations, std::ceil(k)));
}

}  // namespace

RobustFitResult RansacAffineFundamental(const std::vector<Eigen::Vector2d>& x1,
                                        const std::vector<Eigen::Vector2d>& x2, double threshold_px,
                                        double confidence, int max_iterations, std::uint64_t seed) {
  SEMVIS_CHECK(x1.size() == x2.size(),
               "RansacAffineFundamental: " << x1.size() << " and " << x2.size() << " points");
  SEMVIS_CHECK(threshold_px > 0 && confidence > 0 && confidence < 1 && max_iterations >= 1,
               "RansacAffineFundamental: invalid threshold, confidence or iterations");
  RobustFitResult result;
  const int n = static_cast<int>(x1.size());
  if (n < 4) return result;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  int best = -1;
  Eigen::Matrix3d best_f = Eigen::Matrix3d::Zero();
  int needed = max_iterations;
  std::vector<Eigen::Vector2d> s1(4), s2(4);
  int it = 0;
  for (; it < needed; ++it) {
    int idx[4];
    for (int k = 0; k < 4; ++k) {
      bool fresh;
      do {
        idx[k] = pick(rng);
        fresh = true;
        for (int j = 0; j < k; ++j) fresh = fresh && idx[j] != idx[k];
      } while (!fresh);
      s1[k] = x1[idx[k]];
      s2[k] = x2[idx[k]];
    }
    const Eigen::Matrix3d f = FitAffineFundamental(s1, s2);
    const int count = CountInliers(f, x1, x2, threshold_px, nullptr);
    if (count > best) {
      best = count;
      best_f = f;
      needed = std::max(it + 1, RequiredIterations(count, n, 4, confidence, max_iterations));
    }
  }
  result.iterations = it;
  if (best < 4) return result;
  // Refit on the inliers until the set stops growing (two or three rounds in practice).
  Eigen::Matrix3d f = best_f;
  std::vector<char> inliers;
  int count = CountInliers(f, x1, x2, threshold_px, &inliers);
  for (int round = 0; round < 5 && count >= 4; ++round) {
    std::vector<Eigen::Vector2d> in1, in2;
    for (int i = 0; i < n; ++i) {
      if (inliers[i]) {
        in1.push_back(x1[i]);
        in2.push_back(x2[i]);
      }
    }
    const Eigen::Matrix3d refit = FitAffineFundamental(in1, in2);
    std::vector<char> refit_inliers;
    const int refit_count = CountInliers(refit, x1, x2, threshold_px, &refit_inliers);
    if (refit_count < count) break;
    const bool same = refit_inliers == inliers;
    f = refit;
    inliers = std::move(refit_inliers);
    count = refit_count;
    if (same) break;
  }
  result.ok = count >= 4;
  result.f = f;
  result.inliers = std::move(inliers);
  result.num_inliers = count;
  return result;
}

RobustFitResult RansacFundamental(const std::vector<Eigen::Vector2d>& x1,
                                  const std::vector<Eigen::Vector2d>& x2, double threshold_px,
                                  double confidence, int max_iterations) {
  SEMVIS_CHECK(x1.size() == x2.size(),
               "RansacFundamental: " << x1.size() << " and " << x2.size() << " points");
  RobustFitResult result;
  const int n = static_cast<int>(x1.size());
  if (n < 8) return result;
  std::vector<cv::Point2f> p1(n), p2(n);
  for (int i = 0; i < n; ++i) {
    p1[i] = cv::Point2f(static_cast<float>(x1[i].x()), static_cast<float>(x1[i].y()));
    p2[i] = cv::Point2f(static_cast<float>(x2[i].x()), static_cast<float>(x2[i].y()));
  }
  cv::Mat mask;
  const cv::Mat f = cv::findFundamentalMat(p1, p2, cv::USAC_DEFAULT, threshold_px, confidence,
                                           max_iterations, mask);
  if (f.rows != 3 || f.cols != 3 || mask.empty()) return result;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) result.f(r, c) = f.at<double>(r, c);
  }
  result.inliers.assign(n, 0);
  for (int i = 0; i < n; ++i) {
    result.inliers[i] = mask.at<std::uint8_t>(i) ? 1 : 0;
    result.num_inliers += result.inliers[i];
  }
  result.ok = result.num_inliers >= 8;
  return result;
}

namespace {

// Displacements d_i = x2_i - x1_i: their median (per component), each one's distance from it,
// and sigma = RMS of those distances (sec. 5.1.1). n > 0.
struct DisplacementStats {
  Eigen::Vector2d median = Eigen::Vector2d::Zero();
  std::vector<double> residual;
  double sigma = 0.0;
};

DisplacementStats Displacements(const std::vector<Eigen::Vector2d>& x1,
                                const std::vector<Eigen::Vector2d>& x2) {
  const std::size_t n = x1.size();
  std::vector<double> du(n), dv(n);
  for (std::size_t i = 0; i < n; ++i) {
    du[i] = x2[i].x() - x1[i].x();
    dv[i] = x2[i].y() - x1[i].y();
  }
  const auto median = [](std::vector<double> v) {
    const std::size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    double m = v[mid];
    if (v.size() % 2 == 0) {
      m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid)));
    }
    return m;
  };
  DisplacementStats stats;
  stats.median = Eigen::Vector2d(median(du), median(dv));
  stats.residual.resize(n);
  double sum_sq = 0;
  for (std::size_t i = 0; i < n; ++i) {
    stats.residual[i] = std::hypot(du[i] - stats.median.x(), dv[i] - stats.median.y());
    sum_sq += stats.residual[i] * stats.residual[i];
  }
  stats.sigma = std::sqrt(sum_sq / static_cast<double>(n));
  return stats;
}

}  // namespace

std::vector<char> DistanceFilter(const std::vector<Eigen::Vector2d>& x1,
                                 const std::vector<Eigen::Vector2d>& x2, double k,
                                 double min_sigma_px) {
  SEMVIS_CHECK(x1.size() == x2.size(),
               "DistanceFilter: " << x1.size() << " and " << x2.size() << " points");
  SEMVIS_CHECK(k > 0 && min_sigma_px >= 0, "DistanceFilter: k must be > 0, got " << k);
  const std::size_t n = x1.size();
  std::vector<char> keep(n, 1);
  if (n == 0) return keep;
  const DisplacementStats stats = Displacements(x1, x2);
  const double sigma = std::max(stats.sigma, min_sigma_px);
  for (std::size_t i = 0; i < n; ++i) keep[i] = stats.residual[i] <= k * sigma ? 1 : 0;
  return keep;
}

double SampsonDistance(const Eigen::Matrix3d& f, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2) {
  const Eigen::Vector3d p1(x1.x(), x1.y(), 1.0);
  const Eigen::Vector3d p2(x2.x(), x2.y(), 1.0);
  const Eigen::Vector3d line2 = f * p1;
  const Eigen::Vector3d line1 = f.transpose() * p2;
  const double norm2 = line2.head<2>().squaredNorm() + line1.head<2>().squaredNorm();
  if (!(norm2 > 0)) return std::numeric_limits<double>::infinity();
  return std::abs(p2.dot(line2)) / std::sqrt(norm2);
}

namespace {

// The two nearest rows of b for every row of a (squared L2 or Hamming distance, ties to the
// lower index as in cv::BFMatcher) and the nearest row of a for every row of b.
struct Nearest {
  std::vector<int> best;        // per row of a
  std::vector<double> d1, d2;   // per row of a: nearest and second nearest distance
  std::vector<int> back_best;   // per row of b
  std::vector<double> back_d;   // per row of b
};

// dist_block(r0, r1, d) fills d ((r1 - r0) x db rows, row-major) with the distances of rows
// [r0, r1) of a to every row of b; blocks of rows keep the matrix a few MB whatever the counts.
template <class DistanceBlock>
Nearest NearestNeighbours(int rows_a, int rows_b, DistanceBlock&& dist_block) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr int kBlockRows = 256;
  Nearest nn;
  nn.best.assign(rows_a, -1);
  nn.d1.assign(rows_a, kInf);
  nn.d2.assign(rows_a, kInf);
  nn.back_best.assign(rows_b, -1);
  nn.back_d.assign(rows_b, kInf);
  std::vector<double> d;
  for (int r0 = 0; r0 < rows_a; r0 += kBlockRows) {
    const int r1 = std::min(rows_a, r0 + kBlockRows);
    d.resize(static_cast<std::size_t>(r1 - r0) * rows_b);
    dist_block(r0, r1, d);
    for (int i = r0; i < r1; ++i) {
      const double* row = d.data() + static_cast<std::ptrdiff_t>(i - r0) * rows_b;
      double d1 = kInf, d2 = kInf;
      int best = -1;
      for (int j = 0; j < rows_b; ++j) {
        const double v = row[j];
        if (v < d1) {
          d2 = d1;
          d1 = v;
          best = j;
        } else if (v < d2) {
          d2 = v;
        }
        if (v < nn.back_d[j]) {
          nn.back_d[j] = v;
          nn.back_best[j] = i;
        }
      }
      nn.best[i] = best;
      nn.d1[i] = d1;
      nn.d2[i] = d2;
    }
  }
  return nn;
}

// Ratio + mutual test for one detector's descriptor block (CV_32F rows: L2; CV_8U: Hamming);
// indices local to the block. The SIFT distances come from one matrix product,
// |a|^2 + |b|^2 - 2 a.b, in blocks (Eigen's GEMM: several times cv::BFMatcher's pairwise loop,
// which also runs twice for the mutual check); OpenCV's SIFT descriptors hold whole numbers
// below 256, so the float sums are exact and the matches are BFMatcher's
// (matching_test.cc).
void MatchBlock(const cv::Mat& da, const cv::Mat& db, double ratio, bool mutual, int offset_a,
                int offset_b, std::vector<std::pair<int, int>>& out) {
  if (da.rows < 2 || db.rows < 2) return;
  Nearest nn;
  if (da.type() == CV_32F) {
    using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const Eigen::Map<const RowMajor> a(da.ptr<float>(), da.rows, da.cols);
    const Eigen::Map<const RowMajor> b(db.ptr<float>(), db.rows, db.cols);
    const Eigen::VectorXf norm_a = a.rowwise().squaredNorm(), norm_b = b.rowwise().squaredNorm();
    RowMajor dots;
    nn = NearestNeighbours(da.rows, db.rows, [&](int r0, int r1, std::vector<double>& d) {
      dots.noalias() = a.middleRows(r0, r1 - r0) * b.transpose();
      for (int i = r0; i < r1; ++i) {
        for (int j = 0; j < db.rows; ++j) {
          d[static_cast<std::size_t>(i - r0) * db.rows + j] = std::max(
              0.0, static_cast<double>(norm_a(i)) + norm_b(j) - 2.0 * dots(i - r0, j));
        }
      }
    });
    ratio *= ratio;  // squared distances
  } else {
    nn = NearestNeighbours(da.rows, db.rows, [&](int r0, int r1, std::vector<double>& d) {
      for (int i = r0; i < r1; ++i) {
        for (int j = 0; j < db.rows; ++j) {
          d[static_cast<std::size_t>(i - r0) * db.rows + j] =
              cv::hal::normHamming(da.ptr<std::uint8_t>(i), db.ptr<std::uint8_t>(j), da.cols);
        }
      }
    });
  }
  for (int i = 0; i < da.rows; ++i) {
    if (!(nn.d1[i] < ratio * nn.d2[i])) continue;
    if (mutual && nn.back_best[nn.best[i]] != i) continue;
    out.emplace_back(offset_a + i, offset_b + nn.best[i]);
  }
}

}  // namespace

std::vector<std::pair<int, int>> MatchDescriptors(const FrameFeatures& a, const FrameFeatures& b,
                                                  double ratio, bool mutual) {
  SEMVIS_CHECK(ratio > 0 && ratio <= 1, "MatchDescriptors: ratio must be in (0, 1], got " << ratio);
  std::vector<std::pair<int, int>> out;
  const cv::Mat sa(a.num_sift, FrameFeatures::kSiftDims, CV_32F,
                   const_cast<float*>(a.sift_descriptors.data()));
  const cv::Mat sb(b.num_sift, FrameFeatures::kSiftDims, CV_32F,
                   const_cast<float*>(b.sift_descriptors.data()));
  MatchBlock(sa, sb, ratio, mutual, 0, 0, out);
  const cv::Mat ka(a.num_akaze, FrameFeatures::kAkazeBytes, CV_8U,
                   const_cast<std::uint8_t*>(a.akaze_descriptors.data()));
  const cv::Mat kb(b.num_akaze, FrameFeatures::kAkazeBytes, CV_8U,
                   const_cast<std::uint8_t*>(b.akaze_descriptors.data()));
  MatchBlock(ka, kb, ratio, mutual, a.num_sift, b.num_sift, out);
  return out;
}

namespace {

// Keypoints [begin, end) of one detector bucketed into square cells, for disc queries.
class KeypointGrid {
 public:
  KeypointGrid(const FrameFeatures& frame, int begin, int end, double cell_px)
      : frame_(frame), cell_(std::max(cell_px, 1.0)) {
    cols_ = std::max(1, static_cast<int>(std::ceil(frame.width / cell_)));
    rows_ = std::max(1, static_cast<int>(std::ceil(frame.height / cell_)));
    start_.assign(static_cast<std::size_t>(cols_) * rows_ + 1, 0);
    std::vector<int> cell_of(end - begin);
    for (int k = begin; k < end; ++k) {
      cell_of[k - begin] = CellOf(frame.keypoints[k].xy);
      ++start_[cell_of[k - begin] + 1];
    }
    std::partial_sum(start_.begin(), start_.end(), start_.begin());
    index_.resize(end - begin);
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (int k = begin; k < end; ++k) index_[fill[cell_of[k - begin]]++] = k;
  }

  // Calls fn(k) for every keypoint k within `radius` of `centre`, in a fixed order.
  template <class Fn>
  void ForEachWithin(const Eigen::Vector2d& centre, double radius, Fn&& fn) const {
    const int c0 = Clamp((centre.x() - radius) / cell_, cols_);
    const int c1 = Clamp((centre.x() + radius) / cell_, cols_);
    const int r0 = Clamp((centre.y() - radius) / cell_, rows_);
    const int r1 = Clamp((centre.y() + radius) / cell_, rows_);
    const double radius2 = radius * radius;
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const int cell = r * cols_ + c;
        for (int i = start_[cell]; i < start_[cell + 1]; ++i) {
          const int k = index_[i];
          if ((frame_.keypoints[k].xy - centre).squaredNorm() <= radius2) fn(k);
        }
      }
    }
  }

 private:
  static int Clamp(double v, int n) {
    return std::clamp(static_cast<int>(std::floor(v)), 0, n - 1);
  }
  int CellOf(const Eigen::Vector2d& xy) const {
    return Clamp(xy.y() / cell_, rows_) * cols_ + Clamp(xy.x() / cell_, cols_);
  }

  const FrameFeatures& frame_;
  double cell_;
  int cols_ = 1;
  int rows_ = 1;
  std::vector<int> start_;
  std::vector<int> index_;
};

// Ratio + mutual test over the guided candidates of one detector block; dist(ka, kb) takes
// keypoint indices. Every keypoint of b inside the displacement window is compared; the
// nearest descriptor must lie in the epipolar band, and the ratio test takes the second
// nearest from the whole window, so a repeated structure nearby still makes a match ambiguous.
// The mutual check runs over the in-band pairs.
template <class Distance>
void MatchBlockGuided(const FrameFeatures& a, const FrameFeatures& b, int begin_a, int end_a,
                      int begin_b, int end_b, const MatchGuide& guide, double ratio, bool mutual,
                      Distance&& dist, std::vector<std::pair<int, int>>& out) {
  if (end_a <= begin_a || end_b <= begin_b) return;
  const KeypointGrid grid(b, begin_b, end_b, std::max(8.0, guide.radius_px / 2));
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> back_distance(end_b - begin_b, kInf);
  std::vector<int> back_best(end_b - begin_b, -1);
  for (int ka = begin_a; ka < end_a; ++ka) {
    const Eigen::Vector2d& xa = a.keypoints[ka].xy;
    double d1 = kInf, d2 = kInf;
    int best = -1;  // -1 also when the nearest lies off the band
    grid.ForEachWithin(xa + guide.displacement, guide.radius_px, [&](int kb) {
      const bool in_band = SampsonDistance(guide.f, xa, b.keypoints[kb].xy) <= guide.band_px;
      const double d = dist(ka, kb);
      if (d < d1) {
        d2 = d1;
        d1 = d;
        best = in_band ? kb : -1;
      } else if (d < d2) {
        d2 = d;
      }
      if (in_band && d < back_distance[kb - begin_b]) {
        back_distance[kb - begin_b] = d;
        back_best[kb - begin_b] = ka;
      }
    });
    if (best >= 0 && d1 < ratio * d2) out.emplace_back(ka, best);
  }
  if (!mutual) return;
  std::erase_if(out, [&](const std::pair<int, int>& m) {
    return m.first >= begin_a && m.first < end_a && back_best[m.second - begin_b] != m.first;
  });
}

// Indices (ascending) of the `count` keypoints of [begin, end) with the highest response.
std::vector<int> Strongest(const FrameFeatures& frame, int begin, int end, int count) {
  std::vector<int> order(end - begin);
  std::iota(order.begin(), order.end(), begin);
  if (static_cast<int>(order.size()) > count) {
    std::nth_element(order.begin(), order.begin() + count, order.end(), [&](int i, int j) {
      const float ri = frame.keypoints[i].response, rj = frame.keypoints[j].response;
      return ri != rj ? ri > rj : i < j;
    });
    order.resize(count);
    std::sort(order.begin(), order.end());
  }
  return order;
}

template <class T>
cv::Mat SelectRows(const std::vector<T>& descriptors, int width, int offset,
                   const std::vector<int>& rows, int type) {
  cv::Mat out(static_cast<int>(rows.size()), width, type);
  for (int r = 0; r < out.rows; ++r) {
    const T* src = descriptors.data() + static_cast<std::ptrdiff_t>(rows[r] - offset) * width;
    std::copy(src, src + width, out.ptr<T>(r));
  }
  return out;
}

// Exhaustive ratio + mutual matching among the strongest `count` keypoints per detector.
std::vector<std::pair<int, int>> MatchStrongest(const FrameFeatures& a, const FrameFeatures& b,
                                                int count, double ratio, bool mutual) {
  std::vector<std::pair<int, int>> out;
  const auto match = [&](int begin_a, int end_a, int begin_b, int end_b, bool sift) {
    const std::vector<int> ia = Strongest(a, begin_a, end_a, count);
    const std::vector<int> ib = Strongest(b, begin_b, end_b, count);
    const cv::Mat da =
        sift ? SelectRows(a.sift_descriptors, FrameFeatures::kSiftDims, begin_a, ia, CV_32F)
             : SelectRows(a.akaze_descriptors, FrameFeatures::kAkazeBytes, begin_a, ia, CV_8U);
    const cv::Mat db =
        sift ? SelectRows(b.sift_descriptors, FrameFeatures::kSiftDims, begin_b, ib, CV_32F)
             : SelectRows(b.akaze_descriptors, FrameFeatures::kAkazeBytes, begin_b, ib, CV_8U);
    std::vector<std::pair<int, int>> local;
    MatchBlock(da, db, ratio, mutual, 0, 0, local);
    for (const auto& [i, j] : local) out.emplace_back(ia[i], ib[j]);
  };
  match(0, a.num_sift, 0, b.num_sift, true);
  match(a.num_sift, a.size(), b.num_sift, b.size(), false);
  return out;
}

// RANSAC on the two-view model, then the distance filter; fills the pair's counts, F and
// ok, and returns the surviving matches (empty when the pair is not ok). With `guide`, also the
// guide the survivors imply for a full pass.
std::vector<std::pair<int, int>> FilterMatches(const FrameFeatures& a, const FrameFeatures& b,
                                               std::vector<std::pair<int, int>> matches,
                                               const MatchOptions& options, PairMatches& pair,
                                               MatchGuide* guide) {
  pair.putative = static_cast<int>(matches.size());
  pair.after_ransac = pair.after_distance = 0;
  pair.ok = false;
  const auto points = [&](std::vector<Eigen::Vector2d>& x1, std::vector<Eigen::Vector2d>& x2) {
    x1.clear();
    x2.clear();
    for (const auto& [i, j] : matches) {
      x1.push_back(a.keypoints[i].xy);
      x2.push_back(b.keypoints[j].xy);
    }
  };
  const auto keep_where = [&](const std::vector<char>& keep) {
    std::vector<std::pair<int, int>> kept;
    for (std::size_t k = 0; k < matches.size(); ++k) {
      if (keep[k]) kept.push_back(matches[k]);
    }
    matches = std::move(kept);
  };
  std::vector<Eigen::Vector2d> x1, x2;
  points(x1, x2);
  const RobustFitResult fit =
      options.model == TwoViewModel::kAffine
          ? RansacAffineFundamental(x1, x2, options.ransac_threshold_px, options.ransac_confidence,
                                    options.ransac_max_iterations, options.seed)
          : RansacFundamental(x1, x2, options.ransac_threshold_px, options.ransac_confidence,
                              options.ransac_max_iterations);
  if (!fit.ok) {
    pair.message = "no two-view model from " + std::to_string(pair.putative) + " putative matches";
    return {};
  }
  pair.f = fit.f;
  keep_where(fit.inliers);
  pair.after_ransac = static_cast<int>(matches.size());
  if (options.distance_filter_k > 0) {
    points(x1, x2);
    keep_where(
        DistanceFilter(x1, x2, options.distance_filter_k, options.distance_filter_min_sigma_px));
  }
  pair.after_distance = static_cast<int>(matches.size());
  pair.ok = pair.after_distance >= options.min_matches;
  if (!pair.ok) {
    pair.message = std::to_string(pair.after_distance) + " matches survive filtering, fewer than " +
                   std::to_string(options.min_matches);
    return {};
  }
  if (guide) {
    points(x1, x2);
    const DisplacementStats stats = Displacements(x1, x2);
    double window = *std::max_element(stats.residual.begin(), stats.residual.end());
    if (options.distance_filter_k > 0) {
      window = std::max(window, options.distance_filter_k *
                                    std::max(stats.sigma, options.distance_filter_min_sigma_px));
    }
    guide->f = fit.f;
    guide->displacement = stats.median;
    guide->band_px = options.guide_band_factor * options.ransac_threshold_px;
    guide->radius_px = options.guide_window_factor * window + guide->band_px;
  }
  return matches;
}

}  // namespace

std::vector<std::pair<int, int>> MatchDescriptorsGuided(const FrameFeatures& a,
                                                        const FrameFeatures& b,
                                                        const MatchGuide& guide, double ratio,
                                                        bool mutual) {
  SEMVIS_CHECK(ratio > 0 && ratio <= 1,
               "MatchDescriptorsGuided: ratio must be in (0, 1], got " << ratio);
  SEMVIS_CHECK(guide.radius_px > 0 && guide.band_px > 0,
               "MatchDescriptorsGuided: radius and band must be > 0, got " << guide.radius_px
                                                                           << ", " << guide.band_px);
  std::vector<std::pair<int, int>> out;
  constexpr int kSift = FrameFeatures::kSiftDims;
  constexpr int kAkaze = FrameFeatures::kAkazeBytes;
  MatchBlockGuided(a, b, 0, a.num_sift, 0, b.num_sift, guide, ratio, mutual,
                   [&](int ka, int kb) {
                     return std::sqrt(static_cast<double>(cv::hal::normL2Sqr_(
                         a.sift_descriptors.data() + static_cast<std::ptrdiff_t>(ka) * kSift,
                         b.sift_descriptors.data() + static_cast<std::ptrdiff_t>(kb) * kSift,
                         kSift)));
                   },
                   out);
  MatchBlockGuided(a, b, a.num_sift, a.size(), b.num_sift, b.size(), guide, ratio, mutual,
                   [&](int ka, int kb) {
                     return static_cast<double>(cv::hal::normHamming(
                         a.akaze_descriptors.data() +
                             static_cast<std::ptrdiff_t>(ka - a.num_sift) * kAkaze,
                         b.akaze_descriptors.data() +
                             static_cast<std::ptrdiff_t>(kb - b.num_sift) * kAkaze,
                         kAkaze));
                   },
                   out);
  return out;
}

PairMatches MatchPair(const FrameFeatures& a, const FrameFeatures& b, const MatchOptions& options) {
  SEMVIS_CHECK(options.Check(), "MatchPair: invalid MatchOptions");
  PairMatches pair;
  if (options.guided && options.model == TwoViewModel::kAffine &&
      std::min(a.size(), b.size()) > options.guide_min_keypoints) {
    MatchGuide guide;
    const std::vector<std::pair<int, int>> coarse =
        FilterMatches(a, b, MatchStrongest(a, b, options.guide_features, options.ratio,
                                           options.mutual),
                      options, pair, &guide);
    if (pair.ok) {
      pair.matches = FilterMatches(
          a, b, MatchDescriptorsGuided(a, b, guide, options.guide_ratio, options.mutual), options,
          pair, nullptr);
      return pair;
    }
    pair = PairMatches();
  }
  pair.matches = FilterMatches(a, b, MatchDescriptors(a, b, options.ratio, options.mutual),
                               options, pair, nullptr);
  return pair;
}

std::vector<PairMatches> MatchSeries(const std::vector<FrameFeatures>& frames,
                                     const MatchOptions& options) {
  SEMVIS_CHECK(options.Check(), "MatchSeries: invalid MatchOptions");
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(frames.size());
  std::vector<std::pair<int, int>> jobs;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j <= std::min(n - 1, i + options.window); ++j) jobs.emplace_back(i, j);
  }
  std::vector<PairMatches> pairs(jobs.size());
  std::atomic<std::size_t> next{0};
  std::atomic<long> done{0};
  std::vector<std::exception_ptr> errors;
  std::mutex error_mutex;
  const auto work = [&] {
    for (std::size_t k = next++; k < jobs.size(); k = next++) {
      try {
        const auto [i, j] = jobs[k];
        MatchOptions pair_options = options;
        pair_options.seed = options.seed + static_cast<std::uint64_t>(i) * 1000003u + j;
        pairs[k] = MatchPair(frames[i], frames[j], pair_options);
        pairs[k].frame_a = i;
        pairs[k].frame_b = j;
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_mutex);
        errors.push_back(std::current_exception());
      }
      LogProgress("matching", ++done, static_cast<long>(jobs.size()));
    }
  };
  const int threads = std::max(
      1, std::min<int>(static_cast<int>(jobs.size()),
                       options.threads > 0
                           ? options.threads
                           : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()))));
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
  EndProgress();
  if (!errors.empty()) std::rethrow_exception(errors.front());
  long matches = 0, usable = 0;
  for (const PairMatches& pair : pairs) {
    matches += static_cast<long>(pair.matches.size());
    usable += pair.ok;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::ostringstream line;
  line << "matching: " << pairs.size() << " pairs (" << usable << " usable), " << matches
       << " matches, " << (options.guided ? "guided" : "exhaustive") << ", " << threads
       << " thread(s) in " << std::fixed << std::setprecision(2) << seconds << " s";
  LogInfo(line.str());
  return pairs;
}

}  // namespace semvis
