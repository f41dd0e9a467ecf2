// live: the closed loop scan -> track -> plan -> scan (live/live_session.h) on the simulated
// SEM, set up as `semvis live` sets it up (models and initial poses from the scenario).
#include <pybind11/stl.h>

#include "convert.h"
#include "microscope.h"
#include "semvis/live/live_session.h"
#include "semvis/track/tracker_io.h"

namespace semvis::python {
namespace {

struct PyLiveSession {
  PySimulatedSem* sim = nullptr;  // kept alive by py::keep_alive
  std::unique_ptr<LiveSession> session;
};

LiveOptions LiveOptionsArg(py::handle options) {
  LiveOptions o = LiveOptions::Default();
  if (options.is_none()) return o;
  if (!py::isinstance<py::dict>(options)) ThrowTypeError("options: expected a dict or None");
  nlohmann::json j = ToJson(options, "options");
  if (j.contains("tracker")) {
    o.tracker = TrackerOptionsFromJson(j["tracker"].dump(), "options: tracker", o.tracker);
    j.erase("tracker");
  }
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    const auto number = [&](double* v) {
      if (!it->is_number()) ThrowValueError("options: " + key + ": expected a number");
      *v = it->get<double>();
    };
    const auto flag = [&](bool* v) {
      if (!it->is_boolean()) ThrowValueError("options: " + key + ": expected a bool");
      *v = it->get<bool>();
    };
    const auto integer = [&](int* v) {
      if (!it->is_number_integer()) ThrowValueError("options: " + key + ": expected an integer");
      *v = it->get<int>();
    };
    if (key == "roi") flag(&o.roi);
    else if (key == "target_hz") number(&o.target_hz);
    else if (key == "duration_s") number(&o.duration_s);
    else if (key == "full_frame_period_s") number(&o.full_frame_period_s);
    else if (key == "coarse_step") integer(&o.coarse_step);
    else if (key == "coarse_dwell_s") number(&o.coarse_dwell_s);
    else if (key == "retries") integer(&o.retries);
    else if (key == "search_together") flag(&o.search_together);
    else if (key == "charge_compute") flag(&o.charge_compute);
    else if (key == "incomplete_sigma_ratio") number(&o.incomplete_sigma_ratio);
    else ThrowValueError("options: " + key + ": unknown key");
  }
  o.planner = RegionPlannerOptions::FromTracker(o.tracker);
  if (const std::string problem = o.Problem(); !problem.empty()) ThrowValueError("options: " + problem);
  return o;
}

std::unique_ptr<PyLiveSession> MakeSession(PySimulatedSem& sim, py::handle options) {
  const LiveOptions o = LiveOptionsArg(options);
  auto live = std::make_unique<PyLiveSession>();
  live->sim = &sim;
  const Scenario& scenario = sim.scenario;
  SimulatedSem& sem = *sim.sem;
  const ScanRequest full = ScanRequest::FullFrame(Width(scenario.scene.camera), Height(scenario.scene.camera), scenario.dwell_s);
  const ScanRequest coarse = LiveSession::CoarseRequest(full, o.coarse_step, o.coarse_dwell_s);
  std::vector<EdgeModel> models;
  for (const SceneBody& body : scenario.scene.bodies) models.push_back(BuildEdgeModel(*body.mesh, o.tracker.edge_classes));
  std::vector<SE3> initial;
  for (const BodyPose& p : sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(full))) initial.push_back(p.camera_from_model);
  auto truth = [&sem](double t_s) {
    std::vector<SE3> poses;
    for (const BodyPose& p : sem.GroundTruth(t_s)) poses.push_back(p.camera_from_model);
    return poses;
  };
  live->session = std::make_unique<LiveSession>(sim.controller(), full, sem.RequestCamera(full), sem.RequestCamera(coarse),
                                                std::move(models), std::move(initial), o, ConstraintSet{}, truth);
  return live;
}

py::dict StepDict(const LiveStep& step) {
  const LiveFrame& f = step.frame;
  py::dict frame;
  frame["index"] = f.index;
  frame["kind"] = LiveScanKindName(f.kind);
  frame["t_s"] = f.t_s, frame["start_s"] = f.start_s, frame["scan_s"] = f.scan_s, frame["cycle_s"] = f.cycle_s;
  frame["compute_s"] = f.compute_s, frame["estimated_hz"] = f.estimated_hz, frame["measured_hz"] = f.measured_hz;
  frame["regions"] = f.regions.size();
  frame["fault"] = f.fault, frame["plan_status"] = f.plan_status, frame["event"] = f.event, frame["detail"] = f.detail;
  py::list poses;
  for (const LivePose& p : step.poses) {
    py::dict d;
    d["body"] = p.body;
    d["result"] = py::cast(p.result);
    d["error_px"] = p.has_truth ? py::cast(p.error_px) : py::none();
    d["error_m"] = p.has_truth ? py::cast(p.error_m) : py::none();
    poses.append(d);
  }
  py::dict out;
  out["frame"] = frame;
  out["poses"] = poses;
  return out;
}

LiveStep Step(PyLiveSession& live) {
  py::gil_scoped_release release;
  std::unique_lock lock(live.sim->busy, std::try_to_lock);
  if (!lock.owns_lock()) throw RuntimeError("LiveSession.step: the simulator is scanning in another thread");
  return live.session->Step();
}

}  // namespace

void BindLive(py::module_& m) {
  py::class_<PyLiveSession>(
      m, "LiveSession",
      "The live loop scan -> track -> plan -> scan (sec. 4.6) on a SimulatedSem, as `semvis live` "
      "runs it: bodies and initial poses from the scenario, full-frame or ROI scans, "
      "re-acquisition after a loss. Times in seconds on the simulator's clock.\n"
      "options: dict of roi, target_hz, duration_s, full_frame_period_s, coarse_step, "
      "coarse_dwell_s, retries, search_together, charge_compute, incomplete_sigma_ratio, and "
      "tracker (track/tracker_io.h keys over the live defaults).")
      .def(py::init(&MakeSession), py::arg("sem"), py::arg("options") = py::none(), py::keep_alive<1, 2>())
      .def("step", [](PyLiveSession& live) { return StepDict(Step(live)); },
           "One scan, its tracking (or re-acquisition) and the plan of the next scan, without the GIL. "
           "Returns {'frame': {index, kind, t_s, start_s, scan_s, cycle_s, compute_s, estimated_hz, "
           "measured_hz, regions, fault, plan_status, event, detail}, 'poses': [{body, result "
           "(BodyTrackResult), error_px, error_m}]}.")
      .def_property_readonly("poses", [](const PyLiveSession& live) { return live.session->tracker().poses(); },
                             "The tracker's current camera_from_model of every body.");
}

}  // namespace semvis::python
