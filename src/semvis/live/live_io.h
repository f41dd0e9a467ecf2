// The JSON lines of a live session (`semvis live` and `semvis serve` write the same):
//   poses.jsonl, one line per tracked frame and body: TrackLineJson (track/tracker_io.h) plus
//     "t_s" (the pose's time), "error_px" and "error_m" when the session has a truth, and
//     "truth" (camera_from_model at t_s, {"rotation", "translation"}) when `truth` holds the body;
//   frames.jsonl, one line per scan: "frame", "kind", "t_s", "start_s", "scan_s", "cycle_s",
//     "compute_s", "target_hz", "estimated_hz", "measured_hz", "regions" ([u0, v0, w, h] px),
//     and "fault", "plan", "event", "detail" when not empty.
#pragma once

#include <string>
#include <vector>

#include "semvis/live/live_session.h"

namespace semvis {

std::string LivePoseLineJson(const LiveStep& step, const LivePose& pose, const std::vector<SE3>& truth);
std::string LiveFrameLineJson(const LiveFrame& frame);

}  // namespace semvis
