// libFuzzer entry: CameraFromJson on arbitrary bytes. A parsed camera must pass CheckCamera
// and survive CameraToJson -> CameraFromJson unchanged (nlohmann writes doubles that read
// back exactly); InvalidArgument is the only accepted error.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <variant>

#include "semvis/camera/camera_io.h"
#include "semvis/core/check.h"

namespace {

bool Same(const semvis::Camera& a, const semvis::Camera& b) {
  if (a.index() != b.index()) return false;
  if (const auto* p = std::get_if<semvis::PerspectiveCamera>(&a)) {
    const auto& q = std::get<semvis::PerspectiveCamera>(b);
    return p->fu == q.fu && p->fv == q.fv && p->s == q.s && p->u0 == q.u0 && p->v0 == q.v0 &&
           p->width == q.width && p->height == q.height;
  }
  const auto& p = std::get<semvis::ParallelCamera>(a);
  const auto& q = std::get<semvis::ParallelCamera>(b);
  return p.k == q.k && p.s == q.s && p.u0 == q.u0 && p.v0 == q.v0 && p.width == q.width &&
         p.height == q.height;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  semvis::Camera camera;
  try {
    camera = semvis::CameraFromJson(text, "fuzz.json");
  } catch (const semvis::InvalidArgument&) {
    return 0;
  }
  if (!semvis::CheckCamera(camera)) __builtin_trap();
  const semvis::Camera again = semvis::CameraFromJson(semvis::CameraToJson(camera), "again.json");
  if (!Same(camera, again)) __builtin_trap();
  return 0;
}
