#include "semvis/mesh/generators.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kPi = std::numbers::pi;

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}
double Orient(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  return Cross2(b - a, c - a);
}

// Uniform in [0, 1) from the standard-specified mt19937_64 stream, so that seeded models
// are the same with every standard library (std distributions are not specified).
double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }
double Uniform(std::mt19937_64& rng, double lo, double hi) { return lo + (hi - lo) * Uniform(rng); }

// Builds closed meshes face by face; the *Outward variants fix the winding from a
// direction known to point out of the body, so each face is wound correctly by
// construction rather than by careful index order.
class MeshBuilder {
 public:
  int Add(const Eigen::Vector3d& p) {
    mesh_.vertices.push_back(p);
    return static_cast<int>(mesh_.vertices.size()) - 1;
  }
  const Eigen::Vector3d& Vertex(int i) const { return mesh_.vertices[i]; }
  void Triangle(int a, int b, int c) { mesh_.triangles.emplace_back(a, b, c); }
  void TriangleOutward(int a, int b, int c, const Eigen::Vector3d& outward) {
    const auto& v = mesh_.vertices;
    if ((v[b] - v[a]).cross(v[c] - v[a]).dot(outward) >= 0) {
      Triangle(a, b, c);
    } else {
      Triangle(a, c, b);
    }
  }
  // a b c d in cyclic order around a planar convex quad.
  void QuadOutward(int a, int b, int c, int d, const Eigen::Vector3d& outward) {
    TriangleOutward(a, b, c, outward);
    TriangleOutward(a, c, d, outward);
  }
  TriangleMesh Take() { return std::move(mesh_); }

 private:
  TriangleMesh mesh_;
};

// A closed plate with the top z = height(x, y) sampled on an (nx + 1) x (ny + 1) grid over
// x in +-size_x/2, y in +-size_y/2 (height called row by row, y outer, x inner: seeded
// generators rely on that order), walls down to a flat bottom at z = -thickness.
template <typename Height>
TriangleMesh HeightFieldPlate(int nx, int ny, double size_x, double size_y, double thickness,
                              Height height) {
  MeshBuilder b;
  auto top = [&](int i, int j) { return j * (nx + 1) + i; };
  for (int j = 0; j <= ny; ++j) {
    for (int i = 0; i <= nx; ++i) {
      const double x = -size_x / 2 + size_x * i / nx;
      const double y = -size_y / 2 + size_y * j / ny;
      b.Add({x, y, height(x, y)});
    }
  }
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      b.Triangle(top(i, j), top(i + 1, j), top(i + 1, j + 1));
      b.Triangle(top(i, j), top(i + 1, j + 1), top(i, j + 1));
    }
  }
  // The top rim, counter-clockwise seen from +z, and a bottom copy of it.
  std::vector<int> rim;
  for (int i = 0; i < nx; ++i) rim.push_back(top(i, 0));
  for (int j = 0; j < ny; ++j) rim.push_back(top(nx, j));
  for (int i = nx; i > 0; --i) rim.push_back(top(i, ny));
  for (int j = ny; j > 0; --j) rim.push_back(top(0, j));
  std::vector<int> bottom;
  for (int k : rim) {
    const Eigen::Vector3d p = b.Vertex(k);
    bottom.push_back(b.Add({p.x(), p.y(), -thickness}));
  }
  const int centre = b.Add({0, 0, -thickness});
  const int m = static_cast<int>(rim.size());
  for (int k = 0; k < m; ++k) {
    const int l = (k + 1) % m;
    b.Triangle(bottom[k], bottom[l], rim[l]);
    b.Triangle(bottom[k], rim[l], rim[k]);
    b.Triangle(centre, bottom[l], bottom[k]);
  }
  return b.Take();
}

// Drops repeated points and points on a straight line (or a zero-width spike) between
// their neighbours; returns the indices that remain, in input order.
std::vector<int> CleanPolygon(const std::vector<Eigen::Vector2d>& polygon) {
  SEMVIS_CHECK(polygon.size() >= 3, "polygon needs at least 3 points, got " << polygon.size());
  Eigen::Vector2d lo = polygon[0], hi = polygon[0];
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    SEMVIS_CHECK(polygon[i].allFinite(), "polygon point " << i << " is not finite");
    lo = lo.cwiseMin(polygon[i]);
    hi = hi.cwiseMax(polygon[i]);
  }
  const double scale = (hi - lo).norm();
  SEMVIS_CHECK(scale > 0, "polygon has all its points at one place");
  const double eps_length = 1e-12 * scale, eps_area = 1e-12 * scale * scale;
  std::vector<int> idx(polygon.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<int>(i);
  bool changed = true;
  while (changed && idx.size() >= 3) {
    changed = false;
    for (std::size_t i = 0; i < idx.size() && idx.size() >= 3; ++i) {
      const Eigen::Vector2d& prev = polygon[idx[(i + idx.size() - 1) % idx.size()]];
      const Eigen::Vector2d& cur = polygon[idx[i]];
      const Eigen::Vector2d& next = polygon[idx[(i + 1) % idx.size()]];
      if ((cur - prev).norm() <= eps_length || std::abs(Orient(prev, cur, next)) <= eps_area) {
        idx.erase(idx.begin() + static_cast<std::ptrdiff_t>(i));
        changed = true;
        --i;
      }
    }
  }
  SEMVIS_CHECK(idx.size() >= 3, "polygon has fewer than 3 distinct, non-collinear points");
  return idx;
}

bool SegmentsIntersect(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                       const Eigen::Vector2d& c, const Eigen::Vector2d& d) {
  const double o1 = Orient(a, b, c), o2 = Orient(a, b, d), o3 = Orient(c, d, a),
               o4 = Orient(c, d, b);
  if (((o1 > 0 && o2 < 0) || (o1 < 0 && o2 > 0)) && ((o3 > 0 && o4 < 0) || (o3 < 0 && o4 > 0))) {
    return true;
  }
  auto on_segment = [](const Eigen::Vector2d& p, const Eigen::Vector2d& q,
                       const Eigen::Vector2d& r) {  // r on pq, given collinear
    return r.x() >= std::min(p.x(), q.x()) && r.x() <= std::max(p.x(), q.x()) &&
           r.y() >= std::min(p.y(), q.y()) && r.y() <= std::max(p.y(), q.y());
  };
  return (o1 == 0 && on_segment(a, b, c)) || (o2 == 0 && on_segment(a, b, d)) ||
         (o3 == 0 && on_segment(c, d, a)) || (o4 == 0 && on_segment(c, d, b));
}

// O(n^2) test over the edge pairs that do not share a vertex.
void CheckSimple(const std::vector<Eigen::Vector2d>& polygon, const std::vector<int>& idx) {
  const std::size_t n = idx.size();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d &a = polygon[idx[i]], &b = polygon[idx[(i + 1) % n]];
    for (std::size_t j = i + 2; j < n; ++j) {
      if (i == 0 && j == n - 1) continue;  // adjacent through the closing edge
      const Eigen::Vector2d &c = polygon[idx[j]], &d = polygon[idx[(j + 1) % n]];
      SEMVIS_CHECK(!SegmentsIntersect(a, b, c, d),
                   "polygon is not simple: edge " << idx[i] << "-" << idx[(i + 1) % n]
                                                  << " crosses or touches edge " << idx[j]
                                                  << "-" << idx[(j + 1) % n]);
    }
  }
}

// Ear clipping of a cleaned, simple polygon; `idx` in counter-clockwise order.
std::vector<Eigen::Vector3i> EarClip(const std::vector<Eigen::Vector2d>& polygon,
                                     const std::vector<int>& idx) {
  const int n = static_cast<int>(idx.size());
  std::vector<int> prev(n), next(n);
  for (int i = 0; i < n; ++i) {
    prev[i] = (i + n - 1) % n;
    next[i] = (i + 1) % n;
  }
  auto p = [&](int i) -> const Eigen::Vector2d& { return polygon[idx[i]]; };
  auto is_ear = [&](int i) {
    const int a = prev[i], c = next[i];
    if (Orient(p(a), p(i), p(c)) <= 0) return false;  // reflex or flat
    for (int j = next[c]; j != a; j = next[j]) {
      // Inclusive: a vertex on the ear's boundary also blocks it.
      if (Orient(p(a), p(i), p(j)) >= 0 && Orient(p(i), p(c), p(j)) >= 0 &&
          Orient(p(c), p(a), p(j)) >= 0) {
        return false;
      }
    }
    return true;
  };
  std::vector<Eigen::Vector3i> triangles;
  triangles.reserve(n - 2);
  int remaining = n, i = 0, misses = 0;
  while (remaining > 3) {
    if (is_ear(i)) {
      triangles.emplace_back(idx[prev[i]], idx[i], idx[next[i]]);
      next[prev[i]] = next[i];
      prev[next[i]] = prev[i];
      --remaining;
      misses = 0;
      i = prev[i];
    } else {
      SEMVIS_CHECK_RUNTIME(++misses <= remaining,
                           "ear clipping found no ear among " << remaining
                                                              << " points (polygon nearly degenerate)");
      i = next[i];
    }
  }
  triangles.emplace_back(idx[prev[i]], idx[i], idx[next[i]]);
  return triangles;
}

// Unit icosphere: 20 f^2 triangles, outward.
TriangleMesh UnitIcosphere(int frequency) {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  const std::vector<Eigen::Vector3d> ico = {
      {-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
      {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                            {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                            {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                            {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  const int f = frequency;
  TriangleMesh mesh;
  for (const auto& face : faces) {
    Eigen::Vector3d a = ico[face[0]], b = ico[face[1]], c = ico[face[2]];
    if ((b - a).cross(c - a).dot(a + b + c) < 0) std::swap(b, c);
    const int base = static_cast<int>(mesh.vertices.size());
    auto index = [&](int i, int j) {  // row i (towards b), column j (towards c)
      return base + i * (f + 1) - i * (i - 1) / 2 + j;
    };
    for (int i = 0; i <= f; ++i) {
      for (int j = 0; j <= f - i; ++j) {
        const Eigen::Vector3d q = a + (b - a) * (double(i) / f) + (c - a) * (double(j) / f);
        mesh.vertices.push_back(q.normalized());
      }
    }
    for (int i = 0; i < f; ++i) {
      for (int j = 0; j < f - i; ++j) {
        mesh.triangles.emplace_back(index(i, j), index(i + 1, j), index(i, j + 1));
        if (i + j <= f - 2) {
          mesh.triangles.emplace_back(index(i + 1, j), index(i + 1, j + 1), index(i, j + 1));
        }
      }
    }
  }
  // Points on shared icosahedron edges were computed once per face; the closest distinct
  // vertices are about 1/f apart on the unit sphere.
  WeldVertices(1e-4 / f, &mesh);
  return mesh;
}

}  // namespace

double SignedArea2(const std::vector<Eigen::Vector2d>& polygon) {
  double area2 = 0;
  for (std::size_t i = 0; i < polygon.size(); ++i) {
    area2 += Cross2(polygon[i], polygon[(i + 1) % polygon.size()]);
  }
  return area2;
}

std::vector<Eigen::Vector3i> TriangulatePolygon(const std::vector<Eigen::Vector2d>& polygon) {
  std::vector<int> idx = CleanPolygon(polygon);
  CheckSimple(polygon, idx);
  std::vector<Eigen::Vector2d> clean(idx.size());
  for (std::size_t i = 0; i < idx.size(); ++i) clean[i] = polygon[idx[i]];
  if (SignedArea2(clean) < 0) std::reverse(idx.begin(), idx.end());
  return EarClip(polygon, idx);
}

TriangleMesh MakePrism(const std::vector<Eigen::Vector2d>& polygon, double thickness_m) {
  SEMVIS_CHECK(std::isfinite(thickness_m) && thickness_m > 0,
               "MakePrism: thickness must be positive, got " << thickness_m << " m");
  std::vector<int> idx = CleanPolygon(polygon);
  CheckSimple(polygon, idx);
  std::vector<Eigen::Vector2d> ring(idx.size());
  for (std::size_t i = 0; i < idx.size(); ++i) ring[i] = polygon[idx[i]];
  if (SignedArea2(ring) < 0) std::reverse(ring.begin(), ring.end());
  std::vector<int> identity(ring.size());
  for (std::size_t i = 0; i < ring.size(); ++i) identity[i] = static_cast<int>(i);
  const std::vector<Eigen::Vector3i> cap = EarClip(ring, identity);

  const int n = static_cast<int>(ring.size());
  const double h = thickness_m / 2;
  TriangleMesh mesh;
  mesh.vertices.reserve(2 * n);
  for (const Eigen::Vector2d& p : ring) mesh.vertices.emplace_back(p.x(), p.y(), -h);
  for (const Eigen::Vector2d& p : ring) mesh.vertices.emplace_back(p.x(), p.y(), h);
  for (const Eigen::Vector3i& t : cap) {
    mesh.triangles.emplace_back(t[0] + n, t[1] + n, t[2] + n);  // top, +z
    mesh.triangles.emplace_back(t[2], t[1], t[0]);               // bottom, -z
  }
  // Counter-clockwise ring: the interior is on the left, so (b_i, b_j, t_j) faces out.
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    mesh.triangles.emplace_back(i, j, j + n);
    mesh.triangles.emplace_back(i, j + n, i + n);
  }
  return mesh;
}

bool GripperOptions::Check() const {
  return length_m > 0 && tip_width_m > 0 && base_width_m >= tip_width_m && thickness_m > 0 &&
         gap_m > 0 && jaw_length_m > 0 && jaw_length_m < length_m && flare_m >= 0 &&
         std::isfinite(length_m + tip_width_m + base_width_m + thickness_m + gap_m +
                       jaw_length_m + flare_m);
}

GripperModel MakeGripper(const GripperOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeGripper: invalid options (need positive sizes, base_width >= "
                          "tip_width, jaw_length < length, flare >= 0)");
  const double g = o.gap_m / 2;
  // Left arm, counter-clockwise: tip outer corner, tip inner corner, end of the jaw,
  // base inner corner, base outer corner.
  const std::vector<Eigen::Vector2d> left = {{-g - o.tip_width_m, 0.0},
                                             {-g, 0.0},
                                             {-g, o.jaw_length_m},
                                             {-g - o.flare_m, o.length_m},
                                             {-g - o.flare_m - o.base_width_m, o.length_m}};
  std::vector<Eigen::Vector2d> right;
  for (const Eigen::Vector2d& p : left) right.emplace_back(-p.x(), p.y());
  return {MakePrism(left, o.thickness_m), MakePrism(right, o.thickness_m)};
}

bool CantileverOptions::Check() const {
  const double s = beam_length_m + beam_width_m + beam_thickness_m + tip_height_m + tip_base_m +
                   tip_setback_m + chip_length_m + chip_width_m + chip_thickness_m + chip_below_m;
  return std::isfinite(s) && beam_length_m > 0 && beam_width_m > 0 && beam_thickness_m > 0 &&
         tip_height_m > 0 && tip_base_m > 0 && tip_base_m < beam_width_m &&
         tip_setback_m > tip_base_m / 2 && beam_length_m - tip_setback_m > tip_base_m / 2 &&
         chip_length_m > 0 && chip_width_m > beam_width_m && chip_below_m > 0 &&
         chip_thickness_m - chip_below_m > beam_thickness_m;
}

TriangleMesh MakeCantilever(const CantileverOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeCantilever: invalid options (the beam must fit inside the chip "
                          "face and the tip base inside the beam)");
  const double L = o.beam_length_m, w = o.beam_width_m / 2, t = o.beam_thickness_m;
  const double cw = o.chip_width_m / 2, z0 = -o.chip_below_m, z1 = o.chip_thickness_m - o.chip_below_m;
  const double cl = o.chip_length_m;
  MeshBuilder b;
  // Chip corners: c[x][y][z] with 0 = low, 1 = high.
  int c[2][2][2];
  for (int ix = 0; ix < 2; ++ix)
    for (int iy = 0; iy < 2; ++iy)
      for (int iz = 0; iz < 2; ++iz) c[ix][iy][iz] = b.Add({ix ? 0.0 : -cl, iy ? cw : -cw, iz ? z1 : z0});
  // Beam corners at the root (x = 0) and the free end (x = L), same order as the chip
  // face: (-y, low z), (+y, low z), (+y, high z), (-y, high z).
  int r[4], e[4];
  const double ys[4] = {-w, w, w, -w}, zs[4] = {0, 0, t, t};
  for (int k = 0; k < 4; ++k) {
    r[k] = b.Add({0, ys[k], zs[k]});
    e[k] = b.Add({L, ys[k], zs[k]});
  }
  const Eigen::Vector3d px(1, 0, 0), py(0, 1, 0), pz(0, 0, 1);
  // Chip: back, sides, top and bottom.
  b.QuadOutward(c[0][0][0], c[0][1][0], c[0][1][1], c[0][0][1], -px);
  b.QuadOutward(c[0][0][0], c[1][0][0], c[1][0][1], c[0][0][1], -py);
  b.QuadOutward(c[0][1][0], c[1][1][0], c[1][1][1], c[0][1][1], py);
  b.QuadOutward(c[0][0][1], c[1][0][1], c[1][1][1], c[0][1][1], pz);
  b.QuadOutward(c[0][0][0], c[1][0][0], c[1][1][0], c[0][1][0], -pz);
  // Chip front face (x = 0): a ring around the beam root.
  const int front[4] = {c[1][0][0], c[1][1][0], c[1][1][1], c[1][0][1]};
  for (int k = 0; k < 4; ++k) b.QuadOutward(front[k], front[(k + 1) % 4], r[(k + 1) % 4], r[k], px);
  // Beam: top, sides, free end.
  b.QuadOutward(r[3], r[2], e[2], e[3], pz);
  b.QuadOutward(r[0], r[3], e[3], e[0], -py);
  b.QuadOutward(r[1], r[2], e[2], e[1], py);
  b.QuadOutward(e[0], e[1], e[2], e[3], px);
  // Beam lower face (z = 0): a ring around the pyramid base.
  const double xc = L - o.tip_setback_m, s = o.tip_base_m / 2;
  const int outer[4] = {r[0], e[0], e[1], r[1]};
  int q[4];
  const double qx[4] = {xc - s, xc + s, xc + s, xc - s}, qy[4] = {-s, -s, s, s};
  for (int k = 0; k < 4; ++k) q[k] = b.Add({qx[k], qy[k], 0});
  for (int k = 0; k < 4; ++k) b.QuadOutward(outer[k], outer[(k + 1) % 4], q[(k + 1) % 4], q[k], -pz);
  const int apex = b.Add({xc, 0, -o.tip_height_m});
  const Eigen::Vector3d inside(xc, 0, -o.tip_height_m / 4);
  for (int k = 0; k < 4; ++k) {
    const int l = (k + 1) % 4;
    const Eigen::Vector3d centroid =
        Eigen::Vector3d(qx[k] + qx[l] + xc, qy[k] + qy[l], -o.tip_height_m) / 3.0;
    b.TriangleOutward(q[k], q[l], apex, centroid - inside);
  }
  return b.Take();
}

bool ProbeOptions::Check() const {
  return std::isfinite(shank_diameter_m + tip_radius_m + taper_length_m + length_m) &&
         tip_radius_m > 0 && shank_diameter_m / 2 > tip_radius_m &&
         taper_length_m > 2 * tip_radius_m && length_m > taper_length_m && segments >= 3 &&
         segments <= 100000 && tip_rings >= 1 && tip_rings <= 1000;
}

TriangleMesh MakeProbe(const ProbeOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeProbe: invalid options (need shank radius > tip radius, "
                          "length > taper_length > 2 tip_radius, segments >= 3, tip_rings >= 1)");
  const double r = o.tip_radius_m, R = o.shank_diameter_m / 2, X = o.taper_length_m;
  // Cone half angle theta: the cone through (X, R) tangent to the tip sphere, centre
  // (r, 0), whose ideal apex is at x = r - r / sin(theta). Monotone in theta: bisect.
  double lo = 1e-9, hi = kPi / 2 - 1e-9;
  for (int it = 0; it < 200; ++it) {
    const double th = 0.5 * (lo + hi);
    (std::tan(th) * (X - r + r / std::sin(th)) > R ? hi : lo) = th;
  }
  const double theta = 0.5 * (lo + hi);
  // Profile (axial x, radius) from the apex to the back.
  std::vector<Eigen::Vector2d> profile = {{0.0, 0.0}};
  for (int i = 1; i <= o.tip_rings; ++i) {
    const double phi = (kPi / 2 - theta) * i / o.tip_rings;
    profile.emplace_back(r - r * std::cos(phi), r * std::sin(phi));
  }
  profile.emplace_back(X, R);
  profile.emplace_back(o.length_m, R);
  profile.emplace_back(o.length_m, 0.0);

  // Outward is d/dphi x d/dprofile for (x, rho cos phi, rho sin phi), so quads are
  // (k, j), (k, j+1), (k+1, j+1), (k+1, j); poles collapse them to triangles.
  const int s = o.segments;
  TriangleMesh mesh;
  std::vector<int> ring_start(profile.size());
  for (std::size_t k = 0; k < profile.size(); ++k) {
    ring_start[k] = static_cast<int>(mesh.vertices.size());
    if (profile[k].y() == 0) {
      mesh.vertices.emplace_back(profile[k].x(), 0, 0);
      continue;
    }
    for (int j = 0; j < s; ++j) {
      const double phi = 2 * kPi * j / s;
      mesh.vertices.emplace_back(profile[k].x(), profile[k].y() * std::cos(phi),
                                 profile[k].y() * std::sin(phi));
    }
  }
  auto at = [&](std::size_t k, int j) {
    return profile[k].y() == 0 ? ring_start[k] : ring_start[k] + (j % s);
  };
  for (std::size_t k = 0; k + 1 < profile.size(); ++k) {
    for (int j = 0; j < s; ++j) {
      const int a = at(k, j), b = at(k, j + 1), c = at(k + 1, j + 1), d = at(k + 1, j);
      if (profile[k].y() != 0) mesh.triangles.emplace_back(a, b, c);
      if (profile[k + 1].y() != 0) mesh.triangles.emplace_back(a, c, d);
    }
  }
  return mesh;
}

bool SphereOptions::Check() const {
  return std::isfinite(diameter_m) && diameter_m > 0 && frequency >= 1 && frequency <= 1000;
}

TriangleMesh MakeSphere(const SphereOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeSphere: need diameter > 0 and frequency in 1..1000, got "
                              << o.diameter_m << " m, " << o.frequency);
  TriangleMesh mesh = UnitIcosphere(o.frequency);
  for (Eigen::Vector3d& v : mesh.vertices) v *= o.diameter_m / 2;
  return mesh;
}

bool PollenOptions::Check() const {
  return std::isfinite(diameter_m + ridge_height_m + ridge_width_m) && diameter_m > 0 &&
         cells >= 2 && cells <= 100000 && ridge_height_m >= 0 && ridge_height_m < diameter_m / 4 &&
         ridge_width_m > 0 && frequency >= 1 && frequency <= 1000;
}

TriangleMesh MakePollen(const PollenOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakePollen: invalid options (need diameter > 0, cells >= 2, "
                          "0 <= ridge_height < diameter/4, ridge_width > 0, frequency 1..1000)");
  std::mt19937_64 rng(o.seed);
  std::vector<Eigen::Vector3d> centres(o.cells);
  for (Eigen::Vector3d& c : centres) {
    const double z = Uniform(rng, -1, 1), phi = Uniform(rng, 0, 2 * kPi);
    const double rho = std::sqrt(std::max(0.0, 1 - z * z));
    c = Eigen::Vector3d(rho * std::cos(phi), rho * std::sin(phi), z);
  }
  TriangleMesh mesh = UnitIcosphere(o.frequency);
  const double base_radius = o.diameter_m / 2 - o.ridge_height_m;
  for (Eigen::Vector3d& u : mesh.vertices) {
    int best = 0, second = 1;
    double d_best = -2, d_second = -2;
    for (int k = 0; k < o.cells; ++k) {
      const double d = centres[k].dot(u);
      if (d > d_best) {
        d_second = d_best;
        second = best;
        d_best = d;
        best = k;
      } else if (d > d_second) {
        d_second = d;
        second = k;
      }
    }
    // Angular distance to the great circle that bisects the two nearest centres.
    const double chord = (centres[best] - centres[second]).norm();
    const double angle = chord > 0 ? std::asin(std::clamp((d_best - d_second) / chord, 0.0, 1.0)) : 0;
    const double x = angle * base_radius / o.ridge_width_m;
    const double relief = x < 1 ? o.ridge_height_m * (1 - x * x) * (1 - x * x) : 0;
    u *= base_radius + relief;
  }
  return mesh;
}

bool SpecimenOptions::Check() const {
  const double s = size_x_m + size_y_m + thickness_m + spacing_m + min_bump_height_m +
                   max_bump_height_m + min_bump_sigma_m + max_bump_sigma_m + roughness_m;
  return std::isfinite(s) && size_x_m > 0 && size_y_m > 0 && thickness_m > 0 && spacing_m > 0 &&
         size_x_m / spacing_m <= 4000 && size_y_m / spacing_m <= 4000 && bumps >= 0 &&
         min_bump_height_m >= 0 && max_bump_height_m >= min_bump_height_m &&
         min_bump_sigma_m > 0 && max_bump_sigma_m >= min_bump_sigma_m && roughness_m >= 0;
}

TriangleMesh MakeSpecimen(const SpecimenOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeSpecimen: invalid options (sizes and spacing positive, at most "
                          "4000 grid cells a side, min <= max for bump heights and radii)");
  std::mt19937_64 rng(o.seed);
  struct Bump {
    double x, y, height, sigma;
  };
  std::vector<Bump> bumps(o.bumps);
  for (Bump& bump : bumps) {
    bump.x = Uniform(rng, -o.size_x_m / 2, o.size_x_m / 2);
    bump.y = Uniform(rng, -o.size_y_m / 2, o.size_y_m / 2);
    bump.height = Uniform(rng, o.min_bump_height_m, o.max_bump_height_m);
    bump.sigma = Uniform(rng, o.min_bump_sigma_m, o.max_bump_sigma_m);
  }
  const int nx = std::max(1, static_cast<int>(std::lround(o.size_x_m / o.spacing_m)));
  const int ny = std::max(1, static_cast<int>(std::lround(o.size_y_m / o.spacing_m)));
  return HeightFieldPlate(nx, ny, o.size_x_m, o.size_y_m, o.thickness_m, [&](double x, double y) {
    double z = o.roughness_m * Uniform(rng);
    for (const Bump& bump : bumps) {
      const double r2 = (x - bump.x) * (x - bump.x) + (y - bump.y) * (y - bump.y);
      if (r2 < 25 * bump.sigma * bump.sigma) {
        z += bump.height * std::exp(-0.5 * r2 / (bump.sigma * bump.sigma));
      }
    }
    return z;
  });
}

bool ReliefOptions::Check() const {
  const double sum = size_m + thickness_m + spacing_m + step_height_m + sphere_radius_m +
                     sphere_centre_z_m + groove_width_m + groove_wall_deg;
  return std::isfinite(sum) && size_m > 0 && thickness_m > 0 && spacing_m > 0 &&
         size_m / spacing_m <= 4000 && step_height_m > 0 && sphere_radius_m > 0 &&
         std::abs(sphere_centre_z_m) < sphere_radius_m && 2 * sphere_radius_m < size_m &&
         groove_width_m > 0 && groove_width_m < size_m && groove_wall_deg > 0 &&
         groove_wall_deg < 90 && (kind != ReliefKind::kGroove ||
                                  GrooveDepth(*this) < thickness_m);
}

double GrooveDepth(const ReliefOptions& o) {
  return o.groove_width_m / 2 * std::tan(o.groove_wall_deg * kPi / 180);
}

std::array<ReliefPad, 3> ReliefPads(const ReliefOptions& o) {
  std::array<ReliefPad, 3> pads;
  for (int k = 0; k < 3; ++k) {
    const double centre = (k - 1) * 0.3 * o.size_m;
    pads[k] = {centre - 0.1 * o.size_m, centre + 0.1 * o.size_m, -0.25 * o.size_m, 0.25 * o.size_m,
               (k + 1) * o.step_height_m};
  }
  return pads;
}

double ReliefHeight(const ReliefOptions& o, double x, double y) {
  switch (o.kind) {
    case ReliefKind::kFlat:
      return 0;
    case ReliefKind::kSteps: {
      // Each pad's wall ramps down over one grid spacing outside its edges.
      const auto ramp = [&](double d) { return std::clamp(1 - d / o.spacing_m, 0.0, 1.0); };
      double z = 0;
      for (const ReliefPad& p : ReliefPads(o)) {
        const double dx = std::max({p.x0_m - x, x - p.x1_m, 0.0});
        const double dy = std::max({p.y0_m - y, y - p.y1_m, 0.0});
        z = std::max(z, p.height_m * ramp(dx) * ramp(dy));
      }
      return z;
    }
    case ReliefKind::kSphere: {
      const double r2 = x * x + y * y, R2 = o.sphere_radius_m * o.sphere_radius_m;
      return r2 < R2 ? std::max(0.0, o.sphere_centre_z_m + std::sqrt(R2 - r2)) : 0.0;
    }
    case ReliefKind::kGroove:
      return -std::max(0.0, (o.groove_width_m / 2 - std::abs(x)) * std::tan(o.groove_wall_deg * kPi / 180));
  }
  return 0;
}

TriangleMesh MakeRelief(const ReliefOptions& o) {
  SEMVIS_CHECK(o.Check(), "MakeRelief: invalid options (need sizes > 0, at most 4000 cells a "
                          "side, |sphere centre z| < radius, sphere inside the plate, groove "
                          "narrower than the plate and shallower than its thickness, wall 0..90 deg)");
  const int n = std::max(1, static_cast<int>(std::lround(o.size_m / o.spacing_m)));
  return HeightFieldPlate(n, n, o.size_m, o.size_m, o.thickness_m,
                          [&](double x, double y) { return ReliefHeight(o, x, y); });
}

}  // namespace semvis
