// Tracker options from JSON (the `--options TRACKER.json` file of `semvis track`), and one
// JSON line per frame and body for POSES.jsonl.
//
// Options JSON mirrors TrackerOptions; every key is optional, unknown keys are errors:
// {"se2": false, "optical_axis_constraint": true, "weak_direction_prior": 0.01,
//  "coarse_half_length_px": 0, "motion_prediction": false,
//  "max_iterations": 10, "min_iterations": 1, "convergence_px": 0.02,
//  "smoothing_sigma_px": 1.0,
//  "search": {"half_length_px": 12, "selection": "max_gradient"|"nearest_above_threshold",
//             "threshold": 0.0, "multiple_edge_ratio": 0.5},
//  "weights": {"false_matches": true, "multiple_edges": true, "edge_quality": true,
//              "quality_low": 0.2, "quality_high": 0.5, "reject_fraction": 0.05,
//              "min_sigma_px": 0.05},
//  "sampling": {"spacing_px": 6, "target_samples_per_body": 0, "border_px": 14,
//               "min_spacing_px": 1},
//  "edges": {"sharp_angle_deg": 30, "coplanar_angle_deg": 1},
//  "loss": {"min_samples": 12, "found_contrast": 6, "min_found_fraction": 0.3,
//           "collapse_ratio": 0.5, "max_rms_px": 4, "rms_jump_ratio": 4, "max_motion_px": 40}}
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "semvis/track/tracker.h"

namespace semvis {

// Throws InvalidArgument naming `source` and the JSON path of a bad value.
TrackerOptions TrackerOptionsFromJson(std::string_view text, std::string_view source,
                                      TrackerOptions defaults = {});
TrackerOptions ReadTrackerOptions(const std::filesystem::path& path, TrackerOptions defaults = {});

// {"frame":i, "body":k, "rotation":[[...]], "translation":[...], "covariance":[...],
//  "samples":n, "used":m, "rms_px":r, "iterations":it, "status":"ok"|"lost"[, "reason":...]}
std::string TrackLineJson(int frame, int body, const BodyTrackResult& result);

}  // namespace semvis
