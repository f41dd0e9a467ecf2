// Global pose re-acquisition after a loss (issue 13 item 4; the thesis's sec. 6.3 names its
// absence): find a group of bodies anywhere in one image, typically a coarse full field (a
// larger pixel step and a short dwell), from their last good poses.
//
// Hypotheses. The bodies are searched as ONE rigid group moved by a common in-plane rigid
// motion: a rotation by theta about the axis parallel to the camera's z through the group's
// centre C, then a translation t in the camera's x-y plane,
//     camera_from_model_i = T(t) * T(C) * Rz(theta) * T(-C) * reference_camera_from_model_i,
// so the depth and the out-of-plane attitude stay those of the reference (the SEM case: a stage
// or manipulator moves in the specimen plane, and focus fixes the depth). C is the mean of the
// group's visible edge samples that lie in the image at the reference (or of all of them when
// none do), at their mean depth; t is searched so that C's image lands anywhere in the image.
// Keeping the group rigid keeps a gripper's two arms from being swapped or split.
//
// Score: oriented chamfer matching (Shotton et al. 2008). Image edges (Canny, thresholds
// relative to the median gradient so that shot noise sets them) are split into orientation
// bins over [0, pi) (edge polarity is not used: SE edge brightening flips it); the distance
// transform of each bin, with its two neighbours, gives every pixel the distance to the nearest
// edge of about the same orientation. The template is the group's visible edge samples at the
// reference (visible_edges.h), moved by the hypothesis. Samples that fall outside the image or
// on unscanned pixels are out of view; with d_i the distance of an in-view sample, truncated
// at tau, and D = max(in view, min_visible_fraction * in view at the reference):
//     score = 1 - (sum_i d_i / tau + (D - in view)) / D   in [0, 1], 1 a perfect match,
// so a hypothesis cannot score by pushing most of the group out of view.
//
// Search. A grid over (theta, t) with steps that move the farthest in-view sample by
// grid_step_px, scored on a subset of the template with the wider grid_truncation_px; the best
// distinct grid nodes are refined by a pattern search on (theta, t) down to final_step_px with
// the exact 3D poses projected through `camera`. The result is good to about one pixel of the
// image searched (reacquire_test: <= 0.55 px of a step-4 field, 2.2 px at full resolution); refine
// it with the tracker, Tracker::ResetPose then Track on a full-resolution scan, whose fine
// search (+-12 px) covers that. (A coarse first search, TrackerOptions::coarse_half_length_px 16,
// made the tracker diverge on the 200x gripper even from the truth: it picks neighbouring edges.)
// The rotation is only as well determined as the in-view edges make it: a short piece of the
// group in view (the jaws alone) can leave it off by degrees.
// Cost: the grid dominates, about (2 range R / grid_step) (W H / grid_step^2) grid_samples
// lookups for R the template radius in px (bench_track_reacquire: 31 ms CPU for 125 x 125, 0.17 s
// for 250 x 250, the 200x gripper).
//
// Units: pixels of the image searched, radians; poses in metres.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/image.h"
#include "semvis/lie/se3.h"
#include "semvis/track/visible_edges.h"

namespace semvis {

struct ReacquireEdgeOptions {
  double smoothing_sigma_px = 1.0;  // Gaussian before Canny
  // Canny hysteresis thresholds as multiples of the median gradient magnitude of the scanned
  // pixels (mostly background, so about the noise), and at least min_contrast (a fraction of
  // the 1-99 % grey range) for a noise-free image.
  double low_threshold = 2.5;
  double high_threshold = 5.0;
  double min_contrast = 0.03;
  int orientation_bins = 8;  // over [0, pi); a sample matches its own bin and both neighbours
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

struct ReacquireOptions {
  double rotation_range_deg = 30.0;  // theta in +-range about the reference
  double grid_step_px = 3.0;         // grid: translation step and arc of the farthest sample
  double grid_truncation_px = 5.0;   // tau on the grid (wide: the truth is between nodes)
  int grid_samples = 200;            // template samples in view at the reference, on the grid
  int candidates = 8;                // distinct grid nodes refined
  double truncation_px = 3.0;        // tau in the refinement and the reported score
  double final_step_px = 0.125;      // the pattern search stops below this step
  double support_px = 1.5;           // a sample within this of an edge is supported
  double template_spacing_px = 1.5;  // between template samples along an edge
  // Candidates whose poses move the template by more than this (translation plus arc of the
  // farthest sample) are distinct.
  double distinct_px = 6.0;
  double min_visible_fraction = 0.5;  // see D in the file comment
  int min_template_samples = 30;      // in view at the reference, else this many are expected
  double min_score = 0.6;             // found: score at least this ...
  double max_runner_up_ratio = 0.85;  // ... and the best distinct other below this fraction of it
  ReacquireEdgeOptions edges;
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

enum class ReacquireStatus { kFound, kNotFound };
const char* ReacquireStatusName(ReacquireStatus status);

struct ReacquireResult {
  ReacquireStatus status = ReacquireStatus::kNotFound;
  std::string reason;                  // why not found; empty when found
  // Per body, the best hypothesis (also when not found, for diagnostics; empty when there was
  // none: no template or no view).
  std::vector<SE3> camera_from_model;
  double rotation_rad = 0.0;           // theta of the best hypothesis
  Eigen::Vector2d translation_px = Eigen::Vector2d::Zero();  // of C's image
  double score = 0.0;                  // file comment, at truncation_px
  double supported_fraction = 0.0;     // in-view samples within support_px, over D
  double runner_up_score = 0.0;        // best distinct other candidate; 0 when none
  double runner_up_ratio = 0.0;        // runner_up_score / score
  long hypotheses = 0;                 // grid nodes and refinement evaluations
  int template_samples = 0;            // in all (also those out of view)
  int reference_in_view = 0;           // template samples in view at the reference
  int image_edges = 0;                 // Canny edge pixels in the scanned area
};

// Searches `image` (16-bit counts, `camera`'s size; the camera of that pixel grid, e.g.
// SimulatedSem::RequestCamera of a coarse request) for the group `models` near
// `reference_camera_from_model` (one per model: the last good poses) up to the group motion of
// the file comment. `mask` (optional, the image's size, non-zero where scanned): unscanned
// pixels hold no edges and samples on them are out of view. Throws InvalidArgument for invalid
// options or camera, an empty image, an image or mask of another size than the camera's, no
// models, a pose count that differs from the model count, or a non-finite pose.
ReacquireResult Reacquire(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask,
                          const Camera& camera, std::span<const EdgeModel> models,
                          std::span<const SE3> reference_camera_from_model,
                          const ReacquireOptions& options = {});

}  // namespace semvis
