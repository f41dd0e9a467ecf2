#include "semvis/dense/dense.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <numbers>
#include <sstream>
#include <thread>

#include "semvis/core/check.h"
#include "semvis/core/log.h"
#include "semvis/dense/disparity.h"
#include "semvis/dense/fusion.h"
#include "semvis/dense/pair_selection.h"
#include "semvis/dense/rectification.h"

namespace semvis {

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

struct SearchRange {
  int min_disparity = -64;
  int num_disparities = 128;
};

// The sparse points' disparities on this pair's canvas (points projecting into both images),
// 0.5th to 99.5th percentile, widened by the margins; a multiple of 16 wide.
SearchRange RangeFromSparse(const Reconstruction& rec, const ViewCamera& a, const ViewCamera& b,
                            const Rectification& rect, int width, int height,
                            const DenseOptions& o) {
  std::vector<double> d;
  const auto inside = [&](const Eigen::Vector2d& u) {
    return u.x() >= 0 && u.y() >= 0 && u.x() <= width - 1 && u.y() <= height - 1;
  };
  for (const ReconstructedPoint& p : rec.points) {
    const Eigen::Vector2d u_a = a.Project(p.position), u_b = b.Project(p.position);
    if (!inside(u_a) || !inside(u_b)) continue;
    d.push_back(rect.ToRectifiedA(u_a).x() - rect.ToRectifiedB(u_b).x());
  }
  SearchRange range;
  range.num_disparities = std::min(range.num_disparities, o.max_disparities);
  range.min_disparity = -range.num_disparities / 2;
  if (d.size() < 10) return range;
  std::sort(d.begin(), d.end());
  const double lo = d[static_cast<std::size_t>(0.005 * (d.size() - 1))];
  const double hi = d[static_cast<std::size_t>(0.995 * (d.size() - 1))];
  const double margin = o.range_margin_fraction * (hi - lo) + o.range_margin_px;
  const int first = static_cast<int>(std::floor(lo - margin));
  const int last = static_cast<int>(std::ceil(hi + margin));
  int num = ((last - first + 1 + 15) / 16) * 16;
  num = std::min(num, o.max_disparities);
  range.min_disparity = (first + last) / 2 - num / 2;
  range.num_disparities = num;
  return range;
}

Eigen::Vector3d SparseCentroid(const Reconstruction& rec) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const ReconstructedPoint& p : rec.points) c += p.position;
  return rec.points.empty() ? c : Eigen::Vector3d(c / static_cast<double>(rec.points.size()));
}

}  // namespace

std::string DenseOptions::Problem() const {
  std::ostringstream s;
  if (!(min_baseline_deg > 0 && min_baseline_deg <= max_baseline_deg && max_baseline_deg < 90))
    s << "baseline window must satisfy 0 < min_baseline_deg <= max_baseline_deg < 90, got "
      << min_baseline_deg << ", " << max_baseline_deg;
  else if (max_frame_gap < 1) s << "max_frame_gap must be >= 1, got " << max_frame_gap;
  else if (max_pairs_per_frame < 1) s << "max_pairs_per_frame must be >= 1, got " << max_pairs_per_frame;
  else if (prefilter_radius_px < 1 || prefilter_radius_px > 7)
    s << "prefilter_radius_px must be in [1, 7], got " << prefilter_radius_px;
  else if (block_size < 1 || block_size % 2 == 0 || block_size > 11)
    s << "block_size must be odd and in [1, 11], got " << block_size;
  else if (p1 < 0 || p2 <= p1) s << "need 0 <= p1 < p2, got " << p1 << ", " << p2;
  else if (uniqueness_ratio < 0 || uniqueness_ratio > 100)
    s << "uniqueness_ratio must be in [0, 100], got " << uniqueness_ratio;
  else if (speckle_window < 0 || speckle_range_px < 0)
    s << "speckle_window and speckle_range_px must be >= 0, got " << speckle_window << ", "
      << speckle_range_px;
  else if (!(range_margin_fraction >= 0) || !(range_margin_px >= 0))
    s << "range margins must be >= 0, got " << range_margin_fraction << ", " << range_margin_px;
  else if (max_disparities < 16 || max_disparities % 16 != 0)
    s << "max_disparities must be a positive multiple of 16, got " << max_disparities;
  else if (!(lr_max_diff_px >= 0)) s << "lr_max_diff_px must be >= 0, got " << lr_max_diff_px;
  else if (refine_radius_px < 1 || refine_iterations < 0)
    s << "refine_radius_px must be >= 1 and refine_iterations >= 0, got " << refine_radius_px
      << ", " << refine_iterations;
  else if (!(max_refine_step_px > 0) || !(max_disparity_sigma_px > 0))
    s << "max_refine_step_px and max_disparity_sigma_px must be > 0, got " << max_refine_step_px
      << ", " << max_disparity_sigma_px;
  else if (!(consistency_sigmas > 0) || !(consistency_min_px >= 0))
    s << "consistency_sigmas must be > 0 and consistency_min_px >= 0, got " << consistency_sigmas
      << ", " << consistency_min_px;
  else if (min_agreeing_pairs < 1 || min_agreeing_pairs > 255)
    s << "min_agreeing_pairs must be in [1, 255], got " << min_agreeing_pairs;
  else if (normal_radius_px < 1) s << "normal_radius_px must be >= 1, got " << normal_radius_px;
  else if (threads < 0) s << "threads must be >= 0, got " << threads;
  return s.str();
}

const char* ToString(DenseStatus status) {
  switch (status) {
    case DenseStatus::kOk: return "ok";
    case DenseStatus::kTooFewFrames: return "too few frames";
    case DenseStatus::kNoBaseline: return "no baseline";
    case DenseStatus::kNoPoints: return "no points";
  }
  return "?";
}

const char* ToString(DensePrefilter prefilter) {
  switch (prefilter) {
    case DensePrefilter::kNone: return "none";
    case DensePrefilter::kLocalNormalization: return "normalize";
    case DensePrefilter::kRank: return "rank";
  }
  return "?";
}

DenseResult RunDense(const Reconstruction& rec, const std::vector<ImageU8>& images,
                     const DenseOptions& options) {
  SEMVIS_CHECK(options.Check(), options.Problem());
  DenseResult result;
  const int n_frames = static_cast<int>(rec.frames.size());
  if (n_frames < 2) {
    result.status = DenseStatus::kTooFewFrames;
    result.reason = "the reconstruction has " + std::to_string(n_frames) + " frame(s); need 2";
    return result;
  }
  std::vector<const ImageU8*> frame_images(n_frames);
  for (int f = 0; f < n_frames; ++f) {
    const int i = rec.frames[f].image_index;
    SEMVIS_CHECK(i >= 0 && i < static_cast<int>(images.size()) && !images[i].empty(),
                 "frame " << f << " needs image " << i << ", but " << images.size()
                          << " images were given");
    SEMVIS_CHECK(images[i].width() == images[rec.frames[0].image_index].width() &&
                     images[i].height() == images[rec.frames[0].image_index].height(),
                 "image " << i << " differs in size from the first frame's");
    frame_images[f] = &images[i];
  }
  const int width = frame_images[0]->width(), height = frame_images[0]->height();
  SEMVIS_CHECK(width >= 16 && height >= 16, "images of " << width << "x" << height << " are too small");
  std::vector<ViewCamera> cameras;
  for (int f = 0; f < n_frames; ++f) cameras.push_back(CameraOfFrame(rec, f, width, height));
  const std::vector<StereoPair> pairs = SelectPairs(cameras, options);
  if (pairs.empty()) {
    std::ostringstream reason;
    reason << "no pair of frames within " << options.max_frame_gap << " of each other has a baseline in ["
           << options.min_baseline_deg << ", " << options.max_baseline_deg << "] deg; steps:";
    for (int f = 1; f < n_frames; ++f)
      reason << " " << BaselineAngle(cameras[f - 1], cameras[f]) * kDegPerRad;
    result.status = DenseStatus::kNoBaseline;
    result.reason = reason.str();
    return result;
  }
  const Eigen::Vector3d centroid = SparseCentroid(rec);

  // Pre-filter each frame once; then the pairs on worker threads (each pair's work is
  // independent, so the result does not depend on the thread count).
  std::vector<FilteredImage> filtered(n_frames);
  std::vector<bool> needed(n_frames, false);
  for (const StereoPair& p : pairs) needed[p.frame_a] = needed[p.frame_b] = true;
  for (int f = 0; f < n_frames; ++f)
    if (needed[f]) filtered[f] = FilterImage(*frame_images[f], options);

  const int n_pairs = static_cast<int>(pairs.size());
  std::vector<PairMeasurements> measured(n_pairs);
  result.pairs.resize(n_pairs);
  std::atomic<int> next{0};
  std::vector<std::exception_ptr> errors(n_pairs);
  const auto work = [&] {
    for (int k = next++; k < n_pairs; k = next++) {
      try {
        const auto start = std::chrono::steady_clock::now();
        const StereoPair& sp = pairs[k];
        PairMeasurements& m = measured[k];
        m.frame_a = sp.frame_a;
        m.frame_b = sp.frame_b;
        m.camera_a = cameras[sp.frame_a];
        m.camera_b = cameras[sp.frame_b];
        m.rectification = RectifyPair(m.camera_a, m.camera_b, width, height, centroid);
        const SearchRange range =
            RangeFromSparse(rec, m.camera_a, m.camera_b, m.rectification, width, height, options);
        const RectifiedPair warped =
            WarpPair(filtered[sp.frame_a], filtered[sp.frame_b], m.rectification);
        DisparityMap map = MatchPair(warped, range.min_disparity, range.num_disparities, options);
        m.disparity = std::move(map.disparity);
        m.disparity_sigma = std::move(map.sigma);
        TriangulatePair(m, centroid);
        DensePairStats& s = result.pairs[k];
        s.frame_a = sp.frame_a;
        s.frame_b = sp.frame_b;
        s.baseline_deg = sp.baseline_rad * kDegPerRad;
        s.min_disparity = range.min_disparity;
        s.num_disparities = range.num_disparities;
        s.pixels = map.pixels;
        s.sgbm_valid = map.sgbm_valid;
        s.lr_consistent = map.lr_consistent;
        s.refined = map.refined;
        s.median_sigma_px = map.median_sigma_px;
        s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      } catch (...) {
        errors[k] = std::current_exception();
      }
    }
  };
  const int n_threads = std::min(
      n_pairs, options.threads > 0 ? options.threads
                                   : std::max(1, static_cast<int>(std::thread::hardware_concurrency())));
  std::vector<std::thread> workers;
  for (int t = 1; t < n_threads; ++t) workers.emplace_back(work);
  work();
  for (std::thread& t : workers) t.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
  for (const DensePairStats& s : result.pairs) {
    LogInfo("dense pair " + std::to_string(s.frame_a) + "-" + std::to_string(s.frame_b) + ": " +
            std::to_string(s.refined) + " of " + std::to_string(s.pixels) + " pixels, disparities [" +
            std::to_string(s.min_disparity) + ", " + std::to_string(s.min_disparity + s.num_disparities) +
            "), median sigma " + std::to_string(s.median_sigma_px) + " px");
  }

  const auto fusion_start = std::chrono::steady_clock::now();
  double mean_scale = 0;
  for (const ReconstructedFrame& f : rec.frames) mean_scale += f.scale / n_frames;
  FusionResult fused = FuseMeasurements(measured, frame_images, 1.0 / mean_scale, options);
  result.fusion_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - fusion_start).count();
  long total_fused = 0;
  double weighted = 0;
  for (int k = 0; k < n_pairs; ++k) {
    result.pairs[k].fused = fused.fused[k];
    result.pairs[k].consistency_px = fused.consistency_px[k];
    total_fused += fused.fused[k];
    weighted += fused.consistency_px[k] * fused.fused[k];
  }
  result.mean_consistency_px = total_fused > 0 ? weighted / total_fused : 0.0;
  result.measurements = fused.measurements;
  result.inconsistent = fused.inconsistent;
  result.redundant = fused.redundant;
  result.points = std::move(fused.points);
  if (result.points.empty()) {
    result.status = DenseStatus::kNoPoints;
    result.reason = "no measurement was confirmed by " + std::to_string(options.min_agreeing_pairs) +
                    " pairs (" + std::to_string(n_pairs) + " pairs)";
    return result;
  }
  result.status = DenseStatus::kOk;
  return result;
}

}  // namespace semvis
