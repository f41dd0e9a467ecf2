// nlohmann::json-level (de)serialisation of cameras and poses, for modules that embed them
// in their own JSON documents. Formats are described in camera_io.h. `where` prefixes error
// messages ("scene.json: camera"), which then read "<where>: <key>: <problem>".
#pragma once

#include <nlohmann/json_fwd.hpp>
#include <string>

#include "semvis/camera/camera.h"
#include "semvis/lie/se3.h"

namespace semvis {

nlohmann::json CameraToJsonValue(const Camera& camera);
// Throws InvalidArgument naming `where` and the key on a missing, non-finite or
// out-of-range field or an unknown model.
Camera CameraFromJsonValue(const nlohmann::json& value, const std::string& where);

nlohmann::json PoseToJsonValue(const SE3& pose);
// Accepts "rotation" (3x3 rows, a rotation within 1e-6) or "rotation_vector" (axis*angle,
// rad), and "translation" (metres). Throws InvalidArgument naming `where` and the key.
SE3 PoseFromJsonValue(const nlohmann::json& value, const std::string& where);

}  // namespace semvis
