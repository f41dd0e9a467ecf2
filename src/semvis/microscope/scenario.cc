#include "semvis/microscope/scenario.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/log.h"
#include "semvis/mesh/generators.h"
#include "semvis/mesh/stl.h"

namespace semvis {
namespace {

using nlohmann::json;

constexpr double kPi = 3.14159265358979323846;
constexpr double kUm = 1e-6;
constexpr double kDeg = kPi / 180.0;

// The message of a library error without its "semvis/<file>.cc:<line>: " prefix.
// A JSON value with its path, for messages "source: path: problem".
class Node {
 public:
  Node(const json& value, std::string path, const std::string* source)
      : value_(&value), path_(std::move(path)), source_(source) {}

  [[noreturn]] void Fail(const std::string& problem) const {
    internal::ThrowInvalidArgument(__FILE__, __LINE__,
                                   *source_ + ": " + (path_.empty() ? "(top level)" : path_) + ": " +
                                       problem);
  }
  const json& value() const { return *value_; }
  const std::string& path() const { return path_; }
  const std::string* source() const { return source_; }

  std::string ChildPath(const std::string& key) const {
    return path_.empty() ? key : path_ + "." + key;
  }
  bool Has(const std::string& key) const { return value_->contains(key); }
  // A missing key gives a null node (so messages can still name it).
  Node At(const std::string& key) const {
    static const json kNull;
    const auto it = value_->is_object() ? value_->find(key) : value_->end();
    return Node(it != value_->end() ? *it : kNull, ChildPath(key), source_);
  }
  Node Item(std::size_t i) const {
    return Node((*value_)[i], path_ + "[" + std::to_string(i) + "]", source_);
  }

  void ExpectObject(std::initializer_list<const char*> allowed) const {
    if (!value_->is_object()) Fail("expected an object");
    const std::set<std::string> keys(allowed.begin(), allowed.end());
    for (auto it = value_->begin(); it != value_->end(); ++it) {
      if (!keys.count(it.key())) At(it.key()).Fail("unknown key");
    }
  }
  std::size_t ExpectArray() const {
    if (!value_->is_array()) Fail("expected an array");
    return value_->size();
  }

  double Number() const {
    if (!value_->is_number()) Fail("expected a number");
    const double x = value_->get<double>();
    if (!std::isfinite(x)) Fail("expected a finite number");
    return x;
  }
  double Number(const std::string& key, double fallback) const {
    return Has(key) ? At(key).Number() : fallback;
  }
  double Positive(const std::string& key, double fallback) const {
    if (!Has(key)) return fallback;
    const double x = At(key).Number();
    if (!(x > 0)) At(key).Fail("expected a positive number");
    return x;
  }
  double NonNegative(const std::string& key, double fallback) const {
    if (!Has(key)) return fallback;
    const double x = At(key).Number();
    if (x < 0) At(key).Fail("expected a number >= 0");
    return x;
  }
  int Integer(const std::string& key, int fallback, int lo, int hi) const {
    if (!Has(key)) return fallback;
    const Node n = At(key);
    if (!n.value().is_number_integer()) n.Fail("expected an integer");
    const auto x = n.value().get<long long>();
    if (x < lo || x > hi) n.Fail("expected an integer in " + std::to_string(lo) + ".." + std::to_string(hi));
    return static_cast<int>(x);
  }
  std::uint64_t Seed(const std::string& key, std::uint64_t fallback) const {
    if (!Has(key)) return fallback;
    const Node n = At(key);
    if (!n.value().is_number_integer() || n.value().get<long long>() < 0) {
      n.Fail("expected a non-negative integer");
    }
    return n.value().get<std::uint64_t>();
  }
  bool Bool(const std::string& key, bool fallback) const {
    if (!Has(key)) return fallback;
    const Node n = At(key);
    if (!n.value().is_boolean()) n.Fail("expected true or false");
    return n.value().get<bool>();
  }
  std::string String(const std::string& key, const std::string& fallback) const {
    if (!Has(key)) return fallback;
    const Node n = At(key);
    if (!n.value().is_string()) n.Fail("expected a string");
    return n.value().get<std::string>();
  }
  template <int N>
  Eigen::Matrix<double, N, 1> Vector(const std::string& key,
                                     const Eigen::Matrix<double, N, 1>& fallback) const {
    if (!Has(key)) return fallback;
    const Node n = At(key);
    if (!n.value().is_array() || n.value().size() != N) {
      n.Fail("expected an array of " + std::to_string(N) + " numbers");
    }
    Eigen::Matrix<double, N, 1> v;
    for (int i = 0; i < N; ++i) v[i] = n.Item(i).Number();
    return v;
  }
  Eigen::Vector3d UnitVector(const std::string& key, const Eigen::Vector3d& fallback) const {
    const Eigen::Vector3d v = Vector<3>(key, fallback);
    if (!(v.norm() > 0)) At(key).Fail("expected a non-zero vector");
    return v.normalized();
  }

 private:
  const json* value_;
  std::string path_;
  const std::string* source_;
};

SE3 ParsePose(const Node& n) {
  n.ExpectObject({"translation_um", "rotation_deg"});
  const Eigen::Vector3d t = n.Vector<3>("translation_um", Eigen::Vector3d::Zero()) / 1e6;
  const Eigen::Vector3d r = n.Vector<3>("rotation_deg", Eigen::Vector3d::Zero()) * kDeg;
  return SE3(SO3::Exp(r), t);
}

// Rejects an axis pair that is not orthogonal, naming the second axis.
void CheckOrthogonal(const Node& n, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  if (std::abs(u.dot(v)) > 1e-6) n.At("axis_v").Fail("expected a vector orthogonal to axis_u");
}

Motion ParseMotion(const Node& n, const ScenarioOverrides& overrides) {
  if (!n.value().is_object()) n.Fail("expected an object");
  if (!n.Has("type")) n.Fail("missing \"type\"");
  const std::string type = n.String("type", "");
  const Eigen::Vector3d ex = Eigen::Vector3d::UnitX(), ey = Eigen::Vector3d::UnitY();
  {
    if (type == "static") {
      n.ExpectObject({"type", "pose"});
      return StaticMotion{n.Has("pose") ? ParsePose(n.At("pose")) : SE3()};
    }
    if (type == "waypoints") {
      n.ExpectObject({"type", "waypoints"});
      if (!n.Has("waypoints")) n.Fail("missing \"waypoints\"");
      const Node list = n.At("waypoints");
      const std::size_t count = list.ExpectArray();
      if (count == 0) list.Fail("expected at least one waypoint");
      WaypointMotion m;
      for (std::size_t i = 0; i < count; ++i) {
        const Node w = list.Item(i);
        w.ExpectObject({"time_s", "pose"});
        if (!w.Has("time_s")) w.Fail("missing \"time_s\"");
        const double t = w.At("time_s").Number();
        if (i > 0 && !(t > m.waypoints.back().time_s)) w.At("time_s").Fail("expected times to increase");
        m.waypoints.push_back({t, w.Has("pose") ? ParsePose(w.At("pose")) : SE3()});
      }
      return m;
    }
    if (type == "rectangle") {
      n.ExpectObject({"type", "width_um", "height_um", "speed_um_s", "axis_u", "axis_v", "start_s"});
      RectanglePath m;
      m.width_m = n.NonNegative("width_um", 100) / 1e6;
      m.height_m = n.NonNegative("height_um", 100) / 1e6;
      if (m.width_m + m.height_m <= 0) n.Fail("width_um and height_um must not both be 0");
      m.speed_m_per_s = overrides.speed_m_per_s.value_or(n.NonNegative("speed_um_s", 28) / 1e6);
      m.axis_u = n.UnitVector("axis_u", ex);
      m.axis_v = n.UnitVector("axis_v", ey);
      CheckOrthogonal(n, m.axis_u, m.axis_v);
      m.start_s = overrides.path_start_s.value_or(n.Number("start_s", 0));
      return m;
    }
    if (type == "circle") {
      n.ExpectObject({"type", "radius_um", "speed_um_s", "axis_u", "axis_v", "start_s"});
      CirclePath m;
      m.radius_m = n.Positive("radius_um", 50) / 1e6;
      m.speed_m_per_s = overrides.speed_m_per_s.value_or(n.NonNegative("speed_um_s", 28) / 1e6);
      m.axis_u = n.UnitVector("axis_u", ex);
      m.axis_v = n.UnitVector("axis_v", ey);
      CheckOrthogonal(n, m.axis_u, m.axis_v);
      m.start_s = overrides.path_start_s.value_or(n.Number("start_s", 0));
      return m;
    }
    if (type == "opening") {
      n.ExpectObject({"type", "axis", "profile", "amplitude_um", "period_s", "rate_um_s", "start_s"});
      OpeningMotion m;
      m.axis = n.UnitVector("axis", ex);
      const std::string profile = n.String("profile", "periodic");
      if (profile == "periodic") {
        m.profile = OpeningMotion::Profile::kPeriodic;
      } else if (profile == "ramp") {
        m.profile = OpeningMotion::Profile::kRamp;
      } else {
        n.At("profile").Fail("expected \"periodic\" or \"ramp\"");
      }
      m.amplitude_m = n.NonNegative("amplitude_um", 10) / 1e6;
      m.period_s = n.Positive("period_s", 4);
      m.rate_m_per_s = n.Number("rate_um_s", 0) / 1e6;
      m.start_s = n.Number("start_s", 0);
      return m;
    }
    if (type == "rotation") {
      n.ExpectObject({"type", "axis", "point_um", "angle0_deg", "rate_deg_s", "step_deg",
                      "step_period_s", "start_s"});
      RotationMotion m;
      m.axis = n.UnitVector("axis", ey);
      m.point_m = n.Vector<3>("point_um", Eigen::Vector3d::Zero()) / 1e6;
      m.angle0_rad = n.Number("angle0_deg", 0) * kDeg;
      m.rate_rad_per_s = n.Number("rate_deg_s", 0) * kDeg;
      m.step_rad = n.Number("step_deg", 0) * kDeg;
      m.step_period_s = n.Positive("step_period_s", 1);
      m.start_s = n.Number("start_s", 0);
      return m;
    }
    if (type == "goniometer") {
      n.ExpectObject({"type", "axis", "point_um", "deg_per_um", "displacement0_um", "rate_um_s",
                      "step_um", "step_period_s", "start_s"});
      GoniometerMotion m;
      m.axis = n.UnitVector("axis", ey);
      m.point_m = n.Vector<3>("point_um", Eigen::Vector3d::Zero()) / 1e6;
      const double deg_per_um = n.Number("deg_per_um", GoniometerMotion::kDegPerUm);
      if (deg_per_um == 0) n.At("deg_per_um").Fail("expected a non-zero number");
      m.rad_per_m = deg_per_um * kDeg / kUm;
      m.displacement0_m = n.Number("displacement0_um", 0) / 1e6;
      m.rate_m_per_s = n.Number("rate_um_s", 0) / 1e6;
      m.step_m = n.Number("step_um", 0) / 1e6;
      m.step_period_s = n.Positive("step_period_s", 1);
      m.start_s = n.Number("start_s", 0);
      return m;
    }
    if (type == "vibration") {
      n.ExpectObject({"type", "amplitude_um", "frequency_hz", "phase_deg"});
      VibrationMotion m;
      m.amplitude_m = n.Vector<3>("amplitude_um", Eigen::Vector3d::Zero()) / 1e6;
      m.frequency_hz = n.NonNegative("frequency_hz", 0);
      m.phase_rad = n.Number("phase_deg", 0) * kDeg;
      return m;
    }
  }
  n.At("type").Fail("expected one of static, waypoints, rectangle, circle, opening, rotation, "
                    "goniometer, vibration; got \"" + type + "\"");
}

std::vector<Motion> ParseMotions(const Node& parent, const std::string& key,
                                 const ScenarioOverrides& overrides) {
  std::vector<Motion> motions;
  if (!parent.Has(key)) return motions;
  const Node list = parent.At(key);
  const std::size_t count = list.ExpectArray();
  for (std::size_t i = 0; i < count; ++i) {
    motions.push_back(ParseMotion(list.Item(i), overrides));
    try {
      CheckMotion(motions.back());
    } catch (const InvalidArgument& e) {
      list.Item(i).Fail(std::string(WithoutLocation(e.what())));
    }
  }
  return motions;
}

// A table of (key, field, scale) for the generators' option structs.
struct Field {
  const char* key;
  double* value;
  double scale;
};

void ParseFields(const Node& options, std::initializer_list<Field> fields,
                 std::initializer_list<std::pair<const char*, int*>> ints = {},
                 std::uint64_t* seed = nullptr) {
  if (!options.value().is_object()) options.Fail("expected an object");
  std::set<std::string> known;
  for (const Field& f : fields) known.insert(f.key);
  for (const auto& [key, ptr] : ints) known.insert(key);
  if (seed) known.insert("seed");
  for (auto it = options.value().begin(); it != options.value().end(); ++it) {
    if (!known.count(it.key())) options.At(it.key()).Fail("unknown option");
  }
  for (const Field& f : fields) {
    if (options.Has(f.key)) *f.value = options.Positive(f.key, 0) * f.scale;
  }
  for (const auto& [key, ptr] : ints) *ptr = options.Integer(key, *ptr, 1, 1 << 20);
  if (seed) *seed = options.Seed("seed", *seed);
}

template <typename Options>
void CheckOptions(const Node& node, const Options& options, const char* what) {
  if (!options.Check()) node.Fail(std::string("invalid ") + what + " options");
}

struct GeneratedBody {
  std::string suffix;
  TriangleMesh mesh;
  double opening_sign = 0;  // gripper arms: -1 left, +1 right
};

// Triangles and work of a generator before it runs (generators.h gives the triangle counts),
// against what is left of the scenario's limits.
void CheckGeneratorSize(const Node& options, double triangles, double work,
                        const ScenarioLimits& limits, long used_triangles) {
  const double left = static_cast<double>(limits.max_triangles - used_triangles);
  if (triangles > left) {
    options.Fail("would make about " + std::to_string(static_cast<long long>(triangles)) +
                 " triangles, over the scenario limit of " + std::to_string(limits.max_triangles) +
                 (used_triangles > 0 ? " for all bodies" : ""));
  }
  if (work > limits.max_generator_work) {
    options.Fail("would take about " + std::to_string(static_cast<long long>(work)) +
                 " steps, over the scenario limit of " +
                 std::to_string(static_cast<long long>(limits.max_generator_work)));
  }
}

std::vector<GeneratedBody> Generate(const Node& body, const std::string& generator,
                                    const ScenarioLimits& limits, long used_triangles) {
  const json empty = json::object();
  const Node options =
      body.Has("options") ? body.At("options") : Node(empty, body.ChildPath("options"), body.source());
  const bool has = body.Has("options");
  std::vector<GeneratedBody> out;
  if (generator == "gripper") {
    GripperOptions o;
    if (has) {
      ParseFields(options, {{"length_um", &o.length_m, kUm}, {"tip_width_um", &o.tip_width_m, kUm},
                            {"base_width_um", &o.base_width_m, kUm}, {"thickness_um", &o.thickness_m, kUm},
                            {"gap_um", &o.gap_m, kUm}, {"jaw_length_um", &o.jaw_length_m, kUm},
                            {"flare_um", &o.flare_m, kUm}});
      CheckOptions(options, o, "gripper");
    }
    GripperModel g = MakeGripper(o);
    out.push_back({"_left", std::move(g.left_arm), -1});
    out.push_back({"_right", std::move(g.right_arm), +1});
  } else if (generator == "cantilever") {
    CantileverOptions o;
    if (has) {
      ParseFields(options, {{"beam_length_um", &o.beam_length_m, kUm}, {"beam_width_um", &o.beam_width_m, kUm},
                            {"beam_thickness_um", &o.beam_thickness_m, kUm}, {"tip_height_um", &o.tip_height_m, kUm},
                            {"tip_base_um", &o.tip_base_m, kUm}, {"tip_setback_um", &o.tip_setback_m, kUm},
                            {"chip_length_um", &o.chip_length_m, kUm}, {"chip_width_um", &o.chip_width_m, kUm},
                            {"chip_thickness_um", &o.chip_thickness_m, kUm}, {"chip_below_um", &o.chip_below_m, kUm}});
      CheckOptions(options, o, "cantilever");
    }
    out.push_back({"", MakeCantilever(o), 0});
  } else if (generator == "probe") {
    ProbeOptions o;
    if (has) {
      ParseFields(options, {{"shank_diameter_um", &o.shank_diameter_m, kUm}, {"tip_radius_um", &o.tip_radius_m, kUm},
                            {"taper_length_um", &o.taper_length_m, kUm}, {"length_um", &o.length_m, kUm}},
                  {{"segments", &o.segments}, {"tip_rings", &o.tip_rings}});
      CheckOptions(options, o, "probe");
    }
    const double triangles = 2.0 * o.segments * (o.tip_rings + 4);
    CheckGeneratorSize(options, triangles, triangles, limits, used_triangles);
    out.push_back({"", MakeProbe(o), 0});
  } else if (generator == "sphere") {
    SphereOptions o;
    if (has) {
      ParseFields(options, {{"diameter_um", &o.diameter_m, kUm}}, {{"frequency", &o.frequency}});
      CheckOptions(options, o, "sphere");
    }
    const double triangles = 20.0 * o.frequency * o.frequency;
    CheckGeneratorSize(options, triangles, triangles, limits, used_triangles);
    out.push_back({"", MakeSphere(o), 0});
  } else if (generator == "pollen") {
    PollenOptions o;
    if (has) {
      ParseFields(options, {{"diameter_um", &o.diameter_m, kUm}, {"ridge_height_um", &o.ridge_height_m, kUm},
                            {"ridge_width_um", &o.ridge_width_m, kUm}},
                  {{"cells", &o.cells}, {"frequency", &o.frequency}}, &o.seed);
      CheckOptions(options, o, "pollen");
    }
    const double triangles = 20.0 * o.frequency * o.frequency;
    CheckGeneratorSize(options, triangles, triangles / 2 * o.cells, limits, used_triangles);
    out.push_back({"", MakePollen(o), 0});
  } else if (generator == "specimen") {
    SpecimenOptions o;
    if (has) {
      ParseFields(options, {{"size_x_um", &o.size_x_m, kUm}, {"size_y_um", &o.size_y_m, kUm},
                            {"thickness_um", &o.thickness_m, kUm}, {"spacing_um", &o.spacing_m, kUm},
                            {"min_bump_height_um", &o.min_bump_height_m, kUm},
                            {"max_bump_height_um", &o.max_bump_height_m, kUm},
                            {"min_bump_sigma_um", &o.min_bump_sigma_m, kUm},
                            {"max_bump_sigma_um", &o.max_bump_sigma_m, kUm},
                            {"roughness_um", &o.roughness_m, kUm}},
                  {{"bumps", &o.bumps}}, &o.seed);
      CheckOptions(options, o, "specimen");
    }
    const double points = (std::ceil(o.size_x_m / o.spacing_m) + 1) * (std::ceil(o.size_y_m / o.spacing_m) + 1);
    CheckGeneratorSize(options, 2 * points, points * std::max(o.bumps, 1), limits, used_triangles);
    out.push_back({"", MakeSpecimen(o), 0});
  } else if (generator == "relief") {
    ReliefOptions o;
    if (has) {
      static const std::pair<const char*, ReliefKind> kKinds[] = {
          {"flat", ReliefKind::kFlat}, {"steps", ReliefKind::kSteps},
          {"sphere", ReliefKind::kSphere}, {"groove", ReliefKind::kGroove}};
      const std::string kind = options.String("kind", "steps");
      const auto it = std::find_if(std::begin(kKinds), std::end(kKinds),
                                   [&](const auto& k) { return kind == k.first; });
      if (it == std::end(kKinds)) options.At("kind").Fail("expected flat, steps, sphere or groove");
      o.kind = it->second;
      // The cap height (> 0) stands for the signed centre height in the file.
      double cap_m = o.sphere_radius_m + o.sphere_centre_z_m;
      json rest = options.value();
      if (rest.is_object()) rest.erase("kind");
      ParseFields(Node(rest, options.path(), options.source()),
                  {{"size_um", &o.size_m, kUm}, {"thickness_um", &o.thickness_m, kUm},
                   {"spacing_um", &o.spacing_m, kUm}, {"step_height_um", &o.step_height_m, kUm},
                   {"sphere_radius_um", &o.sphere_radius_m, kUm}, {"sphere_cap_height_um", &cap_m, kUm},
                   {"groove_width_um", &o.groove_width_m, kUm}, {"groove_wall_deg", &o.groove_wall_deg, 1.0}});
      o.sphere_centre_z_m = cap_m - o.sphere_radius_m;
      CheckOptions(options, o, "relief");
    }
    const double cells = std::pow(std::ceil(o.size_m / o.spacing_m) + 1, 2);
    CheckGeneratorSize(options, 2 * cells, cells * 3, limits, used_triangles);
    out.push_back({"", MakeRelief(o), 0});
  } else {
    body.At("generator").Fail("expected one of gripper, cantilever, probe, sphere, pollen, "
                              "specimen, relief; got \"" + generator + "\"");
  }
  return out;
}

// A body's surface texture (scene.h BodyTexture): {"amplitude", "grain_um", "seed"}.
BodyTexture ParseBodyTexture(const Node& n) {
  n.ExpectObject({"amplitude", "grain_um", "seed"});
  BodyTexture t;
  t.amplitude = n.NonNegative("amplitude", t.amplitude);
  if (t.amplitude >= 1) n.At("amplitude").Fail("expected a number in [0, 1)");
  t.grain_size_m = n.Positive("grain_um", t.grain_size_m / kUm) / 1e6;
  t.seed = n.Seed("seed", t.seed);
  return t;
}

void ParseBodies(const Node& root, const std::filesystem::path& base_dir,
                 const ScenarioOverrides& overrides, Scene* scene) {
  if (!root.Has("bodies")) root.Fail("missing \"bodies\" (an array, may be empty)");
  const Node list = root.At("bodies");
  const std::size_t count = list.ExpectArray();
  long used_triangles = 0;
  for (std::size_t i = 0; i < count; ++i) {
    const Node b = list.Item(i);
    b.ExpectObject({"name", "stl", "stl_unit", "generator", "options", "yield", "texture", "pose",
                    "trajectory", "local", "opening", "smooth_shading"});
    const std::string name = b.String("name", "body" + std::to_string(i));
    const double yield = b.NonNegative("yield", 0.5);
    const bool smooth_shading = b.Bool("smooth_shading", false);
    const BodyTexture texture = b.Has("texture") ? ParseBodyTexture(b.At("texture")) : BodyTexture();
    const SE3 pose = b.Has("pose") ? ParsePose(b.At("pose")) : SE3();
    const std::vector<Motion> base = ParseMotions(b, "trajectory", overrides);
    const std::vector<Motion> local = ParseMotions(b, "local", overrides);

    std::vector<GeneratedBody> parts;
    if (b.Has("stl") == b.Has("generator")) b.Fail("expected exactly one of \"stl\" and \"generator\"");
    if (b.Has("stl")) {
      const std::filesystem::path file = base_dir / b.String("stl", "");
      const std::string unit = b.String("stl_unit", "m");
      double scale = 1;
      if (unit == "mm") {
        scale = 1e-3;
      } else if (unit == "um") {
        scale = 1e-6;
      } else if (unit != "m") {
        b.At("stl_unit").Fail("expected \"m\", \"mm\" or \"um\"");
      }
      StlReadResult stl;
      try {
        stl = ReadStl(file);
      } catch (const IoError& e) {
        internal::ThrowIoError(__FILE__, __LINE__,
                               *b.source() + ": " + b.ChildPath("stl") + ": " + std::string(WithoutLocation(e.what())));
      } catch (const InvalidArgument& e) {
        internal::ThrowIoError(__FILE__, __LINE__,
                               *b.source() + ": " + b.ChildPath("stl") + ": " + std::string(WithoutLocation(e.what())));
      }
      for (const std::string& w : stl.warnings) LogWarning(file.string() + ": " + w);
      if (stl.mesh.empty()) {
        internal::ThrowIoError(__FILE__, __LINE__, *b.source() + ": " + b.ChildPath("stl") + ": " +
                                                       file.string() + ": no triangles");
      }
      for (Eigen::Vector3d& p : stl.mesh.vertices) p *= scale;
      parts.push_back({"", std::move(stl.mesh), 0});
    } else {
      parts = Generate(b, b.String("generator", ""), overrides.limits, used_triangles);
    }
    for (const GeneratedBody& part : parts) used_triangles += static_cast<long>(part.mesh.triangles.size());
    if (used_triangles > overrides.limits.max_triangles) {
      b.Fail("the bodies have " + std::to_string(used_triangles) + " triangles, over the scenario limit of " +
             std::to_string(overrides.limits.max_triangles));
    }
    if (b.Has("opening") && parts.size() != 2) b.At("opening").Fail("only the gripper generator opens");

    for (GeneratedBody& part : parts) {
      SceneBody body;
      body.name = name + part.suffix;
      body.mesh = std::make_shared<const TriangleMesh>(std::move(part.mesh));
      body.yield = yield;
      body.texture = texture;
      body.smooth_shading = smooth_shading;
      for (const Motion& m : base) body.trajectory.Then(m);
      body.trajectory.Then(StaticMotion{pose});
      for (const Motion& m : local) body.trajectory.Then(m);
      if (b.Has("opening")) {
        const Node o = b.At("opening");
        o.ExpectObject({"profile", "amplitude_um", "period_s", "rate_um_s", "start_s"});
        json with_type = o.value();
        with_type["type"] = "opening";
        with_type["axis"] = {part.opening_sign, 0.0, 0.0};
        Motion m = ParseMotion(Node(with_type, o.path(), o.source()), overrides);
        body.trajectory.Then(m);
      }
      scene->bodies.push_back(std::move(body));
    }
  }
}

double Probability(const Node& n) {
  const double p = n.NonNegative("probability", 0);
  if (p > 1) n.At("probability").Fail("expected a number in [0, 1]");
  return p;
}

std::vector<ScheduledScanFault> ParseFaultSchedule(const Node& list) {
  std::vector<ScheduledScanFault> schedule;
  const std::size_t count = list.ExpectArray();
  for (std::size_t i = 0; i < count; ++i) {
    const Node item = list.Item(i);
    item.ExpectObject({"scan", "kind"});
    if (!item.Has("scan") || !item.Has("kind")) item.Fail("expected {\"scan\": index, \"kind\": name}");
    ScheduledScanFault fault;
    fault.scan = item.Seed("scan", 0);
    try {
      fault.kind = ParseScanFaultKind(item.String("kind", ""));
    } catch (const InvalidArgument& e) {
      item.At("kind").Fail(WithoutLocation(e.what()));
    }
    schedule.push_back(fault);
  }
  return schedule;
}

// The "faults" object (scenario.h); the black level defaults to the microscope's brightness.
ScanFaultOptions ParseFaults(const Node& n, double brightness_counts) {
  n.ExpectObject({"seed", "black_level_counts", "schedule", "dropped_lines", "region_timeout",
                  "partial_scan", "charging_burst", "beam_blanked"});
  ScanFaultOptions o;
  o.seed = n.Seed("seed", o.seed);
  o.black_level_counts = n.NonNegative("black_level_counts", brightness_counts);
  if (n.Has("schedule")) o.schedule = ParseFaultSchedule(n.At("schedule"));
  if (n.Has("dropped_lines")) {
    const Node d = n.At("dropped_lines");
    d.ExpectObject({"probability", "fraction", "burst_lines"});
    o.dropped_lines.probability = Probability(d);
    o.dropped_lines.fraction = d.Positive("fraction", o.dropped_lines.fraction);
    o.dropped_lines.burst_lines = d.Integer("burst_lines", o.dropped_lines.burst_lines, 1, 1 << 20);
  }
  if (n.Has("region_timeout")) {
    const Node d = n.At("region_timeout");
    d.ExpectObject({"probability", "timeout_ms"});
    o.region_timeout.probability = Probability(d);
    o.region_timeout.timeout_s = d.NonNegative("timeout_ms", o.region_timeout.timeout_s * 1e3) / 1e3;
  }
  if (n.Has("partial_scan")) {
    const Node d = n.At("partial_scan");
    d.ExpectObject({"probability", "min_kept", "max_kept"});
    o.partial_scan.probability = Probability(d);
    o.partial_scan.min_kept = d.NonNegative("min_kept", o.partial_scan.min_kept);
    o.partial_scan.max_kept = d.NonNegative("max_kept", o.partial_scan.max_kept);
  }
  if (n.Has("charging_burst")) {
    const Node d = n.At("charging_burst");
    d.ExpectObject({"probability", "duration_s", "ramp_s", "gain", "offset_counts", "blob_counts",
                    "blob_radius_px"});
    ChargingBurstFault& c = o.charging_burst;
    c.probability = Probability(d);
    c.duration_s = d.Positive("duration_s", c.duration_s);
    c.ramp_s = d.NonNegative("ramp_s", c.ramp_s);
    c.gain = d.Number("gain", c.gain);
    c.offset_counts = d.Number("offset_counts", c.offset_counts);
    c.blob_counts = d.NonNegative("blob_counts", c.blob_counts);
    c.blob_radius_px = d.Positive("blob_radius_px", c.blob_radius_px);
  }
  if (n.Has("beam_blanked")) {
    const Node d = n.At("beam_blanked");
    d.ExpectObject({"probability", "noise_counts"});
    o.beam_blanked.probability = Probability(d);
    o.beam_blanked.noise_counts = d.NonNegative("noise_counts", o.beam_blanked.noise_counts);
  }
  const std::string problem = o.Problem();
  if (!problem.empty()) n.Fail(problem);
  return o;
}

}  // namespace

ScanRequest Scenario::FrameRequest() const {
  const int w = Width(scene.camera), h = Height(scene.camera);
  ScanRequest request = ScanRequest::FullFrame(w, h, dwell_s, sem.nominal_step);
  request.field_origin_x = sem.nominal_origin_x;
  request.field_origin_y = sem.nominal_origin_y;
  if (!regions.empty()) request.regions = regions;
  return request;
}

Scenario ParseScenario(std::string_view json_text, std::string_view source_name,
                       const std::filesystem::path& base_dir, const ScenarioOverrides& overrides) {
  const std::string source(source_name);
  json doc;
  try {
    doc = json::parse(json_text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number like 1e999
    SEMVIS_CHECK(false, source << ": not valid JSON: " << e.what());
  }
  const Node root(doc, "", &source);
  root.ExpectObject({"description", "microscope", "contrast", "substrate", "drift", "charging",
                     "sequence", "faults", "bodies"});
  Scenario s;
  s.description = root.String("description", "");

  // Microscope.
  if (!root.Has("microscope")) root.Fail("missing \"microscope\"");
  const Node mic = root.At("microscope");
  mic.ExpectObject({"magnification", "working_distance_mm", "width", "height", "projection",
                    "dwell_ns", "beam_current_pa", "beam_energy_kv", "detector_noise_se",
                    "brightness", "contrast", "bit_depth", "shot_noise", "seed", "optics"});
  if (!mic.Has("magnification")) mic.Fail("missing \"magnification\"");
  const double magnification = mic.Positive("magnification", 0);
  const double wd_m = mic.Positive("working_distance_mm", 10) / 1e3;
  const int width = mic.Integer("width", 512, 1, 16384);
  const int height = mic.Integer("height", 512, 1, 16384);
  const std::string projection_name = mic.String("projection", "perspective");
  Projection projection = Projection::kPerspective;
  if (projection_name == "parallel") {
    projection = Projection::kParallel;
  } else if (projection_name == "auto") {
    projection = Projection::kAuto;
  } else if (projection_name != "perspective") {
    mic.At("projection").Fail("expected \"perspective\", \"parallel\" or \"auto\"");
  }
  if (mic.Has("optics")) {
    const Node o = mic.At("optics");
    o.ExpectObject({"lambda_per_m", "offset_mm", "aperture_half_angle_mrad"});
    s.optics.lambda_per_m = o.Positive("lambda_per_m", s.optics.lambda_per_m);
    s.optics.offset_m = o.Number("offset_mm", s.optics.offset_m * 1e3) / 1e3;
    s.optics.aperture_half_angle_rad =
        o.Positive("aperture_half_angle_mrad", s.optics.aperture_half_angle_rad * 1e3) / 1e3;
  }
  if (wd_m + s.optics.offset_m <= 0) mic.Fail("working distance + optics offset must be > 0");
  s.scene = MakeEmptyScene(s.optics, magnification, wd_m, width, height, projection);
  s.dwell_s = overrides.dwell_s.value_or(mic.Positive("dwell_ns", 500) / 1e9);
  NoiseOptions& noise = s.sem.noise;
  noise.beam_current_a = mic.Positive("beam_current_pa", noise.beam_current_a * 1e12) / 1e12;
  s.sem.beam_energy_ev = mic.Positive("beam_energy_kv", 20) * 1e3;
  noise.detector_noise_se = mic.NonNegative("detector_noise_se", noise.detector_noise_se);
  noise.offset_counts = mic.Number("brightness", noise.offset_counts);
  noise.gain_counts_per_yield = mic.Positive("contrast", noise.gain_counts_per_yield);
  noise.bit_depth = mic.Integer("bit_depth", 16, 8, 16);
  if (noise.bit_depth != 8 && noise.bit_depth != 16) mic.At("bit_depth").Fail("expected 8 or 16");
  noise.shot_noise = mic.Bool("shot_noise", true);
  s.sem.seed = overrides.seed.value_or(mic.Seed("seed", 1));

  // Contrast.
  if (root.Has("contrast")) {
    const Node c = root.At("contrast");
    c.ExpectObject({"tilt_exponent", "max_tilt_deg", "edge_gain", "edge_decay_px",
                    "edge_max_distance_px", "sharp_edges", "sharp_edge_angle_deg",
                    "detector_shading", "detector_direction", "blur_sigma_px", "blur_sigma_nm",
                    "background_yield"});
    ContrastOptions& o = s.sem.contrast;
    o.tilt_exponent = c.NonNegative("tilt_exponent", o.tilt_exponent);
    o.max_tilt_rad = c.NonNegative("max_tilt_deg", o.max_tilt_rad / kDeg) * kDeg;
    o.edge_gain = c.NonNegative("edge_gain", o.edge_gain);
    o.edge_decay_px = c.Positive("edge_decay_px", o.edge_decay_px);
    o.edge_max_distance_px = c.Positive("edge_max_distance_px", o.edge_max_distance_px);
    o.sharp_edges = c.Bool("sharp_edges", o.sharp_edges);
    o.sharp_edge_angle_rad = c.Positive("sharp_edge_angle_deg", o.sharp_edge_angle_rad / kDeg) * kDeg;
    o.detector_shading = c.NonNegative("detector_shading", o.detector_shading);
    o.detector_direction = c.UnitVector("detector_direction", o.detector_direction);
    o.blur_sigma_px = c.NonNegative("blur_sigma_px", o.blur_sigma_px);
    o.blur_sigma_m = c.NonNegative("blur_sigma_nm", o.blur_sigma_m * 1e9) / 1e9;
    o.background_yield = c.NonNegative("background_yield", o.background_yield);
    if (!o.Check()) c.Fail("invalid contrast settings (max_tilt_deg < 90, edge_max_distance_px "
                           "in 1..64, blur_sigma_px <= 16)");
  }

  // Substrate, drift, charging.
  if (root.Has("substrate")) {
    const Node n = root.At("substrate");
    n.ExpectObject({"enabled", "offset_um", "yield", "texture", "grain_um", "seed"});
    Substrate& o = s.scene.substrate;
    o.enabled = n.Bool("enabled", o.enabled);
    o.offset_m = n.Number("offset_um", o.offset_m / kUm) / 1e6;
    o.yield = n.NonNegative("yield", o.yield);
    o.texture_amplitude = n.NonNegative("texture", o.texture_amplitude);
    if (o.texture_amplitude >= 1) n.At("texture").Fail("expected a number in [0, 1)");
    o.grain_size_m = n.Positive("grain_um", o.grain_size_m / kUm) / 1e6;
    o.seed = n.Seed("seed", o.seed);
  }
  if (root.Has("drift")) {
    const Node n = root.At("drift");
    n.ExpectObject({"velocity_nm_per_min", "rotation_deg_per_min", "vibration_amplitude_nm",
                    "vibration_frequency_hz", "vibration_phase_deg", "line_jitter_px"});
    DriftModel& o = s.scene.drift;
    o.velocity_m_per_s = n.Vector<2>("velocity_nm_per_min", o.velocity_m_per_s * 60e9) / 60e9;
    o.rotation_rad_per_s = n.Number("rotation_deg_per_min", o.rotation_rad_per_s * 60 / kDeg) * kDeg / 60;
    o.vibration_amplitude_m = n.Vector<2>("vibration_amplitude_nm", o.vibration_amplitude_m * 1e9) / 1e9;
    o.vibration_frequency_hz = n.NonNegative("vibration_frequency_hz", o.vibration_frequency_hz);
    o.vibration_phase_rad = n.Number("vibration_phase_deg", 0) * kDeg;
    o.line_jitter_px = n.NonNegative("line_jitter_px", o.line_jitter_px);
    if (o.line_jitter_px > 16) n.At("line_jitter_px").Fail("expected a number in [0, 16]");
  }
  if (root.Has("charging")) {
    const Node n = root.At("charging");
    n.ExpectObject({"enabled", "gain_amplitude", "offset_amplitude", "time_scale_s", "seed"});
    ChargingModel& o = s.scene.charging;
    o.enabled = n.Bool("enabled", true);
    o.gain_amplitude = n.NonNegative("gain_amplitude", o.gain_amplitude);
    if (o.gain_amplitude >= 1) n.At("gain_amplitude").Fail("expected a number in [0, 1)");
    o.offset_amplitude = n.NonNegative("offset_amplitude", o.offset_amplitude);
    o.time_scale_s = n.Positive("time_scale_s", o.time_scale_s);
    o.seed = n.Seed("seed", o.seed);
  }

  // Sequence.
  if (root.Has("sequence")) {
    const Node n = root.At("sequence");
    n.ExpectObject({"frames", "frame_interval_s", "regions"});
    s.frames = n.Integer("frames", 1, 1, 1000000);
    s.frame_interval_s = n.NonNegative("frame_interval_s", 0);
    if (n.Has("regions")) {
      const Node list = n.At("regions");
      const std::size_t count = list.ExpectArray();
      for (std::size_t i = 0; i < count; ++i) {
        const Node r = list.Item(i);
        if (!r.value().is_array() || r.value().size() != 4) r.Fail("expected [u0, v0, width, height]");
        int v[4];
        for (int k = 0; k < 4; ++k) {
          const Node x = r.Item(k);
          if (!x.value().is_number_integer()) x.Fail("expected an integer");
          v[k] = x.value().get<int>();
        }
        if (v[0] < 0 || v[1] < 0 || v[2] <= 0 || v[3] <= 0 || v[0] + v[2] > width || v[1] + v[3] > height) {
          r.Fail("region outside the " + std::to_string(width) + "x" + std::to_string(height) + " image");
        }
        s.regions.push_back(ScanRegion{v[0], v[1], v[2], v[3], s.dwell_s});
      }
    }
  }
  // The black level is the detector offset (brightness) also when faults come from elsewhere.
  s.faults.black_level_counts = std::max(0.0, noise.offset_counts);
  if (root.Has("faults")) s.faults = ParseFaults(root.At("faults"), s.faults.black_level_counts);
  if (overrides.frames) {
    SEMVIS_CHECK(*overrides.frames >= 1, "frames must be >= 1, got " << *overrides.frames);
    s.frames = *overrides.frames;
  }

  ParseBodies(root, base_dir, overrides, &s.scene);
  s.scene.Check();
  SEMVIS_CHECK(s.sem.Check(), source << ": invalid microscope settings");
  const double q = QuantizeDwell(s.dwell_s, s.sem.capabilities);
  if (std::abs(q - s.dwell_s) > 1e-9 * s.dwell_s) {
    SEMVIS_CHECK(s.dwell_s >= s.sem.capabilities.min_dwell_s * (1 - 1e-9) &&
                     s.dwell_s <= s.sem.capabilities.max_dwell_s * (1 + 1e-9),
                 source << ": microscope.dwell_ns: " << s.dwell_s * 1e9 << " ns is outside the "
                        << s.sem.capabilities.min_dwell_s * 1e9 << " .. "
                        << s.sem.capabilities.max_dwell_s * 1e9 << " ns of the scan controller");
    LogWarning(source + ": microscope.dwell_ns: " + std::to_string(s.dwell_s * 1e9) +
               " ns quantized to " + std::to_string(q * 1e9) + " ns");
    s.dwell_s = q;
    for (ScanRegion& r : s.regions) r.dwell_s = q;
  }
  return s;
}

Scenario ReadScenario(const std::filesystem::path& path, const ScenarioOverrides& overrides) {
  const std::string text = ReadFile(path, 64u << 20);
  return ParseScenario(text, path.string(), path.parent_path(), overrides);
}

}  // namespace semvis
