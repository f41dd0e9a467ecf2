#include "semvis/mesh/mesh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <unordered_map>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// One directed edge of a triangle, keyed by its undirected vertex pair.
struct HalfEdge {
  int lo, hi;
  int triangle;
  bool forward;  // true when the triangle runs lo -> hi
};

std::vector<HalfEdge> SortedHalfEdges(const TriangleMesh& mesh) {
  std::vector<HalfEdge> half_edges;
  half_edges.reserve(mesh.triangles.size() * 3);
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
    const Eigen::Vector3i& tri = mesh.triangles[t];
    for (int i = 0; i < 3; ++i) {
      const int a = tri[i], b = tri[(i + 1) % 3];
      half_edges.push_back({std::min(a, b), std::max(a, b), t, a < b});
    }
  }
  std::sort(half_edges.begin(), half_edges.end(), [](const HalfEdge& x, const HalfEdge& y) {
    if (x.lo != y.lo) return x.lo < y.lo;
    if (x.hi != y.hi) return x.hi < y.hi;
    return x.triangle < y.triangle;
  });
  return half_edges;
}

// One past the last half-edge of the undirected edge that starts at `i` (sorted input).
std::size_t EdgeGroupEnd(const std::vector<HalfEdge>& half_edges, std::size_t i) {
  std::size_t j = i;
  while (j < half_edges.size() && half_edges[j].lo == half_edges[i].lo &&
         half_edges[j].hi == half_edges[i].hi) {
    ++j;
  }
  return j;
}

void CheckIndices(const TriangleMesh& mesh) {
  const int n = static_cast<int>(mesh.vertices.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3i& tri = mesh.triangles[t];
    SEMVIS_CHECK(tri.minCoeff() >= 0 && tri.maxCoeff() < n,
                 "mesh triangle " << t << " indexes a vertex outside 0.." << n - 1);
  }
}

std::int64_t CellIndex(double x, double cell) {
  const double c = std::floor(x / cell);
  SEMVIS_CHECK(std::isfinite(c) && std::abs(c) < 1e15,
               "WeldVertices: coordinate " << x << " is not finite or too large for tolerance "
                                           << cell);
  return static_cast<std::int64_t>(c);
}

struct CellKey {
  std::int64_t x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellKeyHash {
  std::size_t operator()(const CellKey& k) const {
    std::uint64_t h = static_cast<std::uint64_t>(k.x) * 0x9E3779B97F4A7C15ull;
    h ^= static_cast<std::uint64_t>(k.y) * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
    h ^= static_cast<std::uint64_t>(k.z) * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
    return static_cast<std::size_t>(h);
  }
};

std::uint64_t Bits(double x) {
  if (x == 0) x = 0;  // -0 == +0
  std::uint64_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  return bits;
}

}  // namespace

Eigen::Vector3d TriangleNormal(const TriangleMesh& mesh, int triangle) {
  const Eigen::Vector3i& t = mesh.triangles[triangle];
  const Eigen::Vector3d& a = mesh.vertices[t[0]];
  const Eigen::Vector3d n = (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a);
  const double norm = n.norm();
  return norm > 0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::Zero();
}

double TriangleArea(const TriangleMesh& mesh, int triangle) {
  const Eigen::Vector3i& t = mesh.triangles[triangle];
  const Eigen::Vector3d& a = mesh.vertices[t[0]];
  return 0.5 * (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a).norm();
}

BoundingBox ComputeBoundingBox(const TriangleMesh& mesh) {
  SEMVIS_CHECK(!mesh.empty(), "ComputeBoundingBox: the mesh has no triangles");
  CheckIndices(mesh);
  BoundingBox box;
  box.min.setConstant(std::numeric_limits<double>::infinity());
  box.max.setConstant(-std::numeric_limits<double>::infinity());
  for (const Eigen::Vector3i& t : mesh.triangles) {
    for (int i = 0; i < 3; ++i) {
      box.min = box.min.cwiseMin(mesh.vertices[t[i]]);
      box.max = box.max.cwiseMax(mesh.vertices[t[i]]);
    }
  }
  return box;
}

void Transform(const SE3& target_from_source, TriangleMesh* mesh) {
  SEMVIS_CHECK(mesh != nullptr, "Transform: mesh is null");
  for (Eigen::Vector3d& p : mesh->vertices) p = target_from_source * p;
}

TriangleMesh Merge(const std::vector<TriangleMesh>& meshes) {
  TriangleMesh out;
  for (const TriangleMesh& m : meshes) {
    const int offset = static_cast<int>(out.vertices.size());
    out.vertices.insert(out.vertices.end(), m.vertices.begin(), m.vertices.end());
    for (const Eigen::Vector3i& t : m.triangles) {
      out.triangles.push_back(t + Eigen::Vector3i::Constant(offset));
    }
  }
  return out;
}

double SignedVolume(const TriangleMesh& mesh) {
  CheckIndices(mesh);
  if (mesh.empty()) return 0;
  // Relative to the first vertex: the sum is translation invariant for a closed mesh and
  // this keeps the products small (less cancellation).
  const Eigen::Vector3d o = mesh.vertices[mesh.triangles[0][0]];
  double volume = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]] - o, b = mesh.vertices[t[1]] - o,
                          c = mesh.vertices[t[2]] - o;
    volume += a.dot(b.cross(c));
  }
  return volume / 6.0;
}

double SurfaceArea(const TriangleMesh& mesh) {
  CheckIndices(mesh);
  double area = 0;
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) area += TriangleArea(mesh, t);
  return area;
}

int WeldVertices(double tolerance_m, TriangleMesh* mesh) {
  SEMVIS_CHECK(mesh != nullptr, "WeldVertices: mesh is null");
  SEMVIS_CHECK(std::isfinite(tolerance_m) && tolerance_m >= 0,
               "WeldVertices: tolerance must be finite and >= 0, got " << tolerance_m);
  CheckIndices(*mesh);
  const int n = static_cast<int>(mesh->vertices.size());
  std::vector<int> new_index(n, -1);
  std::vector<Eigen::Vector3d> kept;
  kept.reserve(n);

  // Only vertices that triangles use take part (unused ones are removed).
  std::vector<char> used(n, 0);
  for (const Eigen::Vector3i& t : mesh->triangles) used[t[0]] = used[t[1]] = used[t[2]] = 1;

  if (tolerance_m == 0) {
    struct Key {
      std::uint64_t x, y, z;
      bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
    };
    struct KeyHash {
      std::size_t operator()(const Key& k) const {
        std::uint64_t h = k.x * 0x9E3779B97F4A7C15ull;
        h ^= k.y * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
        h ^= k.z * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
        return static_cast<std::size_t>(h);
      }
    };
    std::unordered_map<Key, int, KeyHash> index;
    index.reserve(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      if (!used[i]) continue;
      const Eigen::Vector3d& p = mesh->vertices[i];
      const auto [it, inserted] =
          index.emplace(Key{Bits(p.x()), Bits(p.y()), Bits(p.z())}, static_cast<int>(kept.size()));
      if (inserted) kept.push_back(p);
      new_index[i] = it->second;
    }
  } else {
    // Grid of cell = tolerance: any vertex within tolerance lies in one of the 27 cells
    // around, so each lookup is O(1) for a mesh whose vertices are not piled up.
    std::unordered_map<CellKey, std::vector<int>, CellKeyHash> grid;
    grid.reserve(static_cast<std::size_t>(n));
    const double tol2 = tolerance_m * tolerance_m;
    for (int i = 0; i < n; ++i) {
      if (!used[i]) continue;
      const Eigen::Vector3d& p = mesh->vertices[i];
      const CellKey key{CellIndex(p.x(), tolerance_m), CellIndex(p.y(), tolerance_m),
                        CellIndex(p.z(), tolerance_m)};
      int found = -1;
      for (int dx = -1; dx <= 1 && found < 0; ++dx) {
        for (int dy = -1; dy <= 1 && found < 0; ++dy) {
          for (int dz = -1; dz <= 1 && found < 0; ++dz) {
            const auto it = grid.find({key.x + dx, key.y + dy, key.z + dz});
            if (it == grid.end()) continue;
            for (int k : it->second) {
              if ((kept[k] - p).squaredNorm() <= tol2) {
                found = k;
                break;
              }
            }
          }
        }
      }
      if (found < 0) {
        found = static_cast<int>(kept.size());
        kept.push_back(p);
        grid[key].push_back(found);
      }
      new_index[i] = found;
    }
  }
  for (Eigen::Vector3i& t : mesh->triangles) {
    for (int i = 0; i < 3; ++i) t[i] = new_index[t[i]];
  }
  const int removed = n - static_cast<int>(kept.size());
  mesh->vertices = std::move(kept);
  return removed;
}

std::vector<std::array<int, 3>> TriangleNeighbours(const TriangleMesh& mesh) {
  CheckIndices(mesh);
  std::vector<std::array<int, 3>> neighbours(mesh.triangles.size(), {-1, -1, -1});
  const std::vector<HalfEdge> half_edges = SortedHalfEdges(mesh);
  for (std::size_t i = 0; i < half_edges.size();) {
    const std::size_t j = EdgeGroupEnd(half_edges, i);
    if (j - i == 2) {
      const int ta = half_edges[i].triangle, tb = half_edges[i + 1].triangle;
      const int lo = half_edges[i].lo, hi = half_edges[i].hi;
      for (const auto& [self, other] : {std::pair{ta, tb}, std::pair{tb, ta}}) {
        const Eigen::Vector3i& t = mesh.triangles[self];
        for (int e = 0; e < 3; ++e) {
          const int a = t[e], b = t[(e + 1) % 3];
          if (std::min(a, b) == lo && std::max(a, b) == hi) neighbours[self][e] = other;
        }
      }
    }
    i = j;
  }
  return neighbours;
}

const char* EdgeClassName(EdgeClass edge_class) {
  switch (edge_class) {
    case EdgeClass::kSharp:
      return "sharp";
    case EdgeClass::kSilhouette:
      return "silhouette";
    case EdgeClass::kInvisible:
      return "invisible";
    case EdgeClass::kBoundary:
      return "boundary";
  }
  return "unknown";
}

bool EdgeClassOptions::Check() const {
  return std::isfinite(sharp_angle_rad) && std::isfinite(coplanar_angle_rad) &&
         coplanar_angle_rad >= 0 && coplanar_angle_rad <= sharp_angle_rad &&
         sharp_angle_rad <= 3.14159265358979323846;
}

std::vector<MeshEdge> ClassifyEdges(const TriangleMesh& mesh, const EdgeClassOptions& options) {
  SEMVIS_CHECK(options.Check(), "ClassifyEdges: need 0 <= coplanar_angle <= sharp_angle <= pi, got "
                                    << options.coplanar_angle_rad << " and "
                                    << options.sharp_angle_rad << " rad");
  CheckIndices(mesh);
  std::vector<Eigen::Vector3d> normals(mesh.triangles.size());
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
    normals[t] = TriangleNormal(mesh, t);
  }
  const std::vector<HalfEdge> half_edges = SortedHalfEdges(mesh);
  std::vector<MeshEdge> edges;
  edges.reserve(half_edges.size() / 2 + 1);
  for (std::size_t i = 0; i < half_edges.size();) {
    const std::size_t j = EdgeGroupEnd(half_edges, i);
    MeshEdge edge;
    edge.v0 = half_edges[i].lo;
    edge.v1 = half_edges[i].hi;
    edge.num_triangles = static_cast<int>(j - i);
    edge.t0 = half_edges[i].triangle;
    if (edge.num_triangles == 1) {
      edge.edge_class = EdgeClass::kBoundary;
    } else {
      edge.t1 = half_edges[i + 1].triangle;
      Eigen::Vector3d n1 = normals[edge.t1];
      if (half_edges[i].forward == half_edges[i + 1].forward) n1 = -n1;
      edge.angle_rad = std::acos(std::clamp(normals[edge.t0].dot(n1), -1.0, 1.0));
      if (edge.num_triangles > 2 || edge.angle_rad > options.sharp_angle_rad) {
        edge.edge_class = EdgeClass::kSharp;
      } else if (edge.angle_rad < options.coplanar_angle_rad) {
        edge.edge_class = EdgeClass::kInvisible;
      } else {
        edge.edge_class = EdgeClass::kSilhouette;
      }
    }
    edges.push_back(edge);
    i = j;
  }
  return edges;
}

EdgeClassCounts CountEdgeClasses(const std::vector<MeshEdge>& edges) {
  EdgeClassCounts counts;
  for (const MeshEdge& e : edges) {
    switch (e.edge_class) {
      case EdgeClass::kSharp:
        ++counts.sharp;
        break;
      case EdgeClass::kSilhouette:
        ++counts.silhouette;
        break;
      case EdgeClass::kInvisible:
        ++counts.invisible;
        break;
      case EdgeClass::kBoundary:
        ++counts.boundary;
        break;
    }
    if (e.num_triangles > 2) ++counts.non_manifold;
  }
  return counts;
}

bool IsWatertight(const TriangleMesh& mesh) {
  if (mesh.empty()) return false;
  CheckIndices(mesh);
  const std::vector<HalfEdge> half_edges = SortedHalfEdges(mesh);
  for (std::size_t i = 0; i < half_edges.size();) {
    const std::size_t j = EdgeGroupEnd(half_edges, i);
    if (j - i != 2 || half_edges[i].forward == half_edges[i + 1].forward) return false;
    if (half_edges[i].lo == half_edges[i].hi) return false;  // a repeated vertex
    i = j;
  }
  return true;
}

int MarkRepeatedTriangles(const TriangleMesh& mesh, std::vector<char>* keep) {
  SEMVIS_CHECK(keep->size() == mesh.triangles.size(), "one keep flag per triangle");
  std::vector<std::pair<std::array<int, 3>, std::size_t>> keys;
  keys.reserve(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    if (!(*keep)[t]) continue;
    std::array<int, 3> key{mesh.triangles[t][0], mesh.triangles[t][1], mesh.triangles[t][2]};
    std::sort(key.begin(), key.end());
    keys.emplace_back(key, t);
  }
  std::sort(keys.begin(), keys.end());  // equal keys in triangle order: the first copy stays
  int repeated = 0;
  for (std::size_t i = 1; i < keys.size(); ++i) {
    if (keys[i].first == keys[i - 1].first) {
      (*keep)[keys[i].second] = 0;
      ++repeated;
    }
  }
  return repeated;
}

}  // namespace semvis
