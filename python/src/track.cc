// track: the model-based edge tracker (track/tracker.h) with its options and constraints as
// dicts (the JSON of track/tracker_io.h), and force-free per-body results.
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <mutex>

#include "convert.h"
#include "microscope.h"
#include "semvis/camera/camera_json.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"

namespace semvis::python {
namespace {

constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;

// The tracker and the names of its bodies. `busy` makes a second thread's track() on the same
// tracker a RuntimeError instead of a data race (track() runs without the GIL).
struct PyTracker {
  std::unique_ptr<Tracker> tracker;
  TrackerOptions options;
  std::vector<std::string> names;
  std::mutex busy;
};

// TrackerOptions as the dict of tracker_io.h's schema (the inverse of TrackerOptionsFromJson
// for every key listed there).
nlohmann::json OptionsJson(const TrackerOptions& o) {
  nlohmann::json j;
  j["se2"] = o.se2;
  j["optical_axis_constraint"] = o.optical_axis_constraint;
  j["weak_direction_sigma_px"] = o.weak_direction_sigma_px;
  j["weak_direction_relative_info"] = o.weak_direction_relative_info;
  j["coarse_half_length_px"] = o.coarse_half_length_px;
  j["motion_prediction"] = o.motion_prediction;
  j["scan_compensation"] = o.scan_compensation;
  j["velocity_gate_sigma"] = o.velocity_gate_sigma;
  j["max_iterations"] = o.max_iterations;
  j["min_iterations"] = o.min_iterations;
  j["convergence_px"] = o.convergence_px;
  j["convergence_sigma"] = o.convergence_sigma;
  j["smoothing_sigma_px"] = o.smoothing_sigma_px;
  j["search"] = {{"half_length_px", o.search.half_length_px},
                 {"selection", o.search.selection == EdgeSelection::kMaxGradient ? "max_gradient"
                                                                                 : "nearest_above_threshold"},
                 {"threshold", o.search.threshold},
                 {"multiple_edge_ratio", o.search.multiple_edge_ratio}};
  j["edge_profile"] = {{"enabled", o.edge_profile.enabled},
                       {"window_px", o.edge_profile.window_px},
                       {"bin_px", o.edge_profile.bin_px},
                       {"min_samples", o.edge_profile.min_samples},
                       {"min_feature_ratio", o.edge_profile.min_feature_ratio},
                       {"max_fit_rms", o.edge_profile.max_fit_rms},
                       {"max_offset_px", o.edge_profile.max_offset_px},
                       {"line", o.edge_profile.line}};
  j["weights"] = {{"false_matches", o.weights.false_matches},
                  {"multiple_edges", o.weights.multiple_edges},
                  {"edge_quality", o.weights.edge_quality},
                  {"quality_low", o.weights.quality_low},
                  {"quality_high", o.weights.quality_high},
                  {"reject_fraction", o.weights.reject_fraction},
                  {"min_sigma_px", o.weights.min_sigma_px},
                  {"protect_leverage", o.weights.protect_leverage}};
  j["sampling"] = {{"spacing_px", o.sampling.spacing_px},
                   {"target_samples_per_body", o.sampling.target_samples_per_body},
                   {"border_px", o.sampling.border_px},
                   {"min_spacing_px", o.sampling.min_spacing_px}};
  j["edges"] = {{"sharp_angle_deg", o.edge_classes.sharp_angle_rad * kDegPerRad},
                {"coplanar_angle_deg", o.edge_classes.coplanar_angle_rad * kDegPerRad}};
  j["loss"] = {{"min_samples", o.loss.min_samples},
               {"found_contrast", o.loss.found_contrast},
               {"min_found_fraction", o.loss.min_found_fraction},
               {"collapse_ratio", o.loss.collapse_ratio},
               {"max_rms_px", o.loss.max_rms_px},
               {"rms_jump_ratio", o.loss.rms_jump_ratio},
               {"max_motion_px", o.loss.max_motion_px}};
  return j;
}

TrackerOptions OptionsArg(py::handle options) {
  if (options.is_none()) return {};
  if (!py::isinstance<py::dict>(options)) ThrowTypeError("options: expected a dict (track/tracker_io.h keys) or None");
  return TrackerOptionsFromJson(ToJson(options, "options").dump(), "options");
}

TriangleMesh ModelArg(py::handle model, const std::string& name) {
  if (py::isinstance<TriangleMesh>(model)) return model.cast<TriangleMesh>();
  if (const std::optional<std::string> path = PathArg(model)) return ReadStl(*path).mesh;
  ThrowTypeError(name + ": expected a TriangleMesh or an STL path, got " +
                 TypeName(model));
}

SE3 PoseArg(py::handle pose, const std::string& name) {
  if (py::isinstance<SE3>(pose)) return pose.cast<SE3>();
  if (py::isinstance<py::dict>(pose)) return PoseFromJsonValue(ToJson(pose, name), name);
  ThrowTypeError(name + ": expected an SE3 or a pose dict {rotation | rotation_vector, translation}, got " +
                 TypeName(pose));
}

std::vector<py::object> ListArg(py::handle sequence, const std::string& name) {
  if (!py::isinstance<py::list>(sequence) && !py::isinstance<py::tuple>(sequence)) {
    ThrowTypeError(name + ": expected a list, got " + TypeName(sequence));
  }
  std::vector<py::object> items;
  for (auto item : sequence) items.push_back(py::reinterpret_borrow<py::object>(item));
  return items;
}

std::unique_ptr<PyTracker> MakeTracker(const Camera& camera, py::handle models, py::handle initial_poses,
                                       py::handle options, py::handle constraints, py::handle body_names) {
  auto t = std::make_unique<PyTracker>();
  t->options = OptionsArg(options);
  const std::vector<py::object> model_list = ListArg(models, "models");
  const std::vector<py::object> pose_list = ListArg(initial_poses, "initial_poses");
  if (model_list.size() != pose_list.size()) {
    ThrowValueError("initial_poses: expected one pose per model (" + std::to_string(model_list.size()) + "), got " +
                    std::to_string(pose_list.size()));
  }
  std::vector<EdgeModel> edge_models;
  std::vector<SE3> poses;
  for (std::size_t i = 0; i < model_list.size(); ++i) {
    const std::string index = std::string("[").append(std::to_string(i)).append("]");
    edge_models.push_back(BuildEdgeModel(ModelArg(model_list[i], "models" + index), t->options.edge_classes));
    poses.push_back(PoseArg(pose_list[i], "initial_poses" + index));
    t->names.push_back("body" + std::to_string(i));
  }
  if (!body_names.is_none()) {
    t->names = body_names.cast<std::vector<std::string>>();
    if (t->names.size() != model_list.size()) ThrowValueError("body_names: expected one name per model");
  }
  ConstraintSet constraint_set;
  if (!constraints.is_none()) {
    constraint_set = ConstraintsFromJson(ToJson(constraints, "constraints").dump(), "constraints", t->names, t->options.se2);
  }
  py::gil_scoped_release release;
  t->tracker = std::make_unique<Tracker>(camera, std::move(edge_models), std::move(poses), t->options, constraint_set);
  return t;
}

std::vector<double> RowTimesArg(py::handle row_times, int height) {
  const py::array_t<double> a = RealArray(row_times, "row_times_s");
  if (a.ndim() != 1 || a.shape(0) != height) {
    ThrowValueError("row_times_s: expected an (height,) array with height = " + std::to_string(height) +
                    ", got shape " + ShapeText(a));
  }
  return std::vector<double>(a.data(), a.data() + height);
}

TrackResult Track(PyTracker& t, py::handle image, std::optional<double> time_s, py::handle row_times_s,
                  py::handle mask) {
  ImageView<std::uint16_t> view;
  ImageView<std::uint8_t> mask_view;
  std::vector<double> row_times;
  double time = time_s ? *time_s : Tracker::kNoTime;
  if (time_s && !std::isfinite(*time_s)) ThrowValueError("time_s: expected a finite time (s) or None");
  if (py::isinstance<ScanResult>(image)) {
    const ScanResult& scan = image.cast<const ScanResult&>();
    view = scan.image.view();
    mask_view = scan.mask.view();
    row_times = ScanRowTimes(scan);
    if (!time_s) time = scan.MidTime();
  } else if (py::isinstance<SemImage>(image)) {
    view = image.cast<const SemImage&>().pixels.view();
  } else {
    view = ImageArg<std::uint16_t>(image, "image");
  }
  if (!row_times_s.is_none()) row_times = RowTimesArg(row_times_s, view.height());
  if (!mask.is_none()) {
    mask_view = ImageArg<std::uint8_t>(mask, "mask");
    if (mask_view.width() != view.width() || mask_view.height() != view.height()) {
      ThrowValueError("mask: expected the image's shape (" + std::to_string(view.height()) + ", " +
                      std::to_string(view.width()) + ")");
    }
  }
  py::gil_scoped_release release;
  std::unique_lock lock(t.busy, std::try_to_lock);
  if (!lock.owns_lock()) throw RuntimeError("Tracker.track: already tracking in another thread");
  return t.tracker->Track(view, time, row_times, mask_view);
}

void BindResults(py::module_& m) {
  py::class_<BodyTrackResult>(m, "BodyTrackResult", "One body's result of Tracker.track.")
      .def_readonly("camera_from_model", &BodyTrackResult::camera_from_model, "The pose (SE3, metres).")
      .def_property_readonly("pose", [](const BodyTrackResult& r) { return r.camera_from_model; },
                             "Alias of camera_from_model.")
      .def_property_readonly("covariance", [](const BodyTrackResult& r) { return ToNumpy(r.covariance); },
                             "Pose covariance in the body frame: 6x6 over [v (m), w (rad)] (SE3) or 3x3 "
                             "over [v1, v2, w] (SE2); m^2, m rad, rad^2.")
      .def_readonly("samples", &BodyTrackResult::samples, "Edge samples searched.")
      .def_readonly("unscanned", &BodyTrackResult::unscanned, "Visible samples whose search line left the scan.")
      .def_readonly("used", &BodyTrackResult::used, "Samples with weight > 0 in the last iteration.")
      .def_readonly("protected_samples", &BodyTrackResult::protected_samples,
                    "Samples kept against rejection for their leverage.")
      .def_readonly("prior_directions", &BodyTrackResult::prior_directions,
                    "Directions the weak-direction prior held.")
      .def_readonly("found_fraction", &BodyTrackResult::found_fraction, "Fraction of samples that found a clear edge.")
      .def_readonly("rms_px", &BodyTrackResult::rms_px, "Weighted RMS of the normal residuals, pixels.")
      .def_readonly("iterations", &BodyTrackResult::iterations, "Iterations run.")
      .def_property_readonly("status", [](const BodyTrackResult& r) { return std::string(TrackStatusName(r.status)); },
                             "'ok', 'lost' or 'unscanned'.")
      .def_readonly("reason", &BodyTrackResult::reason, "Why lost; empty when ok.")
      .def("to_json_line", [](const BodyTrackResult& r, int frame, int body) { return TrackLineJson(frame, body, r); },
           py::arg("frame"), py::arg("body"), "The POSES.jsonl line `semvis track` writes for this result.")
      .def("__repr__", [](const BodyTrackResult& r) {
        return "BodyTrackResult(status='" + std::string(TrackStatusName(r.status)) + "', rms_px=" +
               std::to_string(r.rms_px) + ", used=" + std::to_string(r.used) + ")";
      });
  py::class_<TrackResult>(m, "TrackResult", "Per-body results of one image (Tracker.track).")
      .def_readonly("bodies", &TrackResult::bodies, "A list of BodyTrackResult, one per body.")
      .def("all_ok", &TrackResult::AllOk, "True when every body is ok.")
      .def_property_readonly("poses",
                             [](const TrackResult& r) {
                               std::vector<SE3> poses;
                               for (const BodyTrackResult& b : r.bodies) poses.push_back(b.camera_from_model);
                               return poses;
                             },
                             "camera_from_model of every body (list of SE3).")
      .def("__len__", [](const TrackResult& r) { return r.bodies.size(); })
      .def("__getitem__", [](const TrackResult& r, int i) {
        if (i < 0) i += static_cast<int>(r.bodies.size());
        if (i < 0 || i >= static_cast<int>(r.bodies.size())) throw py::index_error("body index out of range");
        return r.bodies[i];
      });
}

void BindTracker(py::module_& m) {
  py::class_<PyTracker>(
      m, "Tracker",
      "Model-based rigid-body edge tracker in SE(3) and SE(2) (thesis ch. 4).\n\n"
      "Per image: light smoothing, then iterations of visible-edge sampling, 1D normal search, "
      "robust weights (sec. 4.3.1) and weighted least squares per body, H <- H exp(alpha) "
      "(eq. 4.12). Each body gets a pose (camera_from_model, metres), a covariance (body frame), "
      "the residual RMS (px) and a status ('ok', 'lost' with a reason, 'unscanned').\n\n"
      "Tracker(camera, models, initial_poses, options=None, constraints=None, body_names=None):\n"
      "  camera: PerspectiveCamera or ParallelCamera of the images;\n"
      "  models: list of TriangleMesh (metres) or STL paths;\n"
      "  initial_poses: list of SE3 or pose dicts ({'rotation' or 'rotation_vector', "
      "'translation'}, metres), camera_from_model at the first image;\n"
      "  options: dict with the keys of track/tracker_io.h (e.g. {'se2': True, 'search': "
      "{'half_length_px': 12}}); unknown keys are ValueErrors with their path;\n"
      "  constraints: dict {'constraints': [...]} (sec. 4.4; bodies by index or body_names).\n"
      "track(image_or_scan) runs without the GIL.")
      .def(py::init(&MakeTracker), py::arg("camera"), py::arg("models"), py::arg("initial_poses"),
           py::arg("options") = py::none(), py::arg("constraints") = py::none(), py::arg("body_names") = py::none())
      .def("track", &Track, py::arg("image"), py::arg("time_s") = py::none(), py::arg("row_times_s") = py::none(),
           py::arg("mask") = py::none(),
           "Tracks one image: a (height, width) uint16 array of the camera's size (read in place, no "
           "copy), a SemImage (read_image) or a ScanResult (its image, mask, row times and mid time). time_s: the image's scan "
           "time (s) for motion prediction; row_times_s: (height,) per-row scan times (s, NaN "
           "unscanned) for scan_compensation; mask: (height, width) uint8, nonzero where scanned. "
           "Returns a TrackResult. Releases the GIL while it runs.")
      .def_property_readonly("poses", [](const PyTracker& t) { return t.tracker->poses(); },
                             "Current camera_from_model of every body (list of SE3).")
      .def_property_readonly("options", [](const PyTracker& t) { return FromJson(OptionsJson(t.options)); },
                             "The options as a dict (track/tracker_io.h keys; angles in degrees as there).")
      .def_property_readonly("camera", [](const PyTracker& t) { return t.tracker->camera(); }, "The camera.")
      .def_property_readonly("busy",
                             [](PyTracker& t) {
                               std::unique_lock lock(t.busy, std::try_to_lock);
                               return !lock.owns_lock();
                             },
                             "True while track() runs in another thread (without the GIL).")
      .def_property_readonly("body_names", [](const PyTracker& t) { return t.names; }, "Names of the bodies.")
      .def_property_readonly("last_sample_count", [](const PyTracker& t) { return t.tracker->last_samples().size(); },
                             "Edge samples of the last iteration, all bodies.")
      .def("reset_pose",
           [](PyTracker& t, int body, py::handle pose) {
             if (body < 0 || body >= static_cast<int>(t.names.size())) {
               ThrowValueError("body: expected an index in [0, " + std::to_string(t.names.size()) + ")");
             }
             std::unique_lock lock(t.busy, std::try_to_lock);
             if (!lock.owns_lock()) throw RuntimeError("Tracker.reset_pose: the tracker is tracking in another thread");
             t.tracker->ResetPose(body, PoseArg(pose, "pose"));
           },
           py::arg("body"), py::arg("pose"), "Re-initialises one body's pose (SE3 or pose dict).");
  m.def("default_tracker_options", [] { return FromJson(OptionsJson(TrackerOptions{})); },
        "The tracker's default options as a dict (track/tracker_io.h keys).");
  m.def("tracker_options",
        [](py::handle options) { return FromJson(OptionsJson(OptionsArg(options))); }, py::arg("options"),
        "Checks an options dict and returns it completed with the defaults; ValueError with the "
        "JSON path of an unknown key or bad value.");
}

}  // namespace

void BindTrack(py::module_& m) {
  BindResults(m);
  BindTracker(m);
}

}  // namespace semvis::python
