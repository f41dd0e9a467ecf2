#include "semvis/apps/plot_util.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <string_view>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis::apps {
namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

// The tick spacing: the smallest of 1, 2, 5 x 10^k that splits `span` into at most `count`.
double TickSpacing(double span, int count) {
  const double rough = span / count;
  const double decade = std::pow(10.0, std::floor(std::log10(rough)));
  for (double multiple : {1.0, 2.0, 5.0, 10.0}) {
    if (multiple * decade >= rough) return multiple * decade;
  }
  return 10.0 * decade;
}

// As many decimals as the spacing needs, and never "-0".
std::string FormatTick(double value, double spacing) {
  const int decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(spacing) - 1e-9)));
  char text[32];
  std::snprintf(text, sizeof(text), "%.*f", decimals, std::abs(value) < 1e-9 * spacing ? 0.0 : value);
  return text;
}

}  // namespace

void PlotText(cv::Mat& canvas, const std::string& text, cv::Point at, double scale, const cv::Scalar& ink) {
  cv::putText(canvas, text, at, kFont, scale, ink, 1, cv::LINE_AA);
}

int PlotTextWidth(const std::string& text, double scale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline).width;
}

PlotBox::PlotBox(cv::Rect box, double x0, double x1, double y0, double y1)
    : box_(box), x0_(x0), x1_(x1), y0_(y0), y1_(y1) {
  SEMVIS_CHECK(x1 > x0 && y1 > y0 && box.width > 0 && box.height > 0,
               "PlotBox: empty range or box: x [" << x0 << ", " << x1 << "], y [" << y0 << ", " << y1 << "]");
}

cv::Point2d PlotBox::ToPixel(double x, double y) const {
  return {box_.x + (x - x0_) / (x1_ - x0_) * box_.width,
          box_.y + box_.height - (y - y0_) / (y1_ - y0_) * box_.height};
}

void PlotBox::DrawAxes(cv::Mat& canvas, const std::string& title, const std::string& x_label,
                       const std::string& y_label) const {
  const cv::Scalar grid(225, 225, 225), ink(0, 0, 0);
  const int left = box_.x, right = box_.x + box_.width, top = box_.y, bottom = box_.y + box_.height;
  const double dy = TickSpacing(y1_ - y0_, 6);
  for (double y = std::ceil(y0_ / dy) * dy; y <= y1_ + 1e-9 * dy; y += dy) {
    const int py = static_cast<int>(std::lround(ToPixel(x0_, y).y));
    cv::line(canvas, {left, py}, {right, py}, grid, 1);
    cv::line(canvas, {left - 4, py}, {left, py}, ink, 1);
    const std::string label = FormatTick(y, dy);
    PlotText(canvas, label, {left - 8 - PlotTextWidth(label), py + 4});
  }
  const double dx = TickSpacing(x1_ - x0_, 8);
  for (double x = std::ceil(x0_ / dx) * dx; x <= x1_ + 1e-9 * dx; x += dx) {
    const int px = static_cast<int>(std::lround(ToPixel(x, y0_).x));
    cv::line(canvas, {px, top}, {px, bottom}, grid, 1);
    cv::line(canvas, {px, bottom}, {px, bottom + 4}, ink, 1);
    const std::string label = FormatTick(x, dx);
    PlotText(canvas, label, {px - PlotTextWidth(label) / 2, bottom + 18});
  }
  cv::rectangle(canvas, box_, ink, 1);
  PlotText(canvas, x_label, {(left + right) / 2 - PlotTextWidth(x_label) / 2, bottom + 40});
  PlotText(canvas, y_label, {std::max(4, left - 50), top - 10});
  PlotText(canvas, title, {(left + right) / 2 - PlotTextWidth(title, 0.55) / 2, top - 34}, 0.55);
}

void WritePng(const std::filesystem::path& path, const cv::Mat& canvas) {
  std::vector<unsigned char> png;
  SEMVIS_CHECK_IO(cv::imencode(".png", canvas, png), path.string() << ": cannot encode PNG");
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace semvis::apps
