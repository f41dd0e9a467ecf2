// Least-squares matching of every observation of a track against one reference view
// (issue #5: feature positions beyond what a blob detector gives).
//
// Why: SIFT and AKAZE place a keypoint at an extremum of a blurred image, and in an SEM image
// the grey values of a turning surface change with the view: the secondary-electron yield
// delta0 / cos(theta) makes each flank of the exine relief brighter or darker as the grain
// turns, so the extrema slide over the surface and their triangulated points lie off it
// (docs/reconstruction_results.md, ablations). Matching the whole texture of a patch instead
// of its extremum follows the surface: least-squares matching (Gruen 1985, "Adaptive least
// squares correlation") with the patch geometry predicted by the reconstruction, as in
// multi-photo geometrically constrained matching (Gruen and Baltsavias 1988) and the
// keypoint adjustment of pixel-perfect SfM (Lindenberger et al. 2021).
//
// Per point X with unit normal n (jet fit over its neighbours in the cloud, CGAL; sfm/
// surface_mesh.h), the reference frame r is the observing frame that sees the tangent plane
// most squarely (largest |n . v_f|) among those whose largest angle to the track's other
// frames is within reference_margin_deg of the smallest (ReferenceFrame below). Why frontal:
// there the tilt yield delta0 / cos(theta) is flattest in theta (its derivative tan(theta)
// vanishes) and the patch least foreshortened, so the reference carries the least
// view-dependent shading into the matches; why the margin: a reference at one end of a long
// track must be matched across its whole span, and the cloud's normals are noisy on small
// images (docs/reconstruction_results.md, session 5). A (2h+1)^2 grid of offsets d around the reference observation x_r maps into frame
// f by the affine map the tangent plane induces between the two scaled-orthographic cameras
// A_f = s_f R_f.topRows<2>() (U: a basis of the plane):
//   x_f(d) = p_f + H_f d,   H_f = (A_f U) (A_r U)^-1.
// Gauss-Newton over p_f and a radiometric model whose gain varies linearly across the patch
// (gain a + c.d, offset b) minimises
//   sum_k w_k ((a + c.d_k) I_f(p_f + H_f d_k) + b - I_r(x_r + d_k))^2,
// w_k a Gaussian window (sigma = h / 2), from p_f = the measured position. The gain ramp c
// absorbs the first-order change of the tilt yield delta0 / cos(theta) across the patch
// between the two views (a uniform gain leaves it to pull the match towards the side that
// brightens). The refined p_f replaces the measurement when the zero-mean normalised
// cross-correlation of the final patches reaches min_ncc and p_f moved at most max_shift_px;
// otherwise the observation is dropped (drop_unmatched, the default) or kept as measured.
// Why drop: a measurement the texture does not confirm is most often a keypoint that slid with
// the shading, and those bias the angles (docs/reconstruction_results.md, the tilt series).
// A track none of whose matches succeeds is dropped whole when at most half of the series'
// tracks are like it, else kept as measured: then the planes (normals) or the texture are more
// likely at fault than the tracks.
// The reference observation itself is not moved.
//
// Track extension: frames that miss the point, within extend_max_angle_deg of the reference
// view and at least extend_min_step_deg from every frame the track has by then (nearest
// first), are searched the same way from the point's projection; a match of correlation
// >= extend_min_ncc adds an observation. A wrong depth projects to the wrong place and fails
// the correlation, so this also confirms a point beyond its first two views; det(H_f) <= 0
// (the plane seen from behind) or singular values of H_f outside [1/max_foreshortening,
// max_foreshortening] skip a frame. The caller re-triangulates, filters by reprojection error
// and bundle adjusts.
//
// Units: pixels; the reconstruction must still be in pixel units (before FinishReconstruction
// converts to metres), since only the cameras' scale and translation_px are used.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

// Least-squares matching of the observations after track completion (the file comment says
// why and how).
struct ObservationRefinementOptions {
  int rounds = 2;               // refine + refit rounds (Reconstruct); 0: off
  int half_width_px = 4;        // patch of (2 h + 1)^2 samples in the reference view
  int normal_neighbours = 24;   // k of the jet-fitted normals
  int max_iterations = 12;      // Gauss-Newton steps per observation
  double max_shift_px = 1.0;    // farther from the measurement: not refined
  double min_ncc = 0.8;         // lower final correlation: not refined
  double max_foreshortening = 3.0;  // singular values of H_f within [1/x, x], else not refined
  // An observation that is not refined is dropped (true) or kept as measured (false).
  bool drop_unmatched = true;
  // Radiometry: a gain that varies linearly across the patch (true) or a uniform gain.
  bool gain_ramp = true;
  // A track's reference view: the one that sees its tangent plane most squarely among the
  // frames whose largest angle to the track's others is within this of the smallest (0: the
  // view closest to all the others, ties to the more frontal; 180: the most frontal).
  double reference_margin_deg = 10.0;
  // Frames that miss a point, within this angle of its reference view, are searched from
  // the point's projection; a match of correlation >= extend_min_ncc adds an observation.
  double extend_max_angle_deg = 60.0;  // 0: refine only
  double extend_min_ncc = 0.8;
  // An added frame is at least this far from the track's other frames: views closer than a
  // few degrees add little baseline but cost matching and bundle adjustment (a 3.6 degree
  // series would otherwise add every frame of a 60 degree window).
  double extend_min_step_deg = 6.0;
  // After each round, points farther from the plane through their surface_neighbours nearest
  // points than this times the median such distance are dropped (0: keep all).
  double surface_outlier_factor = 5.0;
  int surface_neighbours = 16;
  // After the last round, points whose position moves more per pixel of image noise (along
  // their views' worst-determined direction) than this times the median point's are dropped
  // (0: keep all).
  double point_sigma_factor = 4.0;
  int threads = 2;
  bool Check() const;
};

struct ObservationRefinementResult {
  MeasurementMatrix observations;  // rec.observations with the refined positions
  int refined = 0;                 // observations moved to the least-squares position
  // Not refined (dropped with drop_unmatched where another frame confirmed the point, else
  // kept as measured):
  int rejected_ncc = 0;            // correlation below min_ncc
  int rejected_shift = 0;          // moved more than max_shift_px, or diverged
  int rejected_geometry = 0;       // patch leaves the image or the plane is seen edge-on
  double mean_shift_px = 0.0;      // over the refined observations
  int added = 0;                   // new observations in frames the track missed
  int dropped = 0;                 // observations dropped (drop_unmatched)
  int unconfirmed_tracks = 0;      // tracks none of whose matches succeeded
  bool unconfirmed_dropped = false;  // whether they were dropped (at most half of the tracks)
};

// The reference view of a point with unit normal n among `frames` (indices into rec.frames),
// as described above. Throws InvalidArgument for an empty list or a frame out of range.
int ReferenceFrame(const Reconstruction& rec, const std::vector<int>& frames,
                   const Eigen::Vector3d& normal, double margin_deg);

// rec: a scaled-orthographic reconstruction in pixel units whose frame f is images[f], with
// rec.observations' column k for rec.points[k]. Throws InvalidArgument for mismatched sizes
// or invalid options.
ObservationRefinementResult RefineObservations(const Reconstruction& rec,
                                               const std::vector<const ImageU8*>& images,
                                               const ObservationRefinementOptions& options);

}  // namespace semvis
