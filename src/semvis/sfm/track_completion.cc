#include "semvis/sfm/track_completion.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <numbers>

#include "semvis/core/check.h"

namespace semvis {

bool TrackCompletionOptions::Check() const {
  return rounds >= 0 && radius_px > 0 && std::isfinite(radius_px) && search_factor >= 1 &&
         std::isfinite(search_factor) && max_view_angle_deg > 0 && max_view_angle_deg < 90 &&
         ratio > 0 && ratio <= 1 && distance_factor > 0 && std::isfinite(distance_factor);
}

namespace {

// Keypoints of one frame bucketed on a square grid (cell = the search radius), so the
// neighbourhood of a projection costs a 3 x 3 block of cells.
class KeypointGrid {
 public:
  KeypointGrid(const FrameFeatures& frame, double cell) : cell_(cell) {
    cols_ = std::max(1, static_cast<int>(std::ceil(frame.width / cell)) + 1);
    rows_ = std::max(1, static_cast<int>(std::ceil(frame.height / cell)) + 1);
    start_.assign(static_cast<std::size_t>(cols_) * rows_ + 1, 0);
    for (const Keypoint& k : frame.keypoints) ++start_[Cell(k.xy) + 1];
    for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    index_.resize(frame.keypoints.size());
    std::vector<int> fill(start_.begin(), start_.end() - 1);
    for (int i = 0; i < frame.size(); ++i) index_[fill[Cell(frame.keypoints[i].xy)]++] = i;
  }

  // Calls visit(i) for the keypoints of the cells within one cell of p.
  template <typename Visit>
  void Near(const Eigen::Vector2d& p, Visit visit) const {
    const int cx = ClampX(p.x()), cy = ClampY(p.y());
    for (int y = std::max(0, cy - 1); y <= std::min(rows_ - 1, cy + 1); ++y) {
      for (int x = std::max(0, cx - 1); x <= std::min(cols_ - 1, cx + 1); ++x) {
        const int c = y * cols_ + x;
        for (int k = start_[c]; k < start_[c + 1]; ++k) visit(index_[k]);
      }
    }
  }

 private:
  int ClampX(double x) const { return std::clamp(static_cast<int>(std::floor(x / cell_)), 0, cols_ - 1); }
  int ClampY(double y) const { return std::clamp(static_cast<int>(std::floor(y / cell_)), 0, rows_ - 1); }
  int Cell(const Eigen::Vector2d& p) const { return ClampY(p.y()) * cols_ + ClampX(p.x()); }

  double cell_;
  int cols_ = 1, rows_ = 1;
  std::vector<int> start_;  // CSR: keypoints of cell c are index_[start_[c] .. start_[c+1])
  std::vector<int> index_;
};

// Descriptor distance of keypoint a of frame fa and keypoint b of frame fb (same detector):
// squared L2 for SIFT, Hamming for AKAZE. Only compared within one detector and one point.
double DescriptorDistance(const FrameFeatures& fa, int a, const FrameFeatures& fb, int b) {
  if (fa.keypoints[a].type == FeatureType::kSift) {
    const float* x = fa.sift_descriptors.data() + static_cast<std::size_t>(a) * FrameFeatures::kSiftDims;
    const float* y = fb.sift_descriptors.data() + static_cast<std::size_t>(b) * FrameFeatures::kSiftDims;
    float sum = 0;
    for (int d = 0; d < FrameFeatures::kSiftDims; ++d) sum += (x[d] - y[d]) * (x[d] - y[d]);
    return sum;
  }
  const std::uint8_t* x = fa.akaze_descriptors.data() +
                          static_cast<std::size_t>(a - fa.num_sift) * FrameFeatures::kAkazeBytes;
  const std::uint8_t* y = fb.akaze_descriptors.data() +
                          static_cast<std::size_t>(b - fb.num_sift) * FrameFeatures::kAkazeBytes;
  int bits = 0;
  for (int d = 0; d < FrameFeatures::kAkazeBytes; ++d) bits += std::popcount(static_cast<unsigned>(x[d] ^ y[d]));
  return bits;
}

struct Proposal {
  int point = 0;
  int frame = 0;
  int keypoint = 0;
  double ratio = 1;  // best / second-best distance (smaller: more distinctive)
};

// The proposals of point k: one per frame that does not observe it, at most.
void ProposeForPoint(int k, const Reconstruction& rec, const Track& track,
                     const std::vector<FrameFeatures>& features,
                     const std::vector<KeypointGrid>& grids, const Eigen::MatrixXd& cos_between,
                     const TrackCompletionOptions& options, std::vector<int>& observed_in,
                     std::vector<Proposal>& out) {
  const int frames = static_cast<int>(rec.frames.size());
  for (const Observation& o : track.observations) observed_in[o.frame] = o.keypoint;
  const double min_cos = std::cos(options.max_view_angle_deg * std::numbers::pi / 180.0);
  const double search = options.radius_px * options.search_factor;
  const Eigen::Vector3d& x = rec.points[k].position;
  // The largest descriptor change along the track itself: a lone candidate (no second one to
  // run the ratio test against) must not differ from the reference by much more.
  double own = 0;
  for (std::size_t i = 1; i < track.observations.size(); ++i) {
    const Observation& a = track.observations[i - 1];
    const Observation& b = track.observations[i];
    own = std::max(own, DescriptorDistance(features[a.frame], a.keypoint, features[b.frame], b.keypoint));
  }
  for (int f = 0; f < frames; ++f) {
    if (observed_in[f] >= 0) continue;
    int nearest = -1;
    for (const Observation& o : track.observations) {
      if (nearest < 0 || cos_between(f, o.frame) > cos_between(f, nearest)) nearest = o.frame;
    }
    if (nearest < 0 || cos_between(f, nearest) < min_cos) continue;
    const ReconstructedFrame& frame = rec.frames[f];
    const Eigen::Vector2d p = frame.Project(x);
    const FrameFeatures& target = features[f];
    if (!(p.x() >= 0 && p.y() >= 0 && p.x() < target.width && p.y() < target.height)) continue;
    const int reference = observed_in[nearest];
    const FeatureType type = features[nearest].keypoints[reference].type;
    double best = std::numeric_limits<double>::infinity(), second = best;
    int best_index = -1;
    grids[f].Near(p, [&](int i) {
      const Keypoint& kp = target.keypoints[i];
      if (kp.type != type || (kp.xy - p).squaredNorm() > search * search) return;
      const double d = DescriptorDistance(features[nearest], reference, target, i);
      if (d < best) {
        second = best;
        best = d;
        best_index = i;
      } else if (d < second) {
        second = d;
      }
    });
    if (best_index < 0 || (target.keypoints[best_index].xy - p).norm() > options.radius_px) continue;
    // SIFT distances are squared here, so the factor is squared for them.
    const double factor = type == FeatureType::kSift
                              ? options.distance_factor * options.distance_factor
                              : options.distance_factor;
    if (best > factor * own) continue;
    // SIFT distances are squared: compare the ratio of the distances themselves.
    const double ratio = std::isfinite(second) && second > 0
                             ? (type == FeatureType::kSift ? std::sqrt(best / second) : best / second)
                             : options.ratio;
    if (std::isfinite(second) && ratio >= options.ratio) continue;
    out.push_back({k, f, best_index, ratio});
  }
  for (const Observation& o : track.observations) observed_in[o.frame] = -1;
}

// True when tracks a and b (sorted by frame) never see one frame with different keypoints.
bool Compatible(const Track& a, const Track& b) {
  std::size_t i = 0, j = 0;
  while (i < a.observations.size() && j < b.observations.size()) {
    const Observation& x = a.observations[i];
    const Observation& y = b.observations[j];
    if (x.frame == y.frame) {
      if (x.keypoint != y.keypoint) return false;
      ++i;
      ++j;
    } else if (x.frame < y.frame) {
      ++i;
    } else {
      ++j;
    }
  }
  return true;
}

// a := a united with b (both sorted by frame, compatible).
void MergeInto(Track& a, const Track& b) {
  std::vector<Observation> merged;
  merged.reserve(a.observations.size() + b.observations.size());
  std::merge(a.observations.begin(), a.observations.end(), b.observations.begin(),
             b.observations.end(), std::back_inserter(merged),
             [](const Observation& x, const Observation& y) { return x.frame < y.frame; });
  merged.erase(std::unique(merged.begin(), merged.end(),
                           [](const Observation& x, const Observation& y) {
                             return x.frame == y.frame;
                           }),
               merged.end());
  a.observations = std::move(merged);
}

}  // namespace

TrackCompletionResult CompleteTracks(const Reconstruction& rec, const std::vector<Track>& tracks,
                                     const std::vector<FrameFeatures>& features,
                                     const TrackCompletionOptions& options) {
  SEMVIS_CHECK(options.Check(), "CompleteTracks: invalid TrackCompletionOptions");
  const int frames = static_cast<int>(rec.frames.size());
  const int points = static_cast<int>(rec.points.size());
  SEMVIS_CHECK(static_cast<int>(features.size()) == frames,
               "CompleteTracks: " << features.size() << " feature sets for " << frames << " frames");
  SEMVIS_CHECK(static_cast<int>(tracks.size()) == points,
               "CompleteTracks: " << tracks.size() << " tracks for " << points << " points");
  // owner[f][i]: the point that uses keypoint i of frame f, or -1.
  std::vector<std::vector<int>> owner(frames);
  for (int f = 0; f < frames; ++f) owner[f].assign(features[f].keypoints.size(), -1);
  for (int k = 0; k < points; ++k) {
    for (const Observation& o : tracks[k].observations) {
      SEMVIS_CHECK(o.frame >= 0 && o.frame < frames && o.keypoint >= 0 &&
                       o.keypoint < features[o.frame].size(),
                   "CompleteTracks: track " << k << " has an observation out of range");
      owner[o.frame][o.keypoint] = k;
    }
  }
  Eigen::MatrixXd cos_between(frames, frames);
  for (int f = 0; f < frames; ++f) {
    for (int g = 0; g < frames; ++g) {
      cos_between(f, g) =
          rec.frames[f].camera_from_world.row(2).dot(rec.frames[g].camera_from_world.row(2));
    }
  }
  std::vector<KeypointGrid> grids;
  grids.reserve(frames);
  for (int f = 0; f < frames; ++f) grids.emplace_back(features[f], options.radius_px * options.search_factor);

  std::vector<Proposal> proposals;
  std::vector<int> observed_in(frames, -1);
  for (int k = 0; k < points; ++k) {
    ProposeForPoint(k, rec, tracks[k], features, grids, cos_between, options, observed_in, proposals);
  }
  std::stable_sort(proposals.begin(), proposals.end(),
                   [](const Proposal& a, const Proposal& b) { return a.ratio < b.ratio; });

  TrackCompletionResult result;
  std::vector<Track> merged = tracks;
  // parent[k]: the point k was merged into (itself while it is a root); merges always keep
  // the lower index, so the output keeps the input order.
  std::vector<int> parent(points);
  for (int k = 0; k < points; ++k) parent[k] = k;
  const auto root = [&](int k) {
    while (parent[k] != k) k = parent[k] = parent[parent[k]];
    return k;
  };
  for (const Proposal& p : proposals) {
    const int k = root(p.point);
    const int o = owner[p.frame][p.keypoint];
    Track& track = merged[k];
    if (o < 0) {
      const bool has_frame = std::any_of(track.observations.begin(), track.observations.end(),
                                         [&](const Observation& x) { return x.frame == p.frame; });
      if (has_frame) continue;
      const Observation added{p.frame, p.keypoint};
      track.observations.insert(
          std::upper_bound(track.observations.begin(), track.observations.end(), added,
                           [](const Observation& x, const Observation& y) { return x.frame < y.frame; }),
          added);
      owner[p.frame][p.keypoint] = k;
      ++result.observations_added;
      continue;
    }
    const int j = root(o);
    if (j == k || !Compatible(track, merged[j])) continue;
    const int keep = std::min(j, k), gone = std::max(j, k);
    MergeInto(merged[keep], merged[gone]);
    merged[gone].observations.clear();
    for (const Observation& x : merged[keep].observations) owner[x.frame][x.keypoint] = keep;
    parent[gone] = keep;
    ++result.points_merged;
  }
  for (Track& t : merged) {
    if (!t.observations.empty()) result.tracks.push_back(std::move(t));
  }
  return result;
}

}  // namespace semvis
