// libFuzzer entry: PoseFromJson on arbitrary bytes. A parsed pose must be finite with an
// orthonormal rotation, and PoseToJson -> PoseFromJson must give it back (to 1e-12: the
// rotation is re-projected onto SO(3) when read); InvalidArgument is the only accepted error.
#include <Eigen/LU>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "semvis/camera/camera_io.h"
#include "semvis/core/check.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  semvis::SE3 pose;
  try {
    pose = semvis::PoseFromJson(text, "fuzz.json");
  } catch (const semvis::InvalidArgument&) {
    return 0;
  }
  const Eigen::Matrix3d& r = pose.rotation();
  if (!r.allFinite() || !pose.translation().allFinite()) __builtin_trap();
  if ((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-9) __builtin_trap();
  if (std::abs(r.determinant() - 1.0) > 1e-9) __builtin_trap();
  const semvis::SE3 again = semvis::PoseFromJson(semvis::PoseToJson(pose), "again.json");
  if ((again.rotation() - r).norm() > 1e-12) __builtin_trap();
  if (again.translation() != pose.translation()) __builtin_trap();
  return 0;
}
