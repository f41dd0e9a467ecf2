// Visible model edges at a pose, sampled for the 1D edge search (thesis sec. 4.2).
//
// Each body keeps its `sharp`, `boundary` and `silhouette` edges (never `invisible` ones:
// diagonals of flat faces). At a pose, an edge is projected and sampled every
// `spacing_px` pixels; a sample is kept when
// - its edge is sharp or boundary, or it is a silhouette edge on the outline (one adjacent
//   face turned towards the beam, the other away),
// - it lies inside the image with room for the search line, and
// - no face of any body lies between it and the beam source: an exact ray cast against each
//   body's BVH (faces double-sided, so open CAD surfaces occlude like closed ones).
// Samples carry their model point, pixel and unit image normal. Allocation-free once the
// output and scratch vectors have grown to their working size.
// Cost: the ray cast is the expensive part, so two exact early-outs come first. An edge of a
// closed, outward-wound body whose two faces both turn away from the beam along its whole
// length is hidden by that body (just before the point the ray is inside the solid, and it
// entered from outside), so it is dropped without casting. A ray is only cast against the
// bodies whose projected bounding box contains the sample's pixel (every point of a viewing
// ray projects to that pixel).
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/lie/se3.h"
#include "semvis/mesh/mesh.h"
#include "semvis/render/bvh.h"

namespace semvis {

// A body prepared for tracking; build once per model.
struct EdgeModel {
  TriangleMesh mesh;                         // model frame, metres
  std::vector<MeshEdge> edges;               // trackable edges only (no invisible ones)
  std::vector<Eigen::Vector3d> face_normals;  // per triangle, model frame
  Bvh bvh;
  double radius_m = 0.0;                     // bounding-sphere radius about the bbox centre
  Eigen::Vector3d centre_in_model = Eigen::Vector3d::Zero();
  // Watertight with outward normals (positive signed volume): back-facing edges are hidden.
  bool closed = false;
};

// Throws InvalidArgument for an empty mesh or one without trackable edges.
EdgeModel BuildEdgeModel(TriangleMesh mesh, const EdgeClassOptions& options = {});

struct EdgeSample {
  Eigen::Vector3d p_in_model;
  Eigen::Vector2d pixel;
  Eigen::Vector2d normal;  // unit, image plane
  int body = 0;
  int edge = -1;           // index into the body's EdgeModel::edges
  // +1 when the body's image lies along +normal, -1 along -normal, 0 on a crease between two
  // faces seen on both sides. From the edge's faces projected at least 1 px wide (a grazing
  // wall narrower than that is part of the edge's profile, not a side); on both sides, the
  // faces turned towards the beam decide (closed bodies).
  int body_side = 0;
  // One of the edge's faces is turned towards the beam but projects narrower than 1 px: a
  // grazing wall, whose strong SE yield makes a line along the edge (edge_search.h).
  bool grazing_wall = false;
};

struct SamplingOptions {
  double spacing_px = 6.0;        // distance between samples along an edge
  int target_samples_per_body = 0;  // > 0: choose the spacing per body to reach about this many
  double border_px = 14.0;        // keep samples this far inside the image (search length + 2)
  double min_spacing_px = 1.0;
  bool Check() const;
};

// Samples the visible edges of every body; `camera_from_model[i]` poses `models[i]`.
// With target_samples_per_body > 0, `spacing_per_body` (one entry per body, reused between
// calls) is adapted from the previous call's counts.
void SampleVisibleEdges(const Camera& camera, std::span<const EdgeModel> models,
                        std::span<const SE3> camera_from_model, const SamplingOptions& options,
                        std::vector<double>* spacing_per_body, std::vector<EdgeSample>* samples);

// Mean image distance (px) of body `body`'s samples' model points between two poses of it:
// where on the image one pose is off from the other (e.g. an estimate from the truth). NaN when
// the body has no samples.
double MeanSampleDisplacementPx(const Camera& camera, std::span<const EdgeSample> samples, int body,
                                const SE3& camera_from_model_a, const SE3& camera_from_model_b);

// Exact visibility of a point (camera frame) on a model surface: nothing of any body lies
// between it and the beam source.
bool IsPointVisible(const Camera& camera, std::span<const EdgeModel> models,
                    std::span<const SE3> camera_from_model, const Eigen::Vector3d& p_in_camera);

}  // namespace semvis
