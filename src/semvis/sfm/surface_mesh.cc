// The only translation unit that includes CGAL (its headers are heavy to compile).
//
// Why Poisson and not an interpolating method (advancing front, ball pivoting, scale space):
// a pollen cloud from SEM structure from motion is noisy (0.3-1 px), has stray mismatches and
// uneven density (more points where the texture is rich). Interpolating methods keep every
// noisy point on the surface, leave holes wherever the density drops, and give a non-manifold
// soup near outliers. Poisson fits a smooth indicator function to oriented normals, so noise
// is averaged out, sparse regions are bridged and the result is one closed, manifold surface.
// Its one need, consistently oriented normals, is met by the cameras: a point is seen from
// its outer side, so the direction to the viewers fixes the sign of every normal.
#include "semvis/sfm/surface_mesh.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Orthogonal_k_neighbor_search.h>
#include <CGAL/Poisson_reconstruction_function.h>
#include <CGAL/Random.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/grid_simplify_point_set.h>
#include <CGAL/jet_estimate_normals.h>
#include <CGAL/mst_orient_normals.h>
#include <CGAL/property_map.h>

#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <new>
#include <numeric>
#include <optional>
#include <sstream>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/core/log.h"

namespace semvis {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Vector = Kernel::Vector_3;
using PointNormal = std::pair<Point, Vector>;

// Below this ratio of the smallest to the largest principal standard deviation the cloud is
// flat (or a line): Poisson would close a sheet into a pancake with no meaning.
constexpr double kMinFlatness = 1e-3;

struct Normalisation {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 1.0;  // world units per normalised unit
};

// Checks the input: sizes, finite coordinates, not degenerate.
void CheckCloud(const std::vector<Eigen::Vector3d>& points,
                const std::vector<Eigen::Vector3d>& toward_viewer,
                const SurfaceMeshOptions& options) {
  SEMVIS_CHECK(options.Check(), "ReconstructSurfaceMesh: invalid SurfaceMeshOptions");
  SEMVIS_CHECK(
      static_cast<int>(points.size()) >= options.min_points,
      "surface mesh: needs at least " << options.min_points << " points, got " << points.size());
  SEMVIS_CHECK(toward_viewer.empty() || toward_viewer.size() == points.size(),
               "surface mesh: " << toward_viewer.size() << " view directions for " << points.size()
                                << " points");
  for (std::size_t i = 0; i < points.size(); ++i) {
    SEMVIS_CHECK(points[i].allFinite(), "surface mesh: point " << i << " is not finite");
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) centre += p;
  centre /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) scatter += (p - centre) * (p - centre).transpose();
  scatter /= static_cast<double>(points.size());
  const Eigen::Vector3d variances =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvalues().cwiseMax(
          0.0);  // ascending
  SEMVIS_CHECK(variances(2) > 0, "surface mesh: all " << points.size() << " points coincide");
  SEMVIS_CHECK(std::sqrt(variances(1) / variances(2)) > kMinFlatness,
               "surface mesh: the points lie on a line (no surface to mesh)");
  SEMVIS_CHECK(std::sqrt(variances(0) / variances(2)) > kMinFlatness,
               "surface mesh: the points lie in a plane (no closed surface to mesh)");
}

// Cells of side `cell` that hold a point: the cells of CGAL::grid_simplify_point_set (floor of
// coordinate / cell), so this is the count it leaves.
long OccupiedCells(const std::vector<PointNormal>& cloud, double cell) {
  std::unordered_set<std::uint64_t> cells;
  cells.reserve(cloud.size());
  // 21 bits per axis: the cloud is normalised to unit RMS radius and a thinning cell is wider
  // than the average spacing, so the indices stay far inside +-2^20.
  const auto index = [cell](double x) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(x / cell)) + (1 << 20)) &
           0x1fffff;
  };
  for (const PointNormal& pn : cloud) {
    const Point& p = pn.first;
    cells.insert(index(p.x()) << 42 | index(p.y()) << 21 | index(p.z()));
  }
  return static_cast<long>(cells.size());
}

// Keeps one point per cell of the coarsest grid that leaves at most max_points (see
// SurfaceMeshOptions::max_points). On a surface the occupied cells fall as 1 / cell^2, which
// gives the first guess from the average spacing and each correction.
void ThinCloud(std::vector<PointNormal>& cloud, int max_points, double spacing) {
  const long n = static_cast<long>(cloud.size());
  if (max_points == 0) return;
  if (n <= max_points) {
    // Below the count, only clusters are merged: a fifth of the bench cloud's points lie
    // within half the mean spacing of another (most likely tracks of one surface feature,
    // such as a SIFT and an AKAZE keypoint on one blob; not traced), and the mesher's bounds,
    // set by the mean spacing, then refine the whole surface to their scale (the 28.7k-point
    // bench cloud took 17.8 s unthinned, 6.6 s with its clusters merged).
    const auto first_removed = CGAL::grid_simplify_point_set(
        cloud, 0.5 * spacing,
        CGAL::parameters::point_map(CGAL::First_of_pair_property_map<PointNormal>()));
    cloud.erase(first_removed, cloud.end());
    return;
  }
  double cell = spacing * std::sqrt(static_cast<double>(n) / max_points);
  long count = OccupiedCells(cloud, cell);
  for (int round = 0; round < 3 && count > 0; ++round) {
    cell *= std::sqrt(static_cast<double>(count) / max_points);
    count = OccupiedCells(cloud, cell);
  }
  while (count > max_points) {
    cell *= 1.03;
    count = OccupiedCells(cloud, cell);
  }
  const auto first_removed = CGAL::grid_simplify_point_set(
      cloud, cell, CGAL::parameters::point_map(CGAL::First_of_pair_property_map<PointNormal>()));
  cloud.erase(first_removed, cloud.end());
}

// Jet normals, then their sign: toward the viewers where known, else by MST propagation.
// Returns how many points were dropped because no orientation reached them.
int EstimateOrientedNormals(std::vector<PointNormal>& cloud,
                            const std::vector<Eigen::Vector3d>& toward_viewer_of,
                            const SurfaceMeshOptions& options) {
  const auto point_map = CGAL::First_of_pair_property_map<PointNormal>();
  const auto normal_map = CGAL::Second_of_pair_property_map<PointNormal>();
  CGAL::jet_estimate_normals<CGAL::Sequential_tag>(
      cloud, options.normal_neighbours,
      CGAL::parameters::point_map(point_map).normal_map(normal_map));
  if (toward_viewer_of.empty()) {
    const auto unoriented =
        CGAL::mst_orient_normals(cloud, options.normal_neighbours,
                                 CGAL::parameters::point_map(point_map).normal_map(normal_map));
    const int removed = static_cast<int>(cloud.end() - unoriented);
    cloud.erase(unoriented, cloud.end());
    return removed;
  }
  std::vector<PointNormal> oriented;
  oriented.reserve(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3d& d = toward_viewer_of[i];
    const Vector& n = cloud[i].second;
    const double dot = n.x() * d.x() + n.y() * d.y() + n.z() * d.z();
    if (d.squaredNorm() == 0) continue;
    oriented.push_back({cloud[i].first, dot < 0 ? -n : n});
  }
  const int removed = static_cast<int>(cloud.size() - oriented.size());
  cloud = std::move(oriented);
  return removed;
}

// Per point, the mean distance to its k nearest other points and their indices (CGAL k-d
// tree; the search is exact, so ties do not change the mean).
struct Neighbours {
  std::vector<double> mean_distance;
  std::vector<int> index;  // k per point
};

Neighbours FindNeighbours(const std::vector<Point>& cloud, int k) {
  using Traits = CGAL::Search_traits_adapter<int, CGAL::Pointer_property_map<Point>::const_type,
                                             CGAL::Search_traits_3<Kernel>>;
  using Search = CGAL::Orthogonal_k_neighbor_search<Traits>;
  const auto point_of = CGAL::make_property_map(cloud);
  std::vector<int> ids(cloud.size());
  std::iota(ids.begin(), ids.end(), 0);
  const Search::Tree tree(ids.begin(), ids.end(), Search::Tree::Splitter(), Traits(point_of));
  const Search::Distance distance(point_of);
  Neighbours out;
  out.mean_distance.assign(cloud.size(), 0.0);
  out.index.assign(cloud.size() * k, 0);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Search search(tree, cloud[i], static_cast<unsigned>(k + 1), 0, true, distance);
    double sum = 0;
    int n = 0;
    for (const auto& [j, squared_distance] : search) {
      if (j == static_cast<int>(i)) continue;
      if (n == k) break;
      sum += std::sqrt(squared_distance);
      out.index[i * k + n] = j;
      ++n;
    }
    for (int m = n; m < k; ++m) out.index[i * k + m] = static_cast<int>(i);
    out.mean_distance[i] = n > 0 ? sum / n : 0.0;
  }
  return out;
}

// The value below which `fraction` of `values` lie (nth_element on a copy).
double Quantile(std::vector<double> values, double fraction) {
  const auto k = static_cast<std::ptrdiff_t>(fraction * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[static_cast<std::size_t>(k)];
}

// Which points to keep (SurfaceMeshOptions::extent_factor and outlier_spacing). First the
// extent: points farther from the per-axis median than extent_factor x the 90th percentile of
// that distance go (medians and percentiles, not the bounding box or the mean, which a few
// hundred far points in ten thousand inflate; clusters of more than k far points pass any
// neighbour test). Then, of the rest, the points whose mean distance to their k nearest
// neighbours exceeds outlier_spacing x the median of that distance over those neighbours: a
// local ratio, so a sparsely matched substrate beside a densely matched grain stays, and a
// point floating off the surface goes.
struct Inliers {
  std::vector<char> keep;
  double median_neighbour_distance = 0.0;  // world units, over the kept points
  int far_from_neighbours = 0;
  int outside_extent = 0;
};

Inliers FindInliers(const std::vector<Point>& cloud, const SurfaceMeshOptions& options) {
  Inliers in;
  in.keep.assign(cloud.size(), 1);
  std::vector<double> coordinate[3];
  for (const Point& p : cloud) {
    for (int a = 0; a < 3; ++a) coordinate[a].push_back(p[a]);
  }
  const Eigen::Vector3d centre(Quantile(coordinate[0], 0.5), Quantile(coordinate[1], 0.5),
                               Quantile(coordinate[2], 0.5));
  std::vector<double> radius(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    radius[i] = (Eigen::Vector3d(cloud[i].x(), cloud[i].y(), cloud[i].z()) - centre).norm();
  }
  const double limit = options.extent_factor * Quantile(radius, 0.9);
  std::vector<int> inside;
  std::vector<Point> inside_points;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (radius[i] > limit) {
      in.keep[i] = 0;
      ++in.outside_extent;
    } else {
      inside.push_back(static_cast<int>(i));
      inside_points.push_back(cloud[i]);
    }
  }
  const int k = options.outlier_neighbours;
  if (static_cast<int>(inside_points.size()) <= k) return in;
  const Neighbours nb = FindNeighbours(inside_points, k);
  std::vector<double> local(k);
  std::vector<double> kept_distance;
  for (std::size_t i = 0; i < inside_points.size(); ++i) {
    for (int m = 0; m < k; ++m) local[m] = nb.mean_distance[nb.index[i * k + m]];
    if (nb.mean_distance[i] > options.outlier_spacing * Quantile(local, 0.5)) {
      in.keep[inside[i]] = 0;
      ++in.far_from_neighbours;
    } else {
      kept_distance.push_back(nb.mean_distance[i]);
    }
  }
  if (!kept_distance.empty()) in.median_neighbour_distance = Quantile(kept_distance, 0.5);
  return in;
}

// Centre (mean) and RMS radius of the kept points: the frame the Poisson stage works in.
Normalisation NormaliseKept(const std::vector<Eigen::Vector3d>& points,
                            const std::vector<char>& keep) {
  Normalisation n;
  double count = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (keep[i]) n.centre += points[i], count += 1;
  }
  n.centre /= count;
  double squared = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (keep[i]) squared += (points[i] - n.centre).squaredNorm();
  }
  n.scale = std::sqrt(squared / count);
  if (!(n.scale > 0)) n.scale = 1.0;
  return n;
}

using Poisson = CGAL::Poisson_reconstruction_function<Kernel>;

// The zero level set of Poisson's piecewise-linear function over its own Delaunay
// tetrahedra (marching tetrahedra), in normalised units. Inside is f < 0, so a vertex with
// f = 0 counts as outside and every crossing lies on an edge with one vertex of each kind:
// each such edge gives one mesh vertex, shared by the tetrahedra around it, so the surface is
// closed and manifold wherever it does not reach the convex hull. The mesh is the function's
// exact level set (CGAL's surface mesher samples the same one), and nothing here depends on
// memory addresses: cells and vertices are visited in their container's order, and the hash
// maps are looked up, never iterated. (CGAL's mesher keeps its bad vertices in a
// std::set<Vertex_handle>, ordered by address: one cloud gave different meshes, or failed,
// from run to run.)
TriangleMesh PoissonLevelSet(const Poisson& function) {
  const auto& tr = function.tr();
  std::unordered_map<const void*, int> vertex_index;
  std::vector<const Point*> position;
  std::vector<double> value;
  vertex_index.reserve(tr.number_of_vertices());
  for (auto v = tr.finite_vertices_begin(); v != tr.finite_vertices_end(); ++v) {
    vertex_index.emplace(&*v, static_cast<int>(position.size()));
    position.push_back(&v->point());
    value.push_back(v->f());
  }
  TriangleMesh mesh;
  std::unordered_map<std::uint64_t, int> edge_vertex;
  const auto crossing = [&](int a, int b) {
    if (a > b) std::swap(a, b);
    const std::uint64_t key = static_cast<std::uint64_t>(a) << 32 | static_cast<std::uint32_t>(b);
    const auto [it, added] = edge_vertex.emplace(key, static_cast<int>(mesh.vertices.size()));
    if (added) {
      const double t = value[a] / (value[a] - value[b]);
      const Point& pa = *position[a];
      const Point& pb = *position[b];
      mesh.vertices.emplace_back(pa.x() + t * (pb.x() - pa.x()), pa.y() + t * (pb.y() - pa.y()),
                                 pa.z() + t * (pb.z() - pa.z()));
    }
    return it->second;
  };
  for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
    int id[4];
    std::vector<int> inside, outside;
    for (int i = 0; i < 4; ++i) {
      id[i] = vertex_index.at(&*c->vertex(i));
      (value[id[i]] < 0 ? inside : outside).push_back(id[i]);
    }
    if (inside.empty() || outside.empty()) continue;
    // Outward: from the inside vertices' centroid toward the outside ones'.
    Eigen::Vector3d out_dir = Eigen::Vector3d::Zero();
    for (int v : outside) {
      out_dir +=
          Eigen::Vector3d(position[v]->x(), position[v]->y(), position[v]->z()) / outside.size();
    }
    for (int v : inside) {
      out_dir -=
          Eigen::Vector3d(position[v]->x(), position[v]->y(), position[v]->z()) / inside.size();
    }
    const auto add = [&](int a, int b, int d) {
      const Eigen::Vector3d n =
          (mesh.vertices[b] - mesh.vertices[a]).cross(mesh.vertices[d] - mesh.vertices[a]);
      mesh.triangles.push_back(n.dot(out_dir) >= 0 ? Eigen::Vector3i(a, b, d)
                                                   : Eigen::Vector3i(a, d, b));
    };
    if (inside.size() == 2) {
      // Crossings on the edges i0-o0, i0-o1, i1-o1, i1-o0 form a quadrilateral, in this order.
      const int q0 = crossing(inside[0], outside[0]), q1 = crossing(inside[0], outside[1]);
      const int q2 = crossing(inside[1], outside[1]), q3 = crossing(inside[1], outside[0]);
      add(q0, q1, q2);
      add(q0, q2, q3);
    } else {
      const std::vector<int>& one = inside.size() == 1 ? inside : outside;
      const std::vector<int>& three = inside.size() == 1 ? outside : inside;
      add(crossing(one[0], three[0]), crossing(one[0], three[1]), crossing(one[0], three[2]));
    }
  }
  return mesh;
}

// Keeps the connected parts of `mesh` with at least `fraction` of the largest part's
// triangles (Poisson closes small bubbles around isolated clusters); returns how many
// parts were dropped. Unused vertices are removed; the order of what is kept is unchanged.
int KeepLargeComponents(TriangleMesh& mesh, double fraction) {
  const int nv = static_cast<int>(mesh.vertices.size());
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  const std::function<int(int)> find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const Eigen::Vector3i& t : mesh.triangles) {
    parent[find(t[1])] = find(t[0]);
    parent[find(t[2])] = find(t[0]);
  }
  std::unordered_map<int, int> size;
  for (const Eigen::Vector3i& t : mesh.triangles) ++size[find(t[0])];
  int largest = 0;
  for (const auto& [root, count] : size) largest = std::max(largest, count);
  int dropped = 0;
  for (const auto& [root, count] : size) dropped += count < fraction * largest;
  if (dropped == 0) return 0;
  TriangleMesh kept;
  std::vector<int> index(nv, -1);
  for (const Eigen::Vector3i& t : mesh.triangles) {
    if (size[find(t[0])] < fraction * largest) continue;
    Eigen::Vector3i u;
    for (int k = 0; k < 3; ++k) {
      if (index[t[k]] < 0) {
        index[t[k]] = static_cast<int>(kept.vertices.size());
        kept.vertices.push_back(mesh.vertices[t[k]]);
      }
      u[k] = index[t[k]];
    }
    kept.triangles.push_back(u);
  }
  mesh = std::move(kept);
  return dropped;
}

// What the bounded stage returns (also its wire format between the processes).
struct PoissonOutcome {
  std::string failure;  // empty: solved
  TriangleMesh mesh;    // normalised units
  long delaunay_vertices = 0;
  int components_dropped = 0;
};

std::string Serialise(const PoissonOutcome& o) {
  std::string bytes;
  const auto put = [&bytes](const void* data, std::size_t size) {
    bytes.append(static_cast<const char*>(data), size);
  };
  const std::int64_t sizes[5] = {static_cast<std::int64_t>(o.failure.size()),
                                 static_cast<std::int64_t>(o.mesh.vertices.size()),
                                 static_cast<std::int64_t>(o.mesh.triangles.size()),
                                 o.delaunay_vertices, o.components_dropped};
  put(sizes, sizeof sizes);
  put(o.failure.data(), o.failure.size());
  for (const Eigen::Vector3d& v : o.mesh.vertices) put(v.data(), 3 * sizeof(double));
  for (const Eigen::Vector3i& t : o.mesh.triangles) put(t.data(), 3 * sizeof(int));
  return bytes;
}

PoissonOutcome Deserialise(const std::string& bytes) {
  PoissonOutcome o;
  std::int64_t sizes[5];
  SEMVIS_CHECK_RUNTIME(bytes.size() >= sizeof sizes, "surface mesh: truncated result");
  std::memcpy(sizes, bytes.data(), sizeof sizes);
  const std::size_t expected =
      sizeof sizes + sizes[0] + sizes[1] * 3 * sizeof(double) + sizes[2] * 3 * sizeof(int);
  SEMVIS_CHECK_RUNTIME(bytes.size() == expected, "surface mesh: result of " << bytes.size()
                                                                            << " bytes, expected "
                                                                            << expected);
  const char* p = bytes.data() + sizeof sizes;
  o.failure.assign(p, sizes[0]);
  p += sizes[0];
  o.mesh.vertices.resize(sizes[1]);
  for (Eigen::Vector3d& v : o.mesh.vertices)
    std::memcpy(v.data(), p, 3 * sizeof(double)), p += 3 * sizeof(double);
  o.mesh.triangles.resize(sizes[2]);
  for (Eigen::Vector3i& t : o.mesh.triangles)
    std::memcpy(t.data(), p, 3 * sizeof(int)), p += 3 * sizeof(int);
  o.delaunay_vertices = sizes[3];
  o.components_dropped = static_cast<int>(sizes[4]);
  return o;
}

// Poisson's function (CGAL: Delaunay refinement, then the sparse solve by conjugate gradients)
// and its level set.
PoissonOutcome SolvePoisson(const std::vector<PointNormal>& cloud, double min_component_fraction) {
  PoissonOutcome o;
  // Fixed seed: CGAL draws from its thread-local default generator, seeded from the clock.
  CGAL::get_default_random() = CGAL::Random(1);
  try {
    Poisson function(cloud.begin(), cloud.end(), CGAL::First_of_pair_property_map<PointNormal>(),
                     CGAL::Second_of_pair_property_map<PointNormal>());
    if (!function.compute_implicit_function()) {
      o.failure = "the Poisson solve failed";
      return o;
    }
    o.delaunay_vertices = static_cast<long>(function.tr().number_of_vertices());
    o.mesh = PoissonLevelSet(function);
  } catch (const CGAL::Failure_exception& e) {
    o.failure = "the Poisson reconstruction failed: " + e.message() + " (" + e.expression() + ")";
    return o;
  }
  if (o.mesh.triangles.empty()) {
    o.failure = "the Poisson level set is empty";
    return o;
  }
  o.components_dropped = KeepLargeComponents(o.mesh, min_component_fraction);
  return o;
}

// Address space in use by this process (bytes; /proc/self/statm).
long AddressSpaceBytes() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0;
  statm >> pages;
  return pages * sysconf(_SC_PAGESIZE);
}

// Memory that process `pid` holds for itself: Private_Clean + Private_Dirty of
// /proc/PID/smaps_rollup, in bytes (0 when unreadable). A forked child starts with every page
// shared with its parent and reuses the parent's free heap without new address space, so
// this, not its address space or RSS, is what it adds.
double PrivateBytes(pid_t pid) {
  std::ifstream rollup("/proc/" + std::to_string(pid) + "/smaps_rollup");
  std::string key;
  std::getline(rollup, key);  // the address range line
  double kb = 0, total = 0;
  while (rollup >> key >> kb) {
    if (key == "Private_Clean:" || key == "Private_Dirty:") total += kb;
    rollup.ignore(1 << 20, '\n');
  }
  return total * 1024.0;
}

// Runs `work` in a child process with at most `memory_mb` of its own memory (PrivateBytes,
// polled every 0.1 s; and RLIMIT_AS at this process's address space + memory_mb, so that a
// fast runaway fails inside the child) and `seconds` of CPU time (RLIMIT_CPU: SIGXCPU ends
// it): a stage that runs away stops with a reason, and this process keeps its memory. CPU time, not wall time, so that a loaded machine does not
// change the outcome; a wall limit of 4 x seconds + 10 s only catches a child that waits.
// Returns the child's bytes, or an empty optional and `why`.
std::optional<std::string> RunBounded(const std::function<std::string()>& work, double seconds,
                                      double memory_mb, std::string* why) {
  int fds[2];
  if (pipe(fds) != 0) {
    *why = std::string("cannot create a pipe for the meshing process: ") + std::strerror(errno);
    return std::nullopt;
  }
  const long limit =
      memory_mb > 0 ? AddressSpaceBytes() + static_cast<long>(memory_mb * 1048576.0) : 0;
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    *why = std::string("cannot start the meshing process: ") + std::strerror(errno);
    return std::nullopt;
  }
  if (pid == 0) {
    close(fds[0]);
    if (limit > 0) {
      const rlimit rl{static_cast<rlim_t>(limit), static_cast<rlim_t>(limit)};
      setrlimit(RLIMIT_AS, &rl);
    }
    if (seconds > 0) {
      // The child's CPU clock starts at zero; the hard limit (SIGKILL) one second later.
      const auto cpu = static_cast<rlim_t>(std::ceil(seconds));
      const rlimit rl{cpu, cpu + 1};
      setrlimit(RLIMIT_CPU, &rl);
    }
    std::string bytes;
    char status = 'k';
    try {
      bytes = work();
    } catch (const std::bad_alloc&) {
      status = 'm';
      bytes.clear();
    } catch (const std::exception& e) {
      status = 'e';
      bytes = e.what();
    }
    bytes.insert(bytes.begin(), status);
    const char* p = bytes.data();
    std::size_t left = bytes.size();
    while (left > 0) {
      const ssize_t n = write(fds[1], p, left);
      if (n <= 0) break;
      p += n;
      left -= static_cast<std::size_t>(n);
    }
    _exit(0);
  }
  close(fds[1]);
  std::string bytes;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration<double>(seconds > 0 ? 4 * seconds + 10 : 1e9);
  bool timed_out = false, over_memory = false;
  char buffer[1 << 16];
  for (;;) {
    const double left_s =
        std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    if (left_s <= 0) {
      timed_out = true;
      break;
    }
    if (memory_mb > 0 && PrivateBytes(pid) > memory_mb * 1048576.0) {
      over_memory = true;
      break;
    }
    pollfd pfd{fds[0], POLLIN, 0};
    const int ready = poll(&pfd, 1, static_cast<int>(std::min(left_s * 1000.0 + 1, 100.0)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t n = read(fds[0], buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    bytes.append(buffer, static_cast<std::size_t>(n));
  }
  close(fds[0]);
  if (timed_out || over_memory) kill(pid, SIGKILL);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  std::ostringstream reason;
  if (timed_out) {
    reason << "the meshing process did not finish within " << 4 * seconds + 10
           << " s of wall time (stopped)";
  } else if (over_memory || (!bytes.empty() && bytes[0] == 'm')) {
    reason << "stopped at the mesh memory budget of " << memory_mb << " MB";
  } else if (WIFSIGNALED(status) && (WTERMSIG(status) == SIGXCPU || WTERMSIG(status) == SIGKILL)) {
    reason << "stopped at the mesh CPU-time budget of " << seconds << " s";
  } else if (WIFSIGNALED(status)) {
    reason << "the meshing process ended on signal " << WTERMSIG(status) << " ("
           << strsignal(WTERMSIG(status)) << ")";
  } else if (bytes.empty()) {
    reason << "the meshing process ended without a result";
  } else if (bytes[0] == 'e') {
    reason << "the meshing process failed: " << bytes.substr(1);
  } else {
    return bytes.substr(1);
  }
  *why = reason.str();
  return std::nullopt;
}

}  // namespace

bool SurfaceMeshOptions::Check() const {
  return min_points >= 10 && (max_points == 0 || max_points >= min_points) &&
         outlier_neighbours >= 3 && outlier_spacing > 1 && extent_factor >= 1 &&
         normal_neighbours >= 6 && min_component_fraction >= 0 && min_component_fraction <= 1 &&
         budget_seconds >= 0 && budget_memory_mb >= 0;
}

SurfaceMeshResult ReconstructSurfaceMesh(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& toward_viewer,
                                         const SurfaceMeshOptions& options) {
  CheckCloud(points, toward_viewer, options);
  SurfaceMeshResult result;
  result.input_points = static_cast<int>(points.size());

  // Repeated points go first (Delaunay insertion keeps one of them, and they would count
  // twice in the neighbour statistics); the cloud keeps its order.
  const std::vector<char> first = FirstOccurrences(points);
  std::vector<int> unique_index;
  std::vector<Point> unique;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!first[i]) {
      ++result.duplicates_removed;
      continue;
    }
    unique_index.push_back(static_cast<int>(i));
    unique.emplace_back(points[i].x(), points[i].y(), points[i].z());
  }
  SEMVIS_CHECK(static_cast<int>(unique.size()) > options.outlier_neighbours,
               "surface mesh: only " << unique.size() << " distinct points, needs more than "
                                     << options.outlier_neighbours);
  const Inliers inliers = FindInliers(unique, options);
  result.outliers_removed = inliers.far_from_neighbours + inliers.outside_extent;
  result.outliers_outside_extent = inliers.outside_extent;
  std::vector<char> keep(points.size(), 0);
  for (std::size_t u = 0; u < unique.size(); ++u) keep[unique_index[u]] = inliers.keep[u];
  SEMVIS_CHECK_RUNTIME(
      static_cast<int>(unique.size()) - result.outliers_removed >= options.min_points / 2,
      "surface mesh: only " << unique.size() - result.outliers_removed << " of " << points.size()
                            << " points left after outlier removal");
  const Normalisation n = NormaliseKept(points, keep);

  // The view direction travels with its point through the thinning via the index in the
  // normal slot (normals are estimated afterwards).
  std::vector<PointNormal> cloud;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!keep[i]) continue;
    const Eigen::Vector3d q = (points[i] - n.centre) / n.scale;
    cloud.push_back({Point(q.x(), q.y(), q.z()), Vector(static_cast<double>(i), 0, 0)});
  }
  // The mean distance to the k nearest neighbours over-estimates the spacing by about
  // sqrt(k / 6) on a surface; the thinning only needs a first guess.
  ThinCloud(
      cloud, options.max_points,
      inliers.median_neighbour_distance / n.scale * std::sqrt(6.0 / options.outlier_neighbours));
  result.thinned_points = static_cast<int>(cloud.size());
  std::vector<Eigen::Vector3d> toward_viewer_of;
  if (!toward_viewer.empty()) {
    for (const PointNormal& pn : cloud) {
      toward_viewer_of.push_back(toward_viewer[static_cast<std::size_t>(pn.second.x())]);
    }
  }
  result.unoriented_removed = EstimateOrientedNormals(cloud, toward_viewer_of, options);
  SEMVIS_CHECK_RUNTIME(static_cast<int>(cloud.size()) >= options.min_points / 2,
                       "surface mesh: only " << cloud.size() << " of " << points.size()
                                             << " points left after outlier removal");
  const auto point_map = CGAL::First_of_pair_property_map<PointNormal>();
  result.average_spacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(
                               cloud, 6, CGAL::parameters::point_map(point_map)) *
                           n.scale;
  LogInfo("surface mesh: Poisson on " + std::to_string(cloud.size()) + " of " +
          std::to_string(points.size()) + " points (" + std::to_string(result.outliers_removed) +
          " outliers, " + std::to_string(inliers.outside_extent) +
          " of them outside the extent, and " + std::to_string(result.duplicates_removed) +
          " duplicates removed" +
          (options.max_points > 0 ? ", thinned to at most " + std::to_string(options.max_points)
                                  : std::string()) +
          ")");

  PoissonOutcome outcome;
  if (options.budget_seconds > 0 || options.budget_memory_mb > 0) {
    std::string why;
    const std::optional<std::string> bytes =
        RunBounded([&] { return Serialise(SolvePoisson(cloud, options.min_component_fraction)); },
                   options.budget_seconds, options.budget_memory_mb, &why);
    if (!bytes) {
      result.message = why;
      return result;
    }
    outcome = Deserialise(*bytes);
  } else {
    outcome = SolvePoisson(cloud, options.min_component_fraction);
  }
  result.delaunay_vertices = outcome.delaunay_vertices;
  result.components_dropped = outcome.components_dropped;
  if (!outcome.failure.empty()) {
    result.message = outcome.failure;
    return result;
  }
  result.mesh = std::move(outcome.mesh);
  for (Eigen::Vector3d& v : result.mesh.vertices) v = n.centre + n.scale * v;
  // The level set is wound outward by construction; a negative volume means the normals'
  // orientation turned the function inside out.
  if (SignedVolume(result.mesh) < 0) {
    for (Eigen::Vector3i& t : result.mesh.triangles) std::swap(t[1], t[2]);
  }
  result.vertices = static_cast<int>(result.mesh.vertices.size());
  result.triangles = static_cast<int>(result.mesh.triangles.size());
  result.watertight = IsWatertight(result.mesh);
  result.area = SurfaceArea(result.mesh);
  result.volume = SignedVolume(result.mesh);
  result.ok = true;
  if (!result.watertight)
    result.message = "the mesh is not closed (it reaches the Poisson domain's hull)";
  return result;
}

std::vector<Eigen::Vector3d> EstimateNormals(const std::vector<Eigen::Vector3d>& points,
                                             int neighbours) {
  SEMVIS_CHECK(neighbours >= 3,
               "EstimateNormals: neighbours must be at least 3, got " << neighbours);
  SEMVIS_CHECK(static_cast<int>(points.size()) > neighbours, "EstimateNormals: needs more than "
                                                                 << neighbours << " points, got "
                                                                 << points.size());
  std::vector<PointNormal> cloud;
  cloud.reserve(points.size());
  for (const Eigen::Vector3d& p : points) cloud.push_back({Point(p.x(), p.y(), p.z()), Vector()});
  CGAL::jet_estimate_normals<CGAL::Sequential_tag>(
      cloud, neighbours,
      CGAL::parameters::point_map(CGAL::First_of_pair_property_map<PointNormal>())
          .normal_map(CGAL::Second_of_pair_property_map<PointNormal>()));
  std::vector<Eigen::Vector3d> normals;
  normals.reserve(cloud.size());
  for (const PointNormal& pn : cloud) {
    const Eigen::Vector3d n(pn.second.x(), pn.second.y(), pn.second.z());
    normals.push_back(n.squaredNorm() > 0 ? n.normalized() : Eigen::Vector3d::UnitZ());
  }
  return normals;
}

std::vector<char> FirstOccurrences(const std::vector<Eigen::Vector3d>& points) {
  const auto less = [&](std::size_t a, std::size_t b) {
    return std::lexicographical_compare(points[a].data(), points[a].data() + 3, points[b].data(),
                                        points[b].data() + 3);
  };
  std::vector<std::size_t> order(points.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), less);  // equal points keep index order
  std::vector<char> first(points.size(), 1);
  for (std::size_t i = 1; i < order.size(); ++i) {
    if (points[order[i]] == points[order[i - 1]]) first[order[i]] = 0;
  }
  return first;
}

std::vector<double> LocalPlaneDistances(const std::vector<Eigen::Vector3d>& points,
                                        int neighbours) {
  SEMVIS_CHECK(neighbours >= 3,
               "LocalPlaneDistances: neighbours must be at least 3, got " << neighbours);
  SEMVIS_CHECK(static_cast<int>(points.size()) > neighbours, "LocalPlaneDistances: needs more than "
                                                                 << neighbours << " points, got "
                                                                 << points.size());
  std::vector<Point> cloud;
  cloud.reserve(points.size());
  for (const Eigen::Vector3d& p : points) cloud.emplace_back(p.x(), p.y(), p.z());
  const Neighbours nb = FindNeighbours(cloud, neighbours);
  std::vector<double> distances(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
    for (int m = 0; m < neighbours; ++m) {
      const Eigen::Vector3d& x = points[nb.index[i * neighbours + m]];
      mean += x;
      second += x * x.transpose();
    }
    mean /= neighbours;
    const Eigen::Matrix3d covariance = second / neighbours - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen(covariance);
    distances[i] = std::abs(eigen.eigenvectors().col(0).dot(points[i] - mean));
  }
  return distances;
}

std::vector<Eigen::Vector3d> TowardViewerDirections(const Reconstruction& reconstruction,
                                                    const MeasurementMatrix& observations) {
  const int frames = static_cast<int>(reconstruction.frames.size());
  const int points = static_cast<int>(reconstruction.points.size());
  SEMVIS_CHECK(observations.w.rows() == 2 * frames && observations.w.cols() == points,
               "view directions: the observation mask is "
                   << observations.w.rows() << "x" << observations.w.cols()
                   << ", the reconstruction has " << frames << " frames and " << points
                   << " points (needs " << 2 * frames << "x" << points << ")");
  std::vector<Eigen::Vector3d> toward(points, Eigen::Vector3d::Zero());
  for (int f = 0; f < frames; ++f) {
    // Camera z points into the scene (x right, y down), so the viewer is at -z.
    const Eigen::Vector3d to_camera =
        -reconstruction.frames[f].camera_from_world.row(2).transpose();
    for (int p = 0; p < points; ++p) {
      if (observations.w(2 * f, p) != 0) toward[p] += to_camera;
    }
  }
  return toward;
}

}  // namespace semvis
