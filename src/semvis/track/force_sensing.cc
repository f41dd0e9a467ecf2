#include "semvis/track/force_sensing.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

using nlohmann::json;

bool Finite(const Eigen::Vector3d& v) { return v.allFinite(); }

Eigen::MatrixXd CovarianceFromJson(const json& value, const std::string& where) {
  SEMVIS_CHECK(value.is_array() && (value.size() == 3 || value.size() == 6),
               where << ": covariance: expected a 3x3 or 6x6 array of rows");
  const int n = static_cast<int>(value.size());
  Eigen::MatrixXd c(n, n);
  for (int i = 0; i < n; ++i) {
    const json& row = value[i];
    SEMVIS_CHECK(row.is_array() && static_cast<int>(row.size()) == n,
                 where << ": covariance: row " << i << " does not have " << n << " entries");
    for (int j = 0; j < n; ++j) {
      SEMVIS_CHECK(row[j].is_number() && std::isfinite(row[j].get<double>()),
                   where << ": covariance: entry (" << i << ", " << j << ") is not a finite number");
      c(i, j) = row[j].get<double>();
    }
  }
  const double scale = std::max(c.cwiseAbs().maxCoeff(), 1e-300);
  SEMVIS_CHECK((c - c.transpose()).cwiseAbs().maxCoeff() <= 1e-6 * scale,
               where << ": covariance: not symmetric");
  return c;
}

// A * S * A^T for the 2 x n map of the twist onto the camera-frame x-y position of a point.
Eigen::Matrix2d Propagate(const Eigen::MatrixXd& j_xy_twist, const Eigen::MatrixXd& covariance) {
  return j_xy_twist * covariance * j_xy_twist.transpose();
}

struct BodyPair {
  const TrackedPose* probe = nullptr;
  const TrackedPose* cantilever = nullptr;
};

}  // namespace

const char* FitStatusName(FitStatus status) {
  return status == FitStatus::kOk ? "ok" : "not_converged";
}

std::vector<TrackedPose> ParseTrackedPoses(std::string_view text, std::string_view source) {
  std::vector<TrackedPose> poses;
  std::istringstream in{std::string(text)};
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = std::string(source) + ":" + std::to_string(line_number);
    json j;
    try {
      j = json::parse(line);
    } catch (const json::parse_error&) {
      SEMVIS_CHECK(false, where << ": not a JSON line");
    }
    SEMVIS_CHECK(j.is_object() && j.contains("frame") && j["frame"].is_number_integer() &&
                     j.contains("body") && j["body"].is_number_integer(),
                 where << ": expected integer \"frame\" and \"body\"");
    TrackedPose p;
    p.frame = j["frame"].get<int>();
    p.body = j["body"].get<int>();
    SEMVIS_CHECK(p.frame >= 0 && p.body >= 0, where << ": frame and body must be >= 0");
    p.camera_from_model = PoseFromJsonValue(j, where);
    SEMVIS_CHECK(j.contains("covariance"), where << ": no \"covariance\" (written by semvis track)");
    p.covariance = CovarianceFromJson(j["covariance"], where);
    const std::string status = j.contains("status") && j["status"].is_string()
                                   ? j["status"].get<std::string>() : std::string("ok");
    SEMVIS_CHECK(status == "ok" || status == "lost",
                 where << ": status: expected \"ok\" or \"lost\", got \"" << status << "\"");
    p.status = status == "ok" ? TrackStatus::kOk : TrackStatus::kLost;
    poses.push_back(std::move(p));
  }
  return poses;
}

std::vector<TrackedPose> ReadTrackedPoses(const std::filesystem::path& path) {
  return ParseTrackedPoses(ReadFile(path), path.string());
}

TrackedPose ToTrackedPose(int frame, int body, const BodyTrackResult& result) {
  return {frame, body, result.camera_from_model, result.covariance, result.status};
}

PlanarPosition PointInCamera(const TrackedPose& pose, const Eigen::Vector3d& point_in_model) {
  const Eigen::Matrix3d r = pose.camera_from_model.rotation();
  PlanarPosition out;
  out.mean = (pose.camera_from_model * point_in_model).head<2>();
  const Eigen::MatrixXd& s = pose.covariance;
  if (s.rows() == 6) {
    // d(R q + t) = R (v + w x q) = R [I, -[q]x] xi.
    Eigen::Matrix<double, 3, 6> j;
    j.leftCols<3>() = Eigen::Matrix3d::Identity();
    j.rightCols<3>() << 0, point_in_model.z(), -point_in_model.y(),
        -point_in_model.z(), 0, point_in_model.x(),
        point_in_model.y(), -point_in_model.x(), 0;
    out.covariance = Propagate((r * j).topRows<2>(), s);
  } else if (s.rows() == 3) {
    const double theta = std::atan2(r(1, 0), r(0, 0));
    Eigen::Matrix2d rz;
    rz << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
    Eigen::Matrix3d rz3 = Eigen::Matrix3d::Identity();
    rz3.topLeftCorner<2, 2>() = rz;
    const Eigen::Vector3d y = rz3.transpose() * r * point_in_model;  // in the planar body frame
    Eigen::Matrix<double, 2, 3> j;
    j << 1, 0, -y.y(), 0, 1, y.x();
    out.covariance = Propagate(rz * j, s);
  } else {
    SEMVIS_CHECK(false, "PointInCamera: covariance is " << s.rows() << "x" << s.cols()
                                                        << ", expected 3x3 or 6x6");
  }
  return out;
}

std::string LineFitOptions::Problem() const {
  std::ostringstream p;
  if (!(confidence > 0 && confidence < 1)) p << "confidence must be in (0, 1), got " << confidence;
  else if (max_iterations < 1) p << "max_iterations must be >= 1, got " << max_iterations;
  else if (!(tolerance > 0 && tolerance < 1)) p << "tolerance must be in (0, 1), got " << tolerance;
  return p.str();
}

double LineFit::BandHalfWidth(double x) const {
  const double variance = intercept_sigma * intercept_sigma + 2.0 * x * slope_intercept_covariance +
                          x * x * slope_sigma * slope_sigma;
  return t_quantile * std::sqrt(std::max(0.0, variance) * ErrorScale());
}

LineFit FitLineWithErrors(const std::vector<ErrorPoint>& points, const LineFitOptions& options) {
  SEMVIS_CHECK(options.Check(), "LineFitOptions: " << options.Problem());
  const int n = static_cast<int>(points.size());
  SEMVIS_CHECK(n >= 3, "a line fit with errors needs at least 3 points, got " << n);
  double x_lo = INFINITY, x_hi = -INFINITY, y_abs = 0;
  for (int i = 0; i < n; ++i) {
    const ErrorPoint& p = points[i];
    SEMVIS_CHECK(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.var_x) &&
                     std::isfinite(p.var_y) && std::isfinite(p.cov_xy) && p.var_x >= 0 && p.var_y >= 0,
                 "point " << i << ": values must be finite and variances >= 0");
    x_lo = std::min(x_lo, p.x);
    x_hi = std::max(x_hi, p.x);
    y_abs = std::max(y_abs, std::abs(p.y));
  }
  SEMVIS_CHECK(x_hi > x_lo, "the points have no spread in x (all x = " << x_lo << ")");
  // Work in units where x and y are of order one: the sums of 1 / variance would otherwise
  // reach 1e30 for forces in newtons.
  const double sx = x_hi - x_lo, sy = y_abs > 0 ? y_abs : 1.0;
  std::vector<double> x(n), y(n), vx(n), vy(n), cxy(n), w(n), beta(n);
  for (int i = 0; i < n; ++i) {
    x[i] = points[i].x / sx;
    y[i] = points[i].y / sy;
    vx[i] = points[i].var_x / (sx * sx);
    vy[i] = points[i].var_y / (sy * sy);
    cxy[i] = points[i].cov_xy / (sx * sy);
  }
  double x_mean = 0, y_mean = 0;
  // W, the W-weighted means and beta at slope b (York et al. 2004, eq. 13 and the text after).
  auto weigh = [&](double b) {
    double sum_w = 0, sum_wx = 0, sum_wy = 0;
    for (int i = 0; i < n; ++i) {
      const double variance = vy[i] + b * b * vx[i] - 2.0 * b * cxy[i];
      SEMVIS_CHECK(variance > 0 && std::isfinite(variance),
                   "point " << i << ": the residual variance var_y + b^2 var_x - 2 b cov_xy is "
                            << variance * sy * sy << " at slope " << b * sy / sx << "; must be > 0");
      w[i] = 1.0 / variance;
      sum_w += w[i];
      sum_wx += w[i] * x[i];
      sum_wy += w[i] * y[i];
    }
    x_mean = sum_wx / sum_w;
    y_mean = sum_wy / sum_w;
    for (int i = 0; i < n; ++i) {
      const double u = x[i] - x_mean, v = y[i] - y_mean;
      beta[i] = w[i] * (u * vy[i] + b * v * vx[i] - (b * u + v) * cxy[i]);
    }
    return sum_w;
  };
  // Start from ordinary least squares.
  double b = 0;
  {
    double mx = 0, my = 0;
    for (int i = 0; i < n; ++i) mx += x[i], my += y[i];
    mx /= n, my /= n;
    double sxx = 0, sxy = 0;
    for (int i = 0; i < n; ++i) sxx += (x[i] - mx) * (x[i] - mx), sxy += (x[i] - mx) * (y[i] - my);
    b = sxy / sxx;
  }
  LineFit fit;
  bool converged = false;
  for (fit.iterations = 1; fit.iterations <= options.max_iterations; ++fit.iterations) {
    weigh(b);
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i) {
      num += w[i] * beta[i] * (y[i] - y_mean);
      den += w[i] * beta[i] * (x[i] - x_mean);
    }
    const double next = num / den;
    SEMVIS_CHECK_RUNTIME(std::isfinite(next), "the line fit diverged (slope not finite)");
    const double change = std::abs(next - b);
    b = next;
    if (change <= options.tolerance * std::max(std::abs(b), 1e-12)) {
      converged = true;
      break;
    }
  }
  fit.iterations = std::min(fit.iterations, options.max_iterations);
  if (!converged) {
    fit.status = FitStatus::kNotConverged;
    fit.reason = "slope still changing after " + std::to_string(options.max_iterations) + " iterations";
  }
  const double sum_w = weigh(b);
  const double a = y_mean - b * x_mean;
  // Standard errors from the adjusted x values x_mean + beta (York et al. 2004, eq. 13).
  double adjusted_mean = 0;
  for (int i = 0; i < n; ++i) adjusted_mean += w[i] * (x_mean + beta[i]);
  adjusted_mean /= sum_w;
  double sum_wu2 = 0, chi2 = 0, sum_r2 = 0;
  for (int i = 0; i < n; ++i) {
    const double u = x_mean + beta[i] - adjusted_mean;
    sum_wu2 += w[i] * u * u;
    const double r = y[i] - b * x[i] - a;
    chi2 += w[i] * r * r;
    sum_r2 += r * r;
  }
  const double var_b = 1.0 / sum_wu2;
  const double var_a = 1.0 / sum_w + adjusted_mean * adjusted_mean * var_b;
  fit.slope = b * sy / sx;
  fit.intercept = a * sy;
  fit.slope_sigma = std::sqrt(var_b) * sy / sx;
  fit.intercept_sigma = std::sqrt(var_a) * sy;
  fit.slope_intercept_covariance = -adjusted_mean * var_b * sy * sy / sx;
  fit.reduced_chi2 = chi2 / (n - 2);
  fit.t_quantile = StudentTQuantile(options.confidence, n - 2);
  const double half = fit.t_quantile * fit.slope_sigma * std::sqrt(fit.ErrorScale());
  fit.slope_ci_lo = fit.slope - half;
  fit.slope_ci_hi = fit.slope + half;
  fit.residual_rms_y = std::sqrt(sum_r2 / n) * sy;
  return fit;
}

std::string ForceSensingOptions::Problem() const {
  std::ostringstream p;
  if (!(std::isfinite(cantilever_stiffness_n_per_m) && cantilever_stiffness_n_per_m > 0)) {
    p << "cantilever stiffness must be positive and finite, got " << cantilever_stiffness_n_per_m << " N/m";
  } else if (probe_body < 0 || cantilever_body < 0 || probe_body == cantilever_body) {
    p << "probe and cantilever bodies must be distinct and >= 0, got " << probe_body << " and "
      << cantilever_body;
  } else if (!Finite(probe_point_m) || !Finite(cantilever_point_m)) {
    p << "probe and cantilever points must be finite";
  } else if (rest_frames < 1) {
    p << "rest_frames must be >= 1, got " << rest_frames;
  } else if (!(std::isfinite(min_position_sigma_m) && min_position_sigma_m > 0)) {
    p << "min_position_sigma_m must be positive and finite, got " << min_position_sigma_m;
  } else if (!fit.Check()) {
    p << "fit: " << fit.Problem();
  }
  return p.str();
}

ForceSensingResult RunForceSensing(const std::vector<TrackedPose>& poses,
                                   const ForceSensingOptions& options) {
  SEMVIS_CHECK(options.Check(), "force sensing options: " << options.Problem());
  std::map<int, BodyPair> frames;
  bool probe_seen = false, cantilever_seen = false;
  for (const TrackedPose& p : poses) {
    BodyPair& pair = frames[p.frame];
    const TrackedPose** slot = p.body == options.probe_body        ? &pair.probe
                               : p.body == options.cantilever_body ? &pair.cantilever
                                                                   : nullptr;
    if (slot == nullptr) continue;
    SEMVIS_CHECK(*slot == nullptr, "frame " << p.frame << " has body " << p.body << " twice");
    *slot = &p;
    probe_seen |= p.body == options.probe_body;
    cantilever_seen |= p.body == options.cantilever_body;
  }
  SEMVIS_CHECK(probe_seen, "the probe body " << options.probe_body << " is not in the poses");
  SEMVIS_CHECK(cantilever_seen, "the cantilever body " << options.cantilever_body << " is not in the poses");

  ForceSensingResult result;
  std::vector<int> used_frames;
  std::vector<PlanarPosition> probe, cantilever;
  for (const auto& [frame, pair] : frames) {
    if (pair.probe == nullptr || pair.cantilever == nullptr || pair.probe->status != TrackStatus::kOk ||
        pair.cantilever->status != TrackStatus::kOk) {
      ++result.frames_skipped;
      continue;
    }
    used_frames.push_back(frame);
    probe.push_back(PointInCamera(*pair.probe, options.probe_point_m));
    cantilever.push_back(PointInCamera(*pair.cantilever, options.cantilever_point_m));
  }
  const int n = static_cast<int>(used_frames.size());
  result.frames_used = n;
  const int needed = std::max(3, options.rest_frames);
  SEMVIS_CHECK(n >= needed, "only " << n << " frames with both bodies tracked (" << result.frames_skipped
                                    << " skipped); need at least " << needed);

  Eigen::Vector2d probe_rest = Eigen::Vector2d::Zero(), cantilever_rest = Eigen::Vector2d::Zero();
  for (int i = 0; i < options.rest_frames; ++i) {
    probe_rest += probe[i].mean / options.rest_frames;
    cantilever_rest += cantilever[i].mean / options.rest_frames;
  }
  Eigen::Vector2d axis = options.axis == PullAxis::kY ? Eigen::Vector2d::UnitY() : Eigen::Vector2d::UnitX();
  if (options.axis == PullAxis::kAuto) {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const PlanarPosition& p : probe) mean += p.mean / n;
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    for (const PlanarPosition& p : probe) scatter += (p.mean - mean) * (p.mean - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(scatter);
    axis = eigen.eigenvectors().col(1);  // the largest eigenvalue's
  }
  double mean_pull = 0;
  for (const PlanarPosition& p : probe) mean_pull += axis.dot(p.mean - probe_rest);
  if (mean_pull < 0) axis = -axis;
  result.axis = axis;

  const double k = options.cantilever_stiffness_n_per_m;
  const double min_var = options.min_position_sigma_m * options.min_position_sigma_m;
  std::vector<ErrorPoint> points;
  for (int i = 0; i < n; ++i) {
    const double var_p = std::max(min_var, axis.dot(probe[i].covariance * axis));
    const double var_c = std::max(min_var, axis.dot(cantilever[i].covariance * axis));
    ForceSample s;
    s.frame = used_frames[i];
    s.deflection_m = axis.dot(cantilever[i].mean - cantilever_rest);
    s.deflection_sigma_m = std::sqrt(var_c);
    s.elongation_m = axis.dot(probe[i].mean - probe_rest) - s.deflection_m;
    s.elongation_sigma_m = std::sqrt(var_p + var_c);
    s.force_n = k * s.deflection_m;
    s.force_sigma_n = k * s.deflection_sigma_m;
    s.force_elongation_covariance = -k * var_c;
    result.samples.push_back(s);
    points.push_back({s.elongation_m, s.force_n, var_p + var_c, k * k * var_c, -k * var_c});
  }
  result.fit = FitLineWithErrors(points, options.fit);
  return result;
}

}  // namespace semvis
