// Closed surface mesh from a reconstructed point cloud (issue #5 item 9).
//
// Pipeline (CGAL 5.5, all inside surface_mesh.cc): outlier removal by the distance to the k-th
// neighbours -> thinning to at most max_points (one point per occupied cell of a cubic grid,
// CGAL::grid_simplify_point_set; the cell size found by a few counting passes) -> jet-fitted
// normals (a local quadric through k neighbours, robust to noise) ->
// orientation toward the cameras that observed each point (or, without view directions, by
// propagation over a minimum spanning tree) -> Poisson surface reconstruction (Kazhdan, Bolitho
// and Hoppe 2006; CGAL solves it on a refined Delaunay triangulation and meshes the level set
// through the median of the function at the points) -> triangle mesh, wound outward.
//
// Units: whatever the points are in (metres or pixels; TriangleMesh's "metres" then means
// "world units"). Internally the cloud is centred and scaled to unit RMS radius, so the
// tolerances below are relative to the average point spacing, not absolute.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "semvis/mesh/mesh.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct SurfaceMeshOptions {
  int min_points = 100;            // fewer -> InvalidArgument
  int outlier_neighbours = 24;     // k of the outlier test
  double outlier_percent = 2.0;    // at most this % of the points are dropped as outliers,
  double outlier_spacing = 3.0;    // and only those farther than this x the mean k-NN distance
  // Poisson and its mesher cost grow with the points (113k points of a 100-frame series gave a
  // 791k-triangle mesh in ~150 s), but the surface they describe does not: its detail is set by
  // the points' precision (a few tenths of a pixel) and by Poisson's smoothing, not by the
  // sampling density. Above this count the cloud is thinned on a grid first; below it, only
  // points closer than half the mean spacing are merged (near-duplicate tracks would otherwise
  // set the mesher's bounds); 0: never thin. 30,000 leaves a grain of ~600 px diameter a point
  // every ~6 px.
  int max_points = 30000;
  int normal_neighbours = 24;      // k of the jet fit and of the orientation tree
  double mesh_angle_deg = 20.0;    // Poisson surface mesher: minimum facet angle
  // Mesher bounds in average spacings of the cloud Poisson sees (after thinning). On the
  // 100-frame bench cloud thinned to 30k points (spacing ~7 px) these give 35k triangles with
  // the volume of the unthinned 794k-triangle mesh to 0.2%, in 7.5 s on the loaded 2-core
  // machine; 2 and 0.1 took 16.3 s for 67k triangles and the same volume.
  double mesh_radius_spacing = 3.0;     // largest Delaunay-ball radius
  double mesh_distance_spacing = 0.15;  // largest facet-to-surface distance
  bool Check() const;
};

struct SurfaceMeshResult {
  bool ok = false;
  std::string message;            // why not ok, or notes
  TriangleMesh mesh;              // outward winding; world units of the input
  int input_points = 0;
  int outliers_removed = 0;
  int duplicates_removed = 0;     // points at exactly another point's position
  int thinned_points = 0;         // points Poisson saw (after outliers and thinning)
  int unoriented_removed = 0;     // points whose normal the orientation could not fix
  double average_spacing = 0.0;   // world units, before meshing
  int vertices = 0;
  int triangles = 0;
  bool watertight = false;        // IsWatertight(mesh)
  double area = 0.0;              // world units^2
  double volume = 0.0;            // world units^3
};

// points: the cloud; toward_viewer: empty, or one direction per point pointing from the point
// toward the cameras that saw it (any length; a zero direction drops the point). Without view
// directions the normals are oriented by propagation over a minimum spanning tree, which
// assumes a closed, evenly sampled surface. Throws InvalidArgument for fewer than options.min_points
// points, a non-finite coordinate (naming the index), toward_viewer of the wrong size, or a
// degenerate cloud (all points on a line or a plane); a failed Poisson solve or an empty
// surface comes back with ok = false.
SurfaceMeshResult ReconstructSurfaceMesh(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& toward_viewer,
                                         const SurfaceMeshOptions& options);

// Unit normals of a point cloud, one per point in its order, unoriented (sign arbitrary):
// CGAL's jet fit (a quadric through each point's `neighbours` nearest neighbours).
// Throws InvalidArgument for fewer than neighbours + 1 points or neighbours < 3.
std::vector<Eigen::Vector3d> EstimateNormals(const std::vector<Eigen::Vector3d>& points,
                                             int neighbours);

// Per point, 1 unless an earlier point has exactly the same coordinates (0 then). Two tracks
// matched onto the same texture triangulate to one position; CGAL's Poisson mesher rejects a
// repeated point, and the pipeline would count it twice.
std::vector<char> FirstOccurrences(const std::vector<Eigen::Vector3d>& points);

// Per point, its distance to the least-squares plane through its `neighbours` nearest other
// points (CGAL k-d tree): how far it lies off the surface its neighbourhood describes.
// Throws InvalidArgument for fewer than neighbours + 1 points or neighbours < 3.
std::vector<double> LocalPlaneDistances(const std::vector<Eigen::Vector3d>& points,
                                        int neighbours);

// Per point of `reconstruction`, the sum over the frames that observed it of the direction
// toward that frame's camera, -R_f^T e_z (parallel projection: the optical axis; rows 2f, 2f+1 of
// `observations` are reconstruction.frames[f], column k is reconstruction.points[k]).
// Throws InvalidArgument when the shapes do not match.
std::vector<Eigen::Vector3d> TowardViewerDirections(const Reconstruction& reconstruction,
                                                    const MeasurementMatrix& observations);

}  // namespace semvis
