// `semvis plot POSES.jsonl -o FILE.png`: position (um) and rotation (rad, rotation vector)
// of every body against frame number, one panel per quantity, drawn with OpenCV.
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/apps/plot_util.h"
#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"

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

}  // namespace

int RunPlot(int argc, char** argv) {
  CLI::App app("Plot tracked position and rotation of every body against frame number.", "semvis plot");
  std::string input, output;
  app.add_option("poses", input, "POSES.jsonl written by semvis track")->required();
  app.add_option("-o,--output", output, "PNG file to write")->required();
  if (auto code = Parse(app, argc, argv)) return *code;

  std::ifstream in(input);
  SEMVIS_CHECK_IO(in.good(), input << ": cannot open");
  std::map<int, Series> series;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty()) continue;
    const std::string where = input + ":" + std::to_string(line_number);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::parse_error&) {
      SEMVIS_CHECK(false, where << ": not a JSON line");
    }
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
  }
  SEMVIS_CHECK(!series.empty(), input << ": no poses");
  const int panel_w = 480, panel_h = 180;
  cv::Mat canvas(3 * panel_h, 2 * panel_w, CV_8UC3, cv::Scalar(255, 255, 255));
  const char* titles[6] = {"x (um)", "y (um)", "z (um)", "rx (rad)", "ry (rad)", "rz (rad)"};
  for (int c = 0; c < 6; ++c) {
    DrawPanel(canvas, cv::Rect((c / 3) * panel_w, (c % 3) * panel_h, panel_w, panel_h), titles[c], series, c);
  }
  WritePng(output, canvas);
  return kExitOk;
}

}  // namespace semvis::apps
