#include "semvis/calib/optics_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/stats.h"

namespace semvis {
namespace {

// y = a x + b with sigma per point (file comment): x = d_w, y = f / (M w).
struct Point {
  double x = 0, y = 0, sigma = 0;
};

struct Line {
  double a = 0, b = 0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  // (a, b), unscaled
  double chi2 = 0;
};

double Median(std::vector<double> v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

Line WeightedFit(const std::vector<Point>& points, const std::vector<bool>& use) {
  Eigen::Matrix2d normal = Eigen::Matrix2d::Zero();
  Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::Vector2d row(points[i].x, 1.0);
    const double w = 1.0 / (points[i].sigma * points[i].sigma);
    normal += w * row * row.transpose();
    rhs += w * points[i].y * row;
  }
  Line line;
  line.covariance = normal.inverse();
  const Eigen::Vector2d ab = line.covariance * rhs;
  line.a = ab[0];
  line.b = ab[1];
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (use[i]) line.chi2 += std::pow((points[i].y - line.a * points[i].x - line.b) / points[i].sigma, 2);
  }
  return line;
}

double Normalised(const Point& p, double a, double b) { return (p.y - a * p.x - b) / p.sigma; }

// Least median of |normalised residual| over the lines through every pair with distinct x.
std::pair<double, double> LeastMedianLine(const std::vector<Point>& points) {
  double best = std::numeric_limits<double>::infinity(), best_a = 0, best_b = 0;
  std::vector<double> r(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      if (points[i].x == points[j].x) continue;
      const double a = (points[j].y - points[i].y) / (points[j].x - points[i].x);
      const double b = points[i].y - a * points[i].x;
      for (std::size_t k = 0; k < points.size(); ++k) r[k] = std::abs(Normalised(points[k], a, b));
      const double m = Median(r);
      if (m < best) {
        best = m;
        best_a = a;
        best_b = b;
      }
    }
  }
  return {best_a, best_b};
}

// Flags |r| / s > threshold with s the robust scale of the residuals about (a, b).
std::vector<bool> Inliers(const std::vector<Point>& points, double a, double b, double threshold, double* scale) {
  std::vector<double> r(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) r[k] = std::abs(Normalised(points[k], a, b));
  *scale = std::max(1.0, 1.4826 * Median(r));
  std::vector<bool> use(points.size());
  for (std::size_t k = 0; k < points.size(); ++k) use[k] = r[k] <= threshold * *scale;
  return use;
}

void CheckSample(const OpticsSample& s) {
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  SEMVIS_CHECK(positive(s.f_px), s.source << ": f_px must be > 0, got " << s.f_px);
  SEMVIS_CHECK(positive(s.f_sigma_px), s.source << ": f_sigma_px must be > 0, got " << s.f_sigma_px);
  SEMVIS_CHECK(positive(s.magnification), s.source << ": magnification must be > 0, got " << s.magnification);
  SEMVIS_CHECK(positive(s.working_distance_m),
               s.source << ": working_distance_m must be > 0, got " << s.working_distance_m);
  SEMVIS_CHECK(s.width > 0, s.source << ": width must be > 0, got " << s.width);
}

nlohmann::json Pair(double lo, double hi) { return nlohmann::json::array({lo, hi}); }

}  // namespace

std::string OpticsFitOptions::Problem() const {
  std::ostringstream p;
  if (min_samples < 3) p << "min_samples must be >= 3, got " << min_samples;
  else if (!(confidence > 0 && confidence < 1)) p << "confidence must be in (0, 1), got " << confidence;
  else if (!(std::isfinite(outlier_threshold) && outlier_threshold > 0)) p << "outlier_threshold must be > 0, got " << outlier_threshold;
  else if (max_rounds < 1) p << "max_rounds must be >= 1, got " << max_rounds;
  return p.str();
}

SemOptics OpticsFitResult::Optics(const SemOptics& base) const {
  SemOptics optics = base;
  optics.lambda_per_m = lambda_per_m;
  optics.offset_m = offset_m;
  return optics;
}

OpticsFitResult FitOptics(const std::vector<OpticsSample>& samples, const OpticsFitOptions& options) {
  SEMVIS_CHECK(options.Check(), "optics fit options: " << options.Problem());
  const int n = static_cast<int>(samples.size());
  SEMVIS_CHECK(n >= options.min_samples, "the lambda / d_o fit needs at least " << options.min_samples
                                                                               << " calibrations, got " << n);
  std::vector<Point> points;
  for (const OpticsSample& s : samples) {
    CheckSample(s);
    const double scale = s.magnification * s.width;
    points.push_back({s.working_distance_m, s.f_px / scale, s.f_sigma_px / scale});
  }
  const auto [x_lo, x_hi] = std::minmax_element(points.begin(), points.end(),
                                                [](const Point& p, const Point& q) { return p.x < q.x; });
  SEMVIS_CHECK(x_hi->x > x_lo->x, "every calibration is at working distance " << x_lo->x * 1e3
                                      << " mm: lambda and d_o need at least two working distances");

  OpticsFitResult r;
  auto [a, b] = LeastMedianLine(points);
  std::vector<bool> use = Inliers(points, a, b, options.outlier_threshold, &r.robust_scale);
  Line line;
  for (int round = 0; round < options.max_rounds; ++round) {
    const int count = static_cast<int>(std::count(use.begin(), use.end(), true));
    SEMVIS_CHECK(count >= 3, "only " << count << " of " << n << " calibrations agree on one line: no fit");
    line = WeightedFit(points, use);
    const std::vector<bool> next = Inliers(points, line.a, line.b, options.outlier_threshold, &r.robust_scale);
    if (next == use) break;
    use = next;
  }
  r.inliers = static_cast<int>(std::count(use.begin(), use.end(), true));
  r.outliers = n - r.inliers;
  r.dof = r.inliers - 2;
  r.reduced_chi2 = r.dof > 0 ? line.chi2 / r.dof : 0.0;
  SEMVIS_CHECK_RUNTIME(line.a > 0, "the fitted lambda is not positive (" << line.a << " per m)");
  r.lambda_per_m = line.a;
  r.offset_m = line.b / line.a;
  Eigen::Matrix2d J;  // d(lambda, d_o) / d(a, b)
  J << 1.0, 0.0, -line.b / (line.a * line.a), 1.0 / line.a;
  r.covariance = J * line.covariance * J.transpose() * std::max(1.0, r.reduced_chi2);
  r.lambda_sigma_per_m = std::sqrt(r.covariance(0, 0));
  r.offset_sigma_m = std::sqrt(r.covariance(1, 1));
  r.correlation = r.covariance(0, 1) / (r.lambda_sigma_per_m * r.offset_sigma_m);
  r.confidence = options.confidence;
  r.t_quantile = StudentTQuantile(options.confidence, std::max(1, r.dof));
  r.lambda_lo_per_m = r.lambda_per_m - r.t_quantile * r.lambda_sigma_per_m;
  r.lambda_hi_per_m = r.lambda_per_m + r.t_quantile * r.lambda_sigma_per_m;
  r.offset_lo_m = r.offset_m - r.t_quantile * r.offset_sigma_m;
  r.offset_hi_m = r.offset_m + r.t_quantile * r.offset_sigma_m;
  for (int i = 0; i < n; ++i) {
    const OpticsSample& s = samples[i];
    OpticsResidual e{s.source, s.f_px, s.f_sigma_px, s.magnification, s.working_distance_m, s.width};
    e.f_model_px = r.lambda_per_m * s.magnification * (s.working_distance_m + r.offset_m) * s.width;
    e.residual_px = s.f_px - e.f_model_px;
    e.normalised = e.residual_px / s.f_sigma_px;
    e.outlier = !use[i];
    r.residuals.push_back(e);
  }
  return r;
}

std::string OpticsFitToJson(const OpticsFitResult& r) {
  nlohmann::json calibrations = nlohmann::json::array();
  for (const OpticsResidual& e : r.residuals) {
    calibrations.push_back({{"file", e.source},
                            {"f_px", e.f_px},
                            {"f_sigma_px", e.f_sigma_px},
                            {"magnification", e.magnification},
                            {"working_distance_m", e.working_distance_m},
                            {"width", e.width},
                            {"f_model_px", e.f_model_px},
                            {"residual_px", e.residual_px},
                            {"normalised_residual", e.normalised},
                            {"outlier", e.outlier}});
  }
  const nlohmann::json j = {
      {"lambda_per_m", r.lambda_per_m},
      {"lambda_sigma_per_m", r.lambda_sigma_per_m},
      {"lambda_ci_per_m", Pair(r.lambda_lo_per_m, r.lambda_hi_per_m)},
      {"offset_m", r.offset_m},
      {"offset_sigma_m", r.offset_sigma_m},
      {"offset_ci_m", Pair(r.offset_lo_m, r.offset_hi_m)},
      {"covariance", {Pair(r.covariance(0, 0), r.covariance(0, 1)), Pair(r.covariance(1, 0), r.covariance(1, 1))}},
      {"correlation", r.correlation},
      {"confidence", r.confidence},
      {"t_quantile", r.t_quantile},
      {"dof", r.dof},
      {"reduced_chi2", r.reduced_chi2},
      {"robust_scale", r.robust_scale},
      {"inliers", r.inliers},
      {"outliers", r.outliers},
      {"calibrations", calibrations},
      {"tool", {{"name", "semvis optics-fit"}}}};
  return j.dump(1) + "\n";
}

void WriteOpticsFitFile(const std::filesystem::path& path, const OpticsFitResult& result) {
  WriteFileAtomic(path, OpticsFitToJson(result));
}

}  // namespace semvis
