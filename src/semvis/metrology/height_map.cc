#include "semvis/metrology/height_map.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <tuple>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kGaussQ25AbsToSigma = 0.31864;  // P(|z| < 0.31864) = 0.25
constexpr double kTukeyC = 4.685;
// LMedS scores each sample on at most this many points (a fixed stride through the cloud).
constexpr std::size_t kMaxScoredPoints = 20000;

// SplitMix64: the same draws on every platform (no std distributions).
struct Rng {
  std::uint64_t state;
  std::uint64_t Next() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  std::size_t Below(std::size_t n) { return static_cast<std::size_t>(Next() % n); }
};

double Median(std::vector<double>& v) {
  if (v.empty()) return 0;
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  return 0.5 * (upper + *std::max_element(v.begin(), v.begin() + mid));
}

std::optional<Plane> PlaneThrough(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double norm = n.norm();
  if (!(norm > 1e-12 * (b - a).squaredNorm() + std::numeric_limits<double>::min())) return std::nullopt;
  Plane p;
  p.normal = n / norm;
  p.offset_m = p.normal.dot(a);
  return p;
}

// Weighted total least squares plane (smallest eigenvector of the weighted scatter).
std::optional<Plane> WeightedPlane(const std::vector<Eigen::Vector3d>& points,
                                   const std::vector<double>& weight) {
  double total = 0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < points.size(); ++k) {
    total += weight[k];
    centroid += weight[k] * points[k];
  }
  if (!(total > 0)) return std::nullopt;
  centroid /= total;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3d d = points[k] - centroid;
    scatter += weight[k] * d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  // Collinear (or single) points: two vanishing eigenvalues leave the normal undetermined.
  if (!(eig.eigenvalues()(1) > 1e-12 * eig.eigenvalues()(2))) return std::nullopt;
  Plane p;
  p.normal = eig.eigenvectors().col(0).normalized();
  p.offset_m = p.normal.dot(centroid);
  return p;
}

// The residual scale from the lower quartile of |r| (0.3186 sigma for a Gaussian): with 30-45% of
// the points on pads or a sphere, the median |r| falls among them, the MAD's sigma reaches the
// pads' height and the Tukey weights let them tilt the plane.
double RobustSigma(const std::vector<Eigen::Vector3d>& points, const Plane& plane) {
  std::vector<double> r(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) r[k] = std::abs(plane.SignedDistance(points[k]));
  const std::size_t q = r.size() / 4;
  std::nth_element(r.begin(), r.begin() + q, r.end());
  return r[q] / kGaussQ25AbsToSigma;
}

// The RMS of the residuals within 3 sigma_prev, over 0.9866 (the RMS of a Gaussian cut at
// +-3 sigma): the scale of the points on the plane, whatever lies farther off.
double TrimmedSigma(const std::vector<Eigen::Vector3d>& points, const Plane& plane, double sigma_prev) {
  double sum = 0;
  int n = 0;
  for (const Eigen::Vector3d& x : points) {
    const double r = plane.SignedDistance(x);
    if (std::abs(r) <= 3 * sigma_prev) {
      sum += r * r;
      ++n;
    }
  }
  return n > 0 ? std::sqrt(sum / n) / 0.9866 : sigma_prev;
}

// Lateral extent: the larger side of the bounding box of the points in the plane frame.
double LateralExtent(const std::vector<Eigen::Vector3d>& points, const Plane& plane) {
  const Eigen::Isometry3d t = PlaneFromWorld(plane);
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  for (const Eigen::Vector3d& x : points) {
    const Eigen::Vector2d q = (t * x).head<2>();
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  return (hi - lo).maxCoeff();
}

Plane LeastMedianPlane(const std::vector<Eigen::Vector3d>& points, const PlaneFitOptions& options) {
  const std::size_t stride = std::max<std::size_t>(1, points.size() / kMaxScoredPoints);
  std::vector<Eigen::Vector3d> scored;
  for (std::size_t k = 0; k < points.size(); k += stride) scored.push_back(points[k]);
  Rng rng{options.seed};
  std::optional<Plane> best;
  double best_median = std::numeric_limits<double>::infinity();
  std::vector<double> r(scored.size());
  for (int s = 0; s < options.samples; ++s) {
    const std::optional<Plane> p = PlaneThrough(points[rng.Below(points.size())],
                                                points[rng.Below(points.size())],
                                                points[rng.Below(points.size())]);
    if (!p) continue;
    for (std::size_t k = 0; k < scored.size(); ++k) r[k] = std::abs(p->SignedDistance(scored[k]));
    const double median = Median(r);
    if (median < best_median) {
      best_median = median;
      best = p;
    }
  }
  if (best) return *best;
  const std::optional<Plane> all = WeightedPlane(points, std::vector<double>(points.size(), 1.0));
  SEMVIS_CHECK(all.has_value(), "FitReferencePlane: the " << points.size()
                                                          << " points are collinear; no plane");
  return *all;
}

// Tukey IRLS at 4.685 sigma; sigma starts from the lower quartile of |r| on the LMedS plane and
// is then the trimmed RMS, so that a relief off the plane (pads, a sphere) never enters the
// scale. Returns the plane and its sigma.
std::pair<Plane, double> TukeyRefine(const std::vector<Eigen::Vector3d>& points, Plane plane,
                                     int iterations, double sigma_floor) {
  std::vector<double> weight(points.size());
  double sigma = std::max(RobustSigma(points, plane), sigma_floor);
  for (int it = 0; it < iterations; ++it) {
    const double c = kTukeyC * sigma;
    for (std::size_t k = 0; k < points.size(); ++k) {
      const double u = plane.SignedDistance(points[k]) / c;
      weight[k] = std::abs(u) < 1 ? (1 - u * u) * (1 - u * u) : 0.0;
    }
    const std::optional<Plane> next = WeightedPlane(points, weight);
    if (!next) break;
    plane = *next;
    sigma = std::max(TrimmedSigma(points, plane, sigma), sigma_floor);
  }
  return {plane, sigma};
}

}  // namespace

bool PlaneFitOptions::Check() const {
  return samples >= 1 && irls_iterations >= 0 && std::isfinite(planarity_tolerance) &&
         planarity_tolerance > 0;
}

bool HeightMapOptions::Check() const {
  return plane.Check() && toward_viewer.allFinite() && toward_viewer.norm() > 0 &&
         std::isfinite(pixel_size_m) && pixel_size_m >= 0 && std::isfinite(points_per_pixel) &&
         points_per_pixel > 0 && max_hole_pixels >= 0 && max_side_pixels >= 1 && plane_cell_points >= 0;
}

int HeightMap::ValidCount() const {
  int n = 0;
  for (std::size_t k = 0; k < height_m.size(); ++k) n += std::isfinite(height_m.data()[k]) ? 1 : 0;
  return n;
}

Eigen::Isometry3d PlaneFromWorld(const Plane& plane) {
  const Eigen::Vector3d n = plane.normal.normalized();
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - n.x() * n;
  if (x.norm() < 0.1) x = Eigen::Vector3d::UnitY() - n.y() * n;
  x.normalize();
  const Eigen::Vector3d y = n.cross(x);
  Eigen::Matrix3d plane_from_world_rotation;
  plane_from_world_rotation.row(0) = x.transpose();
  plane_from_world_rotation.row(1) = y.transpose();
  plane_from_world_rotation.row(2) = n.transpose();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = plane_from_world_rotation;
  t.translation() = Eigen::Vector3d(0, 0, -plane.offset_m);
  return t;
}

PlaneFit FitReferencePlane(const std::vector<Eigen::Vector3d>& points, const PlaneFitOptions& options) {
  SEMVIS_CHECK(options.Check(), "FitReferencePlane: invalid options (samples "
                                    << options.samples << ", irls_iterations " << options.irls_iterations
                                    << ", planarity_tolerance " << options.planarity_tolerance << ")");
  SEMVIS_CHECK(points.size() >= 3, "FitReferencePlane: need at least 3 points, got " << points.size());
  for (std::size_t k = 0; k < points.size(); ++k) {
    SEMVIS_CHECK(points[k].allFinite(), "FitReferencePlane: point " << k << " is not finite");
  }
  PlaneFit fit;
  const Plane start = LeastMedianPlane(points, options);
  const double extent0 = LateralExtent(points, start);
  std::tie(fit.plane, fit.sigma_m) = TukeyRefine(points, start, options.irls_iterations, 1e-12 * extent0);
  fit.extent_m = LateralExtent(points, fit.plane);
  int inliers = 0;
  const double limit = std::max(3 * fit.sigma_m, 1e-12 * fit.extent_m);
  for (const Eigen::Vector3d& x : points) inliers += std::abs(fit.plane.SignedDistance(x)) <= limit;
  fit.inlier_fraction = double(inliers) / points.size();
  const double ratio = fit.extent_m > 0 ? fit.sigma_m / fit.extent_m : 0;
  fit.planar = ratio <= options.planarity_tolerance && fit.inlier_fraction >= 0.5;
  if (!fit.planar) {
    std::ostringstream s;
    s << "the scene is not planar: robust residual sigma " << fit.sigma_m * 1e6 << " um is "
      << ratio * 100 << "% of the lateral extent " << fit.extent_m * 1e6 << " um (tolerance "
      << options.planarity_tolerance * 100 << "%), " << fit.inlier_fraction * 100
      << "% of the points within 3 sigma; heights are relative to the best plane";
    fit.warning = s.str();
  }
  return fit;
}

namespace {

double ChoosePixelSize(const std::vector<Eigen::Vector2d>& xy, const Eigen::Vector2d& lo,
                       const Eigen::Vector2d& hi, double points_per_pixel) {
  const Eigen::Vector2d size = (hi - lo).cwiseMax(Eigen::Vector2d::Constant(1e-15));
  const double n = static_cast<double>(xy.size());
  // Occupied area on a coarse grid of about 16 points a cell over the bounding box.
  const double coarse = std::max(std::sqrt(size.x() * size.y() / n) * 4, 1e-15);
  const int w = static_cast<int>(size.x() / coarse) + 1, h = static_cast<int>(size.y() / coarse) + 1;
  std::vector<std::uint8_t> occupied(static_cast<std::size_t>(w) * h, 0);
  for (const Eigen::Vector2d& q : xy) {
    const int u = std::min(w - 1, static_cast<int>((q.x() - lo.x()) / coarse));
    const int v = std::min(h - 1, static_cast<int>((q.y() - lo.y()) / coarse));
    occupied[static_cast<std::size_t>(v) * w + u] = 1;
  }
  const double cells = static_cast<double>(std::count(occupied.begin(), occupied.end(), 1));
  return std::sqrt(cells * coarse * coarse * points_per_pixel / n);
}


// One point per coarse cell of about `cell_points` points in the frame of `plane`: the cell's
// mean x, y and median height; cells with fewer than half that many points are left out.
std::vector<Eigen::Vector3d> CellMedians(const std::vector<Eigen::Vector3d>& points, const Plane& plane,
                                         int cell_points) {
  const Eigen::Isometry3d t = PlaneFromWorld(plane);
  std::vector<Eigen::Vector3d> q(points.size());
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (std::size_t k = 0; k < points.size(); ++k) {
    q[k] = t * points[k];
    lo = lo.cwiseMin(q[k].head<2>());
    hi = hi.cwiseMax(q[k].head<2>());
  }
  std::vector<Eigen::Vector2d> xy(q.size());
  for (std::size_t k = 0; k < q.size(); ++k) xy[k] = q[k].head<2>();
  const double cell = ChoosePixelSize(xy, lo, hi, cell_points);
  const int w = static_cast<int>((hi.x() - lo.x()) / cell) + 1, h = static_cast<int>((hi.y() - lo.y()) / cell) + 1;
  std::vector<std::vector<int>> members(static_cast<std::size_t>(w) * h);
  for (std::size_t k = 0; k < q.size(); ++k) {
    const int u = std::min(w - 1, static_cast<int>((q[k].x() - lo.x()) / cell));
    const int v = std::min(h - 1, static_cast<int>((q[k].y() - lo.y()) / cell));
    members[static_cast<std::size_t>(v) * w + u].push_back(static_cast<int>(k));
  }
  std::vector<Eigen::Vector3d> out;
  std::vector<double> z;
  for (const std::vector<int>& m : members) {
    if (static_cast<int>(m.size()) * 2 < cell_points) continue;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    z.clear();
    for (int k : m) {
      mean += q[k].head<2>();
      z.push_back(q[k].z());
    }
    out.emplace_back(mean.x() / m.size(), mean.y() / m.size(), Median(z));
  }
  return out;
}

// The plane fitted in the frame of `outer` (plane_from_world t), back in world coordinates:
// n_p . (R x + p) = d_p  <=>  (R^T n_p) . x = d_p - n_p . p.
Plane ToWorld(const Plane& in_plane_frame, const Plane& outer) {
  const Eigen::Isometry3d t = PlaneFromWorld(outer);
  Plane p;
  p.normal = t.linear().transpose() * in_plane_frame.normal;
  p.offset_m = in_plane_frame.offset_m - in_plane_frame.normal.dot(t.translation());
  return p;
}

}  // namespace

HeightMapResult BuildHeightMap(const std::vector<Eigen::Vector3d>& points,
                               const HeightMapOptions& options) {
  SEMVIS_CHECK(options.Check(), "BuildHeightMap: invalid options (pixel_size_m "
                                    << options.pixel_size_m << ", points_per_pixel " << options.points_per_pixel
                                    << ", max_hole_pixels " << options.max_hole_pixels << ")");
  HeightMapResult out;
  out.plane = FitReferencePlane(points, options.plane);
  if (options.plane_cell_points > 0 && points.size() >= 100u * options.plane_cell_points) {
    const std::vector<Eigen::Vector3d> cells = CellMedians(points, out.plane.plane, options.plane_cell_points);
    if (cells.size() >= 100) {
      const Plane outer = out.plane.plane;
      out.plane = FitReferencePlane(cells, options.plane);
      out.plane.plane = ToWorld(out.plane.plane, outer);
    }
  }
  if (out.plane.plane.normal.dot(options.toward_viewer) < 0) {
    out.plane.plane.normal = -out.plane.plane.normal;
    out.plane.plane.offset_m = -out.plane.plane.offset_m;
  }
  HeightMap& map = out.map;
  map.plane_from_world = PlaneFromWorld(out.plane.plane);
  std::vector<Eigen::Vector2d> xy(points.size());
  std::vector<float> z(points.size());
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3d q = map.plane_from_world * points[k];
    xy[k] = q.head<2>();
    z[k] = static_cast<float>(q.z());
    lo = lo.cwiseMin(xy[k]);
    hi = hi.cwiseMax(xy[k]);
  }
  map.pixel_size_m = options.pixel_size_m > 0 ? options.pixel_size_m
                                              : ChoosePixelSize(xy, lo, hi, options.points_per_pixel);
  const double p = map.pixel_size_m;
  const double w_cells = std::floor((hi.x() - lo.x()) / p + 0.5) + 1;
  const double h_cells = std::floor((hi.y() - lo.y()) / p + 0.5) + 1;
  SEMVIS_CHECK(w_cells <= options.max_side_pixels && h_cells <= options.max_side_pixels,
               "BuildHeightMap: a " << w_cells << " x " << h_cells << " grid at pixel size " << p * 1e9
                                    << " nm is over the limit of " << options.max_side_pixels << " a side");
  const int w = static_cast<int>(w_cells), h = static_cast<int>(h_cells);
  map.x_min_m = lo.x();
  map.y_max_m = hi.y();
  // Counting sort of the points into cells, then the median per cell.
  std::vector<int> cell(points.size());
  std::vector<int> start(static_cast<std::size_t>(w) * h + 1, 0);
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector2d uv = map.Pixel(xy[k]);
    const int u = std::clamp(static_cast<int>(std::lround(uv.x())), 0, w - 1);
    const int v = std::clamp(static_cast<int>(std::lround(uv.y())), 0, h - 1);
    cell[k] = v * w + u;
    ++start[cell[k] + 1];
  }
  for (std::size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<int> fill(start.begin(), start.end() - 1);
  std::vector<double> sorted(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) sorted[fill[cell[k]]++] = z[k];
  map.height_m.Resize(w, h, std::numeric_limits<float>::quiet_NaN());
  std::vector<double> values;
  for (int c = 0; c < w * h; ++c) {
    if (start[c + 1] == start[c]) continue;
    values.assign(sorted.begin() + start[c], sorted.begin() + start[c + 1]);
    map.height_m.data()[c] = static_cast<float>(Median(values));
  }
  out.points = static_cast<int>(points.size());
  out.filled_pixels = FillSmallHoles(map.height_m, options.max_hole_pixels);
  out.empty_pixels = w * h - map.ValidCount();
  return out;
}

int FillSmallHoles(ImageF32& height, int max_pixels) {
  const int w = height.width(), h = height.height();
  std::vector<int> label(static_cast<std::size_t>(w) * h, -1);
  int filled = 0;
  std::vector<int> component, stack;
  for (int seed = 0; seed < w * h; ++seed) {
    if (std::isfinite(height.data()[seed]) || label[seed] >= 0) continue;
    component.clear();
    stack.assign(1, seed);
    label[seed] = seed;
    bool open = false;
    while (!stack.empty()) {
      const int c = stack.back();
      stack.pop_back();
      component.push_back(c);
      const int u = c % w, v = c / w;
      open = open || u == 0 || v == 0 || u == w - 1 || v == h - 1;
      const int next[4][2] = {{u - 1, v}, {u + 1, v}, {u, v - 1}, {u, v + 1}};
      for (const auto& n : next) {
        if (n[0] < 0 || n[1] < 0 || n[0] >= w || n[1] >= h) continue;
        const int d = n[1] * w + n[0];
        if (label[d] >= 0 || std::isfinite(height.data()[d])) continue;
        label[d] = seed;
        stack.push_back(d);
      }
    }
    if (open || static_cast<int>(component.size()) > max_pixels) continue;
    // Onion peeling: each pass reads the values of the pass before, so the order of the cells
    // in `component` does not matter.
    std::vector<std::pair<int, float>> pass;
    for (std::size_t left = component.size(); left > 0;) {
      pass.clear();
      for (int c : component) {
        if (std::isfinite(height.data()[c])) continue;
        const int u = c % w, v = c / w;
        double sum = 0;
        int count = 0;
        for (int dv = -1; dv <= 1; ++dv) {
          for (int du = -1; du <= 1; ++du) {
            if (!height.Contains(u + du, v + dv)) continue;
            const float x = height(u + du, v + dv);
            if (std::isfinite(x)) {
              sum += x;
              ++count;
            }
          }
        }
        if (count > 0) pass.emplace_back(c, static_cast<float>(sum / count));
      }
      if (pass.empty()) break;
      for (const auto& [c, x] : pass) height.data()[c] = x;
      left -= pass.size();
      filled += static_cast<int>(pass.size());
    }
  }
  return filled;
}

}  // namespace semvis
