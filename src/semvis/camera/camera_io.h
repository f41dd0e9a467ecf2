// Camera and pose files (JSON). Formats (exact):
//   camera: {"model": "perspective", "fu":..., "fv":..., "s":..., "u0":..., "v0":...,
//            "width":..., "height":...}   (pixels)
//           {"model": "parallel", "k":..., "s":..., "u0":..., "v0":..., "width":...,
//            "height":...}                 (k in pixels per metre)
//   pose:   {"rotation": [[r00,r01,r02],[r10,r11,r12],[r20,r21,r22]], "translation": [x,y,z]}
//           or {"rotation_vector": [wx,wy,wz], "translation": [...]}; camera_from_model,
//           metres, radians.
// Errors (InvalidArgument) name the source and the JSON path: "cam.json: fu: expected a
// positive number"; a camera's unknown keys are errors ("cam.json: u_0: unknown key"). Unreadable/unwritable files throw IoError. Writes are atomic.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

#include "semvis/camera/camera.h"
#include "semvis/lie/se3.h"

namespace semvis {

std::string CameraToJson(const Camera& camera);
Camera CameraFromJson(std::string_view text, std::string_view source);
Camera ReadCameraFile(const std::filesystem::path& path);
void WriteCameraFile(const std::filesystem::path& path, const Camera& camera);

std::string PoseToJson(const SE3& pose);
SE3 PoseFromJson(std::string_view text, std::string_view source);
SE3 ReadPoseFile(const std::filesystem::path& path);

}  // namespace semvis
