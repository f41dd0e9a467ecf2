// Z-buffer rasterization of rigid bodies (thesis sec. 4.2: visibility by z-buffering) and
// the per-pixel queries built on it: surface point, normal, visibility, outline distance.
//
// Frames and units: bodies are posed by camera_from_model (SE3, metres); depth is the z
// coordinate in the camera frame (metres), nearer = smaller z for both camera models.
// Pixels: (0, 0) is the centre of the top-left pixel, u right, v down; a pixel is covered
// when its centre is inside the projected triangle.
//
// Rasterization rules (exact, no tolerance):
// - Vertices are snapped to 1/256 pixel and edge functions are evaluated in integers
//   (64-bit, or 128-bit for projected coordinates beyond +-2^21 px), with the top-left fill
//   rule: two triangles sharing an edge cover each pixel centre on it exactly once, and a
//   closed surface leaves no gaps. Triangles reaching beyond +-2^50 px are dropped (counted).
// - Depth is not interpolated from the snapped vertices but evaluated from the triangle's
//   plane in the camera frame at the exact pixel centre: 1/z is affine in (u, v) for the
//   perspective model (eq. 3.8), z is affine for the parallel model (eq. 3.9), so the depth
//   buffer holds the exact ray-plane depth (to rounding), clamped to the triangle's z range.
// - Faces are double-sided (no back-face culling): CAD models are often open surfaces.
// - Perspective near plane: triangles entirely at z < near_plane_m are skipped; triangles
//   crossing it are clipped against z = near_plane_m (the clip points are computed from the
//   edge's endpoints in vertex-index order, so neighbours agree bit for bit). The parallel
//   model has no near plane: every triangle is drawn, whatever its z.
// - Scissor: only pixels in rows [row_begin, row_end) and columns [col_begin, col_end) are
//   read or written, so a caller can render bands of rows with different poses (scan-time
//   motion of the simulated SEM) or regions of interest. Pixel work is proportional to the
//   scissor's area; each call still transforms every vertex and bounds-tests every triangle.
// No heap allocation per pixel or per triangle; per-vertex scratch lives in RenderBuffers.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/image.h"
#include "semvis/lie/se3.h"
#include "semvis/mesh/mesh.h"

namespace semvis {

// A mesh at a pose. `mesh` must outlive the call that uses it; `id` is written to
// RenderBuffers::body_id (use ids >= 0; -1 is background).
struct RenderBody {
  const TriangleMesh* mesh = nullptr;
  SE3 camera_from_model;
  int id = 0;
};

namespace internal {
// Per-vertex scratch reused between frames (grows, never shrinks).
struct RasterScratch {
  struct Snapped {
    std::int64_t x = 0, y = 0;  // pixel * 256, rounded
    int range = 0;  // 0: fits 64-bit edge functions, 1: needs 128-bit, 2: too far (or NaN)
  };
  std::vector<Eigen::Vector3d> p_in_camera;
  std::vector<Eigen::Vector2d> pixel;
  std::vector<Snapped> snapped;
};
}  // namespace internal

// One set of buffers per image; reused between frames (Resize does not reallocate when the
// size is unchanged).
struct RenderBuffers {
  Image<double> depth;                 // camera-frame z (m) of the nearest surface; +inf: none
  Image<std::int32_t> body_id;         // RenderBody::id; -1: background
  Image<std::int32_t> triangle_id;     // triangle of that body's mesh; -1: background
  internal::RasterScratch scratch;

  // Sets the size; clears everything when the size changes, keeps contents otherwise.
  void Resize(int width, int height);
  // Resets rows [row_begin, row_end) to background.
  void Clear(int row_begin, int row_end);
  void Clear() { Clear(0, height()); }
  int width() const { return depth.width(); }
  int height() const { return depth.height(); }
  bool IsBackground(int u, int v) const { return body_id(u, v) < 0; }
};

struct RasterOptions {
  int row_begin = 0;
  int row_end = -1;   // -1: image height
  int col_begin = 0;
  int col_end = -1;   // -1: image width
  bool clear = true;  // reset the scissor rectangle before drawing (false: draw over it)
  double near_plane_m = 1e-9;  // perspective only: z of the clipping plane, > 0
  bool Check() const;  // begin >= 0, end >= -1, near_plane_m > 0 and finite
};

struct RasterStats {
  int triangles = 0;          // triangles submitted
  int triangles_drawn = 0;    // reached the pixel loop (overlap the scissor, non-degenerate)
  int triangles_clipped = 0;  // crossed the near plane (perspective)
  int triangles_dropped = 0;  // projected beyond +-2^50 px after clipping (never drawn)
  std::int64_t pixels_written = 0;  // depth-test passes (a pixel may be written twice)
};

// Resizes `buffers` to the camera's image size, clears the scissor rectangle (unless
// options.clear is false) and z-buffers every body into it. Throws InvalidArgument for an
// invalid camera or options, a null mesh, or a triangle indexing outside its mesh.
RasterStats Rasterize(const Camera& camera, const std::vector<RenderBody>& bodies,
                      const RasterOptions& options, RenderBuffers* buffers);

// Anti-aliasing (issue 12 item 6): sub-samples of selected pixels, so that a caller can
// average a signal over a pixel's area where one centre sample would alias (outlines, creases,
// faces narrower than a pixel, which a centre sample hits or misses as the scene drifts by a
// fraction of a pixel).
//
// Pattern: sub-sample k in [0, kSubsamplesPerPixel) of pixel (u, v) sits at
// SubsampleOffset(u, v, k) from the pixel centre. The base pattern is ((k + 1/2) / 16,
// (r(k) + 1/2) / 16) from the pixel's corner, r the 4-bit reversal of k: a Hammersley
// (0,4,2)-net, so each 1/4 x 1/4 cell of the pixel holds one sample and so does each 1/16 px
// wide column and each 1/16 px high row; an edge along a row or a column is resolved to 1/16 px
// (a 4 x 4 grid resolves it to 1/4 px). Each pixel shifts the pattern by its own (jx, jy) in
// [-1/32, 1/32) px, from a fixed hash of (u, v) (deterministic, no seed), which keeps every
// sample in its 1/16 px column and row (the stratification holds), and the 1/16 px steps fall at different places in different pixels,
// so along an edge they average out instead of adding up. Offsets lie in [-1/2, 1/2) px and
// are multiples of 1/256 px, so they are exact in the snapped integer edge functions.
inline constexpr int kSubsamplesPerPixel = 16;
Eigen::Vector2d SubsampleOffset(int u, int v, int k);
// All kSubsamplesPerPixel offsets of pixel (u, v) at once.
void SubsampleOffsets(int u, int v, Eigen::Vector2d* offsets);

// The selected pixels and, for each, kSubsamplesPerPixel depth / body / triangle samples
// (sample k of slot s at index s * kSubsamplesPerPixel + k). Reset() costs O(pixels selected
// before), not O(image), so a caller may select a few pixels per band of rows.
struct SubsampleBuffers {
  Image<std::int32_t> slot;            // per pixel: slot index, -1: not selected
  std::vector<Eigen::Vector2i> pixels;  // pixel of each slot
  std::vector<double> depth;            // camera-frame z (m); +inf: none
  std::vector<std::int32_t> body_id;    // -1: background
  std::vector<std::int32_t> triangle_id;
  internal::RasterScratch scratch;

  // Sets the size and deselects every pixel.
  void Reset(int width, int height);
  // Selects pixel (u, v) (inside the image) and returns its slot; idempotent.
  int Select(int u, int v);
  int size() const { return static_cast<int>(pixels.size()); }
};

// Z-buffers every body into the sub-samples of the selected pixels inside the scissor, with
// Rasterize's rules at each sub-sample position (snapped vertices, top-left rule, exact plane
// depth, near-plane clipping); samples of selected pixels inside the scissor are reset to
// background first (options.clear is ignored). Cost: one bounds scan of each triangle's
// footprint plus kSubsamplesPerPixel edge tests per selected pixel it overlaps. Throws as
// Rasterize; `buffers` must have the camera's image size.
RasterStats RasterizeSubsamples(const Camera& camera, const std::vector<RenderBody>& bodies,
                                const RasterOptions& options, SubsampleBuffers* buffers);

// Selects every pixel inside the scissor whose square footprint may overlap a triangle whose
// projection is narrower than max_width_px (twice its area over its longest side), whether or
// not the triangle is visible there: where such a face lies between two pixel centres, no
// centre sample sees it. Conservative: a pixel is selected when every edge function is
// non-negative at the corner of its square farthest inside that edge. `buffers` must have
// the camera's image size (Reset).
void SelectThinTrianglePixels(const Camera& camera, const std::vector<RenderBody>& bodies,
                              const RasterOptions& options, double max_width_px,
                              SubsampleBuffers* buffers);

// The surface seen at a pixel, recomputed exactly from the triangle in the buffers.
struct SurfaceSample {
  Eigen::Vector3d p_in_camera = Eigen::Vector3d::Zero();       // pixel ray x triangle plane
  Eigen::Vector3d normal_in_camera = Eigen::Vector3d::Zero();  // unit, facing the viewer
  int body_index = -1;   // index into `bodies`
  int body_id = -1;
  int triangle = -1;
};

// False for background, or when the buffers name a body id not in `bodies` (the bodies
// must be the ones rendered into the buffers, at the same poses).
bool SurfaceAt(const Camera& camera, const std::vector<RenderBody>& bodies,
               const RenderBuffers& buffers, int u, int v, SurfaceSample* sample);

// Unit surface normals (camera frame, facing the viewer) for rows [row_begin, row_end);
// zero at background. `normals` is resized to the buffers' size when it differs.
void RenderNormals(const Camera& camera, const std::vector<RenderBody>& bodies,
                   const RenderBuffers& buffers, int row_begin, int row_end,
                   Image<Eigen::Vector3f>* normals);

// Visibility of a point against the depth buffer: the point projects to q, c is the pixel
// centre nearest to q; visible when c is background or p.z <= depth(c) + g . (q - c) +
// tolerance_m, with g the depth gradient per pixel at c from its neighbours on the same
// triangle (else the same body; else 0), so a point on a steep face is compared with the
// face's depth at q, not at c. False when q is outside the image or (perspective) z <= 0.
// Agrees with the exact ray cast (IsVisibleRayCast) except where an outline passes between
// q and c (within half a pixel); O(1), no allocation. Meant for points on the models' own
// surfaces (the tracker's edge samples); tolerance_m absorbs rounding, not geometry.
bool IsVisible(const Camera& camera, const RenderBuffers& buffers,
               const Eigen::Vector3d& p_in_camera, double tolerance_m);

// Distance (pixels) from each pixel centre in rows [row_begin, row_end) to the nearest
// outline pixel, exact Euclidean (Felzenszwalb-Huttenlocher transform), clamped to
// max_distance_px. Outline pixels (distance 0) are those with a 4-neighbour of different
// body_id, on both sides of the outline; with depth_jump_m finite, also those with a
// 4-neighbour of the same body whose depth differs by more than depth_jump_m (self-occlusion).
// Only rows within max_distance_px of the band are read, so the cost is proportional to the
// band. `distance_px` is resized to the buffers' size when it differs; other rows untouched.
struct OutlineOptions {
  double max_distance_px = 32.0;
  double depth_jump_m = -1.0;  // <= 0: body_id discontinuities only
  bool Check() const;          // max_distance_px > 0 and finite
};
void OutlineDistance(const RenderBuffers& buffers, int row_begin, int row_end,
                     const OutlineOptions& options, ImageF32* distance_px);

}  // namespace semvis
