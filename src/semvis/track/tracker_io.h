// Tracker options from JSON (the `--options TRACKER.json` file of `semvis track`), and one
// JSON line per frame and body for POSES.jsonl.
//
// Options JSON mirrors TrackerOptions; every key is optional, unknown keys are errors:
// {"se2": false, "optical_axis_constraint": false, "weak_direction_sigma_px": 1.0,
//  "weak_direction_relative_info": 1e-4,
//  "coarse_half_length_px": 0, "motion_prediction": false, "scan_compensation": false,
//  "max_iterations": 10, "min_iterations": 1, "convergence_px": 0.02, "convergence_sigma": 0.25,
//  "smoothing_sigma_px": 1.0,
//  "search": {"half_length_px": 12, "selection": "max_gradient"|"nearest_above_threshold",
//             "threshold": 0.0, "multiple_edge_ratio": 0.5},
//  "edge_profile": {"enabled": true, "window_px": 6, "bin_px": 0.25, "min_samples": 12,
//                   "min_feature_ratio": 0.1, "max_fit_rms": 0.05, "max_offset_px": 1.5, "line": false},
//  "weights": {"false_matches": true, "multiple_edges": true, "edge_quality": true,
//              "quality_low": 0.2, "quality_high": 0.5, "reject_fraction": 0.05,
//              "min_sigma_px": 0.05},
//  "sampling": {"spacing_px": 6, "target_samples_per_body": 0, "border_px": 14,
//               "min_spacing_px": 1},
//  "edges": {"sharp_angle_deg": 30, "coplanar_angle_deg": 1},
//  "loss": {"min_samples": 12, "found_contrast": 6, "min_found_fraction": 0.3,
//           "collapse_ratio": 0.5, "max_rms_px": 0, "rms_jump_ratio": 4, "max_motion_px": 40}}
#pragma once

#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include "semvis/track/tracker.h"

namespace semvis {

// Throws InvalidArgument naming `source` and the JSON path of a bad value.
TrackerOptions TrackerOptionsFromJson(std::string_view text, std::string_view source,
                                      TrackerOptions defaults = {});
TrackerOptions ReadTrackerOptions(const std::filesystem::path& path, TrackerOptions defaults = {});

// Constraints JSON (the `--constraints FILE` of `semvis track`; sec. 4.4, constraints.h). Bodies
// are named by index or by name (for `semvis track`: the model file's stem); twists are
// [v1 v2 v3 w1 w2 w3] in the body's model frame (SE(2): [v1 v2 w]), SI units; unknown keys are
// errors and every bad value is named by its JSON path:
// {"constraints": [
//   {"type": "optical_axis", "body": "gripper_left"},                      // eq. 4.22
//   {"type": "planar", "body": 0, "normal": [0, 0, 1]},                     // eq. 4.16-4.17
//   {"type": "linked", "body": "gripper_left", "other": "gripper_right",
//    "free": [[1, 0, 0, 0, 0, 0]]},                                         // eq. 4.23-4.26
//   {"type": "kinematics", "body": "probe", "station_from_model": POSE,     // eq. 4.27-4.28
//    "joints": [{"twist": [1, 0, 0, 0, 0, 0], "position": 0}, ...]},
//   {"type": "direction", "body": "probe", "twist": [1, 0, 0, 0, 0, 0]},    // eq. 4.30
//   {"type": "inequality", "body": "probe", "twist": [0, 0, 0, 0, 0, 1], "max": 0.01}]}
// POSE is {"rotation": [[...]], "translation": [...]} (camera_json.h). "comment" keys are allowed.
ConstraintSet ConstraintsFromJson(std::string_view text, std::string_view source,
                                  std::span<const std::string> bodies, bool se2);
ConstraintSet ReadConstraints(const std::filesystem::path& path, std::span<const std::string> bodies,
                              bool se2);

// {"frame":i, "body":k, "rotation":[[...]], "translation":[...], "covariance":[...],
//  "samples":n, "used":m, "rms_px":r, "iterations":it, "status":"ok"|"lost"[, "reason":...]}
std::string TrackLineJson(int frame, int body, const BodyTrackResult& result);

}  // namespace semvis
