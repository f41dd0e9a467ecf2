#include "semvis/camera/camera_io.h"

#include <cmath>
#include <initializer_list>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

using nlohmann::json;

constexpr std::size_t kMaxJsonBytes = 1 << 20;

const json& Member(const json& object, const char* key, const std::string& where) {
  SEMVIS_CHECK(object.is_object(), where << ": expected a JSON object");
  const auto it = object.find(key);
  SEMVIS_CHECK(it != object.end(), where << ": " << key << ": missing");
  return *it;
}

double FiniteNumber(const json& value, const std::string& where, const std::string& path) {
  SEMVIS_CHECK(value.is_number(), where << ": " << path << ": expected a number");
  const double x = value.get<double>();
  SEMVIS_CHECK(std::isfinite(x), where << ": " << path << ": expected a finite number");
  return x;
}

double PositiveNumber(const json& object, const char* key, const std::string& where) {
  const json& value = Member(object, key, where);
  SEMVIS_CHECK(value.is_number(), where << ": " << key << ": expected a positive number");
  const double x = value.get<double>();
  SEMVIS_CHECK(std::isfinite(x) && x > 0, where << ": " << key << ": expected a positive number");
  return x;
}

double Number(const json& object, const char* key, const std::string& where) {
  return FiniteNumber(Member(object, key, where), where, key);
}

// Skew is 0 for every SEM we know of; files may leave it out.
double OptionalNumber(const json& object, const char* key, const std::string& where) {
  return object.contains(key) ? Number(object, key, where) : 0.0;
}

int PositiveInt(const json& object, const char* key, const std::string& where) {
  const json& value = Member(object, key, where);
  const bool ok = value.is_number_integer() && value.get<long long>() > 0 &&
                  value.get<long long>() <= std::numeric_limits<int>::max();
  SEMVIS_CHECK(ok, where << ": " << key << ": expected a positive integer");
  return static_cast<int>(value.get<long long>());
}

Eigen::Vector3d Vector3(const json& object, const char* key, const std::string& where) {
  const json& value = Member(object, key, where);
  SEMVIS_CHECK(value.is_array() && value.size() == 3,
               where << ": " << key << ": expected an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    v(i) = FiniteNumber(value[i], where, std::string(key) + "[" + std::to_string(i) + "]");
  }
  return v;
}

// A typo ("u_0") would otherwise leave a field at its default without a word.
void CheckKeys(const json& object, std::initializer_list<std::string_view> keys,
               const std::string& where) {
  for (const auto& [key, value] : object.items()) {
    bool known = false;
    for (std::string_view k : keys) known = known || key == k;
    SEMVIS_CHECK(known, where << ": " << key << ": unknown key");
  }
}

json Parse(std::string_view text, std::string_view source) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {  // parse_error, or out_of_range for 1e999
    // Drop nlohmann's "[json.exception.parse_error.101] " tag, keep line and column.
    const std::string what = e.what();
    const auto tag_end = what.find("] ");
    SEMVIS_CHECK(false, source << ": not valid JSON: "
                               << (tag_end == std::string::npos ? what : what.substr(tag_end + 2)));
  }
  return json();  // not reached
}

}  // namespace

json CameraToJsonValue(const Camera& camera) {
  if (const auto* p = std::get_if<PerspectiveCamera>(&camera)) {
    return json{{"model", "perspective"}, {"fu", p->fu},       {"fv", p->fv},
                {"s", p->s},              {"u0", p->u0},       {"v0", p->v0},
                {"width", p->width},      {"height", p->height}};
  }
  const auto& c = std::get<ParallelCamera>(camera);
  return json{{"model", "parallel"}, {"k", c.k},         {"s", c.s},
              {"u0", c.u0},          {"v0", c.v0},       {"width", c.width},
              {"height", c.height}};
}

Camera CameraFromJsonValue(const json& value, const std::string& where) {
  const json& model = Member(value, "model", where);
  SEMVIS_CHECK(model.is_string(),
               where << ": model: expected \"perspective\" or \"parallel\"");
  const std::string name = model.get<std::string>();
  if (name == "perspective") {
    CheckKeys(value, {"model", "fu", "fv", "s", "u0", "v0", "width", "height"}, where);
    PerspectiveCamera cam;
    cam.fu = PositiveNumber(value, "fu", where);
    cam.fv = PositiveNumber(value, "fv", where);
    cam.s = OptionalNumber(value, "s", where);
    cam.u0 = Number(value, "u0", where);
    cam.v0 = Number(value, "v0", where);
    cam.width = PositiveInt(value, "width", where);
    cam.height = PositiveInt(value, "height", where);
    return cam;
  }
  SEMVIS_CHECK(name == "parallel", where << ": model: expected \"perspective\" or \"parallel\", got \""
                                         << name << "\"");
  CheckKeys(value, {"model", "k", "s", "u0", "v0", "width", "height"}, where);
  ParallelCamera cam;
  cam.k = PositiveNumber(value, "k", where);
  cam.s = OptionalNumber(value, "s", where);
  cam.u0 = Number(value, "u0", where);
  cam.v0 = Number(value, "v0", where);
  cam.width = PositiveInt(value, "width", where);
  cam.height = PositiveInt(value, "height", where);
  return cam;
}

json PoseToJsonValue(const SE3& pose) {
  const Eigen::Matrix3d& r = pose.rotation();
  const Eigen::Vector3d& t = pose.translation();
  json rows = json::array();
  for (int i = 0; i < 3; ++i) rows.push_back(json::array({r(i, 0), r(i, 1), r(i, 2)}));
  return json{{"rotation", rows}, {"translation", json::array({t.x(), t.y(), t.z()})}};
}

SE3 PoseFromJsonValue(const json& value, const std::string& where) {
  SEMVIS_CHECK(value.is_object(), where << ": expected a JSON object");
  const bool has_matrix = value.contains("rotation");
  const bool has_vector = value.contains("rotation_vector");
  SEMVIS_CHECK(has_matrix != has_vector,
               where << ": expected exactly one of \"rotation\" and \"rotation_vector\"");
  const Eigen::Vector3d translation = Vector3(value, "translation", where);
  if (has_vector) {
    const Eigen::Vector3d w = Vector3(value, "rotation_vector", where);
    const SO3 rotation = SO3::Exp(w);
    // Above about 1e154 rad, angle^2 overflows inside Exp and the matrix is NaN.
    SEMVIS_CHECK(rotation.matrix().allFinite(), where << ": rotation_vector: angle " << w.stableNorm()
                                                      << " rad is too large");
    return SE3(rotation, translation);
  }

  const json& rows = value["rotation"];
  SEMVIS_CHECK(rows.is_array() && rows.size() == 3,
               where << ": rotation: expected 3 rows of 3 numbers");
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i) {
    SEMVIS_CHECK(rows[i].is_array() && rows[i].size() == 3,
                 where << ": rotation[" << i << "]: expected 3 numbers");
    for (int j = 0; j < 3; ++j) {
      r(i, j) = FiniteNumber(rows[i][j], where,
                             "rotation[" + std::to_string(i) + "][" + std::to_string(j) + "]");
    }
  }
  try {
    return SE3(SO3::FromMatrix(r, 1e-6), translation);
  } catch (const InvalidArgument& e) {
    // SO3's own message carries a source location; keep only its description.
    const std::string what = e.what();
    const auto colon = what.find(": ");
    SEMVIS_CHECK(false, where << ": rotation: "
                              << (colon == std::string::npos ? what : what.substr(colon + 2)));
  }
  return SE3();  // not reached
}

std::string CameraToJson(const Camera& camera) { return CameraToJsonValue(camera).dump(2) + "\n"; }

Camera CameraFromJson(std::string_view text, std::string_view source) {
  return CameraFromJsonValue(Parse(text, source), std::string(source));
}

Camera ReadCameraFile(const std::filesystem::path& path) {
  return CameraFromJson(ReadFile(path, kMaxJsonBytes), path.string());
}

void WriteCameraFile(const std::filesystem::path& path, const Camera& camera) {
  SEMVIS_CHECK(CheckCamera(camera), path.string() << ": refusing to write an invalid camera");
  WriteFileAtomic(path, CameraToJson(camera));
}

std::string PoseToJson(const SE3& pose) { return PoseToJsonValue(pose).dump(2) + "\n"; }

SE3 PoseFromJson(std::string_view text, std::string_view source) {
  return PoseFromJsonValue(Parse(text, source), std::string(source));
}

SE3 ReadPoseFile(const std::filesystem::path& path) {
  return PoseFromJson(ReadFile(path, kMaxJsonBytes), path.string());
}

}  // namespace semvis
