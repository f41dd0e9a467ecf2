// Test helpers of the serve layer: a reconstruction folder as `semvis reconstruct` writes it,
// small enough to check by hand (3 points, 2 cameras, a 1-triangle mesh, the COLMAP
// observations: point 0 in both images at (10, 20) and (11, 21), point 2 in image 0 at
// (30, 40), point 1 in none; our pixels, COLMAP's less 0.5).
#pragma once

#include <filesystem>

#include "semvis/core/file.h"
#include "semvis/sfm/export.h"

namespace semvis::testing {

inline void WriteTinyReconstruction(const std::filesystem::path& dir) {
  CreateDirectories(dir / "colmap");
  WriteFileAtomic(dir / "points.ply",
                  "ply\nformat ascii 1.0\ncomment semvis reconstruct, units: px\nelement vertex 3\n"
                  "property double x\nproperty double y\nproperty double z\nproperty uchar red\n"
                  "property uchar green\nproperty uchar blue\nproperty float reprojection_error\n"
                  "property int track_length\nend_header\n"
                  "1 2 3 255 0 51 0.1 2\n-4.5 5 6 10 20 30 0.2 2\n7 8 -9 0 0 0 0.3 2\n");
  WriteFileAtomic(dir / "cameras.json",
                  R"({"units": "px", "frames": [
                    {"image": 0, "file": "a.png", "rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation_px": [1, 2], "scale": 1.0, "angle_deg": 0},
                    {"image": 1, "file": "b.png", "rotation": [[0,0,-1],[0,1,0],[1,0,0]], "translation_px": [3, 4], "scale": 1.0, "angle_deg": 90}]})");
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}};
  WriteMeshPly(dir / "mesh.ply", mesh, PlyFormat::kBinary);
  WriteFileAtomic(dir / "colmap" / "images.txt",
                  "# Image list\n1 1 0 0 0 0 0 10 1 a.png\n10.5 20.5 1 30.5 40.5 3 1 1 -1\n"
                  "2 1 0 0 0 0 0 10 2 b.png\n11.5 21.5 1\n");
}

}  // namespace semvis::testing
