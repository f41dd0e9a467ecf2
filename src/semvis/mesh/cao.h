// ViSP .cao models (the text format of ViSP's model-based tracker, version V1), read into a
// TriangleMesh, so that `semvis track --model object.cao` tracks the models that ship with
// ViSP's sequences.
//
// Format, as read here (one record per line; blank lines and lines whose first non-space
// character is '#' are skipped; text after a record's last number is a comment, as in ViSP):
//   V1                                  version line (only V1 is accepted)
//   load("part.cao")                    any number, before the points: include another file,
//                                       relative to this file's folder (cycles skipped with
//                                       a warning, nesting at most max_load_depth)
//   N      then N points  "x y z"        metres, model frame (no unit conversion; at most 1e6)
//   L      then L lines   "i j"          point indices of a segment
//   F      then F faces   "n l1 .. ln"   a face from n segment indices (a closed loop)
//   P      then P faces   "n p1 .. pn"   a face from n point indices, in order
//   C      then C cylinders "p1 p2 r"    optional section (older files end before it)
//   K      then K circles "r c p1 p2"    optional section
// Of the trailing `name=... useLod=... minPolygonAreaThreshold=...` on a record, a face's name
// is kept (CaoReadResult::face_names); the rest are ViSP's level-of-detail settings, ignored. Indices are 0-based and local to their file.
//
// Mesh: each face is triangulated by ear clipping in the plane of its Newell normal (sec.
// 4.2: the diagonals come out coplanar, so ClassifyEdges calls them invisible), keeping the
// file's winding: ViSP sees a face from the side about which its points turn
// counter-clockwise, which is TriangleMesh's "outside". Bit-identical points are welded
// across faces and files. The result is usually an open surface (ViSP models list only the
// faces worth tracking): its free edges are `boundary` edges, which the tracker samples.
//
// Not converted, each with a warning and a count: segments that belong to no face (a mesh
// has no bare lines), two-point faces (the same), cylinders and circles (ViSP tracks their
// outline analytically; a faceted copy would add facet edges that are not in the image).
// Zero-area faces are skipped with a warning; faces that are not planar within 1% of their
// size are triangulated as projected, with a warning.
//
// Bad input throws IoError naming "file:line" and the token or the problem: a missing or
// unsupported version, a token that is not a number or an index, an index out of range, a
// count above its limit or more than the file holds, a non-finite coordinate, a face whose
// lines do not close one loop, a self-intersecting face, a malformed load(), a file with no
// face at all. Memory is bounded by the limits below: counts are never used to allocate.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis {

struct CaoReadOptions {
  std::size_t max_points = 1'000'000;       // per file
  std::size_t max_records = 1'000'000;      // per section (lines, faces, cylinders, circles)
  std::size_t max_face_points = 4096;       // ear clipping is quadratic in a face's size
  std::size_t max_triangles = 10'000'000;   // all files together
  std::uint64_t max_file_bytes = 256ull << 20;
  int max_load_depth = 8;                   // load() nesting
  int max_files = 256;                      // all load()ed files together
  bool Check() const;
};

struct CaoReadResult {
  TriangleMesh mesh;
  int faces = 0;                // faces triangulated (from points and from lines)
  int skipped_segments = 0;     // segments in no face, and two-point faces
  int skipped_cylinders = 0;
  int skipped_circles = 0;
  int skipped_faces = 0;        // zero area
  // Per face triangulated: its `name=` (without quotes) or, without one, "file:line".
  std::vector<std::string> face_names;
  std::vector<int> triangle_face;  // per mesh triangle: index into face_names
  std::vector<std::filesystem::path> files;  // the main file first, then each load() in order
  std::vector<std::string> warnings;         // "file:line: ..." each
};

// Throws InvalidArgument for invalid options, IoError as above.
CaoReadResult ReadCao(const std::filesystem::path& path, const CaoReadOptions& options = {});
// `source` names the text in messages; load() paths resolve against `base_dir`.
CaoReadResult ParseCao(std::string_view text, std::string_view source,
                       const std::filesystem::path& base_dir, const CaoReadOptions& options = {});

// True for a name ending in ".cao" (any case): the rule by which model files are dispatched.
bool IsCaoPath(const std::filesystem::path& path);

}  // namespace semvis
