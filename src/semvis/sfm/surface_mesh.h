// Closed surface mesh from a reconstructed point cloud (issue #5 item 9; bounded cost and
// reproducible, issue #17 item 1).
//
// Pipeline (CGAL 5.5, all inside surface_mesh.cc): exact duplicates removed -> outliers removed
// by robust statistics (distance from the per-axis median against its 90th percentile; then
// the mean distance to the k nearest neighbours against the neighbours' own) -> thinning to at most
// max_points (one point per occupied cell of a cubic grid, CGAL::grid_simplify_point_set; the
// cell size found by a few counting passes) -> jet-fitted normals (a local quadric through k
// neighbours) -> orientation toward the cameras that observed each point (or, without view
// directions, by propagation over a minimum spanning tree) -> Poisson's indicator function
// (Kazhdan, Bolitho and Hoppe 2006; CGAL solves it on a refined Delaunay triangulation, the
// level through the median of the function at the points) -> its zero level set by marching
// tetrahedra over that triangulation -> the parts with at least min_component_fraction of the
// largest part's triangles, wound outward.
//
// Cost: everything before Poisson is O(n log n) in the points; Poisson sees at most
// max_points. The Poisson stage runs in a child process with a CPU-time and a memory budget,
// so a cloud that still makes it run away costs at most the budget and comes back with
// ok = false and the reason. Reproducible: the same cloud and options give the same mesh, bit
// for bit, in one process or across processes (no step depends on thread timing or memory
// addresses).
//
// Units: whatever the points are in (metres or pixels; TriangleMesh's "metres" then means
// "world units"). Poisson works on the kept points centred and scaled to unit RMS radius, so
// the tolerances below are relative to the point spacing, not absolute.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "semvis/mesh/mesh.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct SurfaceMeshOptions {
  int min_points = 100;         // fewer -> InvalidArgument
  int outlier_neighbours = 24;  // k of the outlier test
  // First, points farther from the per-axis median than extent_factor times the 90th
  // percentile of that distance are outliers (far clusters of any size). Then, of the rest,
  // a point whose mean distance to its k nearest neighbours exceeds outlier_spacing times the
  // median of that distance over those neighbours. No cap on the count: the cloud that ran
  // away (issue 17) had a few hundred scattered points in 9,142, above the 2% cap of before.
  double extent_factor = 2.5;
  double outlier_spacing = 3.0;
  // Poisson and its level set cost grow with the points (113k points of a 100-frame series
  // gave a 791k-triangle mesh in ~150 s), but the surface they describe does not: its detail is
  // set by the points' precision (a few tenths of a pixel) and by Poisson's smoothing, not by
  // the sampling density. Above this count the cloud is thinned on a grid first; below it,
  // only points closer than half the median spacing are merged (near-duplicate tracks would
  // refine Poisson's triangulation to their scale); 0: never thin.
  int max_points = 30000;
  int normal_neighbours = 24;  // k of the jet fit and of the orientation tree
  // Parts of the level set with fewer triangles than this fraction of the largest part's are
  // dropped (bubbles Poisson closes around isolated clusters).
  double min_component_fraction = 0.01;
  // Budget of the Poisson stage (Delaunay refinement, solve, level set), run in a child
  // process: CPU seconds (not wall time: the outcome must not depend on the machine's load)
  // and megabytes of the child's own memory (the pages it allocates or copies from the
  // caller). Both 0: run in this process without a budget. Poisson on 30,000 points (the
  // max_points default) takes about 3 CPU s.
  double budget_seconds = 30.0;
  double budget_memory_mb = 2048.0;
  bool Check() const;
};

struct SurfaceMeshResult {
  bool ok = false;
  std::string message;  // why not ok, or notes
  TriangleMesh mesh;    // outward winding; world units of the input
  int input_points = 0;
  int outliers_removed = 0;         // both tests
  int outliers_outside_extent = 0;  // of outliers_removed, by the extent test
  int duplicates_removed = 0;       // points at exactly another point's position
  int thinned_points = 0;           // points after outliers and thinning
  int unoriented_removed = 0;       // points whose normal the orientation could not fix
  double average_spacing = 0.0;     // world units, of the points Poisson sees
  long delaunay_vertices = 0;       // Poisson's refined triangulation
  int components_dropped = 0;       // small parts of the level set (min_component_fraction)
  int vertices = 0;
  int triangles = 0;
  bool watertight = false;  // IsWatertight(mesh)
  double area = 0.0;        // world units^2
  double volume = 0.0;      // world units^3
};

// points: the cloud; toward_viewer: empty, or one direction per point pointing from the point
// toward the cameras that saw it (any length; a zero direction drops the point). Without view
// directions the normals are oriented by propagation over a minimum spanning tree, which
// assumes a closed, evenly sampled surface. Throws InvalidArgument for fewer than
// options.min_points points, a non-finite coordinate (naming the index), toward_viewer of the wrong
// size, or a degenerate cloud (all points on a line or a plane); a failed Poisson solve, an empty
// surface or a spent budget comes back with ok = false and the reason in message.
SurfaceMeshResult ReconstructSurfaceMesh(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& toward_viewer,
                                         const SurfaceMeshOptions& options);

// Unit normals of a point cloud, one per point in its order, unoriented (sign arbitrary):
// CGAL's jet fit (a quadric through each point's `neighbours` nearest neighbours).
// Throws InvalidArgument for fewer than neighbours + 1 points or neighbours < 3.
std::vector<Eigen::Vector3d> EstimateNormals(const std::vector<Eigen::Vector3d>& points,
                                             int neighbours);

// Per point, 1 unless an earlier point has exactly the same coordinates (0 then). Two tracks
// matched onto the same texture triangulate to one position; the pipeline would count it
// twice, and the neighbour statistics would see a distance of 0.
std::vector<char> FirstOccurrences(const std::vector<Eigen::Vector3d>& points);

// Per point, its distance to the least-squares plane through its `neighbours` nearest other
// points (CGAL k-d tree): how far it lies off the surface its neighbourhood describes.
// Throws InvalidArgument for fewer than neighbours + 1 points or neighbours < 3.
std::vector<double> LocalPlaneDistances(const std::vector<Eigen::Vector3d>& points, int neighbours);

// Per point of `reconstruction`, the sum over the frames that observed it of the direction
// toward that frame's camera, -R_f^T e_z (parallel projection: the optical axis; rows 2f, 2f+1 of
// `observations` are reconstruction.frames[f], column k is reconstruction.points[k]).
// Throws InvalidArgument when the shapes do not match.
std::vector<Eigen::Vector3d> TowardViewerDirections(const Reconstruction& reconstruction,
                                                    const MeasurementMatrix& observations);

}  // namespace semvis
