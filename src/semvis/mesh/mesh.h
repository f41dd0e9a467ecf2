// Triangle meshes of rigid bodies and the edge classes of thesis sec. 4.2.
//
// Vertices are in metres in the model frame; triangles index `vertices` and are wound
// counter-clockwise seen from outside, so the right-hand normal points outward.
// Edge classes (sec. 4.2): the fold angle between the unit normals of the two triangles
// on an edge, acos(n0 . n1), decides: > sharp_angle -> sharp (two faces of the CAD model
// meet), < coplanar_angle -> invisible (a flat face cut into triangles), otherwise
// silhouette (a curved surface, seen only on the outline). One triangle -> boundary;
// more than two (non-manifold) -> sharp.
// The functions work on the given indexing: weld STL triangle soup first (WeldVertices;
// ReadStl does it).
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "semvis/lie/se3.h"

namespace semvis {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;   // metres
  std::vector<Eigen::Vector3i> triangles;  // counter-clockwise seen from outside
  bool empty() const { return triangles.empty(); }
};

// Unit normal from the winding, (b - a) x (c - a) normalised; zero for a zero-area triangle.
Eigen::Vector3d TriangleNormal(const TriangleMesh& mesh, int triangle);
// Twice the area is |(b - a) x (c - a)|; this returns the area in m^2.
double TriangleArea(const TriangleMesh& mesh, int triangle);

struct BoundingBox {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  Eigen::Vector3d size() const { return max - min; }
};
// Over the vertices that triangles use; throws InvalidArgument for an empty mesh.
BoundingBox ComputeBoundingBox(const TriangleMesh& mesh);

// p <- target_from_source * p for every vertex (a rigid motion keeps the winding).
void Transform(const SE3& target_from_source, TriangleMesh* mesh);
// Concatenates meshes (indices offset); the bodies stay separate components.
TriangleMesh Merge(const std::vector<TriangleMesh>& meshes);

// Sum over triangles of a . (b x c) / 6, m^3: positive for a closed, outward mesh.
double SignedVolume(const TriangleMesh& mesh);
double SurfaceArea(const TriangleMesh& mesh);

// Merges vertices closer than tolerance_m (0: bit-identical positions only, with -0 == +0)
// by spatial hashing on a grid of cell tolerance_m, O(n) expected. Each cluster keeps its
// first vertex. Rewrites triangle indices, removes unused vertices; returns how many
// vertices were removed.
int WeldVertices(double tolerance_m, TriangleMesh* mesh);

// For each triangle and each of its edges i = (v[i], v[(i+1)%3]), the triangle on the
// other side, or -1 for a boundary or non-manifold edge.
std::vector<std::array<int, 3>> TriangleNeighbours(const TriangleMesh& mesh);

// Clears keep[t] for every kept triangle whose three vertices (in any order) repeat those of an
// earlier kept one, so the first copy stays; returns how many it cleared. `keep` has one entry
// per triangle. Readers use it before ClassifyEdges: a face listed twice gives non-manifold edges.
int MarkRepeatedTriangles(const TriangleMesh& mesh, std::vector<char>* keep);

enum class EdgeClass { kSharp, kSilhouette, kInvisible, kBoundary };
const char* EdgeClassName(EdgeClass edge_class);  // "sharp", "silhouette", ...

struct MeshEdge {
  int v0 = -1, v1 = -1;  // v0 < v1
  int t0 = -1, t1 = -1;  // the first two triangles using the edge; t1 = -1 for boundary
  int num_triangles = 0;  // > 2: non-manifold
  EdgeClass edge_class = EdgeClass::kBoundary;
  double angle_rad = 0;  // fold angle between the normals of t0 and t1; 0 for boundary
};

struct EdgeClassOptions {
  double sharp_angle_rad = 30.0 * 3.14159265358979323846 / 180.0;
  double coplanar_angle_rad = 1.0 * 3.14159265358979323846 / 180.0;
  bool Check() const;  // 0 <= coplanar <= sharp <= pi
};

// Every undirected edge once, sorted by (v0, v1). Where t0 and t1 run the edge in the same
// direction (inconsistent winding) the angle is taken with one normal flipped, so a badly
// oriented file still gets sensible classes (IsWatertight reports the winding problem).
std::vector<MeshEdge> ClassifyEdges(const TriangleMesh& mesh, const EdgeClassOptions& options = {});

struct EdgeClassCounts {
  int sharp = 0, silhouette = 0, invisible = 0, boundary = 0;
  int non_manifold = 0;  // included in sharp
  int total() const { return sharp + silhouette + invisible + boundary; }
};
EdgeClassCounts CountEdgeClasses(const std::vector<MeshEdge>& edges);

// True when the mesh is non-empty and every edge has exactly two triangles that run it in
// opposite directions (closed, manifold, consistently wound).
bool IsWatertight(const TriangleMesh& mesh);

}  // namespace semvis
