// Depth-order test of the affine depth-reversal (Necker) ambiguity (thesis sec. 5.1: affine
// cameras cannot tell a cloud from its mirror image). An observed point lies on the part of the
// surface nearest to the camera that saw it, so in a depth-reversed reconstruction (the
// mirrored cloud with mirrored rotations fits the images equally well, reconstruction.h,
// MirrorDepth) nearly every point lies behind the mesh. Scaled-orthographic cameras; each
// frame's z-buffer comes from render/raster.h.
#pragma once

#include "semvis/mesh/mesh.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct DepthOrder {
  long tested = 0;
  long in_front = 0;
  // The same fraction for the mirrored solution (ResolveDepthReversal tests both); -1: not tested.
  double mirror_fraction = -1.0;
  double Fraction() const { return tested > 0 ? static_cast<double>(in_front) / tested : 0.0; }
  // Occlusion tells the two depth orders apart only when they differ: a nearly flat specimen
  // hides nothing, so both put every point in front and the relief may come out inverted.
  bool Decided() const { return tested > 0 && mirror_fraction >= 0 && Fraction() - mirror_fraction >= 0.2; }
};

// With observations (rows 2f, 2f+1 for reconstruction.frames[f], column k for
// reconstruction.points[k]) every kept observation is tested against its frame's z-buffer;
// without them only frame 0, over all points, and only when every frame is within 45 degrees
// of frame 0 (else tested = 0). A point counts as in front when it is within tolerance (x the
// cloud's bounding-box diagonal) of the nearest surface or nearer. image_width/height: the
// images' size in pixels. Throws InvalidArgument for an empty mesh or reconstruction, a bad
// size or tolerance, or observations of the wrong shape.
DepthOrder CheckDepthOrder(const TriangleMesh& mesh, const Reconstruction& reconstruction,
                           const MeasurementMatrix* observations, int image_width,
                           int image_height, double tolerance = 0.02);

}  // namespace semvis
