// The reconstruction pipeline: affine structure from motion of an SEM image series, up to a
// metric point cloud (thesis secs. 5.1 and 5.3, Fig. 5.8), and its options. The result is
// the data container of sfm/reconstruction.h (cameras, world frame and axis are defined there).
//
// images -> features (SIFT + AKAZE) -> pairwise matches within a window, RANSAC on the
// (affine) fundamental matrix, distance filter -> tracks (union-find) -> measurement matrix
// M, W -> rank-4 affine factorization (CBC start + VarPro refinement, eq. 5.6) -> outlier loop
// (sec. 5.3: observations whose reprojection error exceeds a threshold shrinking 8 -> 4 -> 2
// -> 1 px are dropped, the factorization is refined from the previous cameras after each round)
// -> metric upgrade (eqs. 5.4-5.5) -> scaled-orthographic refinement (alternating the points
// and each frame's rotation, scale and translation) -> sparse bundle adjustment
// (sfm/bundle_adjustment.h) -> per-point triangulation with the metric cameras. Reconstruct then completes and merges tracks guided by
// the cameras (sfm/track_completion.h, one round), and refines and extends every observation
// by least-squares matching (sfm/observation_refinement.h, two rounds, dropping points off
// their neighbours' surface), each round followed by triangulation and the 1 px filter; BA
// after the last round. With CameraChoice::kPerspective the affine result is then refined as
// pinhole cameras. After it, MeshReconstruction and ResolveDepthReversal settle the depth order.
#pragma once

#include <vector>

#include "semvis/camera/sem_optics.h"
#include "semvis/core/image.h"
#include "semvis/features/features.h"
#include "semvis/features/matching.h"
#include "semvis/features/tracks.h"
#include "semvis/mesh/mesh.h"
#include "semvis/sfm/depth_order.h"
#include "semvis/sfm/factorization.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/observation_refinement.h"
#include "semvis/sfm/reconstruction.h"
#include "semvis/sfm/surface_mesh.h"
#include "semvis/sfm/track_completion.h"

namespace semvis {

enum class CameraChoice {
  kParallel,     // affine fundamental matrix for the two-view filter
  kAuto,         // general fundamental matrix for the filter (valid for either projection)
  kPerspective,  // general F for the filter; the affine result refined as perspective cameras
};

// What the pipeline passes to sfm/bundle_adjustment.h (Huber loss; the model is the
// pipeline's choice).
struct BundleSettings {
  double loss_scale_px = 1.0;  // where the Huber loss leaves the quadratic
  int max_iterations = 50;
  // Ceres sums residuals, gradients and the Schur complement in the order its threads finish
  // (each thread's share is taken dynamically), so more than 1 thread gives results that
  // differ in the last digits from run to run; 1 keeps Reconstruct reproducible (issue 17).
  // Brassica's two BAs take 0.1 s; the 100-frame bench series' final BA a few seconds.
  int threads = 1;
  bool Check() const { return loss_scale_px > 0 && max_iterations >= 1 && threads >= 1; }
};

struct ReconstructionOptions {
  FeatureOptions features;
  MatchOptions matching;
  TrackOptions tracks;
  FactorizationOptions factorization;
  CameraChoice camera = CameraChoice::kParallel;
  bool match_wraparound = true;  // also match the last `window` frames with the first ones
  TrackCompletionOptions completion;  // Reconstruct only (needs the keypoints)
  ObservationRefinementOptions refinement;  // Reconstruct only (needs the images)
  std::vector<double> outlier_thresholds_px = {8.0, 4.0, 2.0, 1.0};  // sec. 5.3
  int min_point_frames = 2;                // a point needs this many frames after filtering
  int min_frame_points = 8;                // a frame needs this many points
  double pixel_size_m = 0.0;               // > 0: output in metres; 0: in pixels
  int metric_refinement_iterations = 200;  // points/cameras alternation after the upgrade; 0: off
  bool bundle_adjustment = true;  // sparse BA (Ceres, robust loss) after the metric refinement
  // Loss, iterations, threads of both BAs; the model is set by the pipeline.
  BundleSettings bundle;
  // kPerspective: focal length in pixels; 0: from `optics` (eq. 3.7) with the magnification
  // and working distance below (both needed then; the CLI takes them from the SEM metadata).
  double focal_length_px = 0.0;
  double magnification = 0.0;
  double working_distance_m = 0.0;
  SemOptics optics;
  // Image size (principal point at its centre for kPerspective); Reconstruct sets it.
  int image_width = 0;
  int image_height = 0;
  bool Check() const;
};

// The back half, from a measurement matrix: factorization, outlier loop, metric upgrade,
// triangulation, axis. Points carry no colour. Throws InvalidArgument for malformed data or
// options; a failed factorization or upgrade comes back with ok = false and the reason.
Reconstruction ReconstructFromMeasurements(const MeasurementMatrix& data,
                                           const ReconstructionOptions& options);

// The whole pipeline on grey images of one size. Throws InvalidArgument for fewer than 3
// images, an empty image, different sizes or invalid options; a series that does not overlap
// (no three frames connected by matches) comes back with ok = false. Frames not connected to
// the largest connected part are left out and named in `left_out_frames` and `message`.
Reconstruction Reconstruct(const std::vector<ImageU8>& images,
                           const ReconstructionOptions& options);

// Poisson surface of the cloud (sfm/surface_mesh.h), normals oriented toward the cameras that
// observed each point (reconstruction.observations). A surface that cannot be made comes back
// with ok = false and the reason, logged as a warning; nothing throws for a bad cloud.
SurfaceMeshResult MeshReconstruction(const Reconstruction& reconstruction,
                                     const SurfaceMeshOptions& options);

// The affine depth reversal (Necker), resolved by occlusion: scaled-orthographic cameras fit
// the cloud and its mirror image equally well (MirrorDepth), but the points a camera observed
// must lie on the surface nearest to it (sfm/depth_order.h). When fewer than half do, the
// mirror is the solution that explains the images: the reconstruction and the mesh are both
// mirrored (z negated, the mesh's winding reversed so that it stays outward). Returns the depth
// order of the kept solution (tested = 0: undecided, nothing changed); logs the change, and a
// warning when neither order puts most points in front. Tested on reconstruction.observations.
// A perspective reconstruction is returned unchanged with tested = 0 (its cameras see the
// difference). image_width and image_height: the images' size in pixels. Throws
// InvalidArgument for an empty mesh or reconstruction, a bad image size, or observations that
// do not match the reconstruction's shape.
DepthOrder ResolveDepthReversal(Reconstruction& reconstruction, TriangleMesh& mesh,
                                int image_width, int image_height);

}  // namespace semvis
