// Bounding-volume hierarchy over one triangle mesh, for exact ray casting (visibility
// queries of the tracker, thesis sec. 4.2; shadowing in the simulated SEM).
//
// Ray p(t) = origin + t * dir in the mesh's model frame (metres); `dir` need not be unit, t
// is in units of |dir|. Hits are the nearest t in the open interval (t_min, t_max); faces are
// double-sided (CAD models are often open surfaces). Intersection is Moller-Trumbore
// (p = (1 - b1 - b2) v0 + b1 v1 + b2 v2) with no scale-dependent epsilon, so micrometre-sized
// triangles are handled like metre-sized ones. Build: binned surface-area heuristic (16 bins
// over centroids, leaves of at most 4 triangles, median split where SAH finds no gain),
// flat node array with sibling pairs adjacent, stack traversal nearest child first.
// The BVH copies the triangles it needs: the mesh may change or die afterwards.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis {

class Bvh {
 public:
  struct Hit {
    double t = 0;       // ray parameter of the hit
    int triangle = -1;  // index into the mesh's triangles
    double b1 = 0, b2 = 0;  // barycentric weights of the triangle's 2nd and 3rd vertex
  };

  Bvh() = default;
  // Throws InvalidArgument when a triangle indexes outside mesh.vertices. Zero-area
  // triangles are kept (they are never hit).
  explicit Bvh(const TriangleMesh& mesh);

  // Nearest hit with t in (t_min, t_max); false when none (hit untouched).
  bool Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                 double t_max, Hit* hit) const;
  // Any hit with t in (t_min, t_max): cheaper than Intersect (stops at the first one).
  bool Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                double t_max) const;

  bool empty() const { return nodes_.empty(); }
  int num_triangles() const { return static_cast<int>(tri_index_.size()); }
  int num_nodes() const { return static_cast<int>(nodes_.size()); }
  int depth() const { return depth_; }
  const Eigen::Vector3d& bounds_min() const;
  const Eigen::Vector3d& bounds_max() const;

 private:
  struct Node {
    Eigen::Vector3d lo, hi;
    int first = 0;   // leaf: first triangle slot; inner: low child (the high one follows)
    int count = 0;   // leaf: number of triangles (> 0); inner: 0
    int axis = 0;    // inner: split axis (the first child is on the low side)
  };
  // Triangle in the precomputed form of Moller-Trumbore: v0, e1 = v1 - v0, e2 = v2 - v0.
  struct Tri {
    Eigen::Vector3d v0, e1, e2;
  };
  template <bool kAnyHit>
  bool Traverse(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                double t_max, Hit* hit) const;

  std::vector<Node> nodes_;
  std::vector<Tri> tris_;       // in leaf order
  std::vector<int> tri_index_;  // leaf slot -> mesh triangle
  int depth_ = 0;
};

// Moller-Trumbore, double-sided, exact zero test only: hit with t in (t_min, t_max).
// Exposed for tests and callers that test one triangle.
bool IntersectTriangle(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                       const Eigen::Vector3d& v0, const Eigen::Vector3d& v1,
                       const Eigen::Vector3d& v2, double t_min, double t_max, double* t,
                       double* b1, double* b2);

}  // namespace semvis
