#include "semvis/render/raster.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
#include <variant>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kSubpixelBits = 8;
constexpr std::int64_t kSubpixel = std::int64_t{1} << kSubpixelBits;
// Beyond these projected coordinates (pixels) the 64-bit edge functions could overflow
// (factors < 2^30, products < 2^60), and beyond the second one even 128-bit ones could.
constexpr double kInt64Range = static_cast<double>(1 << 21);
constexpr double kInt128Range = 1125899906842624.0;  // 2^50

using Int128 = __int128;

// Both camera models as u = fu*x' + s*y' + u0, v = fv*y' + v0, with (x', y') = (x/z, y/z)
// for perspective (eq. 3.8) and (x, y) for parallel (eq. 3.9, fu = fv = k).
struct Intrinsics {
  bool perspective = true;
  double fu = 1, fv = 1, s = 0, u0 = 0, v0 = 0;
  int width = 0, height = 0;
  // Inverse map: x' = au*u + av*v + a0, y' = bv*v + b0.
  double au = 0, av = 0, a0 = 0, bv = 0, b0 = 0;

  Eigen::Vector2d Project(const Eigen::Vector3d& p) const {
    if (perspective) {
      const double inv_z = 1.0 / p.z();
      const double x = p.x() * inv_z, y = p.y() * inv_z;
      return {fu * x + s * y + u0, fv * y + v0};
    }
    return {fu * p.x() + s * p.y() + u0, fv * p.y() + v0};
  }
};

Intrinsics GetIntrinsics(const Camera& camera) {
  SEMVIS_CHECK(CheckCamera(camera), "Rasterize: invalid camera (focal length/k must be positive "
                                    "and finite, image size positive)");
  Intrinsics in;
  std::visit(
      [&](const auto& c) {
        using T = std::decay_t<decltype(c)>;
        if constexpr (std::is_same_v<T, PerspectiveCamera>) {
          in.perspective = true;
          in.fu = c.fu;
          in.fv = c.fv;
        } else {
          in.perspective = false;
          in.fu = c.k;
          in.fv = c.k;
        }
        in.s = c.s;
        in.u0 = c.u0;
        in.v0 = c.v0;
        in.width = c.width;
        in.height = c.height;
      },
      camera);
  in.bv = 1.0 / in.fv;
  in.b0 = -in.v0 / in.fv;
  in.au = 1.0 / in.fu;
  in.av = -in.s / (in.fu * in.fv);
  in.a0 = (-in.u0 + in.s * in.v0 / in.fv) / in.fu;
  return in;
}

// The depth of a triangle's plane n . p = d at pixel (u, v), from the exact pixel ray:
// perspective z = d / (n . (x', y', 1)) = num / (A u + B v + C); parallel
// z = (d - nx x - ny y) / nz = A u + B v + C.
struct DepthPlane {
  double a = 0, b = 0, c = 0, num = 0;
  double z_min = 0, z_max = 0;
  bool perspective = true;
};

bool MakeDepthPlane(const Intrinsics& in, const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                    const Eigen::Vector3d& p2, DepthPlane* plane) {
  const Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);
  const double d = n.dot(p0);
  plane->perspective = in.perspective;
  if (in.perspective) {
    if (d == 0.0) return false;  // the plane contains the centre of projection: edge-on
    plane->a = n.x() * in.au;
    plane->b = n.x() * in.av + n.y() * in.bv;
    plane->c = n.x() * in.a0 + n.y() * in.b0 + n.z();
    plane->num = d;
  } else {
    if (n.z() == 0.0) return false;  // edge-on
    const double inv_nz = 1.0 / n.z();
    plane->a = -n.x() * in.au * inv_nz;
    plane->b = -(n.x() * in.av + n.y() * in.bv) * inv_nz;
    plane->c = (d - n.x() * in.a0 - n.y() * in.b0) * inv_nz;
  }
  return std::isfinite(plane->a) && std::isfinite(plane->b) && std::isfinite(plane->c);
}

std::int64_t FloorDiv(std::int64_t a, std::int64_t b) {
  std::int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}
std::int64_t CeilDiv(std::int64_t a, std::int64_t b) { return -FloorDiv(-a, b); }

struct Scissor {
  int row_begin = 0, row_end = 0, col_begin = 0, col_end = 0;
};

struct TriangleTarget {
  int body_id = 0;
  int triangle = 0;
};

using Snapped = internal::RasterScratch::Snapped;

Snapped Snap(const Eigen::Vector2d& pixel) {
  Snapped s;
  const double extent = std::max(std::abs(pixel.x()), std::abs(pixel.y()));
  if (!(extent < kInt128Range)) {
    s.range = 2;  // also catches NaN
    return s;
  }
  s.range = extent < kInt64Range ? 0 : 1;
  const double scale = static_cast<double>(kSubpixel);
  s.x = std::llround(pixel.x() * scale);
  s.y = std::llround(pixel.y() * scale);
  return s;
}

// The vertices in the order that makes the edge functions positive inside; false for a
// degenerate (zero-area) triangle.
template <typename EdgeT>
bool Orient(const Snapped& s0, const Snapped& s1, const Snapped& s2, std::int64_t* x,
            std::int64_t* y) {
  x[0] = s0.x, x[1] = s1.x, x[2] = s2.x;
  y[0] = s0.y, y[1] = s1.y, y[2] = s2.y;
  const EdgeT area = EdgeT(x[1] - x[0]) * EdgeT(y[2] - y[0]) - EdgeT(y[1] - y[0]) * EdgeT(x[2] - x[0]);
  if (area == 0) return false;
  if (area < 0) {
    std::swap(x[1], x[2]);
    std::swap(y[1], y[2]);
  }
  return true;
}

// Scan-converts one triangle, vertices snapped to 1/256 px (any orientation), into the
// buffers.
template <typename EdgeT>
void DrawTriangle(const Snapped& s0, const Snapped& s1, const Snapped& s2,
                  const DepthPlane& plane, const Scissor& sc, const TriangleTarget& target,
                  RenderBuffers* buffers, RasterStats* stats) {
  std::int64_t x[3], y[3];
  if (!Orient<EdgeT>(s0, s1, s2, x, y)) return;
  const std::int64_t min_x = std::min({x[0], x[1], x[2]});
  const std::int64_t max_x = std::max({x[0], x[1], x[2]});
  const std::int64_t min_y = std::min({y[0], y[1], y[2]});
  const std::int64_t max_y = std::max({y[0], y[1], y[2]});
  const int px0 = static_cast<int>(std::max<std::int64_t>(sc.col_begin, CeilDiv(min_x, kSubpixel)));
  const int px1 =
      static_cast<int>(std::min<std::int64_t>(sc.col_end - 1, FloorDiv(max_x, kSubpixel)));
  const int py0 = static_cast<int>(std::max<std::int64_t>(sc.row_begin, CeilDiv(min_y, kSubpixel)));
  const int py1 =
      static_cast<int>(std::min<std::int64_t>(sc.row_end - 1, FloorDiv(max_y, kSubpixel)));
  if (px0 > px1 || py0 > py1) return;
  ++stats->triangles_drawn;

  // Edge i runs from vertex i to vertex i+1; E_i(P) = dx (Py - Ay) - dy (Px - Ax) > 0 inside.
  // Top-left rule: a pixel centre exactly on an edge belongs to the triangle when the edge
  // is a left edge (dy < 0 with v down) or a top edge (dy == 0, dx > 0); the opposite
  // direction of a shared edge is then neither, so exactly one neighbour takes the pixel.
  EdgeT row_e[3], step_x[3], step_y[3];
  const std::int64_t start_x = static_cast<std::int64_t>(px0) * kSubpixel;
  const std::int64_t start_y = static_cast<std::int64_t>(py0) * kSubpixel;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    const std::int64_t dx = x[j] - x[i];
    const std::int64_t dy = y[j] - y[i];
    const bool top_left = dy < 0 || (dy == 0 && dx > 0);
    row_e[i] = EdgeT(dx) * EdgeT(start_y - y[i]) - EdgeT(dy) * EdgeT(start_x - x[i]) +
               (top_left ? 0 : -1);
    step_x[i] = -EdgeT(dy) * kSubpixel;
    step_y[i] = EdgeT(dx) * kSubpixel;
  }

  const std::int32_t body_id = target.body_id;
  const std::int32_t triangle_id = target.triangle;
  std::int64_t written = 0;
  const EdgeT last = px1 - px0;
  for (int py = py0; py <= py1; ++py) {
    // The covered pixels of a row are one exact span: edge i needs e_i + k * step_x_i >= 0
    // for the k-th pixel, a bound on k from one integer division.
    EdgeT k_lo = 0, k_hi = last;
    for (int i = 0; i < 3 && k_lo <= k_hi; ++i) {
      const EdgeT e = row_e[i], sx = step_x[i];
      if (sx > 0) {
        if (e < 0) k_lo = std::max(k_lo, (-e + sx - 1) / sx);
      } else if (sx < 0) {
        if (e < 0) {
          k_hi = -1;
        } else {
          k_hi = std::min(k_hi, e / -sx);
        }
      } else if (e < 0) {
        k_hi = -1;
      }
    }
    row_e[0] += step_y[0];
    row_e[1] += step_y[1];
    row_e[2] += step_y[2];
    if (k_lo > k_hi) continue;
    double* depth_row = buffers->depth.row(py);
    std::int32_t* body_row = buffers->body_id.row(py);
    std::int32_t* tri_row = buffers->triangle_id.row(py);
    const double row_term = plane.b * py + plane.c;
    const int x_end = px0 + static_cast<int>(k_hi);
    for (int px = px0 + static_cast<int>(k_lo); px <= x_end; ++px) {
      const double lin = plane.a * px + row_term;
      double z = plane.perspective ? plane.num / lin : lin;
      // Clamp guards the 1/512 px fringe that snapping can add; NaN fails the test below.
      z = z < plane.z_min ? plane.z_min : (z > plane.z_max ? plane.z_max : z);
      if (z < depth_row[px]) {
        depth_row[px] = z;
        body_row[px] = body_id;
        tri_row[px] = triangle_id;
        ++written;
      }
    }
  }
  stats->pixels_written += written;
}

// Calls draw(EdgeT{}) with the integer width of the edge functions that the coordinate range
// needs, or counts the triangle as dropped.
template <typename Draw>
void WithEdgeType(const Snapped& s0, const Snapped& s1, const Snapped& s2, RasterStats* stats,
                  Draw&& draw) {
  const int range = std::max({s0.range, s1.range, s2.range});
  if (range == 0) {
    draw(std::int64_t{0});
  } else if (range == 1) {
    draw(Int128{0});
  } else {
    ++stats->triangles_dropped;
  }
}

// Sub-sample positions (SubsampleOffset) in 1/256 px from the pixel's corner at (-1/2, -1/2):
// 16 k + 8 and 16 r(k) + 8 before the pixel's shift.
constexpr int kSubsampleX[kSubsamplesPerPixel] = {8,   24,  40,  56,  72,  88,  104, 120,
                                                  136, 152, 168, 184, 200, 216, 232, 248};
constexpr int kSubsampleY[kSubsamplesPerPixel] = {8,   136, 72,  200, 40,  168, 104, 232,
                                                  24,  152, 88,  216, 56,  184, 120, 248};

// The pixel's shift of the pattern, (jx, jy) in [-8, 8) / 256 px, from a hash of (u, v).
std::pair<int, int> PatternShift(int u, int v) {
  std::uint32_t h = static_cast<std::uint32_t>(u) * 0x9E3779B1u ^ static_cast<std::uint32_t>(v) * 0x85EBCA77u;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  return {static_cast<int>(h & 15u) - 8, static_cast<int>((h >> 4) & 15u) - 8};
}

// Offset of sample k of pixel (u, v) from the pixel centre, 1/256 px, in [-128, 128): the
// pattern shifted by the pixel's shift, which keeps each sample in its 1/16 px column and row.
void SampleOffsets(int u, int v, int* ox, int* oy) {
  const auto [jx, jy] = PatternShift(u, v);
  for (int k = 0; k < kSubsamplesPerPixel; ++k) {
    ox[k] = kSubsampleX[k] + jx - 128;
    oy[k] = kSubsampleY[k] + jy - 128;
  }
}

// Scan-converts one triangle into the sub-samples of the selected pixels.
template <typename EdgeT>
void DrawSubsampleTriangle(const Snapped& s0, const Snapped& s1, const Snapped& s2,
                           const DepthPlane& plane, const Scissor& sc,
                           const TriangleTarget& target, SubsampleBuffers* buffers,
                           RasterStats* stats) {
  std::int64_t x[3], y[3];
  if (!Orient<EdgeT>(s0, s1, s2, x, y)) return;
  // A pixel's samples lie within [-128, 128) / 256 px of its centre.
  constexpr std::int64_t kReach = 128;
  const std::int64_t min_x = std::min({x[0], x[1], x[2]}), max_x = std::max({x[0], x[1], x[2]});
  const std::int64_t min_y = std::min({y[0], y[1], y[2]}), max_y = std::max({y[0], y[1], y[2]});
  const int px0 = static_cast<int>(std::max<std::int64_t>(sc.col_begin, CeilDiv(min_x - kReach, kSubpixel)));
  const int px1 = static_cast<int>(std::min<std::int64_t>(sc.col_end - 1, FloorDiv(max_x + kReach, kSubpixel)));
  const int py0 = static_cast<int>(std::max<std::int64_t>(sc.row_begin, CeilDiv(min_y - kReach, kSubpixel)));
  const int py1 = static_cast<int>(std::min<std::int64_t>(sc.row_end - 1, FloorDiv(max_y + kReach, kSubpixel)));
  if (px0 > px1 || py0 > py1) return;
  ++stats->triangles_drawn;
  // The same edge functions and top-left rule as DrawTriangle, at the sample positions.
  EdgeT dx[3], dy[3], bias[3];
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    dx[i] = EdgeT(x[j] - x[i]);
    dy[i] = EdgeT(y[j] - y[i]);
    bias[i] = (dy[i] < 0 || (dy[i] == 0 && dx[i] > 0)) ? 0 : -1;
  }
  std::int64_t written = 0;
  int ox[kSubsamplesPerPixel], oy[kSubsamplesPerPixel];
  for (int py = py0; py <= py1; ++py) {
    const std::int32_t* slots = buffers->slot.row(py);
    for (int px = px0; px <= px1; ++px) {
      const int slot = slots[px];
      if (slot < 0) continue;
      SampleOffsets(px, py, ox, oy);
      const std::size_t base = static_cast<std::size_t>(slot) * kSubsamplesPerPixel;
      for (int k = 0; k < kSubsamplesPerPixel; ++k) {
        const std::int64_t sx = static_cast<std::int64_t>(px) * kSubpixel + ox[k];
        const std::int64_t sy = static_cast<std::int64_t>(py) * kSubpixel + oy[k];
        bool inside = true;
        for (int i = 0; i < 3 && inside; ++i) {
          inside = dx[i] * EdgeT(sy - y[i]) - dy[i] * EdgeT(sx - x[i]) + bias[i] >= 0;
        }
        if (!inside) continue;
        const double su = px + ox[k] * (1.0 / kSubpixel);
        const double sv = py + oy[k] * (1.0 / kSubpixel);
        const double lin = plane.a * su + plane.b * sv + plane.c;
        double z = plane.perspective ? plane.num / lin : lin;
        z = z < plane.z_min ? plane.z_min : (z > plane.z_max ? plane.z_max : z);
        if (z < buffers->depth[base + k]) {
          buffers->depth[base + k] = z;
          buffers->body_id[base + k] = target.body_id;
          buffers->triangle_id[base + k] = target.triangle;
          ++written;
        }
      }
    }
  }
  stats->pixels_written += written;
}

// Selects the pixels whose squares may overlap a triangle narrower than max_width_px.
void SelectThinTriangle(const Snapped& s0, const Snapped& s1, const Snapped& s2,
                        double max_width_px, const Scissor& sc, SubsampleBuffers* buffers) {
  const double x[3] = {static_cast<double>(s0.x), static_cast<double>(s1.x), static_cast<double>(s2.x)};
  const double y[3] = {static_cast<double>(s0.y), static_cast<double>(s1.y), static_cast<double>(s2.y)};
  double area2 = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
  double longest = 0;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3;
    longest = std::max(longest, std::hypot(x[j] - x[i], y[j] - y[i]));
  }
  // Width = 2 area / longest side, here in 1/256 px; a point (zero area) covers nothing.
  if (!(longest > 0) || !(std::abs(area2) < max_width_px * kSubpixel * longest)) return;
  const double sign = area2 < 0 ? -1.0 : 1.0;
  const double half = 0.5 * kSubpixel;
  const double min_x = std::min({x[0], x[1], x[2]}), max_x = std::max({x[0], x[1], x[2]});
  const double min_y = std::min({y[0], y[1], y[2]}), max_y = std::max({y[0], y[1], y[2]});
  const int px0 = std::max(sc.col_begin, static_cast<int>(std::ceil((min_x - half) / kSubpixel)));
  const int px1 = std::min(sc.col_end - 1, static_cast<int>(std::floor((max_x + half) / kSubpixel)));
  const int py0 = std::max(sc.row_begin, static_cast<int>(std::ceil((min_y - half) / kSubpixel)));
  const int py1 = std::min(sc.row_end - 1, static_cast<int>(std::floor((max_y + half) / kSubpixel)));
  for (int py = py0; py <= py1; ++py) {
    for (int px = px0; px <= px1; ++px) {
      const double cx = static_cast<double>(px) * kSubpixel, cy = static_cast<double>(py) * kSubpixel;
      bool overlaps = true;
      for (int i = 0; i < 3 && overlaps; ++i) {
        const int j = (i + 1) % 3;
        const double dx = x[j] - x[i], dy = y[j] - y[i];
        const double e = sign * (dx * (cy - y[i]) - dy * (cx - x[i]));
        overlaps = e + half * (std::abs(dx) + std::abs(dy)) >= 0;
      }
      if (overlaps) buffers->Select(px, py);
    }
  }
}

bool OutsideScissor(const Eigen::Vector2d& s0, const Eigen::Vector2d& s1,
                    const Eigen::Vector2d& s2, const Scissor& sc) {
  // One pixel of margin covers the snapping; NaN compares false and is handled later.
  const double max_u = std::max({s0.x(), s1.x(), s2.x()});
  const double min_u = std::min({s0.x(), s1.x(), s2.x()});
  const double max_v = std::max({s0.y(), s1.y(), s2.y()});
  const double min_v = std::min({s0.y(), s1.y(), s2.y()});
  return max_u < sc.col_begin - 1.0 || min_u > sc.col_end || max_v < sc.row_begin - 1.0 ||
         min_v > sc.row_end;
}

// Transforms, projects, snaps and (perspective) near-clips every triangle of every body and
// calls draw(s0, s1, s2, plane, target) for each triangle (or clipped piece) that may overlap
// the scissor; throws for a null mesh or a vertex index outside its mesh.
template <typename Draw>
void ForEachTriangle(const Intrinsics& in, const std::vector<RenderBody>& bodies,
                     const Scissor& sc, double near, internal::RasterScratch* scratch,
                     RasterStats* stats, Draw&& draw) {
  std::vector<Eigen::Vector3d>& p_cam = scratch->p_in_camera;
  std::vector<Eigen::Vector2d>& pix = scratch->pixel;
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    const RenderBody& body = bodies[b];
    SEMVIS_CHECK(body.mesh != nullptr, "Rasterize: bodies[" << b << "] has no mesh");
    const TriangleMesh& mesh = *body.mesh;
    const int num_vertices = static_cast<int>(mesh.vertices.size());
    p_cam.resize(num_vertices);
    pix.resize(num_vertices);
    std::vector<Snapped>& snapped = scratch->snapped;
    snapped.resize(num_vertices);
    const Eigen::Matrix3d& r = body.camera_from_model.rotation();
    const Eigen::Vector3d& t = body.camera_from_model.translation();
    for (int i = 0; i < num_vertices; ++i) {
      p_cam[i] = r * mesh.vertices[i] + t;
      pix[i] = in.Project(p_cam[i]);  // garbage for z <= 0 (perspective), never used then
      snapped[i] = Snap(pix[i]);
    }
    const int num_triangles = static_cast<int>(mesh.triangles.size());
    stats->triangles += num_triangles;
    for (int ti = 0; ti < num_triangles; ++ti) {
      const Eigen::Vector3i& tri = mesh.triangles[ti];
      const int i0 = tri[0], i1 = tri[1], i2 = tri[2];
      SEMVIS_CHECK(static_cast<unsigned>(i0) < static_cast<unsigned>(num_vertices) &&
                       static_cast<unsigned>(i1) < static_cast<unsigned>(num_vertices) &&
                       static_cast<unsigned>(i2) < static_cast<unsigned>(num_vertices),
                   "Rasterize: bodies[" << b << "] triangle " << ti << " indexes a vertex outside "
                                        << num_vertices);
      const Eigen::Vector3d& p0 = p_cam[i0];
      const Eigen::Vector3d& p1 = p_cam[i1];
      const Eigen::Vector3d& p2 = p_cam[i2];
      const TriangleTarget target{body.id, ti};
      const bool in0 = !in.perspective || p0.z() >= near;
      const bool in1 = !in.perspective || p1.z() >= near;
      const bool in2 = !in.perspective || p2.z() >= near;
      if (in0 && in1 && in2) {
        if (OutsideScissor(pix[i0], pix[i1], pix[i2], sc)) continue;
        DepthPlane plane;
        if (!MakeDepthPlane(in, p0, p1, p2, &plane)) continue;
        plane.z_min = std::min({p0.z(), p1.z(), p2.z()});
        plane.z_max = std::max({p0.z(), p1.z(), p2.z()});
        draw(snapped[i0], snapped[i1], snapped[i2], plane, target);
        continue;
      }
      if (!in0 && !in1 && !in2) continue;
      // Sutherland-Hodgman against z >= near: a triangle becomes a triangle or a quad.
      ++stats->triangles_clipped;
      DepthPlane plane;
      if (!MakeDepthPlane(in, p0, p1, p2, &plane)) continue;
      const int idx[3] = {i0, i1, i2};
      const bool inside[3] = {in0, in1, in2};
      Eigen::Vector3d poly[4];
      int n = 0;
      for (int k = 0; k < 3; ++k) {
        const int a = idx[k], c = idx[(k + 1) % 3];
        const bool in_a = inside[k], in_c = inside[(k + 1) % 3];
        if (in_a) poly[n++] = p_cam[a];
        if (in_a != in_c) {
          // Lower vertex index first, so both triangles on this edge get the same point.
          const int lo = std::min(a, c), hi = std::max(a, c);
          const Eigen::Vector3d& pl = p_cam[lo];
          const Eigen::Vector3d& ph = p_cam[hi];
          const double s = (near - pl.z()) / (ph.z() - pl.z());
          Eigen::Vector3d q = pl + s * (ph - pl);
          q.z() = near;
          poly[n++] = q;
        }
      }
      plane.z_min = near;
      plane.z_max = std::max({p0.z(), p1.z(), p2.z()});
      Eigen::Vector2d sp[4];
      Snapped snap[4];
      for (int k = 0; k < n; ++k) {
        // The unclipped vertices reuse their snapped values, so neighbours agree exactly.
        sp[k] = in.Project(poly[k]);
        snap[k] = Snap(sp[k]);
      }
      for (int k = 1; k + 1 < n; ++k) {
        if (OutsideScissor(sp[0], sp[k], sp[k + 1], sc)) continue;
        draw(snap[0], snap[k], snap[k + 1], plane, target);
      }
    }
  }
}

// The scissor of `options` in an image of the camera's size; throws for invalid options.
Scissor MakeScissor(const char* who, const Intrinsics& in, const RasterOptions& options) {
  SEMVIS_CHECK(options.Check(), who << ": invalid RasterOptions (rows " << options.row_begin << ".."
                                    << options.row_end << ", cols " << options.col_begin << ".."
                                    << options.col_end << ", near_plane_m " << options.near_plane_m
                                    << ")");
  Scissor sc;
  sc.row_begin = options.row_begin;
  sc.row_end = options.row_end < 0 ? in.height : options.row_end;
  sc.col_begin = options.col_begin;
  sc.col_end = options.col_end < 0 ? in.width : options.col_end;
  SEMVIS_CHECK(sc.row_begin <= sc.row_end && sc.row_end <= in.height,
               who << ": rows [" << sc.row_begin << ", " << sc.row_end
                   << ") outside an image of height " << in.height);
  SEMVIS_CHECK(sc.col_begin <= sc.col_end && sc.col_end <= in.width,
               who << ": columns [" << sc.col_begin << ", " << sc.col_end
                   << ") outside an image of width " << in.width);
  return sc;
}

}  // namespace

void RenderBuffers::Resize(int width, int height) {
  if (depth.width() == width && depth.height() == height && body_id.width() == width &&
      body_id.height() == height && triangle_id.width() == width &&
      triangle_id.height() == height) {
    return;
  }
  depth.Resize(width, height, kInf);
  body_id.Resize(width, height, -1);
  triangle_id.Resize(width, height, -1);
}

void RenderBuffers::Clear(int row_begin, int row_end) {
  SEMVIS_CHECK(0 <= row_begin && row_begin <= row_end && row_end <= height(),
               "RenderBuffers::Clear: rows [" << row_begin << ", " << row_end
                                              << ") outside an image of height " << height());
  const std::size_t begin = static_cast<std::size_t>(row_begin) * width();
  const std::size_t end = static_cast<std::size_t>(row_end) * width();
  std::fill(depth.data() + begin, depth.data() + end, kInf);
  std::fill(body_id.data() + begin, body_id.data() + end, -1);
  std::fill(triangle_id.data() + begin, triangle_id.data() + end, -1);
}

bool RasterOptions::Check() const {
  return row_begin >= 0 && row_end >= -1 && col_begin >= 0 && col_end >= -1 &&
         std::isfinite(near_plane_m) && near_plane_m > 0.0;
}

RasterStats Rasterize(const Camera& camera, const std::vector<RenderBody>& bodies,
                      const RasterOptions& options, RenderBuffers* buffers) {
  SEMVIS_CHECK(buffers != nullptr, "Rasterize: buffers must not be null");
  const Intrinsics in = GetIntrinsics(camera);
  const Scissor sc = MakeScissor("Rasterize", in, options);
  buffers->Resize(in.width, in.height);
  if (options.clear) {
    if (sc.col_begin == 0 && sc.col_end == in.width) {
      buffers->Clear(sc.row_begin, sc.row_end);
    } else {
      for (int v = sc.row_begin; v < sc.row_end; ++v) {
        std::fill(buffers->depth.row(v) + sc.col_begin, buffers->depth.row(v) + sc.col_end, kInf);
        std::fill(buffers->body_id.row(v) + sc.col_begin, buffers->body_id.row(v) + sc.col_end, -1);
        std::fill(buffers->triangle_id.row(v) + sc.col_begin,
                  buffers->triangle_id.row(v) + sc.col_end, -1);
      }
    }
  }
  RasterStats stats;
  if (sc.row_begin == sc.row_end || sc.col_begin == sc.col_end) return stats;
  ForEachTriangle(in, bodies, sc, options.near_plane_m, &buffers->scratch, &stats,
                  [&](const Snapped& a, const Snapped& b, const Snapped& c, const DepthPlane& plane,
                      const TriangleTarget& target) {
                    WithEdgeType(a, b, c, &stats, [&](auto zero) {
                      DrawTriangle<decltype(zero)>(a, b, c, plane, sc, target, buffers, &stats);
                    });
                  });
  return stats;
}

Eigen::Vector2d SubsampleOffset(int u, int v, int k) {
  SEMVIS_CHECK(0 <= k && k < kSubsamplesPerPixel,
               "SubsampleOffset: index " << k << " outside [0, " << kSubsamplesPerPixel << ")");
  int ox[kSubsamplesPerPixel], oy[kSubsamplesPerPixel];
  SampleOffsets(u, v, ox, oy);
  return Eigen::Vector2d(ox[k], oy[k]) / static_cast<double>(kSubpixel);
}

void SubsampleOffsets(int u, int v, Eigen::Vector2d* offsets) {
  int ox[kSubsamplesPerPixel], oy[kSubsamplesPerPixel];
  SampleOffsets(u, v, ox, oy);
  for (int k = 0; k < kSubsamplesPerPixel; ++k) {
    offsets[k] = Eigen::Vector2d(ox[k], oy[k]) / static_cast<double>(kSubpixel);
  }
}

void SubsampleBuffers::Reset(int width, int height) {
  if (slot.width() != width || slot.height() != height) {
    slot.Resize(width, height, -1);
  } else {
    for (const Eigen::Vector2i& p : pixels) slot(p.x(), p.y()) = -1;
  }
  pixels.clear();
  depth.clear();
  body_id.clear();
  triangle_id.clear();
}

int SubsampleBuffers::Select(int u, int v) {
  SEMVIS_CHECK(slot.Contains(u, v), "SubsampleBuffers::Select: pixel (" << u << ", " << v
                                                                         << ") outside the image");
  std::int32_t& s = slot(u, v);
  if (s >= 0) return s;
  s = size();
  pixels.emplace_back(u, v);
  depth.insert(depth.end(), kSubsamplesPerPixel, kInf);
  body_id.insert(body_id.end(), kSubsamplesPerPixel, -1);
  triangle_id.insert(triangle_id.end(), kSubsamplesPerPixel, -1);
  return s;
}

RasterStats RasterizeSubsamples(const Camera& camera, const std::vector<RenderBody>& bodies,
                                const RasterOptions& options, SubsampleBuffers* buffers) {
  SEMVIS_CHECK(buffers != nullptr, "RasterizeSubsamples: buffers must not be null");
  const Intrinsics in = GetIntrinsics(camera);
  const Scissor sc = MakeScissor("RasterizeSubsamples", in, options);
  SEMVIS_CHECK(buffers->slot.width() == in.width && buffers->slot.height() == in.height,
               "RasterizeSubsamples: buffers are " << buffers->slot.width() << "x"
                                                   << buffers->slot.height() << ", the camera "
                                                   << in.width << "x" << in.height);
  RasterStats stats;
  bool any = false;
  for (int s = 0; s < buffers->size(); ++s) {
    const Eigen::Vector2i& p = buffers->pixels[s];
    if (p.x() < sc.col_begin || p.x() >= sc.col_end || p.y() < sc.row_begin || p.y() >= sc.row_end) {
      continue;
    }
    any = true;
    const std::size_t base = static_cast<std::size_t>(s) * kSubsamplesPerPixel;
    std::fill_n(buffers->depth.begin() + base, kSubsamplesPerPixel, kInf);
    std::fill_n(buffers->body_id.begin() + base, kSubsamplesPerPixel, -1);
    std::fill_n(buffers->triangle_id.begin() + base, kSubsamplesPerPixel, -1);
  }
  if (!any) return stats;
  ForEachTriangle(in, bodies, sc, options.near_plane_m, &buffers->scratch, &stats,
                  [&](const Snapped& a, const Snapped& b, const Snapped& c, const DepthPlane& plane,
                      const TriangleTarget& target) {
                    WithEdgeType(a, b, c, &stats, [&](auto zero) {
                      DrawSubsampleTriangle<decltype(zero)>(a, b, c, plane, sc, target, buffers,
                                                            &stats);
                    });
                  });
  return stats;
}

void SelectThinTrianglePixels(const Camera& camera, const std::vector<RenderBody>& bodies,
                              const RasterOptions& options, double max_width_px,
                              SubsampleBuffers* buffers) {
  SEMVIS_CHECK(buffers != nullptr, "SelectThinTrianglePixels: buffers must not be null");
  SEMVIS_CHECK(std::isfinite(max_width_px) && max_width_px > 0,
               "SelectThinTrianglePixels: max_width_px must be positive, got " << max_width_px);
  const Intrinsics in = GetIntrinsics(camera);
  const Scissor sc = MakeScissor("SelectThinTrianglePixels", in, options);
  SEMVIS_CHECK(buffers->slot.width() == in.width && buffers->slot.height() == in.height,
               "SelectThinTrianglePixels: buffers are " << buffers->slot.width() << "x"
                                                        << buffers->slot.height() << ", the camera "
                                                        << in.width << "x" << in.height);
  if (sc.row_begin == sc.row_end || sc.col_begin == sc.col_end) return;
  RasterStats stats;
  ForEachTriangle(in, bodies, sc, options.near_plane_m, &buffers->scratch, &stats,
                  [&](const Snapped& a, const Snapped& b, const Snapped& c, const DepthPlane&,
                      const TriangleTarget&) {
                    if (std::max({a.range, b.range, c.range}) < 2) {
                      SelectThinTriangle(a, b, c, max_width_px, sc, buffers);
                    }
                  });
}

namespace {

int FindBody(const std::vector<RenderBody>& bodies, int id) {
  for (std::size_t i = 0; i < bodies.size(); ++i) {
    if (bodies[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

// Triangle plane in the camera frame; false for a degenerate triangle or bad index.
bool TrianglePlaneInCamera(const RenderBody& body, int triangle, Eigen::Vector3d* p0,
                           Eigen::Vector3d* normal) {
  if (body.mesh == nullptr || triangle < 0 ||
      triangle >= static_cast<int>(body.mesh->triangles.size())) {
    return false;
  }
  const TriangleMesh& mesh = *body.mesh;
  const Eigen::Vector3i& tri = mesh.triangles[triangle];
  const int nv = static_cast<int>(mesh.vertices.size());
  for (int k = 0; k < 3; ++k) {
    if (tri[k] < 0 || tri[k] >= nv) return false;
  }
  const Eigen::Vector3d& a = mesh.vertices[tri[0]];
  const Eigen::Vector3d n_model = (mesh.vertices[tri[1]] - a).cross(mesh.vertices[tri[2]] - a);
  const double len = n_model.norm();
  if (!(len > 0.0)) return false;
  *normal = body.camera_from_model.rotation() * (n_model / len);
  *p0 = body.camera_from_model * a;
  return true;
}

}  // namespace

bool SurfaceAt(const Camera& camera, const std::vector<RenderBody>& bodies,
               const RenderBuffers& buffers, int u, int v, SurfaceSample* sample) {
  SEMVIS_CHECK(sample != nullptr, "SurfaceAt: sample must not be null");
  SEMVIS_CHECK(buffers.body_id.Contains(u, v),
               "SurfaceAt: pixel (" << u << ", " << v << ") outside the buffers");
  const int id = buffers.body_id(u, v);
  if (id < 0) return false;
  const int index = FindBody(bodies, id);
  if (index < 0) return false;
  const int triangle = buffers.triangle_id(u, v);
  Eigen::Vector3d p0, n;
  if (!TrianglePlaneInCamera(bodies[index], triangle, &p0, &n)) return false;
  const Ray ray = PixelRay(camera, Eigen::Vector2d(u, v));
  const double denom = n.dot(ray.direction);
  if (denom == 0.0) return false;
  const double t = n.dot(p0 - ray.origin) / denom;
  sample->p_in_camera = ray.origin + t * ray.direction;
  sample->normal_in_camera = denom > 0.0 ? Eigen::Vector3d(-n) : n;
  sample->body_index = index;
  sample->body_id = id;
  sample->triangle = triangle;
  return true;
}

void RenderNormals(const Camera& camera, const std::vector<RenderBody>& bodies,
                   const RenderBuffers& buffers, int row_begin, int row_end,
                   Image<Eigen::Vector3f>* normals) {
  SEMVIS_CHECK(normals != nullptr, "RenderNormals: normals must not be null");
  SEMVIS_CHECK(0 <= row_begin && row_begin <= row_end && row_end <= buffers.height(),
               "RenderNormals: rows [" << row_begin << ", " << row_end
                                       << ") outside an image of height " << buffers.height());
  const int width = buffers.width();
  if (normals->width() != width || normals->height() != buffers.height()) {
    normals->Resize(width, buffers.height(), Eigen::Vector3f::Zero());
  }
  const Intrinsics in = GetIntrinsics(camera);
  // Consecutive pixels mostly share a triangle: cache its normal.
  int last_id = -2, last_triangle = -2, last_index = -1;
  Eigen::Vector3d last_normal = Eigen::Vector3d::Zero();
  bool last_ok = false;
  for (int v = row_begin; v < row_end; ++v) {
    const std::int32_t* ids = buffers.body_id.row(v);
    const std::int32_t* tris = buffers.triangle_id.row(v);
    Eigen::Vector3f* out = normals->row(v);
    for (int u = 0; u < width; ++u) {
      if (ids[u] < 0) {
        out[u].setZero();
        continue;
      }
      if (ids[u] != last_id || tris[u] != last_triangle) {
        if (ids[u] != last_id) last_index = FindBody(bodies, ids[u]);
        last_id = ids[u];
        last_triangle = tris[u];
        Eigen::Vector3d p0;
        last_ok = last_index >= 0 &&
                  TrianglePlaneInCamera(bodies[last_index], last_triangle, &p0, &last_normal);
      }
      if (!last_ok) {
        out[u].setZero();
        continue;
      }
      // The viewing direction at this pixel: (x', y', 1) for perspective, +z for parallel.
      double view_dot = last_normal.z();
      if (in.perspective) {
        const double yn = in.bv * v + in.b0;
        const double xn = in.au * u + in.av * v + in.a0;
        view_dot += last_normal.x() * xn + last_normal.y() * yn;
      }
      out[u] = (view_dot > 0.0 ? -last_normal : last_normal).cast<float>();
    }
  }
}

bool IsVisible(const Camera& camera, const RenderBuffers& buffers,
               const Eigen::Vector3d& p_in_camera, double tolerance_m) {
  SEMVIS_CHECK(tolerance_m >= 0.0, "IsVisible: tolerance_m must be >= 0, got " << tolerance_m);
  const Eigen::Vector2d q = Project(camera, p_in_camera);
  if (!std::isfinite(q.x()) || !std::isfinite(q.y())) return false;
  const int width = buffers.width(), height = buffers.height();
  if (!(q.x() >= -0.5 && q.x() < width - 0.5 && q.y() >= -0.5 && q.y() < height - 0.5)) {
    return false;
  }
  // Nearest pixel centre (q is inside the image, so it is too).
  const int u = std::clamp(static_cast<int>(std::lround(q.x())), 0, width - 1);
  const int v = std::clamp(static_cast<int>(std::lround(q.y())), 0, height - 1);
  if (buffers.body_id(u, v) < 0) return true;
  // Depth gradient along one axis at (u, v), from neighbours on the same triangle (else the
  // same body), central where both sides qualify.
  auto gradient = [&](int du, int dv) {
    const int tri = buffers.triangle_id(u, v);
    const int id = buffers.body_id(u, v);
    const double d = buffers.depth(u, v);
    double slope[2] = {0.0, 0.0};  // forward, backward
    int level[2] = {0, 0};         // 2: same triangle, 1: same body, 0: neither
    for (int side = 0; side < 2; ++side) {
      const int sign = side == 0 ? 1 : -1;
      const int un = u + sign * du, vn = v + sign * dv;
      if (!buffers.body_id.Contains(un, vn) || buffers.body_id(un, vn) != id) continue;
      level[side] = buffers.triangle_id(un, vn) == tri ? 2 : 1;
      slope[side] = sign * (buffers.depth(un, vn) - d);
    }
    const int top = std::max(level[0], level[1]);
    if (top == 0) return 0.0;
    if (level[0] == top && level[1] == top) return 0.5 * (slope[0] + slope[1]);
    return level[0] == top ? slope[0] : slope[1];
  };
  const double predicted =
      buffers.depth(u, v) + gradient(1, 0) * (q.x() - u) + gradient(0, 1) * (q.y() - v);
  return p_in_camera.z() <= predicted + tolerance_m;
}

bool OutlineOptions::Check() const {
  return std::isfinite(max_distance_px) && max_distance_px > 0.0 && !std::isnan(depth_jump_m);
}

void OutlineDistance(const RenderBuffers& buffers, int row_begin, int row_end,
                     const OutlineOptions& options, ImageF32* distance_px) {
  SEMVIS_CHECK(distance_px != nullptr, "OutlineDistance: distance_px must not be null");
  SEMVIS_CHECK(options.Check(), "OutlineDistance: invalid options (max_distance_px "
                                    << options.max_distance_px << ")");
  const int width = buffers.width(), height = buffers.height();
  SEMVIS_CHECK(0 <= row_begin && row_begin <= row_end && row_end <= height,
               "OutlineDistance: rows [" << row_begin << ", " << row_end
                                         << ") outside an image of height " << height);
  if (distance_px->width() != width || distance_px->height() != height) {
    distance_px->Resize(width, height, static_cast<float>(options.max_distance_px));
  }
  if (row_begin == row_end || width == 0) return;
  const double max_d = options.max_distance_px;
  const int reach = static_cast<int>(std::ceil(max_d));
  const int win_begin = std::max(0, row_begin - reach);
  const int win_end = std::min(height, row_end + reach);
  const int win_rows = win_end - win_begin;
  const bool use_depth = options.depth_jump_m > 0.0;
  const double jump = options.depth_jump_m;
  // Seeds, row by row (row-major, so the passes below stream through memory).
  std::vector<std::uint8_t> seed(static_cast<std::size_t>(win_rows) * width);
  for (int r = 0; r < win_rows; ++r) {
    const int v = win_begin + r;
    const std::int32_t* id = buffers.body_id.row(v);
    const std::int32_t* up = v > 0 ? buffers.body_id.row(v - 1) : nullptr;
    const std::int32_t* down = v + 1 < height ? buffers.body_id.row(v + 1) : nullptr;
    std::uint8_t* out = seed.data() + static_cast<std::size_t>(r) * width;
    for (int u = 0; u < width; ++u) {
      const std::int32_t c = id[u];
      out[u] = (u > 0 && id[u - 1] != c) || (u + 1 < width && id[u + 1] != c) ||
               (up && up[u] != c) || (down && down[u] != c);
    }
    if (!use_depth) continue;
    const double* d = buffers.depth.row(v);
    const double* d_up = v > 0 ? buffers.depth.row(v - 1) : nullptr;
    const double* d_down = v + 1 < height ? buffers.depth.row(v + 1) : nullptr;
    for (int u = 0; u < width; ++u) {
      const std::int32_t c = id[u];
      if (c < 0 || out[u]) continue;  // background, or already a seed (all ids equal here)
      out[u] = (u > 0 && std::abs(d[u - 1] - d[u]) > jump) ||
               (u + 1 < width && std::abs(d[u + 1] - d[u]) > jump) ||
               (d_up && std::abs(d_up[u] - d[u]) > jump) ||
               (d_down && std::abs(d_down[u] - d[u]) > jump);
    }
  }
  // Column pass: vertical distance to the nearest seed in the window (capped), by a
  // downward and an upward sweep over whole rows; then squared, with `big` beyond reach.
  const double cap = max_d + 1.0;
  const double big = 4.0 * (max_d + 2.0) * (max_d + 2.0) + 4.0;
  std::vector<double> g(static_cast<std::size_t>(win_rows) * width);
  for (int r = 0; r < win_rows; ++r) {
    const std::uint8_t* sd = seed.data() + static_cast<std::size_t>(r) * width;
    double* row = g.data() + static_cast<std::size_t>(r) * width;
    const double* prev = r > 0 ? row - width : nullptr;
    for (int u = 0; u < width; ++u) {
      row[u] = sd[u] ? 0.0 : (prev ? std::min(prev[u] + 1.0, cap) : cap);
    }
  }
  for (int r = win_rows - 2; r >= 0; --r) {
    double* row = g.data() + static_cast<std::size_t>(r) * width;
    const double* next = row + width;
    for (int u = 0; u < width; ++u) row[u] = std::min(row[u], next[u] + 1.0);
  }
  // Row pass: lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012).
  std::vector<int> hull(width);
  std::vector<double> bound(width + 1);
  std::vector<double> f(width);
  for (int v = row_begin; v < row_end; ++v) {
    const double* col = g.data() + static_cast<std::size_t>(v - win_begin) * width;
    float* out = distance_px->row(v);
    bool any = false;
    for (int u = 0; u < width; ++u) {
      f[u] = col[u] >= cap ? big : col[u] * col[u];
      any |= col[u] < cap;
    }
    if (!any) {
      std::fill(out, out + width, static_cast<float>(max_d));
      continue;
    }
    int k = 0;
    hull[0] = 0;
    bound[0] = -kInf;
    bound[1] = kInf;
    for (int q = 1; q < width; ++q) {
      // bound[0] = -inf stops the pop at k = 0 (f is finite, so s is finite).
      double s;
      while (true) {
        const int p = hull[k];
        s = ((f[q] + double(q) * q) - (f[p] + double(p) * p)) / (2.0 * (q - p));
        if (s > bound[k]) break;
        --k;
      }
      ++k;
      hull[k] = q;
      bound[k] = s;
      bound[k + 1] = kInf;
    }
    k = 0;
    for (int q = 0; q < width; ++q) {
      while (bound[k + 1] < q) ++k;
      const int p = hull[k];
      const double d2 = double(q - p) * (q - p) + f[p];
      out[q] = static_cast<float>(std::min(max_d, std::sqrt(d2)));
    }
  }
}

}  // namespace semvis
