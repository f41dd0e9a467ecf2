// `semvis plot POSES.jsonl [--ground-truth GT.jsonl] -o FILE.png`: position (um) and rotation
// of every body against frame number, one panel per quantity. `--kind rates FRAMES.jsonl` (of
// `semvis live`): estimated, measured and target frame rate against time (thesis Fig. 4.12).
// `--kind trajectory POSES.jsonl...` (of `semvis live`, e.g. a full-frame and an ROI run): the
// x-y path of every body's model origin, one colour per file (Fig. 4.11), ok poses only.
// The inputs are read and checked here (bad input: exit 2); the figure is drawn by matplotlib
// through python/semvis/plots.py (python_plots.h), with the truth and the covariance's +-2 sigma
// bands; without Python, or when it fails, by the plain OpenCV figures below (no truth, no bands).
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/apps/plot_util.h"
#include "semvis/apps/python_plots.h"
#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"

namespace semvis::apps {
namespace {

struct Series {
  std::vector<double> frame;
  std::vector<double> value[6];  // x y z (um), rx ry rz (rad)
};

void DrawPanel(cv::Mat& canvas, cv::Rect box, const std::string& title,
               const std::map<int, Series>& series, int component) {
  cv::rectangle(canvas, box, cv::Scalar(200, 200, 200), 1);
  double lo = INFINITY, hi = -INFINITY, f0 = INFINITY, f1 = -INFINITY;
  for (const auto& [body, s] : series) {
    for (std::size_t i = 0; i < s.frame.size(); ++i) {
      lo = std::min(lo, s.value[component][i]);
      hi = std::max(hi, s.value[component][i]);
      f0 = std::min(f0, s.frame[i]);
      f1 = std::max(f1, s.frame[i]);
    }
  }
  if (!std::isfinite(lo)) return;
  if (hi - lo < 1e-12) { hi += 0.5; lo -= 0.5; }
  if (f1 <= f0) f1 = f0 + 1;
  const cv::Scalar colours[] = {{200, 60, 0}, {0, 120, 220}, {40, 160, 40}, {160, 0, 160}};
  const PlotBox plot(cv::Rect(box.x + 50, box.y + 20, box.width - 60, box.height - 40), f0, f1, lo, hi);
  auto to_px = [&](double f, double y) { return plot.ToPixel(f, y); };
  for (const auto& [body, s] : series) {
    for (std::size_t i = 1; i < s.frame.size(); ++i) {
      cv::line(canvas, to_px(s.frame[i - 1], s.value[component][i - 1]),
               to_px(s.frame[i], s.value[component][i]), colours[body % 4], 1, cv::LINE_AA);
    }
  }
  char label[96];
  std::snprintf(label, sizeof(label), "%s  [%.4g, %.4g]", title.c_str(), lo, hi);
  PlotText(canvas, label, {box.x + 6, box.y + 16});
  std::snprintf(label, sizeof(label), "frame %.0f..%.0f", f0, f1);
  PlotText(canvas, label, {box.x + box.width - 130, box.y + box.height - 4}, 0.4, {80, 80, 80});
}

// Every JSON line of a file, with "file:line" for messages.
template <typename Fn>
void ForEachJsonLine(const std::string& path, Fn&& fn) {
  // ReadFile refuses folders, devices and FIFOs (/dev/zero would never end a line).
  std::istringstream in(ReadFile(path, std::size_t{1} << 30));
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty()) continue;
    const std::string where = path + ":" + std::to_string(line_number);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::parse_error&) {
      SEMVIS_CHECK(false, where << ": not a JSON line");
    }
    SEMVIS_CHECK(j.is_object(), where << ": expected a JSON object");
    fn(j, where);
  }
}

double Number(const nlohmann::json& j, const char* key, const std::string& where) {
  SEMVIS_CHECK(j.contains(key) && j[key].is_number(), where << ": expected a number \"" << key << "\"");
  const double x = j[key].get<double>();
  SEMVIS_CHECK(std::isfinite(x), where << ": \"" << key << "\" is not finite");
  return x;
}

// Polylines in one box with a legend; ranges from the data.
struct Curve {
  std::string label;
  cv::Scalar colour;
  std::vector<cv::Point2d> points;
  bool markers = false;
};

void DrawCurves(cv::Mat& canvas, const std::vector<Curve>& curves, const std::string& title,
                const std::string& x_label, const std::string& y_label, bool equal_aspect) {
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const Curve& c : curves) {
    for (const cv::Point2d& p : c.points) {
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
  }
  SEMVIS_CHECK(std::isfinite(x0), "nothing to plot");
  if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  const cv::Rect box(80, 50, canvas.cols - 110, canvas.rows - 110);
  if (equal_aspect) {  // same data units per pixel on both axes
    const double scale = std::max((x1 - x0) / box.width, (y1 - y0) / box.height);
    const double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    x0 = cx - 0.5 * scale * box.width, x1 = cx + 0.5 * scale * box.width;
    y0 = cy - 0.5 * scale * box.height, y1 = cy + 0.5 * scale * box.height;
  }
  const PlotBox plot(box, x0, x1, y0, y1);
  plot.DrawAxes(canvas, title, x_label, y_label);
  int legend_y = box.y + 18;
  for (const Curve& c : curves) {
    for (std::size_t i = 1; i < c.points.size(); ++i) {
      cv::line(canvas, plot.ToPixel(c.points[i - 1].x, c.points[i - 1].y), plot.ToPixel(c.points[i].x, c.points[i].y),
               c.colour, 1, cv::LINE_AA);
    }
    if (c.markers) {
      for (const cv::Point2d& p : c.points) cv::circle(canvas, plot.ToPixel(p.x, p.y), 2, c.colour, -1, cv::LINE_AA);
    }
    cv::line(canvas, {box.x + box.width - 190, legend_y - 4}, {box.x + box.width - 165, legend_y - 4}, c.colour, 2);
    PlotText(canvas, c.label, {box.x + box.width - 158, legend_y});
    legend_y += 18;
  }
}

// Fig. 4.12: the rates of every scan against time.
cv::Mat PlotRates(const std::string& input) {
  Curve estimated{"estimated", {200, 60, 0}, {}, true}, measured{"measured", {0, 0, 200}, {}, true},
      target{"target", {150, 150, 150}, {}, false};
  ForEachJsonLine(input, [&](const nlohmann::json& j, const std::string& where) {
    const double t = Number(j, "t_s", where);
    estimated.points.push_back({t, Number(j, "estimated_hz", where)});
    measured.points.push_back({t, Number(j, "measured_hz", where)});
    const double goal = Number(j, "target_hz", where);
    if (goal > 0) target.points.push_back({t, goal});
  });
  SEMVIS_CHECK(!measured.points.empty(), input << ": no frames");
  std::vector<Curve> curves = {estimated, measured};
  if (!target.points.empty()) curves.push_back(target);
  cv::Mat canvas(480, 800, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawCurves(canvas, curves, "frame rate per scan (Fig. 4.12)", "time (s)", "rate (Hz)", false);
  return canvas;
}

// Fig. 4.11: the x-y path of each body's model origin, per file.
cv::Mat PlotTrajectories(const std::vector<std::string>& inputs) {
  const cv::Scalar colours[] = {{200, 60, 0}, {0, 0, 200}, {40, 160, 40}, {160, 0, 160}};
  std::vector<Curve> curves;
  for (std::size_t f = 0; f < inputs.size(); ++f) {
    std::map<int, Curve> bodies;
    ForEachJsonLine(inputs[f], [&](const nlohmann::json& j, const std::string& where) {
      SEMVIS_CHECK(j.contains("body") && j["body"].is_number_integer(), where << ": expected an integer \"body\"");
      if (j.contains("status") && j["status"] != "ok") return;
      const SE3 pose = PoseFromJsonValue(j, where);
      bodies[j["body"].get<int>()].points.push_back({pose.translation().x() * 1e6, -pose.translation().y() * 1e6});
    });
    SEMVIS_CHECK(!bodies.empty(), inputs[f] << ": no ok poses");
    for (auto& [body, curve] : bodies) {
      curve.label = std::filesystem::path(inputs[f]).parent_path().filename().string() + " body " + std::to_string(body);
      curve.colour = colours[f % 4] * (body == 0 ? 1.0 : 0.6);
      curves.push_back(std::move(curve));
    }
  }
  cv::Mat canvas(640, 800, CV_8UC3, cv::Scalar(255, 255, 255));
  DrawCurves(canvas, curves, "tracked trajectories (Fig. 4.11)", "x (um, camera)", "-y (um; camera y points down)", true);
  return canvas;
}

// Pose against frame, one panel per quantity.
cv::Mat PlotPoses(const std::string& input) {
  std::map<int, Series> series;
  ForEachJsonLine(input, [&](const nlohmann::json& j, const std::string& where) {
    SEMVIS_CHECK(j.contains("frame") && j["frame"].is_number() && j.contains("body") && j["body"].is_number_integer(),
                 where << ": expected \"frame\" and \"body\"");
    const SE3 pose = PoseFromJsonValue(j, where);
    Series& s = series[j["body"].get<int>()];
    s.frame.push_back(j["frame"].get<double>());
    const Eigen::Vector3d r = pose.so3().Log();
    for (int k = 0; k < 3; ++k) {
      s.value[k].push_back(pose.translation()(k) * 1e6);
      s.value[3 + k].push_back(r(k));
    }
  });
  SEMVIS_CHECK(!series.empty(), input << ": no poses");
  const int panel_w = 480, panel_h = 180;
  cv::Mat canvas(3 * panel_h, 2 * panel_w, CV_8UC3, cv::Scalar(255, 255, 255));
  const char* titles[6] = {"x (um)", "y (um)", "z (um)", "rx (rad)", "ry (rad)", "rz (rad)"};
  for (int c = 0; c < 6; ++c) {
    DrawPanel(canvas, cv::Rect((c / 3) * panel_w, (c % 3) * panel_h, panel_w, panel_h), titles[c], series, c);
  }
  return canvas;
}

// The ground truth is read by plots.py; here only that it opens and has a line.
void CheckGroundTruth(const std::string& path) {
  int lines = 0;
  ForEachJsonLine(path, [&](const nlohmann::json& j, const std::string& where) {
    SEMVIS_CHECK(j.contains("frame") && j.contains("body") && j.contains("pose"),
                 where << ": expected \"frame\", \"body\" and \"pose\" (ground_truth.jsonl of semvis simulate)");
    ++lines;
  });
  SEMVIS_CHECK(lines > 0, path << ": no poses");
}

}  // namespace

int RunPlot(int argc, char** argv) {
  CLI::App app("Plot tracked poses against frame number, the live loop's rates (Fig. 4.12) or paths (Fig. 4.11).",
               "semvis plot");
  std::vector<std::string> inputs;
  std::string output, kind = "poses", ground_truth;
  app.add_option("input", inputs, "POSES.jsonl (semvis track, semvis live) or FRAMES.jsonl (semvis live)")->required();
  app.add_option("-o,--output", output, "PNG file to write")->required();
  app.add_option("--kind", kind, "poses: pose against frame; rates: FRAMES.jsonl rates against time (Fig. 4.12); "
                                 "trajectory: x-y paths of one or more POSES.jsonl (Fig. 4.11)")
      ->check(CLI::IsMember({"poses", "rates", "trajectory"}))
      ->capture_default_str();
  app.add_option("--ground-truth", ground_truth,
                 "poses: ground_truth.jsonl of semvis simulate, drawn with the estimate and as the error");
  if (auto code = Parse(app, argc, argv)) return *code;
  CheckOutputFile(output);
  SEMVIS_CHECK(kind == "trajectory" || inputs.size() == 1, "--kind " << kind << " takes one input file, got " << inputs.size());
  SEMVIS_CHECK(ground_truth.empty() || kind == "poses", "--ground-truth is for --kind poses, not " << kind);
  // The raster figure is drawn first: it checks the input (one line, exit 2) and is the fallback.
  const cv::Mat fallback = kind == "rates"        ? PlotRates(inputs[0])
                           : kind == "trajectory" ? PlotTrajectories(inputs)
                                                  : PlotPoses(inputs[0]);
  PythonPlotRequest request;
  request.kind = kind;
  request.inputs.assign(inputs.begin(), inputs.end());
  request.output = output;
  if (!ground_truth.empty()) {
    CheckGroundTruth(ground_truth);
    request.extra_args = {"--truth", ground_truth};
  }
  if (!DrawWithPython(request)) WritePng(output, fallback);
  return kExitOk;
}

}  // namespace semvis::apps
