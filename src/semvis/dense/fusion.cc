#include "semvis/dense/fusion.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "semvis/core/check.h"

namespace semvis {

namespace {

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();

// One pair's measurement at a canvas position.
struct Measurement {
  int pair = 0;
  int pixel = 0;  // nearest canvas pixel, y * width + x
  Eigen::Vector2d r = Eigen::Vector2d::Zero();
  double disparity = 0.0;
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  double sigma = 0.0;  // world units
};

// Bilinear disparity and sigma at canvas point r when all four neighbours are measured.
std::optional<Measurement> Sample(const PairMeasurements& p, int index, const Eigen::Vector2d& r) {
  const int w = p.disparity.width(), h = p.disparity.height();
  const int x0 = static_cast<int>(std::floor(r.x())), y0 = static_cast<int>(std::floor(r.y()));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= w || y0 + 1 >= h) return std::nullopt;
  const double fx = r.x() - x0, fy = r.y() - y0;
  double d = 0, s = 0;
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 2; ++i) {
      const float dd = p.disparity(x0 + i, y0 + j);
      if (!std::isfinite(dd)) return std::nullopt;
      const double wt = (i ? fx : 1 - fx) * (j ? fy : 1 - fy);
      d += wt * dd;
      s += wt * p.position_sigma(x0 + i, y0 + j);
    }
  }
  Measurement m;
  m.pair = index;
  m.pixel = static_cast<int>(std::lround(r.y())) * w + static_cast<int>(std::lround(r.x()));
  m.r = r;
  m.disparity = d;
  const Rectification& rect = p.rectification;
  m.x = p.triangulate(rect.FromRectifiedA(r), rect.FromRectifiedB(r - Eigen::Vector2d(d, 0)));
  m.sigma = s;
  return m;
}

double ReprojectionDistance(const PairMeasurements& p, const Measurement& m,
                            const Eigen::Vector3d& x) {
  const Rectification& rect = p.rectification;
  const Eigen::Vector2d u_a = rect.FromRectifiedA(m.r);
  const Eigen::Vector2d u_b = rect.FromRectifiedB(m.r - Eigen::Vector2d(m.disparity, 0));
  return 0.5 * ((p.camera_a.Project(x) - u_a).norm() + (p.camera_b.Project(x) - u_b).norm());
}

double Bilinear(const ImageU8& image, const Eigen::Vector2d& u) {
  const double x = std::clamp(u.x(), 0.0, image.width() - 1.0);
  const double y = std::clamp(u.y(), 0.0, image.height() - 1.0);
  const int x0 = std::min(static_cast<int>(x), image.width() - 2);
  const int y0 = std::min(static_cast<int>(y), image.height() - 2);
  const double fx = x - x0, fy = y - y0;
  return (1 - fy) * ((1 - fx) * image(x0, y0) + fx * image(x0 + 1, y0)) +
         fy * ((1 - fx) * image(x0, y0 + 1) + fx * image(x0 + 1, y0 + 1));
}

// Smallest principal direction of the neighbours on the seed's canvas, towards the camera.
Eigen::Vector3f Normal(const std::vector<DensePoint>& points, const std::vector<int>& ids,
                       const PairMeasurements& p, int pixel, int radius) {
  const int w = p.disparity.width(), h = p.disparity.height();
  const int cx = pixel % w, cy = pixel / w;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  // A point holds at most one pixel of each pair's canvas, so the ids here are distinct.
  std::vector<int> near;
  for (int y = std::max(0, cy - radius); y <= std::min(h - 1, cy + radius); ++y) {
    for (int x = std::max(0, cx - radius); x <= std::min(w - 1, cx + radius); ++x) {
      const int id = ids[static_cast<std::size_t>(y) * w + x];
      if (id >= 0) near.push_back(id);
    }
  }
  if (near.size() < 5) return Eigen::Vector3f::Zero();
  for (int id : near) mean += points[id].position;
  mean /= static_cast<double>(near.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int id : near) {
    const Eigen::Vector3d q = points[id].position - mean;
    cov += q * q.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d n = eig.eigenvectors().col(0);
  if (n.dot(p.camera_a.viewing_direction) > 0) n = -n;
  return n.cast<float>();
}

}  // namespace

void TriangulatePair(PairMeasurements& pair, const Eigen::Vector3d& origin) {
  const int w = pair.rectification.width, h = pair.rectification.height;
  SEMVIS_CHECK(pair.disparity.width() == w && pair.disparity.height() == h &&
                   pair.disparity_sigma.width() == w && pair.disparity_sigma.height() == h,
               "disparity maps of " << pair.disparity.width() << "x" << pair.disparity.height()
                                    << " for a canvas of " << w << "x" << h);
  pair.origin = origin;
  pair.triangulate = PairTriangulator(pair.camera_a, pair.camera_b);
  pair.position.assign(static_cast<std::size_t>(w) * h, Eigen::Vector3f::Constant(kNan));
  pair.position_sigma = ImageF32(w, h, kNan);
  const Rectification& rect = pair.rectification;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float d = pair.disparity(x, y);
      if (!std::isfinite(d)) continue;
      const Eigen::Vector2d r(x, y);
      const Eigen::Vector2d u_a = rect.FromRectifiedA(r);
      const Eigen::Vector3d p0 = pair.triangulate(u_a, rect.FromRectifiedB(r - Eigen::Vector2d(d, 0)));
      const Eigen::Vector3d p1 =
          pair.triangulate(u_a, rect.FromRectifiedB(r - Eigen::Vector2d(d + 1, 0)));
      pair.position[static_cast<std::size_t>(y) * w + x] = (p0 - origin).cast<float>();
      pair.position_sigma(x, y) = static_cast<float>((p1 - p0).norm() * pair.disparity_sigma(x, y));
    }
  }
}

FusionResult FuseMeasurements(const std::vector<PairMeasurements>& pairs,
                              const std::vector<const ImageU8*>& frame_images, double world_per_px,
                              const DenseOptions& options) {
  SEMVIS_CHECK(options.Check(), options.Problem());
  SEMVIS_CHECK(world_per_px > 0 && std::isfinite(world_per_px),
               "world_per_px must be positive, got " << world_per_px);
  const int n_pairs = static_cast<int>(pairs.size());
  for (const PairMeasurements& p : pairs) {
    SEMVIS_CHECK(!p.position.empty() || p.rectification.width * p.rectification.height == 0,
                 "pair " << p.frame_a << "-" << p.frame_b << " was not triangulated");
    for (int f : {p.frame_a, p.frame_b}) {
      SEMVIS_CHECK(f >= 0 && f < static_cast<int>(frame_images.size()) && frame_images[f],
                   "no image for frame " << f);
    }
  }
  FusionResult out;
  out.fused.assign(n_pairs, 0);
  out.consistency_px.assign(n_pairs, 0.0);
  std::vector<std::vector<std::uint8_t>> used(n_pairs);
  std::vector<std::vector<int>> ids(n_pairs);
  for (int p = 0; p < n_pairs; ++p) {
    used[p].assign(pairs[p].position.size(), 0);
    ids[p].assign(pairs[p].position.size(), -1);
  }
  const double floor = options.consistency_min_px * world_per_px;
  std::vector<std::pair<int, int>> seeds;  // (pair, pixel) of each kept point
  std::vector<Measurement> members;
  for (int p = 0; p < n_pairs; ++p) {
    const PairMeasurements& pp = pairs[p];
    const int w = pp.rectification.width;
    for (std::size_t i = 0; i < pp.position.size(); ++i) {
      if (used[p][i] || !std::isfinite(pp.position[i].x())) continue;
      ++out.measurements;
      const int x = static_cast<int>(i % w), y = static_cast<int>(i / w);
      Measurement seed;
      seed.pair = p;
      seed.pixel = static_cast<int>(i);
      seed.r = Eigen::Vector2d(x, y);
      seed.disparity = pp.disparity(x, y);
      seed.x = pp.position[i].cast<double>() + pp.origin;
      seed.sigma = pp.position_sigma(x, y);
      members.assign(1, seed);
      int confirmed_by_used = 0;  // agreeing measurements that already belong to a point
      for (int q = 0; q < n_pairs; ++q) {
        if (q == p) continue;
        const PairMeasurements& pq = pairs[q];
        const Eigen::Vector2d r = pq.rectification.ToRectifiedA(pq.camera_a.Project(seed.x));
        const std::optional<Measurement> m = Sample(pq, q, r);
        if (!m) continue;
        const double tol = std::max(
            options.consistency_sigmas * std::hypot(seed.sigma, m->sigma), floor);
        if ((m->x - seed.x).norm() > tol) continue;
        if (used[q][m->pixel]) {
          ++confirmed_by_used;
        } else {
          members.push_back(*m);
        }
      }
      const int agreeing = static_cast<int>(members.size());
      if (agreeing < options.min_agreeing_pairs) {
        if (agreeing + confirmed_by_used >= options.min_agreeing_pairs) {
          // A duplicate of a point already made (two seeds rounding to one pixel elsewhere).
          ++out.redundant;
          for (const Measurement& m : members) used[m.pair][m.pixel] = 1;
        } else {
          ++out.inconsistent;
        }
        continue;
      }
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double weight = 0;
      for (const Measurement& m : members) {
        const double wt = 1.0 / std::max(m.sigma * m.sigma, 1e-30);
        sum += wt * m.x;
        weight += wt;
      }
      DensePoint point;
      point.position = sum / weight;
      point.sigma = static_cast<float>(1.0 / std::sqrt(weight));
      point.pairs = static_cast<std::uint8_t>(std::min<std::size_t>(members.size(), 255));
      std::vector<std::pair<int, const ViewCamera*>> views;  // distinct frames, their camera
      const int id = static_cast<int>(out.points.size());
      for (const Measurement& m : members) {
        const PairMeasurements& pm = pairs[m.pair];
        used[m.pair][m.pixel] = 1;
        ids[m.pair][m.pixel] = id;
        ++out.fused[m.pair];
        out.consistency_px[m.pair] += ReprojectionDistance(pm, m, point.position);
        for (const auto& view : {std::pair(pm.frame_a, &pm.camera_a), std::pair(pm.frame_b, &pm.camera_b)}) {
          if (std::none_of(views.begin(), views.end(),
                           [&](const auto& v) { return v.first == view.first; }))
            views.push_back(view);
        }
      }
      double grey = 0;
      for (const auto& [f, camera] : views)
        grey += Bilinear(*frame_images[f], camera->Project(point.position));
      point.grey = static_cast<std::uint8_t>(std::lround(grey / views.size()));
      point.views = static_cast<std::uint8_t>(std::min<std::size_t>(views.size(), 255));
      out.points.push_back(point);
      seeds.emplace_back(p, seed.pixel);
    }
  }
  for (int p = 0; p < n_pairs; ++p) {
    if (out.fused[p] > 0) out.consistency_px[p] /= static_cast<double>(out.fused[p]);
  }
  for (std::size_t k = 0; k < out.points.size(); ++k) {
    const auto [p, pixel] = seeds[k];
    out.points[k].normal = Normal(out.points, ids[p], pairs[p], pixel, options.normal_radius_px);
  }
  return out;
}

}  // namespace semvis
