// libFuzzer entry: ParseMeshPly on arbitrary bytes, then the write/read round trip: a parsed
// mesh is written by MeshPlyBytes in both formats and must read back bit for bit (the ASCII
// writer prints the shortest text that reads back exactly). InvalidArgument is the only
// accepted error.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/sfm/export.h"

namespace {

void CheckSame(const semvis::TriangleMesh& a, const semvis::TriangleMesh& b) {
  if (a.vertices != b.vertices || a.triangles != b.triangles) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  semvis::PlyReadOptions options;
  options.max_vertices = 4096;
  options.max_faces = 8192;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  semvis::TriangleMesh mesh;
  try {
    mesh = semvis::ParseMeshPly(bytes, "fuzz.ply", options);
  } catch (const semvis::InvalidArgument&) {
    return 0;
  }
  const semvis::TriangleMesh binary = semvis::ParseMeshPly(
      semvis::MeshPlyBytes(mesh, semvis::PlyFormat::kBinary), "binary.ply", options);
  CheckSame(mesh, binary);
  const semvis::TriangleMesh ascii = semvis::ParseMeshPly(
      semvis::MeshPlyBytes(mesh, semvis::PlyFormat::kAscii), "ascii.ply", options);
  CheckSame(mesh, ascii);
  return 0;
}
