// Track completion and merging guided by a first reconstruction (issue #5: long tracks).
//
// Why: descriptor matching between two frames of a turning grain fails beyond about 20
// degrees (foreshortening changes the SIFT and AKAZE descriptors; on the simulated 36 x 10
// degree pollen series 24% of the keypoints match their neighbour frame, 5% the frame 20
// degrees on and 2% 30 degrees on), so the tracks of pairwise matching are 2-4 frames long.
// Over so short a baseline an affine camera's rotation angle and the depth scale of its
// points trade off against each other (the bas-relief ambiguity of two views, resolved only
// by second-order terms over a few views), and the per-frame rotations scatter by tenths of a
// degree. The keypoints themselves are usually detected again in the frames further on; once
// the cameras are known, a point's projection says where to look.
//
// Every point is projected into the frames that do not observe it, within max_view_angle of
// a frame that does (the view direction of a scaled-orthographic camera is the third row of
// R_f). A keypoint of the same detector within radius_px of the projection is proposed when
// its descriptor is the nearest to the point's descriptor in the observing frame closest in
// angle among the keypoints within search_factor * radius_px, nearer than `ratio` times the
// second nearest, and within distance_factor times the largest descriptor distance between
// consecutive observations of the track itself. Proposals are applied most distinctive (smallest ratio) first: an
// unused keypoint extends the track; one that belongs to another point merges the two points,
// unless they observe a common frame with different keypoints. The caller re-triangulates,
// filters by reprojection error and bundle adjusts, which removes wrong additions (guided
// matching; COLMAP's incremental mapper completes and merges tracks in the same spirit for
// perspective cameras).
#pragma once

#include <vector>

#include "semvis/features/features.h"
#include "semvis/features/tracks.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

// Track completion and merging after the first BA (the file comment says why and how).
struct TrackCompletionOptions {
  int rounds = 1;                     // completion + refit rounds (Reconstruct); 0: off
  double radius_px = 2.0;             // projection to keypoint, after the first BA
  double search_factor = 2.5;         // the ratio test's neighbourhood, in radius_px
  double max_view_angle_deg = 30.0;   // from the nearest observing frame (per round)
  double ratio = 0.9;                 // best descriptor distance < ratio x second best
  // and < distance_factor x the largest distance between consecutive observations of the track
  double distance_factor = 3.0;
  bool Check() const;
};

struct TrackCompletionResult {
  std::vector<Track> tracks;     // the completed tracks (merged points appear once)
  int observations_added = 0;    // previously unused keypoints joined to a track
  int points_merged = 0;         // points joined to another point
};

// rec: a scaled-orthographic reconstruction whose frame f is features[f] (before any unit
// conversion does not matter: scale and translation_px project either way); tracks[k]: the
// kept observations of rec.points[k]. Throws InvalidArgument for mismatched sizes, invalid
// options or a keypoint index out of range.
TrackCompletionResult CompleteTracks(const Reconstruction& rec, const std::vector<Track>& tracks,
                                     const std::vector<FrameFeatures>& features,
                                     const TrackCompletionOptions& options);

}  // namespace semvis
