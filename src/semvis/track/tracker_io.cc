#include "semvis/track/tracker_io.h"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <span>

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
      // get<int> would wrap 4294967297 to 1: the range is checked on the 64-bit value.
      constexpr long long kMin = std::numeric_limits<int>::min(), kMax = std::numeric_limits<int>::max();
      const bool in_range = v->is_number_unsigned()
                                ? v->get<unsigned long long>() <= static_cast<unsigned long long>(kMax)
                                : v->is_number_integer() && v->get<long long>() >= kMin && v->get<long long>() <= kMax;
      SEMVIS_CHECK(in_range, source_ << ": " << Where() << key << ": expected an integer");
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
  } catch (const json::exception& e) {  // parse errors, and numbers such as 1e999 out of range
    SEMVIS_CHECK(false, source << ": not valid JSON: " << e.what());
  }
  SEMVIS_CHECK(!(root.is_object() && root.contains("weak_direction_prior")),
               source << ": weak_direction_prior: replaced by weak_direction_sigma_px (the prior now "
                         "acts only on directions the data determine worse than this many pixels; 0: off)");
  Reader r(root, "", source);
  r.Bool("se2", &o.se2);
  r.Bool("optical_axis_constraint", &o.optical_axis_constraint);
  r.Number("weak_direction_sigma_px", &o.weak_direction_sigma_px);
  r.Number("weak_direction_relative_info", &o.weak_direction_relative_info);
  r.Integer("coarse_half_length_px", &o.coarse_half_length_px);
  r.Bool("motion_prediction", &o.motion_prediction);
  r.Bool("scan_compensation", &o.scan_compensation);
  r.Number("velocity_gate_sigma", &o.velocity_gate_sigma);
  r.Integer("max_iterations", &o.max_iterations);
  r.Integer("min_iterations", &o.min_iterations);
  r.Number("convergence_px", &o.convergence_px);
  r.Number("convergence_sigma", &o.convergence_sigma);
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
  if (const json* v = r.Object("edge_profile")) {
    Reader e(*v, r.Child("edge_profile"), source);
    e.Bool("enabled", &o.edge_profile.enabled);
    e.Number("window_px", &o.edge_profile.window_px);
    e.Number("bin_px", &o.edge_profile.bin_px);
    e.Integer("min_samples", &o.edge_profile.min_samples);
    e.Number("min_feature_ratio", &o.edge_profile.min_feature_ratio);
    e.Number("max_fit_rms", &o.edge_profile.max_fit_rms);
    e.Number("max_offset_px", &o.edge_profile.max_offset_px);
    e.Bool("line", &o.edge_profile.line);
    e.CheckNoUnknownKeys();
    SEMVIS_CHECK(o.edge_profile.Check(), source << ": edge_profile." << o.edge_profile.Problem());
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
    w.Number("protect_leverage", &o.weights.protect_leverage);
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

namespace {

// A JSON array of `size` finite numbers at `where`.
Eigen::VectorXd Vector(const json& v, int size, const std::string& where) {
  SEMVIS_CHECK(v.is_array() && static_cast<int>(v.size()) == size,
               where << ": expected an array of " << size << " numbers");
  Eigen::VectorXd out(size);
  for (int i = 0; i < size; ++i) {
    SEMVIS_CHECK(v[i].is_number() && std::isfinite(v[i].get<double>()),
                 where << "[" << i << "]: expected a finite number");
    out(i) = v[i].get<double>();
  }
  return out;
}

int BodyIndex(const json& v, std::span<const std::string> bodies, const std::string& where) {
  if (v.is_number_integer()) {
    SEMVIS_CHECK(!v.is_number_unsigned() || v.get<unsigned long long>() < bodies.size(),
                 where << ": no body " << v.dump() << " (" << bodies.size() << " bodies)");
    const long long b = v.get<long long>();
    SEMVIS_CHECK(b >= 0 && b < static_cast<long long>(bodies.size()),
                 where << ": no body " << b << " (" << bodies.size() << " bodies)");
    return static_cast<int>(b);
  }
  SEMVIS_CHECK(v.is_string(), where << ": expected a body name or index");
  const std::string name = v.get<std::string>();
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    if (bodies[b] == name) return static_cast<int>(b);
  }
  std::string known;
  for (const std::string& b : bodies) known += (known.empty() ? "" : ", ") + b;
  SEMVIS_CHECK(false, where << ": no body named \"" << name << "\" (bodies: " << known << ")");
  return -1;
}

}  // namespace

ConstraintSet ConstraintsFromJson(std::string_view text, std::string_view source,
                                  std::span<const std::string> bodies, bool se2) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {  // parse errors, and numbers such as 1e999 out of range
    SEMVIS_CHECK(false, source << ": not valid JSON: " << e.what());
  }
  SEMVIS_CHECK(root.is_object() && root.contains("constraints") && root["constraints"].is_array(),
               source << ": expected {\"constraints\": [...]}");
  for (const auto& [key, value] : root.items()) {
    SEMVIS_CHECK(key == "constraints" || key == "comment", source << ": " << key << ": unknown key");
  }
  const int dof = se2 ? 3 : 6;
  ConstraintSet set;
  const json& list = root["constraints"];
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string at = "constraints[" + std::to_string(i) + "]";
    const std::string where = std::string(source) + ": " + at;
    const json& c = list[i];
    SEMVIS_CHECK(c.is_object() && c.contains("type") && c["type"].is_string(),
                 where << ": expected an object with a \"type\"");
    const std::string type = c["type"].get<std::string>();
    std::set<std::string> allowed = {"type", "comment"};
    TrackConstraint t;
    auto body = [&](const char* key) {
      allowed.insert(key);
      SEMVIS_CHECK(c.contains(key), where << "." << key << ": missing");
      return BodyIndex(c[key], bodies, where + "." + key);
    };
    if (type == "optical_axis" || type == "planar") {
      t.type = type == "planar" ? ConstraintType::kPlanar : ConstraintType::kOpticalAxis;
      t.body = body("body");
      if (t.type == ConstraintType::kPlanar && c.contains("normal")) {
        t.normal_in_model = Vector(c["normal"], 3, where + ".normal");
        SEMVIS_CHECK(t.normal_in_model.norm() > 0, where << ".normal: must not be zero");
      }
      allowed.insert("normal");
    } else if (type == "linked") {
      t.type = ConstraintType::kLinked;
      t.body = body("body");
      t.other_body = body("other");
      SEMVIS_CHECK(t.other_body != t.body, where << ".other: must differ from body");
      allowed.insert("free");
      if (c.contains("free")) {
        SEMVIS_CHECK(c["free"].is_array(), where << ".free: expected an array of twists");
        for (std::size_t k = 0; k < c["free"].size(); ++k) {
          t.free.push_back(Vector(c["free"][k], dof, where + ".free[" + std::to_string(k) + "]"));
          SEMVIS_CHECK(t.free.back().norm() > 0, where << ".free[" << k << "]: must not be zero");
        }
      }
    } else if (type == "kinematics") {
      t.type = ConstraintType::kKinematics;
      t.body = body("body");
      allowed.insert({"joints", "station_from_model"});
      if (c.contains("station_from_model")) {
        t.station_from_model = PoseFromJsonValue(c["station_from_model"], where + ".station_from_model");
      }
      SEMVIS_CHECK(c.contains("joints") && c["joints"].is_array() && !c["joints"].empty() &&
                       c["joints"].size() <= 6,
                   where << ".joints: expected an array of 1 to 6 joints");
      for (std::size_t k = 0; k < c["joints"].size(); ++k) {
        const std::string jw = where + ".joints[" + std::to_string(k) + "]";
        const json& j = c["joints"][k];
        SEMVIS_CHECK(j.is_object() && j.contains("twist"), jw << ": expected {\"twist\": [6], \"position\": theta}");
        for (const auto& [key, value] : j.items()) {
          SEMVIS_CHECK(key == "twist" || key == "position", jw << "." << key << ": unknown key");
        }
        Joint joint;
        joint.twist = Vector(j["twist"], 6, jw + ".twist");
        SEMVIS_CHECK(joint.twist.norm() > 0, jw << ".twist: must not be zero");
        if (j.contains("position")) {
          SEMVIS_CHECK(j["position"].is_number() && std::isfinite(j["position"].get<double>()),
                       jw << ".position: expected a finite number");
          joint.position = j["position"].get<double>();
        }
        t.joints.push_back(joint);
      }
    } else if (type == "direction" || type == "inequality") {
      t.type = type == "direction" ? ConstraintType::kDirection : ConstraintType::kInequality;
      t.body = body("body");
      allowed.insert({"twist", "max"});
      SEMVIS_CHECK(c.contains("twist"), where << ".twist: missing");
      t.twist = Vector(c["twist"], dof, where + ".twist");
      SEMVIS_CHECK(t.twist.norm() > 0, where << ".twist: must not be zero");
      if (t.type == ConstraintType::kInequality) {
        SEMVIS_CHECK(c.contains("max") && c["max"].is_number() && std::isfinite(c["max"].get<double>()),
                     where << ".max: expected a finite number");
        t.max = c["max"].get<double>();
      }
    } else {
      SEMVIS_CHECK(false, where << ".type: unknown constraint type \"" << type
                                << "\" (planar, optical_axis, linked, kinematics, direction, inequality)");
    }
    for (const auto& [key, value] : c.items()) {
      SEMVIS_CHECK(allowed.count(key), where << "." << key << ": unknown key for a " << type << " constraint");
    }
    set.constraints.push_back(std::move(t));
  }
  try {
    set.Check(static_cast<int>(bodies.size()), se2);
  } catch (const InvalidArgument& e) {
    SEMVIS_CHECK(false, source << ": " << e.what());
  }
  return set;
}

ConstraintSet ReadConstraints(const std::filesystem::path& path, std::span<const std::string> bodies,
                              bool se2) {
  return ConstraintsFromJson(ReadFile(path, 1 << 20), path.string(), bodies, se2);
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
