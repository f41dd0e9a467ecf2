// `semvis force POSES.jsonl --stiffness K -o DIR`: vision-based force sensing (thesis sec. 4.9.1,
// Fig. 4.17) from the tracked probe and cantilever (track/force_sensing.h). Writes
// DIR/force.json: {"stiffness_n_per_m", "ci90": [lo, hi], "cantilever_stiffness_n_per_m",
// "frames_used", "frames_skipped", "offset_n", "residual_rms_n", ..., "line": what the 90% band
// needs (York's unscaled "slope_sigma_n_per_m", "intercept_sigma_n", "slope_intercept_covariance"
// (N^2/m), "t_quantile", "error_scale": half width t sqrt(scale (var a + 2 e cov + e^2 var b))),
// "samples": one per used frame, with "force_elongation_covariance_n_m"} and DIR/force.png (force
// against elongation with 1-sigma error bars, the fitted line and its 90% confidence band, and
// the residuals; matplotlib through python/semvis/plots.py, the OpenCV figure below without
// Python), and prints force.json without "line" and "samples" as one line. DIR is built as a
// temporary sibling and renamed into place, so it is complete or absent.
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <unistd.h>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/apps/plot_util.h"
#include "semvis/apps/python_plots.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/track/force_sensing.h"

namespace semvis::apps {
namespace {

namespace fs = std::filesystem;
constexpr double kNPerNn = 1e-9;
constexpr double kMPerUm = 1e-6;

std::string Format(const char* format, double a, double b = 0, double c = 0) {
  char text[160];
  std::snprintf(text, sizeof(text), format, a, b, c);
  return text;
}

const cv::Scalar kBarInk(150, 150, 150), kPointInk(170, 90, 20), kLineInk(30, 30, 200), kBandInk(120, 120, 255);

// One point of a panel: x, y with their 1-sigma bars (0: none).
struct PanelPoint {
  double x, y, sigma_x, sigma_y;
};

// Into the plot box's sub-image, which clips: the band line(x) +- band(x) (shaded), the error
// bars, the points, the line.
void DrawData(cv::Mat& canvas, const PlotBox& plot, double x0, double x1, const std::vector<PanelPoint>& points,
              const std::function<double(double)>& line, const std::function<double(double)>& band) {
  cv::Mat inner = canvas(plot.box());
  const cv::Point2d origin = plot.box().tl();
  auto at = [&](double x, double y) { return cv::Point(plot.ToPixel(x, y) - origin); };
  std::vector<cv::Point> outline;
  const int steps = 80;
  for (int i = 0; i <= steps; ++i) {
    const double x = x0 + (x1 - x0) * i / steps;
    outline.push_back(at(x, line(x) + band(x)));
  }
  for (int i = steps; i >= 0; --i) {
    const double x = x0 + (x1 - x0) * i / steps;
    outline.push_back(at(x, line(x) - band(x)));
  }
  cv::Mat shaded = inner.clone();
  cv::fillPoly(shaded, std::vector<std::vector<cv::Point>>{outline}, kBandInk, cv::LINE_AA);
  cv::addWeighted(shaded, 0.35, inner, 0.65, 0.0, inner);
  for (const PanelPoint& p : points) {
    if (p.sigma_x > 0) cv::line(inner, at(p.x - p.sigma_x, p.y), at(p.x + p.sigma_x, p.y), kBarInk, 1, cv::LINE_AA);
    if (p.sigma_y > 0) cv::line(inner, at(p.x, p.y - p.sigma_y), at(p.x, p.y + p.sigma_y), kBarInk, 1, cv::LINE_AA);
  }
  for (const PanelPoint& p : points) cv::circle(inner, at(p.x, p.y), 3, kPointInk, cv::FILLED, cv::LINE_AA);
  cv::line(inner, at(x0, line(x0)), at(x1, line(x1)), kLineInk, 2, cv::LINE_AA);
  cv::rectangle(canvas, plot.box(), cv::Scalar(0, 0, 0), 1);
}

// Top: force (nN) against elongation (um) with the fitted line and its 90% band. Bottom: the
// residuals about the line, where the 1-sigma bars and the band, a few tenths of a nanonewton
// on a load of a hundred, can be seen.
cv::Mat DrawLoadCurve(const ForceSensingResult& r, double k_c) {
  const LineFit& fit = r.fit;
  auto line_nn = [&](double e_um) { return (fit.slope * e_um * kMPerUm + fit.intercept) / kNPerNn; };
  auto band_nn = [&](double e_um) { return fit.BandHalfWidth(e_um * kMPerUm) / kNPerNn; };
  std::vector<PanelPoint> load, residuals;
  for (const ForceSample& s : r.samples) {
    const double e = s.elongation_m / kMPerUm, f = s.force_n / kNPerNn;
    load.push_back({e, f, s.elongation_sigma_m / kMPerUm, s.force_sigma_n / kNPerNn});
    // The residual's own sigma: var F + b^2 var e - 2 b cov(F, e).
    const double variance = s.force_sigma_n * s.force_sigma_n +
                            fit.slope * fit.slope * s.elongation_sigma_m * s.elongation_sigma_m -
                            2.0 * fit.slope * s.force_elongation_covariance;
    residuals.push_back({e, f - line_nn(e), 0.0, std::sqrt(std::max(0.0, variance)) / kNPerNn});
  }
  double e0 = INFINITY, e1 = -INFINITY, f0 = INFINITY, f1 = -INFINITY, r_max = 0;
  for (std::size_t i = 0; i < load.size(); ++i) {
    e0 = std::min(e0, load[i].x - load[i].sigma_x);
    e1 = std::max(e1, load[i].x + load[i].sigma_x);
    f0 = std::min(f0, load[i].y - load[i].sigma_y);
    f1 = std::max(f1, load[i].y + load[i].sigma_y);
    r_max = std::max(r_max, std::abs(residuals[i].y) + residuals[i].sigma_y);
  }
  const double pad_e = 0.05 * std::max(e1 - e0, 1e-6), pad_f = 0.08 * std::max(f1 - f0, 1e-6);
  e0 -= pad_e, e1 += pad_e, f0 -= pad_f, f1 += pad_f;
  for (double e : {e0, e1}) r_max = std::max(r_max, band_nn(e));
  r_max = 1.15 * std::max(r_max, 1e-6);

  cv::Mat canvas(850, 860, CV_8UC3, cv::Scalar(255, 255, 255));
  const PlotBox top(cv::Rect(90, 70, 730, 390), e0, e1, f0, f1);
  top.DrawAxes(canvas,
               Format("load curve: k_s = %.4g N/m, 90%% CI [%.4g, %.4g] N/m", fit.slope, fit.slope_ci_lo,
                      fit.slope_ci_hi),
               "elongation (um)", "force (nN)");
  DrawData(canvas, top, e0, e1, load, line_nn, band_nn);
  const PlotBox bottom(cv::Rect(90, 580, 730, 180), e0, e1, -r_max, r_max);
  bottom.DrawAxes(canvas, "residuals about the line, with the same 90% band", "elongation (um)",
                  "force - (k_s e + F0) (nN)");
  DrawData(canvas, bottom, e0, e1, residuals, [](double) { return 0.0; }, band_nn);
  const std::string note = Format("%.0f frames, cantilever k_c = %.4g N/m, offset F0 = %.3g nN", r.frames_used,
                                  k_c, fit.intercept / kNPerNn);
  PlotText(canvas, note, {bottom.box().br().x - PlotTextWidth(note, 0.42), bottom.box().br().y + 62}, 0.42,
           {60, 60, 60});

  // Legend, top left inside the upper box (the load curve rises to the right).
  const cv::Point legend(top.box().x + 14, top.box().y + 22);
  cv::circle(canvas, legend + cv::Point(6, -4), 3, kPointInk, cv::FILLED, cv::LINE_AA);
  PlotText(canvas, "frames (bars: 1 sigma from the pose covariances)", legend + cv::Point(20, 0), 0.42);
  cv::line(canvas, legend + cv::Point(0, 16), legend + cv::Point(14, 16), kLineInk, 2, cv::LINE_AA);
  PlotText(canvas, "F = k_s e + F0, York fit with errors in both", legend + cv::Point(20, 20), 0.42);
  cv::rectangle(canvas, cv::Rect(legend + cv::Point(0, 32), cv::Size(14, 10)), cv::Scalar(200, 200, 255), cv::FILLED);
  PlotText(canvas, "90% confidence band of the line", legend + cv::Point(20, 41), 0.42);
  return canvas;
}

nlohmann::json ToJson(const ForceSensingResult& r, const ForceSensingOptions& o) {
  const LineFit& fit = r.fit;
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json{v.x(), v.y(), v.z()}; };
  return {{"stiffness_n_per_m", fit.slope},
          {"ci90", {fit.slope_ci_lo, fit.slope_ci_hi}},
          {"stiffness_sigma_n_per_m", fit.slope_sigma * std::sqrt(fit.ErrorScale())},
          {"cantilever_stiffness_n_per_m", o.cantilever_stiffness_n_per_m},
          {"frames_used", r.frames_used},
          {"frames_skipped", r.frames_skipped},
          {"offset_n", fit.intercept},
          {"offset_sigma_n", fit.intercept_sigma * std::sqrt(fit.ErrorScale())},
          {"residual_rms_n", fit.residual_rms_y},
          {"reduced_chi2", fit.reduced_chi2},
          {"fit_status", FitStatusName(fit.status)},
          {"axis", {r.axis.x(), r.axis.y()}},
          {"probe_body", o.probe_body},
          {"cantilever_body", o.cantilever_body},
          {"probe_point_m", vec(o.probe_point_m)},
          {"cantilever_point_m", vec(o.cantilever_point_m)},
          {"rest_frames", o.rest_frames}};
}

nlohmann::json SamplesJson(const ForceSensingResult& r) {
  nlohmann::json samples = nlohmann::json::array();
  for (const ForceSample& s : r.samples) {
    samples.push_back({{"frame", s.frame},
                       {"deflection_m", s.deflection_m},
                       {"deflection_sigma_m", s.deflection_sigma_m},
                       {"elongation_m", s.elongation_m},
                       {"elongation_sigma_m", s.elongation_sigma_m},
                       {"force_n", s.force_n},
                       {"force_sigma_n", s.force_sigma_n},
                       {"force_elongation_covariance_n_m", s.force_elongation_covariance}});
  }
  return samples;
}

// Writes the folder as `dir`.tmp-PID, then swaps it in: an old `dir` is moved aside first and
// removed after, so `dir` is never a half-written folder.
void WriteFolderAtomic(const fs::path& dir, const std::function<void(const fs::path&)>& write) {
  const fs::path target = dir.filename().empty() ? dir.parent_path() : dir;
  const std::string pid = std::to_string(::getpid());
  const fs::path temp = target.string() + ".tmp-" + pid, old = target.string() + ".old-" + pid;
  std::error_code ec;
  SEMVIS_CHECK_IO(!fs::exists(target) || fs::is_directory(target), target.string() << ": exists and is not a folder");
  fs::remove_all(temp, ec);
  CreateDirectories(temp);
  try {
    write(temp);
    if (fs::exists(target)) fs::rename(target, old);
    fs::rename(temp, target);
  } catch (const fs::filesystem_error& e) {
    fs::remove_all(temp, ec);
    SEMVIS_CHECK_IO(false, target.string() << ": cannot write the folder: " << e.code().message());
  } catch (...) {
    fs::remove_all(temp, ec);
    throw;
  }
  fs::remove_all(old, ec);
}

}  // namespace

int RunForce(int argc, char** argv) {
  CLI::App app("Vision-based force sensing (thesis sec. 4.9.1): cantilever deflection and spring "
               "elongation from the tracked poses of a probe and a cantilever, and the spring "
               "stiffness from the load curve with its 90% confidence interval.",
               "semvis force");
  std::string input, output, axis = "auto";
  ForceSensingOptions options;
  std::vector<double> probe_point_um, cantilever_point_um;
  app.add_option("poses", input, "POSES.jsonl written by semvis track")->required();
  app.add_option("--stiffness", options.cantilever_stiffness_n_per_m,
                 "calibrated cantilever stiffness k_c (N/m), > 0")->required();
  app.add_option("-o,--output", output, "output folder (force.json, force.png)")->required();
  app.add_option("--probe-body", options.probe_body, "body index of the probe in POSES.jsonl")->capture_default_str();
  app.add_option("--cantilever-body", options.cantilever_body, "body index of the cantilever")->capture_default_str();
  app.add_option("--axis", axis, "pulling axis in the image: x, y, or auto (the probe's principal direction)")
      ->check(CLI::IsMember({"x", "y", "auto"}))->capture_default_str();
  app.add_option("--probe-point-um", probe_point_um,
                 "the probe's point that holds the spring, model frame, um (default: the model "
                 "origin, the apex of `semvis model probe`)")->expected(3);
  app.add_option("--cantilever-point-um", cantilever_point_um,
                 "the cantilever's point where the spring is clamped, model frame, um (default: the "
                 "model origin; the tip apex of `semvis model cantilever` is 215 0 -15)")->expected(3);
  app.add_option("--rest-frames", options.rest_frames, "the first N used frames are at rest (unloaded)")
      ->capture_default_str();
  if (auto code = Parse(app, argc, argv)) return *code;
  CheckOutputFolder(output);

  options.axis = axis == "x" ? PullAxis::kX : axis == "y" ? PullAxis::kY : PullAxis::kAuto;
  if (!probe_point_um.empty()) {
    options.probe_point_m = Eigen::Vector3d(probe_point_um[0], probe_point_um[1], probe_point_um[2]) * kMPerUm;
  }
  if (!cantilever_point_um.empty()) {
    options.cantilever_point_m =
        Eigen::Vector3d(cantilever_point_um[0], cantilever_point_um[1], cantilever_point_um[2]) * kMPerUm;
  }
  SEMVIS_CHECK(std::isfinite(options.cantilever_stiffness_n_per_m) && options.cantilever_stiffness_n_per_m > 0,
               "--stiffness must be positive and finite, got " << options.cantilever_stiffness_n_per_m << " N/m");
  SEMVIS_CHECK(options.Check(), options.Problem());
  const std::vector<TrackedPose> poses = ReadTrackedPoses(input);
  ForceSensingResult result;
  try {
    result = RunForceSensing(poses, options);
  } catch (const InvalidArgument& e) {
    SEMVIS_CHECK(false, input << ": " << WithoutLocation(e.what()));
  }

  nlohmann::json summary = ToJson(result, options);
  nlohmann::json document = summary;
  document["poses"] = input;
  const LineFit& fit = result.fit;
  document["line"] = {{"slope_sigma_n_per_m", fit.slope_sigma},
                      {"intercept_sigma_n", fit.intercept_sigma},
                      {"slope_intercept_covariance", fit.slope_intercept_covariance},
                      {"t_quantile", fit.t_quantile},
                      {"error_scale", fit.ErrorScale()}};
  document["samples"] = SamplesJson(result);
  const cv::Mat plot = DrawLoadCurve(result, options.cantilever_stiffness_n_per_m);
  WriteFolderAtomic(output, [&](const fs::path& dir) {
    WriteFileAtomic(dir / "force.json", document.dump(2) + "\n");
    PythonPlotRequest figure;
    figure.kind = "force";
    figure.inputs = {dir / "force.json"};
    figure.output = dir / "force.png";
    figure.name = (fs::path(output) / "force.png").string();  // not the temporary folder's
    if (!DrawWithPython(figure)) WritePng(dir / "force.png", plot);
  });
  std::cout << summary.dump() << std::endl;
  SEMVIS_CHECK_RUNTIME(result.fit.status == FitStatus::kOk,
                       input << ": the load-curve fit did not converge (" << result.fit.reason << ")");
  return kExitOk;
}

}  // namespace semvis::apps
