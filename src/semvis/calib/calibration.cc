#include "semvis/calib/calibration.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

using nlohmann::json;

const json& Member(const json& object, const char* key, const std::string& where) {
  SEMVIS_CHECK(object.is_object(), where << ": expected an object");
  auto it = object.find(key);
  SEMVIS_CHECK(it != object.end(), where << ": " << key << ": missing");
  return *it;
}

double Number(const json& object, const char* key, const std::string& where) {
  const json& value = Member(object, key, where);
  SEMVIS_CHECK(value.is_number() && std::isfinite(value.get<double>()),
               where << ": " << key << ": expected a finite number");
  return value.get<double>();
}

std::optional<double> OptionalPositive(const json& object, const char* key,
                                       const std::string& where) {
  const json& value = Member(object, key, where);
  if (value.is_null()) return std::nullopt;
  SEMVIS_CHECK(value.is_number() && std::isfinite(value.get<double>()) && value.get<double>() > 0,
               where << ": " << key << ": expected a positive number or null");
  return value.get<double>();
}

std::string String(const json& object, const char* key, const std::string& where) {
  const json& value = Member(object, key, where);
  SEMVIS_CHECK(value.is_string(), where << ": " << key << ": expected a string");
  return value.get<std::string>();
}

json Optional(const std::optional<double>& value) { return value ? json(*value) : json(nullptr); }

void CheckKeys(const json& object, const std::set<std::string>& known, const std::string& where) {
  for (auto it = object.begin(); it != object.end(); ++it) {
    SEMVIS_CHECK(known.count(it.key()), where << ": " << it.key() << ": unknown key");
  }
}

std::vector<double> Numbers(const json& object, const char* key, const std::string& where,
                            std::size_t size) {
  const json& value = Member(object, key, where);
  SEMVIS_CHECK(value.is_array() && value.size() == size,
               where << ": " << key << ": expected an array of " << size << " numbers");
  std::vector<double> out;
  for (const json& v : value) {
    SEMVIS_CHECK(v.is_number() && std::isfinite(v.get<double>()),
                 where << ": " << key << ": expected finite numbers");
    out.push_back(v.get<double>());
  }
  return out;
}

}  // namespace

const char* RegimeName(Regime regime) {
  return regime == Regime::kPerspective ? "perspective" : "parallel";
}

const char* TiltSourceName(TiltSource source) {
  switch (source) {
    case TiltSource::kMetadata: return "metadata";
    case TiltSource::kGiven: return "given";
    case TiltSource::kEstimated: return "estimated";
  }
  return "estimated";
}

Eigen::Vector2d Distort(const Distortion& d, const Eigen::Vector2d& pixel,
                        const Eigen::Vector2d& principal_point, double half_diagonal_px) {
  if (d.model == DistortionModel::kNone) return pixel;
  const Eigen::Vector2d n = (pixel - principal_point) / half_diagonal_px;
  const double x = n.x(), y = n.y(), r2 = x * x + y * y;
  const double radial = 1 + d.k1 * r2 + d.k2 * r2 * r2;
  const double xd = x * radial + 2 * d.p1 * x * y + d.p2 * (r2 + 2 * x * x);
  const double yd = y * radial + d.p1 * (r2 + 2 * y * y) + 2 * d.p2 * x * y;
  return principal_point + half_diagonal_px * Eigen::Vector2d(xd, yd);
}

double MaxCornerDisplacementPx(const Distortion& d, const Eigen::Vector2d& principal_point,
                               int width, int height) {
  const double r_n = 0.5 * std::hypot(width, height);
  double worst = 0;
  for (int cu : {0, width - 1}) {
    for (int cv : {0, height - 1}) {
      const Eigen::Vector2d c(cu, cv);
      worst = std::max(worst, (Distort(d, c, principal_point, r_n) - c).norm());
    }
  }
  return worst;
}

ResidualStats ComputeResidualStats(const std::vector<Eigen::Vector2d>& residuals) {
  ResidualStats s;
  s.count = static_cast<int>(residuals.size());
  if (residuals.empty()) return s;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  double sum2 = 0;
  std::vector<double> norms;
  norms.reserve(residuals.size());
  for (const auto& r : residuals) {
    mean += r;
    sum2 += r.squaredNorm();
    norms.push_back(r.norm());
  }
  mean /= s.count;
  Eigen::Vector2d var = Eigen::Vector2d::Zero();
  for (const auto& r : residuals) var += (r - mean).cwiseAbs2();
  var /= std::max(1, s.count - 1);
  std::sort(norms.begin(), norms.end());
  s.rms_px = std::sqrt(sum2 / s.count);
  s.mean_u_px = mean.x();
  s.mean_v_px = mean.y();
  s.std_u_px = std::sqrt(var.x());
  s.std_v_px = std::sqrt(var.y());
  s.median_px = norms[norms.size() / 2];
  s.p95_px = norms[std::min(norms.size() - 1, static_cast<std::size_t>(0.95 * norms.size()))];
  s.max_px = norms.back();
  return s;
}

ResidualGrid ComputeResidualGrid(const std::vector<Eigen::Vector2d>& pixels,
                                 const std::vector<Eigen::Vector2d>& residuals, int width,
                                 int height, int cols, int rows) {
  SEMVIS_CHECK(pixels.size() == residuals.size(), "ComputeResidualGrid: sizes differ");
  SEMVIS_CHECK(cols > 0 && rows > 0 && width > 0 && height > 0,
               "ComputeResidualGrid: grid " << cols << "x" << rows << " over " << width << "x"
                                            << height);
  ResidualGrid g;
  g.cols = cols;
  g.rows = rows;
  g.cell_w_px = static_cast<double>(width) / cols;
  g.cell_h_px = static_cast<double>(height) / rows;
  g.count.assign(cols * rows, 0);
  g.mean_u_px.assign(cols * rows, 0.0);
  g.mean_v_px.assign(cols * rows, 0.0);
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    const int c = std::clamp(static_cast<int>((pixels[i].x() + 0.5) / g.cell_w_px), 0, cols - 1);
    const int r = std::clamp(static_cast<int>((pixels[i].y() + 0.5) / g.cell_h_px), 0, rows - 1);
    const int k = r * cols + c;
    ++g.count[k];
    g.mean_u_px[k] += residuals[i].x();
    g.mean_v_px[k] += residuals[i].y();
  }
  for (int k = 0; k < cols * rows; ++k) {
    if (g.count[k] == 0) continue;
    g.mean_u_px[k] /= g.count[k];
    g.mean_v_px[k] /= g.count[k];
  }
  return g;
}

Camera Calibration::ToCamera() const {
  if (regime == Regime::kPerspective) {
    PerspectiveCamera c;
    c.fu = c.fv = f_px;
    c.u0 = principal_point_px.x();
    c.v0 = principal_point_px.y();
    c.width = width;
    c.height = height;
    return c;
  }
  SEMVIS_CHECK(pixel_size_m.has_value(),
               "a parallel calibration needs pixel_size_m for its camera (k = 1 / pixel size)");
  ParallelCamera c;
  c.k = 1.0 / *pixel_size_m;
  c.u0 = principal_point_px.x();
  c.v0 = principal_point_px.y();
  c.width = width;
  c.height = height;
  return c;
}

std::string CalibrationToJson(const Calibration& c) {
  json j;
  j["regime"] = RegimeName(c.regime);
  j["f_px"] = c.f_px;
  j["f_sigma_px"] = c.f_sigma_px;
  j["principal_point_px"] = {c.principal_point_px.x(), c.principal_point_px.y()};
  j["pixel_size_m"] = Optional(c.pixel_size_m);
  j["magnification"] = Optional(c.magnification);
  j["working_distance_m"] = Optional(c.working_distance_m);
  j["image_size_px"] = {c.width, c.height};
  j["reprojection_rms_px"] = c.reprojection_rms_px;
  const ResidualStats& s = c.residual_stats;
  j["residual_stats"] = {{"count", s.count},         {"rms_px", s.rms_px},
                         {"mean_u_px", s.mean_u_px}, {"mean_v_px", s.mean_v_px},
                         {"std_u_px", s.std_u_px},   {"std_v_px", s.std_v_px},
                         {"median_px", s.median_px}, {"p95_px", s.p95_px},
                         {"max_px", s.max_px}};
  const ResidualGrid& g = c.residual_grid;
  j["residual_grid"] = {{"cols", g.cols},           {"rows", g.rows},
                        {"cell_w_px", g.cell_w_px}, {"cell_h_px", g.cell_h_px},
                        {"count", g.count},         {"mean_u_px", g.mean_u_px},
                        {"mean_v_px", g.mean_v_px}};
  const RegimeEvidence& e = c.evidence;
  j["regime_evidence"] = {{"perspective_rms_px", e.perspective_rms_px},
                          {"parallel_rms_px", e.parallel_rms_px},
                          {"chi2_gain", e.chi2_gain},
                          {"f_relative_sigma", e.f_relative_sigma},
                          {"dof_error_px", e.dof_error_px},
                          {"reason", e.reason}};
  const Distortion& d = c.distortion;
  j["distortion"] = {
      {"model", d.model == DistortionModel::kNone ? "none" : "radial_tangential"},
      {"k1", d.k1}, {"k2", d.k2}, {"p1", d.p1}, {"p2", d.p2},
      {"max_corner_px", d.max_corner_px}};
  j["tilt_source"] = TiltSourceName(c.tilt_source);
  json frames = json::array();
  for (const CalibrationFrame& f : c.frames) {
    frames.push_back({{"file", f.file},
                      {"tilt_deg", f.tilt_deg},
                      {"tilt_sigma_deg", f.tilt_sigma_deg},
                      {"camera_from_world", PoseToJsonValue(f.camera_from_world)}});
  }
  j["frames"] = frames;
  j["points"] = c.points;
  j["tool"] = {{"name", "semvis calibrate"}, {"version", c.tool_version}};
  return j.dump(2) + "\n";
}

Calibration CalibrationFromJson(std::string_view text, std::string_view source) {
  const std::string where(source);
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    SEMVIS_CHECK(false, where << ": not valid JSON (" << e.what() << ")");
  }
  SEMVIS_CHECK(j.is_object(), where << ": expected a JSON object");
  CheckKeys(j,
            {"regime", "f_px", "f_sigma_px", "principal_point_px", "pixel_size_m",
             "magnification", "working_distance_m", "image_size_px", "reprojection_rms_px",
             "residual_stats", "residual_grid", "regime_evidence", "distortion", "tilt_source",
             "frames", "points", "tool"},
            where);
  Calibration c;
  const std::string regime = String(j, "regime", where);
  SEMVIS_CHECK(regime == "perspective" || regime == "parallel",
               where << ": regime: expected \"perspective\" or \"parallel\", got \"" << regime
                     << "\"");
  c.regime = regime == "perspective" ? Regime::kPerspective : Regime::kParallel;
  c.f_px = Number(j, "f_px", where);
  SEMVIS_CHECK(c.f_px > 0, where << ": f_px: expected a positive number");
  c.f_sigma_px = Number(j, "f_sigma_px", where);
  SEMVIS_CHECK(c.f_sigma_px >= 0, where << ": f_sigma_px: expected a non-negative number");
  const auto pp = Numbers(j, "principal_point_px", where, 2);
  c.principal_point_px = Eigen::Vector2d(pp[0], pp[1]);
  c.pixel_size_m = OptionalPositive(j, "pixel_size_m", where);
  c.magnification = OptionalPositive(j, "magnification", where);
  c.working_distance_m = OptionalPositive(j, "working_distance_m", where);
  const auto size = Numbers(j, "image_size_px", where, 2);
  SEMVIS_CHECK(size[0] >= 1 && size[1] >= 1 && size[0] == std::floor(size[0]) &&
                   size[1] == std::floor(size[1]),
               where << ": image_size_px: expected two positive integers");
  c.width = static_cast<int>(size[0]);
  c.height = static_cast<int>(size[1]);
  c.reprojection_rms_px = Number(j, "reprojection_rms_px", where);
  if (j.contains("residual_stats")) {
    const json& s = j["residual_stats"];
    const std::string w = where + ": residual_stats";
    c.residual_stats.count = static_cast<int>(Number(s, "count", w));
    c.residual_stats.rms_px = Number(s, "rms_px", w);
    c.residual_stats.mean_u_px = Number(s, "mean_u_px", w);
    c.residual_stats.mean_v_px = Number(s, "mean_v_px", w);
    c.residual_stats.std_u_px = Number(s, "std_u_px", w);
    c.residual_stats.std_v_px = Number(s, "std_v_px", w);
    c.residual_stats.median_px = Number(s, "median_px", w);
    c.residual_stats.p95_px = Number(s, "p95_px", w);
    c.residual_stats.max_px = Number(s, "max_px", w);
  }
  if (j.contains("residual_grid")) {
    const json& g = j["residual_grid"];
    const std::string w = where + ": residual_grid";
    c.residual_grid.cols = static_cast<int>(Number(g, "cols", w));
    c.residual_grid.rows = static_cast<int>(Number(g, "rows", w));
    c.residual_grid.cell_w_px = Number(g, "cell_w_px", w);
    c.residual_grid.cell_h_px = Number(g, "cell_h_px", w);
    const std::size_t n = static_cast<std::size_t>(std::max(0, c.residual_grid.cols)) *
                          static_cast<std::size_t>(std::max(0, c.residual_grid.rows));
    for (const char* key : {"count", "mean_u_px", "mean_v_px"}) {
      SEMVIS_CHECK(g.contains(key) && g[key].is_array() && g[key].size() == n,
                   w << ": " << key << ": expected an array of cols x rows numbers");
    }
    c.residual_grid.count = g["count"].get<std::vector<int>>();
    c.residual_grid.mean_u_px = g["mean_u_px"].get<std::vector<double>>();
    c.residual_grid.mean_v_px = g["mean_v_px"].get<std::vector<double>>();
  }
  if (j.contains("regime_evidence")) {
    const json& e = j["regime_evidence"];
    const std::string w = where + ": regime_evidence";
    c.evidence.perspective_rms_px = Number(e, "perspective_rms_px", w);
    c.evidence.parallel_rms_px = Number(e, "parallel_rms_px", w);
    c.evidence.chi2_gain = Number(e, "chi2_gain", w);
    c.evidence.f_relative_sigma = Number(e, "f_relative_sigma", w);
    c.evidence.dof_error_px = Number(e, "dof_error_px", w);
    c.evidence.reason = String(e, "reason", w);
  }
  {
    const json& d = Member(j, "distortion", where);
    const std::string w = where + ": distortion";
    const std::string model = String(d, "model", w);
    SEMVIS_CHECK(model == "none" || model == "radial_tangential",
                 w << ": model: expected \"none\" or \"radial_tangential\"");
    c.distortion.model =
        model == "none" ? DistortionModel::kNone : DistortionModel::kRadialTangential;
    c.distortion.k1 = Number(d, "k1", w);
    c.distortion.k2 = Number(d, "k2", w);
    c.distortion.p1 = Number(d, "p1", w);
    c.distortion.p2 = Number(d, "p2", w);
    c.distortion.max_corner_px = Number(d, "max_corner_px", w);
  }
  if (j.contains("tilt_source")) {
    const std::string t = String(j, "tilt_source", where);
    SEMVIS_CHECK(t == "metadata" || t == "given" || t == "estimated",
                 where << ": tilt_source: expected \"metadata\", \"given\" or \"estimated\"");
    c.tilt_source = t == "metadata" ? TiltSource::kMetadata
                    : t == "given"  ? TiltSource::kGiven
                                    : TiltSource::kEstimated;
  }
  const json& frames = Member(j, "frames", where);
  SEMVIS_CHECK(frames.is_array(), where << ": frames: expected an array");
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const std::string w = where + ": frames[" + std::to_string(i) + "]";
    CalibrationFrame f;
    f.file = String(frames[i], "file", w);
    f.tilt_deg = Number(frames[i], "tilt_deg", w);
    f.tilt_sigma_deg = Number(frames[i], "tilt_sigma_deg", w);
    f.camera_from_world =
        PoseFromJsonValue(Member(frames[i], "camera_from_world", w), w + ": camera_from_world");
    c.frames.push_back(f);
  }
  c.points = static_cast<int>(Number(j, "points", where));
  if (j.contains("tool") && j["tool"].is_object() && j["tool"].contains("version") &&
      j["tool"]["version"].is_string()) {
    c.tool_version = j["tool"]["version"].get<std::string>();
  }
  return c;
}

void WriteCalibrationFile(const std::filesystem::path& path, const Calibration& calibration) {
  WriteFileAtomic(path, CalibrationToJson(calibration));
}

Calibration ReadCalibrationFile(const std::filesystem::path& path) {
  return CalibrationFromJson(ReadFile(path, 64u << 20), path.string());
}

}  // namespace semvis
