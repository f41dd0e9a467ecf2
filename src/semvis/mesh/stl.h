// STL files (3D Systems stereolithography), ASCII and binary, read into a welded
// TriangleMesh (thesis app. B: the main way to import CAD models of the tracked tools).
//
// The format is decided from the CONTENT, not the name: binary files often begin with
// "solid" too, so a file whose size is 84 + 50 n (n from the header) is binary unless it
// parses completely as ASCII. Units: STL has none; coordinates are taken as metres
// (scale afterwards with Transform or a caller-side factor if the CAD file is in um/mm).
// Stored facet normals are ignored: the winding decides (a warning counts disagreements).
//
// Bad input: empty, truncated, wrong triangle count, malformed ASCII and NaN/inf
// coordinates throw IoError naming the source and the problem. Zero-area triangles are
// dropped (drop_degenerate) and duplicate triangles (same three welded vertices, any
// order) are always dropped, each with a warning; non-manifold edges (more than two
// triangles) are kept with a warning (ClassifyEdges calls them sharp). Memory is bounded:
// the file size and the triangle count are checked before anything is allocated.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis {

struct StlReadOptions {
  double weld_tolerance_m = 0;  // 0: weld bit-identical positions only
  bool drop_degenerate = true;
  std::size_t max_triangles = 50'000'000;
  std::uint64_t max_file_bytes = 3ull << 30;  // checked before reading (ReadStl)
  bool Check() const;
};

struct StlReadResult {
  TriangleMesh mesh;
  std::vector<std::string> warnings;
  int dropped_degenerate = 0;
  int dropped_duplicate = 0;
  int non_manifold_edges = 0;
  bool binary = false;  // the format found
  std::string name;     // ASCII solid name or binary header text (trimmed)
};

StlReadResult ReadStl(const std::filesystem::path& path, const StlReadOptions& options = {});
// `source` names the bytes in messages (usually the file name).
StlReadResult ParseStl(std::string_view bytes, std::string_view source,
                       const StlReadOptions& options = {});

// Atomic write. Binary stores float32 little-endian; ASCII writes 17 significant digits
// (an exact double round trip). Throws InvalidArgument for an empty mesh.
void WriteStl(const std::filesystem::path& path, const TriangleMesh& mesh, bool binary = true,
              const std::string& name = "semvis");
std::string StlBytes(const TriangleMesh& mesh, bool binary = true, const std::string& name = "semvis");

}  // namespace semvis
