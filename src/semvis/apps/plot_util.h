// Shared pieces of the PNG plots the commands draw with OpenCV (`semvis plot`, `semvis force`):
// a plot box that maps data to pixels and draws ticked, labelled axes; text; the atomic PNG
// write. Canvases are 8-bit BGR.
#pragma once

#include <opencv2/core.hpp>

#include <filesystem>
#include <string>

namespace semvis::apps {

// Hershey simplex at `scale` (0.45: about 11 px capitals), anti-aliased.
void PlotText(cv::Mat& canvas, const std::string& text, cv::Point at, double scale = 0.45,
              const cv::Scalar& ink = cv::Scalar(0, 0, 0));
int PlotTextWidth(const std::string& text, double scale = 0.45);

// Data range [x0, x1] x [y0, y1] drawn in `box` (pixels), y up. Ranges must not be empty.
class PlotBox {
 public:
  PlotBox(cv::Rect box, double x0, double x1, double y0, double y1);
  cv::Point2d ToPixel(double x, double y) const;
  const cv::Rect& box() const { return box_; }
  // The frame, grid lines and tick labels at 1, 2 or 5 x 10^k steps, the axis labels (x below,
  // y above the box's left edge) and the title above the box.
  void DrawAxes(cv::Mat& canvas, const std::string& title, const std::string& x_label,
                const std::string& y_label) const;

 private:
  cv::Rect box_;
  double x0_, x1_, y0_, y1_;
};

// Encodes `canvas` as PNG and writes it atomically; throws IoError naming `path`.
void WritePng(const std::filesystem::path& path, const cv::Mat& canvas);

}  // namespace semvis::apps
