// libFuzzer entry: ParseStl on arbitrary bytes with tight limits. Any result or one of
// our two input errors is fine; crashes, sanitizer reports, leaks, hangs and any other
// exception are findings.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/mesh/mesh.h"
#include "semvis/mesh/stl.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  semvis::StlReadOptions options;
  options.max_triangles = 2000;
  options.max_file_bytes = 1 << 20;
  // Exercise the tolerance weld too, with a tolerance taken from the input.
  if (size > 0 && (data[0] & 1)) options.weld_tolerance_m = 1e-6 * (data[0] >> 1);
  try {
    const semvis::StlReadResult result = semvis::ParseStl(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.stl", options);
    const std::vector<semvis::MeshEdge> edges = semvis::ClassifyEdges(result.mesh);
    (void)semvis::IsWatertight(result.mesh);
    (void)semvis::TriangleNeighbours(result.mesh);
    if (edges.empty()) __builtin_trap();  // a non-empty mesh always has edges
  } catch (const semvis::IoError&) {
  } catch (const semvis::InvalidArgument&) {
  }
  return 0;
}
