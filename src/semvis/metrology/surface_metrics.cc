#include "semvis/metrology/surface_metrics.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {
namespace {

struct Cell {
  double x, y, z;  // plane x, y and height, metres
};

std::vector<Eigen::Vector2i> RegionPixels(const PixelRegion& r) {
  std::vector<Eigen::Vector2i> pixels;
  for (int v = r.v0; v <= r.v1; ++v) {
    for (int u = r.u0; u <= r.u1; ++u) pixels.emplace_back(u, v);
  }
  return pixels;
}

// The cells with data among `pixels`; throws when a pixel leaves the map.
std::vector<Cell> ValidCells(const HeightMap& map, const std::vector<Eigen::Vector2i>& pixels,
                             const char* name) {
  std::vector<Cell> cells;
  for (const Eigen::Vector2i& p : pixels) {
    SEMVIS_CHECK(map.height_m.Contains(p.x(), p.y()), name << " pixel " << p.x() << "," << p.y()
                                                           << " leaves the " << map.height_m.width()
                                                           << " x " << map.height_m.height() << " map");
    const float z = map.height_m(p.x(), p.y());
    if (!std::isfinite(z)) continue;
    const Eigen::Vector2d xy = map.PlaneXy(p.x(), p.y());
    cells.push_back({xy.x(), xy.y(), z});
  }
  return cells;
}

bool Overlap(const PixelRegion& a, const PixelRegion& b) {
  return a.u0 <= b.u1 && b.u0 <= a.u1 && a.v0 <= b.v1 && b.v0 <= a.v1;
}

bool Overlap(std::vector<Eigen::Vector2i> a, std::vector<Eigen::Vector2i> b) {
  const auto less = [](const Eigen::Vector2i& p, const Eigen::Vector2i& q) {
    return p.y() < q.y() || (p.y() == q.y() && p.x() < q.x());
  };
  std::sort(a.begin(), a.end(), less);
  std::sort(b.begin(), b.end(), less);
  for (std::size_t i = 0, j = 0; i < a.size() && j < b.size();) {
    if (a[i] == b[j]) return true;
    less(a[i], b[j]) ? ++i : ++j;
  }
  return false;
}

}  // namespace

void CheckRegion(const HeightMap& map, const PixelRegion& r, const std::string& name) {
  const int w = map.height_m.width(), h = map.height_m.height();
  SEMVIS_CHECK(r.u0 <= r.u1 && r.v0 <= r.v1,
               name << " " << r.u0 << "," << r.v0 << "," << r.u1 << "," << r.v1
                    << " is inverted (need u0 <= u1 and v0 <= v1)");
  SEMVIS_CHECK(r.u0 >= 0 && r.v0 >= 0 && r.u1 < w && r.v1 < h,
               name << " " << r.u0 << "," << r.v0 << "," << r.u1 << "," << r.v1
                    << " leaves the " << w << " x " << h << " map");
}

Roughness MeasureRoughness(const HeightMap& map, const PixelRegion& region) {
  CheckRegion(map, region, "region");
  return MeasureRoughness(map, RegionPixels(region));
}

Roughness MeasureRoughness(const HeightMap& map, const std::vector<Eigen::Vector2i>& pixels) {
  const std::vector<Cell> cells = ValidCells(map, pixels, "region");
  SEMVIS_CHECK(cells.size() >= 3, "region has " << cells.size() << " cells with data, need at least 3");
  // Centred coordinates keep the normal equations well conditioned at micrometre scales.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Cell& c : cells) mean += Eigen::Vector3d(c.x, c.y, c.z);
  mean /= static_cast<double>(cells.size());
  Eigen::MatrixXd a(cells.size(), 3);
  Eigen::VectorXd z(cells.size());
  for (std::size_t k = 0; k < cells.size(); ++k) {
    a.row(k) << cells[k].x - mean.x(), cells[k].y - mean.y(), 1.0;
    z(k) = cells[k].z - mean.z();
  }
  const Eigen::Vector3d coef = a.colPivHouseholderQr().solve(z);
  const Eigen::VectorXd r = z - a * coef;
  Roughness out;
  out.pixels = static_cast<int>(cells.size());
  const double n = static_cast<double>(cells.size());
  double s1 = 0, s2 = 0, s3 = 0, s4 = 0;
  for (Eigen::Index k = 0; k < r.size(); ++k) {
    s1 += std::abs(r(k));
    s2 += r(k) * r(k);
    s3 += r(k) * r(k) * r(k);
    s4 += r(k) * r(k) * r(k) * r(k);
  }
  out.sa_m = s1 / n;
  out.sq_m = std::sqrt(s2 / n);
  out.sp_m = r.maxCoeff();
  out.sv_m = -r.minCoeff();
  out.sz_m = out.sp_m + out.sv_m;
  out.ssk = out.sq_m > 0 ? s3 / n / std::pow(out.sq_m, 3) : 0;
  out.sku = out.sq_m > 0 ? s4 / n / std::pow(out.sq_m, 4) : 0;
  out.plane = Eigen::Vector3d(coef(0), coef(1),
                              coef(2) + mean.z() - coef(0) * mean.x() - coef(1) * mean.y());
  return out;
}

StepHeight MeasureStepHeight(const HeightMap& map, const PixelRegion& a, const PixelRegion& b) {
  CheckRegion(map, a, "region A");
  CheckRegion(map, b, "region B");
  SEMVIS_CHECK(!Overlap(a, b), "regions A and B overlap");
  return MeasureStepHeight(map, RegionPixels(a), RegionPixels(b));
}

StepHeight MeasureStepHeight(const HeightMap& map, const std::vector<Eigen::Vector2i>& a,
                             const std::vector<Eigen::Vector2i>& b) {
  SEMVIS_CHECK(!Overlap(a, b), "regions A and B overlap");
  const std::vector<Cell> ca = ValidCells(map, a, "region A"), cb = ValidCells(map, b, "region B");
  SEMVIS_CHECK(ca.size() >= 3, "region A has " << ca.size() << " cells with data, need at least 3");
  SEMVIS_CHECK(cb.size() >= 3, "region B has " << cb.size() << " cells with data, need at least 3");
  const std::size_t n = ca.size() + cb.size();
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Cell& c : ca) centre += Eigen::Vector2d(c.x, c.y);
  for (const Cell& c : cb) centre += Eigen::Vector2d(c.x, c.y);
  centre /= static_cast<double>(n);
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, 4);
  Eigen::VectorXd z(n);
  double mean_a = 0, mean_b = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const bool in_b = k >= ca.size();
    const Cell& c = in_b ? cb[k - ca.size()] : ca[k];
    m.row(k) << c.x - centre.x(), c.y - centre.y(), in_b ? 0.0 : 1.0, in_b ? 1.0 : 0.0;
    z(k) = c.z;
    (in_b ? mean_b : mean_a) += c.z;
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(m);
  StepHeight out;
  out.pixels_a = static_cast<int>(ca.size());
  out.pixels_b = static_cast<int>(cb.size());
  out.mean_difference_m = mean_b / cb.size() - mean_a / ca.size();
  if (qr.rank() < 4) {
    // Both regions on one line: no slope across them; the plain difference is the step.
    out.height_m = out.mean_difference_m;
    return out;
  }
  const Eigen::Vector4d coef = qr.solve(z);
  const Eigen::VectorXd r = z - m * coef;
  out.height_m = coef(3) - coef(2);
  out.residual_sigma_m = std::sqrt(r.squaredNorm() / static_cast<double>(n));
  const double dof_sigma2 = r.squaredNorm() / std::max<double>(1.0, static_cast<double>(n) - 4);
  const Eigen::Matrix4d cov = (m.transpose() * m).inverse() * dof_sigma2;
  const Eigen::Vector4d e(0, 0, -1, 1);
  out.height_sigma_m = std::sqrt(std::max(0.0, e.dot(cov * e)));
  return out;
}

double InterpolateHeight(const HeightMap& map, double u, double v) {
  const ImageF32& h = map.height_m;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!(u >= 0 && v >= 0 && u <= h.width() - 1 && v <= h.height() - 1)) return nan;
  const int u0 = std::min(static_cast<int>(u), std::max(0, h.width() - 2));
  const int v0 = std::min(static_cast<int>(v), std::max(0, h.height() - 2));
  const int u1 = std::min(u0 + 1, h.width() - 1), v1 = std::min(v0 + 1, h.height() - 1);
  const double fu = u - u0, fv = v - v0;
  // A corner with zero weight may be empty: bilinear weights decide which cells count.
  double sum = 0;
  const struct {
    int u, v;
    double w;
  } corners[4] = {{u0, v0, (1 - fu) * (1 - fv)}, {u1, v0, fu * (1 - fv)}, {u0, v1, (1 - fu) * fv},
                  {u1, v1, fu * fv}};
  for (const auto& c : corners) {
    if (c.w == 0) continue;
    const float x = h(c.u, c.v);
    if (!std::isfinite(x)) return nan;
    sum += c.w * x;
  }
  return sum;
}

std::vector<ProfileSample> ExtractProfile(const HeightMap& map, const Eigen::Vector2d& from_px,
                                          const Eigen::Vector2d& to_px, double step_px) {
  SEMVIS_CHECK(std::isfinite(step_px) && step_px > 0, "profile step must be > 0 pixels, got " << step_px);
  const int w = map.height_m.width(), h = map.height_m.height();
  for (const Eigen::Vector2d& p : {from_px, to_px}) {
    SEMVIS_CHECK(p.allFinite() && p.x() >= 0 && p.y() >= 0 && p.x() <= w - 1 && p.y() <= h - 1,
                 "profile end " << p.x() << "," << p.y() << " leaves the " << w << " x " << h
                                << " map (pixels 0.." << w - 1 << ", 0.." << h - 1 << ")");
  }
  const double length_px = (to_px - from_px).norm();
  // A length within 1e-9 px of a multiple of the step includes the end point.
  const int steps = static_cast<int>(std::floor(length_px / step_px + 1e-9));
  std::vector<ProfileSample> out;
  out.reserve(steps + 1);
  const Eigen::Vector2d dir = length_px > 0 ? Eigen::Vector2d((to_px - from_px) / length_px)
                                            : Eigen::Vector2d::Zero();
  for (int k = 0; k <= steps; ++k) {
    const Eigen::Vector2d p = from_px + dir * (k * step_px);
    out.push_back({k * step_px * map.pixel_size_m, p.x(), p.y(), InterpolateHeight(map, p.x(), p.y())});
  }
  return out;
}

}  // namespace semvis
