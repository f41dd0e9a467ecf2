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
#include <CGAL/Random.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/grid_simplify_point_set.h>
#include <CGAL/jet_estimate_normals.h>
#include <CGAL/mst_orient_normals.h>
#include <CGAL/poisson_surface_reconstruction.h>
#include <CGAL/property_map.h>
#include <CGAL/remove_outliers.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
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
using Mesh = CGAL::Surface_mesh<Point>;

// Below this ratio of the smallest to the largest principal standard deviation the cloud is
// flat (or a line): Poisson would close a sheet into a pancake with no meaning.
constexpr double kMinFlatness = 1e-3;

struct Normalisation {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double scale = 1.0;  // world units per normalised unit
};

// Checks the input and returns the centring and scaling to unit RMS radius.
Normalisation CheckCloud(const std::vector<Eigen::Vector3d>& points,
                         const std::vector<Eigen::Vector3d>& toward_viewer,
                         const SurfaceMeshOptions& options) {
  SEMVIS_CHECK(options.Check(), "ReconstructSurfaceMesh: invalid SurfaceMeshOptions");
  SEMVIS_CHECK(static_cast<int>(points.size()) >= options.min_points,
               "surface mesh: needs at least " << options.min_points << " points, got "
                                               << points.size());
  SEMVIS_CHECK(toward_viewer.empty() || toward_viewer.size() == points.size(),
               "surface mesh: " << toward_viewer.size() << " view directions for "
                                << points.size() << " points");
  for (std::size_t i = 0; i < points.size(); ++i) {
    SEMVIS_CHECK(points[i].allFinite(), "surface mesh: point " << i << " is not finite");
  }
  Normalisation n;
  for (const Eigen::Vector3d& p : points) n.centre += p;
  n.centre /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) scatter += (p - n.centre) * (p - n.centre).transpose();
  scatter /= static_cast<double>(points.size());
  const Eigen::Vector3d variances = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter)
                                        .eigenvalues()
                                        .cwiseMax(0.0);  // ascending
  SEMVIS_CHECK(variances(2) > 0, "surface mesh: all " << points.size() << " points coincide");
  SEMVIS_CHECK(std::sqrt(variances(1) / variances(2)) > kMinFlatness,
               "surface mesh: the points lie on a line (no surface to mesh)");
  SEMVIS_CHECK(std::sqrt(variances(0) / variances(2)) > kMinFlatness,
               "surface mesh: the points lie in a plane (no closed surface to mesh)");
  n.scale = std::sqrt(variances.sum());
  return n;
}

// Drops at most outlier_percent of the points, those whose mean distance to their k nearest
// neighbours exceeds outlier_spacing x the cloud's average `spacing` (CGAL::remove_outliers).
int RemoveOutliers(std::vector<PointNormal>& cloud, double spacing,
                   const SurfaceMeshOptions& options) {
  const auto first_removed = CGAL::remove_outliers<CGAL::Sequential_tag>(
      cloud, options.outlier_neighbours,
      CGAL::parameters::point_map(CGAL::First_of_pair_property_map<PointNormal>())
          .threshold_percent(options.outlier_percent)
          .threshold_distance(options.outlier_spacing * spacing));
  const int removed = static_cast<int>(cloud.end() - first_removed);
  cloud.erase(first_removed, cloud.end());
  return removed;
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
    const auto unoriented = CGAL::mst_orient_normals(
        cloud, options.normal_neighbours,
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

TriangleMesh ToTriangleMesh(const Mesh& mesh, const Normalisation& n) {
  TriangleMesh out;
  std::vector<int> index(mesh.number_of_vertices() + mesh.number_of_removed_vertices(), -1);
  for (const Mesh::Vertex_index v : mesh.vertices()) {
    const Point& p = mesh.point(v);
    index[v.idx()] = static_cast<int>(out.vertices.size());
    out.vertices.push_back(n.centre + n.scale * Eigen::Vector3d(p.x(), p.y(), p.z()));
  }
  for (const Mesh::Face_index f : mesh.faces()) {
    Eigen::Vector3i tri;
    int k = 0;
    for (const Mesh::Vertex_index v : CGAL::vertices_around_face(mesh.halfedge(f), mesh)) {
      if (k < 3) tri[k] = index[v.idx()];
      ++k;
    }
    if (k == 3) out.triangles.push_back(tri);
  }
  // Poisson's level set is wound consistently, but its sign follows the normals' convention.
  if (SignedVolume(out) < 0) {
    for (Eigen::Vector3i& t : out.triangles) std::swap(t[1], t[2]);
  }
  return out;
}

}  // namespace

bool SurfaceMeshOptions::Check() const {
  return min_points >= 10 && (max_points == 0 || max_points >= min_points) &&
         outlier_neighbours >= 3 && outlier_percent >= 0 &&
         outlier_percent < 100 && outlier_spacing > 0 && normal_neighbours >= 6 &&
         mesh_angle_deg > 0 && mesh_angle_deg <= 30 && mesh_radius_spacing > 0 &&
         mesh_distance_spacing > 0;
}

SurfaceMeshResult ReconstructSurfaceMesh(const std::vector<Eigen::Vector3d>& points,
                                         const std::vector<Eigen::Vector3d>& toward_viewer,
                                         const SurfaceMeshOptions& options) {
  const Normalisation n = CheckCloud(points, toward_viewer, options);
  SurfaceMeshResult result;
  result.input_points = static_cast<int>(points.size());

  // The view direction travels with its point through outlier removal via the index in the
  // normal slot (normals are estimated afterwards).
  // Repeated points go first (the mesher's Delaunay insertion stops on them); the cloud keeps
  // its order, on which the mesher's run time depends (lexicographic order cost 3 s more on the
  // 100-frame bench cloud).
  const std::vector<char> first = FirstOccurrences(points);
  std::vector<PointNormal> cloud;
  cloud.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!first[i]) {
      ++result.duplicates_removed;
      continue;
    }
    const Eigen::Vector3d q = (points[i] - n.centre) / n.scale;
    cloud.push_back({Point(q.x(), q.y(), q.z()), Vector(static_cast<double>(i), 0, 0)});
  }
  const auto point_map = CGAL::First_of_pair_property_map<PointNormal>();
  const double outlier_spacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(
      cloud, options.outlier_neighbours, CGAL::parameters::point_map(point_map));
  result.outliers_removed = RemoveOutliers(cloud, outlier_spacing, options);
  // The mean distance to the k-th neighbours over-estimates the spacing by about sqrt(k / 6)
  // on a surface; the thinning only needs a first guess.
  ThinCloud(cloud, options.max_points,
            outlier_spacing * std::sqrt(6.0 / options.outlier_neighbours));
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

  const double spacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(
      cloud, 6, CGAL::parameters::point_map(point_map));
  result.average_spacing = spacing * n.scale;
  LogInfo("surface mesh: Poisson on " + std::to_string(cloud.size()) + " of " +
          std::to_string(points.size()) + " points (" + std::to_string(result.outliers_removed) +
          " outliers and " + std::to_string(result.duplicates_removed) + " duplicates removed" +
          (options.max_points > 0 ? ", thinned to at most " + std::to_string(options.max_points)
                                  : std::string()) +
          ")");
  // The surface mesher draws its initial points from CGAL's thread-local default generator,
  // seeded from the clock: fix the seed so that runs repeat. (Two calls in one process can
  // still differ slightly: the mesher breaks ties by cell addresses.)
  CGAL::get_default_random() = CGAL::Random(1);
  Mesh mesh;
  bool solved = false;
  try {
    solved = CGAL::poisson_surface_reconstruction_delaunay(
        cloud.begin(), cloud.end(), CGAL::First_of_pair_property_map<PointNormal>(),
        CGAL::Second_of_pair_property_map<PointNormal>(), mesh, spacing, options.mesh_angle_deg,
        options.mesh_radius_spacing, options.mesh_distance_spacing);
  } catch (const CGAL::Failure_exception& e) {
    // A failed precondition inside the mesher is an outcome for this cloud, not a reason to
    // lose the reconstruction around it.
    result.message = "the Poisson mesher failed: " + e.message() + " (" + e.expression() + ")";
    return result;
  }
  if (!solved || mesh.number_of_faces() == 0) {
    result.message = solved ? "the Poisson level set is empty" : "the Poisson solve failed";
    return result;
  }
  result.mesh = ToTriangleMesh(mesh, n);
  result.vertices = static_cast<int>(result.mesh.vertices.size());
  result.triangles = static_cast<int>(result.mesh.triangles.size());
  result.watertight = IsWatertight(result.mesh);
  result.area = SurfaceArea(result.mesh);
  result.volume = SignedVolume(result.mesh);
  result.ok = true;
  if (!result.watertight) result.message = "the mesh is not closed (boundary or non-manifold edges)";
  return result;
}

std::vector<Eigen::Vector3d> EstimateNormals(const std::vector<Eigen::Vector3d>& points,
                                             int neighbours) {
  SEMVIS_CHECK(neighbours >= 3, "EstimateNormals: neighbours must be at least 3, got " << neighbours);
  SEMVIS_CHECK(static_cast<int>(points.size()) > neighbours,
               "EstimateNormals: needs more than " << neighbours << " points, got " << points.size());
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
  SEMVIS_CHECK(static_cast<int>(points.size()) > neighbours,
               "LocalPlaneDistances: needs more than " << neighbours << " points, got "
                                                       << points.size());
  using Search = CGAL::Orthogonal_k_neighbor_search<CGAL::Search_traits_3<Kernel>>;
  std::vector<Point> cloud;
  cloud.reserve(points.size());
  for (const Eigen::Vector3d& p : points) cloud.emplace_back(p.x(), p.y(), p.z());
  const Search::Tree tree(cloud.begin(), cloud.end());
  std::vector<double> distances(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    // One neighbour more: the query point itself comes back first.
    const Search search(tree, cloud[i], neighbours + 1);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
    int n = 0;
    bool skipped_self = false;
    for (const auto& [q, squared_distance] : search) {
      if (!skipped_self && squared_distance == 0) {
        skipped_self = true;
        continue;
      }
      if (n == neighbours) break;
      const Eigen::Vector3d x(q.x(), q.y(), q.z());
      mean += x;
      second += x * x.transpose();
      ++n;
    }
    mean /= n;
    const Eigen::Matrix3d covariance = second / n - mean * mean.transpose();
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
               "view directions: the observation mask is " << observations.w.rows() << "x"
                   << observations.w.cols() << ", the reconstruction has " << frames
                   << " frames and " << points << " points (needs " << 2 * frames << "x"
                   << points << ")");
  std::vector<Eigen::Vector3d> toward(points, Eigen::Vector3d::Zero());
  for (int f = 0; f < frames; ++f) {
    // Camera z points into the scene (x right, y down), so the viewer is at -z.
    const Eigen::Vector3d to_camera = -reconstruction.frames[f].camera_from_world.row(2).transpose();
    for (int p = 0; p < points; ++p) {
      if (observations.w(2 * f, p) != 0) toward[p] += to_camera;
    }
  }
  return toward;
}

}  // namespace semvis
