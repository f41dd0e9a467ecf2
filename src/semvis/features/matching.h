// Feature matching across a series and robust two-view filtering (thesis sec. 5.1.1, Fig. 5.3).
//
// Pairs: every frame with the next `window` frames. Putative matches: nearest descriptor with
// Lowe's ratio test and a mutual (cross) check, per detector (SIFT by L2, AKAZE by Hamming).
// Guided matching (default): a coarse pass matches only the strongest `guide_features`
// keypoints of each detector exhaustively and fits the two-view model and the displacement
// statistics to them; the full pass then compares a keypoint only with the keypoints of the
// other frame inside a displacement window (`guide_window_factor` times the coarse distance-
// filter bound, about the median displacement): the nearest must lie within
// `guide_band_factor` RANSAC thresholds of the epipolar line, and the ratio test (guide_ratio,
// stricter than `ratio` since the second nearest comes from the window, not the whole frame)
// and the mutual check run over the window, so thousands of descriptors per frame cost a few
// hundred comparisons each instead of all of them. Guided matching is for the affine model
// (parallel projection); the perspective model, a pair whose coarse pass finds no model, and
// frames with at most `guide_min_keypoints` keypoints are matched exhaustively.
// Filtering: RANSAC on the fundamental matrix — the AFFINE fundamental matrix for parallel
// projection (Hartley & Zisserman 2003, sec. 14.2), the general one (cv::findFundamentalMat,
// USAC) for perspective — then the distance filter of sec. 5.1.1: a match whose displacement
// lies more than k standard deviations from the median displacement is rejected.
//
// Affine fundamental matrix: F = [0 0 a; 0 0 b; c d e], x2^T F x1 = a u2 + b v2 + c u1 + d v1 + e,
// normalised to |(a, b, c, d)| = 1, so |x2^T F x1| is the orthogonal (geometric = Sampson)
// distance of the joint point (u2, v2, u1, v1) to the 3-plane of the model, pixels.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "semvis/features/features.h"

namespace semvis {

enum class TwoViewModel { kAffine, kPerspective };

struct MatchOptions {
  int window = 3;      // frame i is matched with frames i+1 .. i+window
  double ratio = 0.8;  // Lowe's ratio test: best < ratio * second best
  bool mutual = true;  // keep (i, j) only if i is also j's best match
  TwoViewModel model = TwoViewModel::kAffine;
  double ransac_threshold_px = 1.5;  // epipolar distance of an inlier
  double ransac_confidence = 0.999;
  int ransac_max_iterations = 5000;
  double distance_filter_k = 2.5;             // 0: no distance filter
  double distance_filter_min_sigma_px = 1.0;  // floor on the standard deviation
  int min_matches = 12;                       // a pair with fewer surviving matches is dropped
  bool guided = true;           // coarse pass + guided full pass (affine model; see above)
  int guide_features = 600;     // strongest keypoints per detector in the coarse pass
  // Pairs whose smaller frame has at most this many keypoints are matched exhaustively: cheap
  // there, and a little more selective than the guided pass. (From 1000 instead, the 512 px
  // pollen series, 2,800 keypoints per frame, match 3.5-5x faster with mixed accuracy: 36
  // frames better everywhere, 100 frames better rotations but a 5% larger surface error.)
  int guide_min_keypoints = 3000;
  double guide_ratio = 0.7;          // ratio test of the full pass (see above)
  double guide_band_factor = 2.0;    // epipolar band of the full pass, in RANSAC thresholds
  double guide_window_factor = 2.5;  // displacement window, in the coarse distance-filter bound
  int threads = 0;              // MatchSeries worker threads; 0: hardware concurrency
  std::uint64_t seed = 1;
  bool Check() const;
};

// Least-squares affine fundamental matrix from >= 4 correspondences (H&Z Algorithm 14.1:
// centre the joint points, (a, b, c, d) = smallest right singular vector, e from the centroid).
// Throws InvalidArgument for fewer than 4 points or sizes that differ.
Eigen::Matrix3d FitAffineFundamental(const std::vector<Eigen::Vector2d>& x1,
                                     const std::vector<Eigen::Vector2d>& x2);

// |x2^T F x1| / |(F02, F12, F20, F21)|: orthogonal distance to an affine F, pixels.
double AffineEpipolarDistance(const Eigen::Matrix3d& f, const Eigen::Vector2d& x1,
                              const Eigen::Vector2d& x2);

struct RobustFitResult {
  bool ok = false;
  Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
  std::vector<char> inliers;  // one per correspondence
  int num_inliers = 0;
  int iterations = 0;
};

// RANSAC over minimal 4-point samples, adaptive iteration count, then a least-squares refit on
// the inliers (and inliers recounted). ok = false with fewer than 4 points or no model.
RobustFitResult RansacAffineFundamental(const std::vector<Eigen::Vector2d>& x1,
                                        const std::vector<Eigen::Vector2d>& x2, double threshold_px,
                                        double confidence, int max_iterations, std::uint64_t seed);

// The perspective fundamental matrix by OpenCV's USAC (Sampson distance threshold).
RobustFitResult RansacFundamental(const std::vector<Eigen::Vector2d>& x1,
                                  const std::vector<Eigen::Vector2d>& x2, double threshold_px,
                                  double confidence, int max_iterations);

// Sec. 5.1.1: keep[i] = |d_i - median(d)| <= k * max(sigma, min_sigma_px), d_i = x2_i - x1_i,
// median per component, sigma = RMS of |d_i - median(d)|.
std::vector<char> DistanceFilter(const std::vector<Eigen::Vector2d>& x1,
                                 const std::vector<Eigen::Vector2d>& x2, double k,
                                 double min_sigma_px);

struct PairMatches {
  int frame_a = 0;
  int frame_b = 0;
  std::vector<std::pair<int, int>> matches;     // keypoint indices (in a, in b), filtered
  Eigen::Matrix3d f = Eigen::Matrix3d::Zero();  // x_b^T F x_a = 0
  int putative = 0;                             // after the ratio and mutual tests
  int after_ransac = 0;
  int after_distance = 0;
  bool ok = false;  // at least min_matches survived
  std::string message;
};

// Putative matches between two frames (ratio + mutual test, per detector); keypoint indices.
std::vector<std::pair<int, int>> MatchDescriptors(const FrameFeatures& a, const FrameFeatures& b,
                                                  double ratio, bool mutual);

// Sampson distance of (x1, x2) to F, pixels; for an affine F it equals AffineEpipolarDistance.
double SampsonDistance(const Eigen::Matrix3d& f, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2);

// Where the full pass looks for x1's partner: within `radius_px` of x1 + displacement, and
// within `band_px` (Sampson) of F.
struct MatchGuide {
  Eigen::Matrix3d f = Eigen::Matrix3d::Zero();
  Eigen::Vector2d displacement = Eigen::Vector2d::Zero();
  double radius_px = 0.0;
  double band_px = 0.0;
};

// Putative matches restricted by a guide (see the file comment; per detector); keypoint indices.
std::vector<std::pair<int, int>> MatchDescriptorsGuided(const FrameFeatures& a,
                                                        const FrameFeatures& b,
                                                        const MatchGuide& guide, double ratio,
                                                        bool mutual);

// Putative matching, robust two-view filtering and the distance filter for one pair.
PairMatches MatchPair(const FrameFeatures& a, const FrameFeatures& b, const MatchOptions& options);

// Every pair (i, j), i < j <= i + window, in order; pairs that are not ok are kept with their
// counts but an empty match list. Pairs run on `threads` workers; each pair's result depends
// only on its frames and seed, so the output does not depend on the thread count or timing.
// Logs one line with the counts and the time. Throws InvalidArgument for invalid options.
std::vector<PairMatches> MatchSeries(const std::vector<FrameFeatures>& frames,
                                     const MatchOptions& options);

}  // namespace semvis
