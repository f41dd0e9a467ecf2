// TriangleMesh -> ViSP .cao model (faces from 3D points), for the ViSP comparison only.
//
// ViSP's edge tracker tracks every side of every polygon whose normal faces the camera, so
// feeding it the raw triangles would make it track the diagonals of flat faces. Triangles
// joined by coplanar (`invisible`) edges are merged into one face and each boundary loop of
// the face becomes one ViSP polygon, oriented counter-clockwise seen from outside (holes are
// reversed so that they turn the same way) and started at a convex corner: ViSP takes the
// face normal from its first three points ((p1 - p0) x (p2 - p1)). Collinear points on a
// loop are dropped. Units are those of the mesh (metres).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis::visp_bench {

struct CaoModel {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::vector<int>> faces;  // indices into points, see above
};

// Throws InvalidArgument for an empty mesh.
CaoModel MeshToCao(const TriangleMesh& mesh, const EdgeClassOptions& options = {});
std::string CaoText(const CaoModel& model);

}  // namespace semvis::visp_bench
