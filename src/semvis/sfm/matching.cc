#include "semvis/sfm/matching.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "semvis/core/check.h"
#include "semvis/core/log.h"

namespace semvis {

bool MatchOptions::Check() const {
  return window >= 1 && ratio > 0 && ratio <= 1 && ransac_threshold_px > 0 &&
         ransac_confidence > 0 && ransac_confidence < 1 && ransac_max_iterations >= 1 &&
         distance_filter_k >= 0 && distance_filter_min_sigma_px >= 0 && min_matches >= 4;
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

std::vector<char> DistanceFilter(const std::vector<Eigen::Vector2d>& x1,
                                 const std::vector<Eigen::Vector2d>& x2, double k,
                                 double min_sigma_px) {
  SEMVIS_CHECK(x1.size() == x2.size(),
               "DistanceFilter: " << x1.size() << " and " << x2.size() << " points");
  SEMVIS_CHECK(k > 0 && min_sigma_px >= 0, "DistanceFilter: k must be > 0, got " << k);
  const std::size_t n = x1.size();
  std::vector<char> keep(n, 1);
  if (n == 0) return keep;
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
  const double mu = median(du), mv = median(dv);
  std::vector<double> r(n);
  double sum_sq = 0;
  for (std::size_t i = 0; i < n; ++i) {
    r[i] = std::hypot(du[i] - mu, dv[i] - mv);
    sum_sq += r[i] * r[i];
  }
  const double sigma = std::max(std::sqrt(sum_sq / n), min_sigma_px);
  for (std::size_t i = 0; i < n; ++i) keep[i] = r[i] <= k * sigma ? 1 : 0;
  return keep;
}

namespace {

// Ratio + mutual test for one detector's descriptor block; indices local to the block.
void MatchBlock(const cv::Mat& da, const cv::Mat& db, int norm, double ratio, bool mutual,
                int offset_a, int offset_b, std::vector<std::pair<int, int>>& out) {
  if (da.rows < 2 || db.rows < 2) return;
  cv::BFMatcher matcher(norm, false);
  std::vector<std::vector<cv::DMatch>> forward;
  matcher.knnMatch(da, db, forward, 2);
  std::vector<int> backward_best;
  if (mutual) {
    std::vector<cv::DMatch> backward;
    matcher.match(db, da, backward);
    backward_best.assign(db.rows, -1);
    for (const cv::DMatch& m : backward) backward_best[m.queryIdx] = m.trainIdx;
  }
  for (const auto& knn : forward) {
    if (knn.size() < 2) continue;
    if (!(knn[0].distance < ratio * knn[1].distance)) continue;
    if (mutual && backward_best[knn[0].trainIdx] != knn[0].queryIdx) continue;
    out.emplace_back(offset_a + knn[0].queryIdx, offset_b + knn[0].trainIdx);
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
  MatchBlock(sa, sb, cv::NORM_L2, ratio, mutual, 0, 0, out);
  const cv::Mat ka(a.num_akaze, FrameFeatures::kAkazeBytes, CV_8U,
                   const_cast<std::uint8_t*>(a.akaze_descriptors.data()));
  const cv::Mat kb(b.num_akaze, FrameFeatures::kAkazeBytes, CV_8U,
                   const_cast<std::uint8_t*>(b.akaze_descriptors.data()));
  MatchBlock(ka, kb, cv::NORM_HAMMING, ratio, mutual, a.num_sift, b.num_sift, out);
  return out;
}

PairMatches MatchPair(const FrameFeatures& a, const FrameFeatures& b, const MatchOptions& options) {
  SEMVIS_CHECK(options.Check(), "MatchPair: invalid MatchOptions");
  PairMatches pair;
  std::vector<std::pair<int, int>> matches = MatchDescriptors(a, b, options.ratio, options.mutual);
  pair.putative = static_cast<int>(matches.size());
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
    return pair;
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
    return pair;
  }
  pair.matches = std::move(matches);
  return pair;
}

std::vector<PairMatches> MatchSeries(const std::vector<FrameFeatures>& frames,
                                     const MatchOptions& options) {
  SEMVIS_CHECK(options.Check(), "MatchSeries: invalid MatchOptions");
  std::vector<PairMatches> pairs;
  const int n = static_cast<int>(frames.size());
  long total = 0;
  for (int i = 0; i < n; ++i) total += std::min(options.window, n - 1 - i);
  long done = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j <= std::min(n - 1, i + options.window); ++j) {
      MatchOptions pair_options = options;
      pair_options.seed = options.seed + static_cast<std::uint64_t>(i) * 1000003u + j;
      PairMatches pair = MatchPair(frames[i], frames[j], pair_options);
      pair.frame_a = i;
      pair.frame_b = j;
      pairs.push_back(std::move(pair));
      LogProgress("matching", ++done, total);
    }
  }
  EndProgress();
  return pairs;
}

}  // namespace semvis
