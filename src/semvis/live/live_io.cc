#include "semvis/live/live_io.h"

#include <nlohmann/json.hpp>

#include "semvis/camera/camera_json.h"
#include "semvis/track/tracker_io.h"

namespace semvis {

std::string LivePoseLineJson(const LiveStep& step, const LivePose& pose, const std::vector<SE3>& truth) {
  std::string line = TrackLineJson(step.frame.index, pose.body, pose.result);
  nlohmann::json extra = {{"t_s", step.frame.t_s}};
  if (pose.has_truth) {
    extra["error_px"] = pose.error_px;
    extra["error_m"] = pose.error_m;
  }
  if (pose.body >= 0 && pose.body < static_cast<int>(truth.size())) {
    extra["truth"] = PoseToJsonValue(truth[pose.body]);
  }
  // TrackLineJson is one JSON object; append the fields before its closing brace.
  const std::string e = extra.dump();
  line.pop_back();
  return line + "," + e.substr(1);
}

std::string LiveFrameLineJson(const LiveFrame& f) {
  nlohmann::json regions = nlohmann::json::array();
  for (const ScanRegion& r : f.regions) regions.push_back({r.u0, r.v0, r.width, r.height});
  nlohmann::json j = {{"frame", f.index},       {"kind", LiveScanKindName(f.kind)},
                      {"t_s", f.t_s},           {"start_s", f.start_s},
                      {"scan_s", f.scan_s},     {"cycle_s", f.cycle_s},
                      {"compute_s", f.compute_s}, {"target_hz", f.target_hz},
                      {"estimated_hz", f.estimated_hz}, {"measured_hz", f.measured_hz},
                      {"regions", regions}};
  if (!f.fault.empty()) j["fault"] = f.fault;
  if (!f.plan_status.empty()) j["plan"] = f.plan_status;
  if (!f.event.empty()) j["event"] = f.event;
  if (!f.detail.empty()) j["detail"] = f.detail;
  return j.dump();
}

}  // namespace semvis
