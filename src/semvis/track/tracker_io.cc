#include "semvis/track/tracker_io.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

using nlohmann::json;

constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

class Reader {
 public:
  Reader(const json& object, std::string path, std::string_view source)
      : object_(object), path_(std::move(path)), source_(source) {
    SEMVIS_CHECK(object_.is_object(), source_ << ": " << Where() << "expected an object");
  }
  ~Reader() = default;

  void Number(const char* key, double* value) {
    if (const json* v = Get(key)) {
      SEMVIS_CHECK(v->is_number() && std::isfinite(v->get<double>()),
                   source_ << ": " << Where() << key << ": expected a number");
      *value = v->get<double>();
    }
  }
  void Integer(const char* key, int* value) {
    if (const json* v = Get(key)) {
      SEMVIS_CHECK(v->is_number_integer(), source_ << ": " << Where() << key << ": expected an integer");
      *value = v->get<int>();
    }
  }
  void Bool(const char* key, bool* value) {
    if (const json* v = Get(key)) {
      SEMVIS_CHECK(v->is_boolean(), source_ << ": " << Where() << key << ": expected true or false");
      *value = v->get<bool>();
    }
  }
  const json* Object(const char* key) { return Get(key); }
  std::string Child(const char* key) const { return path_ + key + "."; }
  std::string Where() const { return path_; }
  // Every key must have been asked for: a typo is an error, not a silent default.
  void CheckNoUnknownKeys() const {
    for (const auto& [key, value] : object_.items()) {
      SEMVIS_CHECK(seen_.count(key), source_ << ": " << path_ << key << ": unknown option");
    }
  }

 private:
  const json* Get(const char* key) {
    seen_.insert(key);
    auto it = object_.find(key);
    return it == object_.end() ? nullptr : &*it;
  }
  const json& object_;
  std::string path_;
  std::string_view source_;
  std::set<std::string> seen_;
};

}  // namespace

TrackerOptions TrackerOptionsFromJson(std::string_view text, std::string_view source,
                                      TrackerOptions o) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::parse_error& e) {
    SEMVIS_CHECK(false, source << ": not valid JSON: " << e.what());
  }
  Reader r(root, "", source);
  r.Bool("se2", &o.se2);
  r.Bool("optical_axis_constraint", &o.optical_axis_constraint);
  r.Number("weak_direction_prior", &o.weak_direction_prior);
  r.Integer("coarse_half_length_px", &o.coarse_half_length_px);
  r.Bool("motion_prediction", &o.motion_prediction);
  r.Integer("max_iterations", &o.max_iterations);
  r.Integer("min_iterations", &o.min_iterations);
  r.Number("convergence_px", &o.convergence_px);
  r.Number("smoothing_sigma_px", &o.smoothing_sigma_px);
  if (const json* v = r.Object("search")) {
    Reader s(*v, r.Child("search"), source);
    s.Integer("half_length_px", &o.search.half_length_px);
    s.Number("threshold", &o.search.threshold);
    s.Number("multiple_edge_ratio", &o.search.multiple_edge_ratio);
    if (const json* sel = s.Object("selection")) {
      const std::string name = sel->is_string() ? sel->get<std::string>() : "";
      SEMVIS_CHECK(name == "max_gradient" || name == "nearest_above_threshold",
                   source << ": search.selection: expected \"max_gradient\" or \"nearest_above_threshold\"");
      o.search.selection = name == "max_gradient" ? EdgeSelection::kMaxGradient
                                                  : EdgeSelection::kNearestAboveThreshold;
    }
    s.CheckNoUnknownKeys();
  }
  if (const json* v = r.Object("weights")) {
    Reader w(*v, r.Child("weights"), source);
    w.Bool("false_matches", &o.weights.false_matches);
    w.Bool("multiple_edges", &o.weights.multiple_edges);
    w.Bool("edge_quality", &o.weights.edge_quality);
    w.Number("quality_low", &o.weights.quality_low);
    w.Number("quality_high", &o.weights.quality_high);
    w.Number("reject_fraction", &o.weights.reject_fraction);
    w.Number("min_sigma_px", &o.weights.min_sigma_px);
    w.CheckNoUnknownKeys();
  }
  if (const json* v = r.Object("sampling")) {
    Reader s(*v, r.Child("sampling"), source);
    s.Number("spacing_px", &o.sampling.spacing_px);
    s.Integer("target_samples_per_body", &o.sampling.target_samples_per_body);
    s.Number("border_px", &o.sampling.border_px);
    s.Number("min_spacing_px", &o.sampling.min_spacing_px);
    s.CheckNoUnknownKeys();
  }
  if (const json* v = r.Object("edges")) {
    Reader e(*v, r.Child("edges"), source);
    double sharp = o.edge_classes.sharp_angle_rad / kDegToRad;
    double coplanar = o.edge_classes.coplanar_angle_rad / kDegToRad;
    e.Number("sharp_angle_deg", &sharp);
    e.Number("coplanar_angle_deg", &coplanar);
    o.edge_classes.sharp_angle_rad = sharp * kDegToRad;
    o.edge_classes.coplanar_angle_rad = coplanar * kDegToRad;
    e.CheckNoUnknownKeys();
  }
  if (const json* v = r.Object("loss")) {
    Reader l(*v, r.Child("loss"), source);
    l.Integer("min_samples", &o.loss.min_samples);
    l.Number("found_contrast", &o.loss.found_contrast);
    l.Number("min_found_fraction", &o.loss.min_found_fraction);
    l.Number("collapse_ratio", &o.loss.collapse_ratio);
    l.Number("max_rms_px", &o.loss.max_rms_px);
    l.Number("rms_jump_ratio", &o.loss.rms_jump_ratio);
    l.Number("max_motion_px", &o.loss.max_motion_px);
    l.CheckNoUnknownKeys();
  }
  r.CheckNoUnknownKeys();
  SEMVIS_CHECK(o.Check(), source << ": the options are out of range (e.g. search.half_length_px must be 1.."
                                 << EdgeSearchOptions::kMaxHalfLength
                                 << ", coarse_half_length_px 0 or half_length_px..64, weights.quality_high > quality_low, "
                                    "reject_fraction < 0.5)");
  return o;
}

TrackerOptions ReadTrackerOptions(const std::filesystem::path& path, TrackerOptions defaults) {
  return TrackerOptionsFromJson(ReadFile(path, 1 << 20), path.string(), defaults);
}

std::string TrackLineJson(int frame, int body, const BodyTrackResult& r) {
  json line = PoseToJsonValue(r.camera_from_model);
  line["frame"] = frame;
  line["body"] = body;
  json cov = json::array();
  for (int i = 0; i < r.covariance.rows(); ++i) {
    json row = json::array();
    for (int j = 0; j < r.covariance.cols(); ++j) row.push_back(r.covariance(i, j));
    cov.push_back(row);
  }
  line["covariance"] = cov;
  line["samples"] = r.samples;
  line["used"] = r.used;
  line["rms_px"] = r.rms_px;
  line["iterations"] = r.iterations;
  line["status"] = TrackStatusName(r.status);
  if (!r.reason.empty()) line["reason"] = r.reason;
  return line.dump();
}

}  // namespace semvis
