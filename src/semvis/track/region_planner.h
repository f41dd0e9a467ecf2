// Information-driven region-of-interest planning (thesis sec. 4.6, Fig. 4.5).
//
// After a pose estimate, choose the rectangles to scan next. Per body, the leverage h_ii of
// every sample the tracker used (weight > 0) in its weighted least-squares problem, eq. 4.37,
// from a thin QR of W^1/2 J (leverage.h, all 6 twist directions, 3 in SE(2)); the samples with
//     score_i = h_ii m / n > lambda
// (m the body's used samples, n the rank, so the mean score is 1; the thesis used lambda = 1.2)
// are selected. Each selected sample asks for the square of half side
//     search_half_length_px + margin_px
// around the segment from where it is now to where the body's predicted motion takes it by the
// time its region is scanned (pixels), clipped to the image and grown to min_region_px. The
// squares are clustered greedily in decreasing score: a square joins the cluster it overlaps or
// whose bounding box scans faster than the two apart (settle and flyback make a few larger
// rectangles cheaper than many small ones), and clusters that come to overlap are merged, so
// no pixel is scanned twice. Beyond max_regions the pair whose merge costs least is merged.
//
// Target rate. With target_hz > 0, lambda is chosen by bisection over the sorted scores (the
// selection only changes there, so this is the exact bisection in lambda): the most samples
// whose request the controller's own EstimateDuration scans within 1 / target_hz, request
// overhead, settle and flyback included; the rest of the budget then goes to the next samples
// by score that still fit (BodyRegionPlan::filled), since one more sample past the bisection's
// end may cost a whole new region while later ones only grow existing regions. If even the smallest useful plan (min_samples_per_body
// and the observability guard alone) is too slow, the plan is that one, at its rate, with
// status kTargetUnreachable and a reason.
//
// Observability guard (beyond the thesis). In the body metric of the tracker's weak-direction
// prior (a unit is one pixel of motion on the body: translations in pixels, rotations times the
// body's radius in pixels), the information matrix of the selected samples, sum w r r^T, must
// have full rank and condition number <= max_condition on the directions the body's used
// samples determine, i.e. the eigen-directions of the full information with e_k >= e_max /
// max_condition (the rest, such as depth under parallel projection, even the full frame leaves
// to the tracker's prior). While it does not, the unselected samples that add most information
// along the weakest direction are added, with their regions.
//
// Allocates per call (vectors of the sample count); cost O(m log m + bisection steps * m * regions).
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "semvis/microscope/scan.h"
#include "semvis/track/leverage.h"
#include "semvis/track/tracker.h"

namespace semvis {

struct RegionPlannerOptions {
  double lambda = 1.2;      // fixed threshold on score_i = h_ii m / n (sec. 4.6); used when target_hz == 0
  double target_hz = 0.0;   // > 0: choose lambda so that the plan scans at least this fast
  int search_half_length_px = 12;  // the tracker's TrackerOptions::search.half_length_px
  // Beyond the search half length: the tracker searches a sample only when its line, extended
  // by 1 + m px at both ends and widened by m px to either side (m = ceil(3 sigma) + 2, sigma
  // the smoothing), lies in scanned pixels (Tracker::Track with a mask). A square of half side
  // L + margin holds that line at any angle when margin >= hypot(L + 1 + m, m) - L, plus 1 px
  // for the pixel grid: 9 px for L = 12 and sigma = 1 (FromTracker computes it).
  double margin_px = 9.0;
  int min_region_px = 8;    // smallest side of a region
  int max_regions = 0;      // > 0: at most this many (and never more than the controller's)
  // Each body keeps at least this many of its highest-score samples (the tracker's
  // LossOptions::min_samples, so that a small plan is not taken for a lost body).
  int min_samples_per_body = 12;
  double max_condition = 1e4;  // observability guard; >= 1
  bool se2 = false;            // the tracker's TrackerOptions::se2 (3 twist directions)

  // The tracker's search length, margin (from its smoothing), SE(2) flag and minimum sample
  // count; the rest defaults.
  static RegionPlannerOptions FromTracker(const TrackerOptions& tracker);
  // Empty when valid, otherwise the field and its value.
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

// One sample as the planner sees it (Tracker::last_samples / last_rows / last_weights).
struct PlannerSample {
  int body = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // where it is at the current pose, px
  JacobianRow row = JacobianRow::Zero();  // d(normal distance px) / d(twist), eq. 4.9; SE(2): [v1 v2 w 0 0 0]
  double weight = 0.0;                    // the tracker's weight; 0: not used
};

struct PlannerBody {
  double pixel_size_m = 0.0;  // metres per pixel at the body (> 0)
  double radius_px = 0.0;     // the body's radius in pixels (> 0)
  Eigen::Vector2d predicted_motion_px = Eigen::Vector2d::Zero();  // until its region is scanned
};

enum class RegionPlanStatus {
  kOk,
  kTargetUnreachable,  // the smallest useful plan is slower than target_hz; it is returned
  kNoSamples,          // no body has a used sample: the full frame is returned
};
const char* RegionPlanStatusName(RegionPlanStatus status);

struct BodyRegionPlan {
  int used = 0;                // samples with weight > 0
  int rank = 0;                // of W^1/2 J (n of the threshold)
  int determined = 0;          // directions the guard holds (see the file comment)
  int selected = 0;            // by leverage, including the min_samples_per_body top ones
  int guard_added = 0;         // by the observability guard
  int filled = 0;              // with target_hz: below lambda, added to use the rest of the budget
  double condition = 0.0;      // of the selected information on the determined directions; inf when singular
  double full_condition = 0.0; // the same for all used samples
};

struct RegionPlan {
  RegionPlanStatus status = RegionPlanStatus::kOk;
  std::string reason;          // why not ok; empty when ok
  ScanRequest request;         // the full frame's grid; every region with its dwell
  double lambda = 0.0;         // the threshold used (chosen, with target_hz)
  double duration_s = 0.0;     // controller.EstimateDuration(request)
  double rate_hz = 0.0;        // 1 / duration_s
  bool target_reachable = true;  // false: status kTargetUnreachable
  double condition = 0.0;      // worst body's BodyRegionPlan::condition
  std::vector<BodyRegionPlan> bodies;
  std::vector<int> selected;   // indices of the selected samples (leverage and guard), ascending
};

// Plans the next scan. `full_frame` is the request of a full frame (its grid and first region's
// dwell are used); `predicted_motion_px` has one entry per body. Throws InvalidArgument for
// invalid options, a body index outside `bodies`, non-finite input, a non-positive pixel size
// or radius, or a full frame without regions or with a non-positive dwell.
RegionPlan PlanRegions(std::span<const PlannerSample> samples, std::span<const PlannerBody> bodies,
                       const ScanController& controller, const ScanRequest& full_frame,
                       const RegionPlannerOptions& options);

// The same from the tracker's last iteration: samples at the tracker's final poses, rows and
// weights of its last iteration, pixel sizes and radii at its poses. A sample whose search line
// the last (partial) scan left out (Tracker::last_scanned) gets its body's median used weight,
// so a plan can move back to edges that earlier regions did not hold. Throws InvalidArgument
// also when the full frame's grid is not the tracker camera's size or the motion count differs
// from the bodies'.
RegionPlan PlanRegions(const Tracker& tracker, const std::vector<Eigen::Vector2d>& predicted_motion_px,
                       const ScanController& controller, const ScanRequest& full_frame,
                       const RegionPlannerOptions& options);

}  // namespace semvis
