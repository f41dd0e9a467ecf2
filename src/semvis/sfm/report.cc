#include "semvis/sfm/report.h"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>
#include <algorithm>
#include <nlohmann/json.hpp>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <numeric>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/lie/se3.h"
#include "semvis/lie/so3.h"
#include "semvis/render/raster.h"

namespace semvis {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kFontScale = 0.5;  // about 12 px capitals: readable at 100%
const cv::Scalar kInk(0, 0, 0);
const cv::Scalar kGridInk(220, 220, 220);
const cv::Scalar kBarInk(180, 110, 40);  // BGR: a blue
const cv::Scalar kSeenInk(110, 30, 10);  // BGR: a dark blue, apart from the black of the axes

void Text(cv::Mat& canvas, const std::string& text, cv::Point at, double scale = kFontScale,
          const cv::Scalar& ink = kInk) {
  cv::putText(canvas, text, at, kFont, scale, ink, 1, cv::LINE_AA);
}

cv::Size TextSize(const std::string& text, double scale = kFontScale) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, scale, 1, &baseline);
}

// A tick step of 1, 2 or 5 x 10^k giving about `target` intervals over `range`.
double NiceStep(double range, int target) {
  if (!(range > 0)) return 1.0;
  const double raw = range / target;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0}) {
    if (m * magnitude >= raw) return m * magnitude;
  }
  return 10.0 * magnitude;
}

std::string TickLabel(double value, double step) {
  char text[32];
  const int decimals = step >= 1 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(text, sizeof(text), "%.*f", decimals, value + 0.0);  // + 0.0: no "-0"
  return text;
}

// A plot box in a canvas with data ranges; maps data to pixels and draws labelled axes.
class Axes {
 public:
  Axes(cv::Mat& canvas, cv::Rect box, double x0, double x1, double y0, double y1)
      : canvas_(canvas), box_(box), x0_(x0), x1_(x1), y0_(y0), y1_(y1) {}

  double X(double x) const { return box_.x + (x - x0_) / (x1_ - x0_) * box_.width; }
  double Y(double y) const { return box_.y + box_.height - (y - y0_) / (y1_ - y0_) * box_.height; }

  // Frame, ticks with labels on both axes, the axis labels and the title above the box.
  void Draw(const std::string& title, const std::string& x_label, const std::string& y_label,
            bool integer_x = false) {
    const double x_step = std::max(integer_x ? 1.0 : 0.0, NiceStep(x1_ - x0_, 8));
    const double y_step = NiceStep(y1_ - y0_, 6);
    for (double y = std::ceil(y0_ / y_step) * y_step; y <= y1_ + 1e-9 * y_step; y += y_step) {
      const int py = static_cast<int>(std::lround(Y(y)));
      cv::line(canvas_, {box_.x, py}, {box_.x + box_.width, py}, kGridInk, 1);
      cv::line(canvas_, {box_.x - 5, py}, {box_.x, py}, kInk, 1);
      const std::string label = TickLabel(y, y_step);
      Text(canvas_, label, {box_.x - 8 - TextSize(label).width, py + 5});
    }
    for (double x = std::ceil(x0_ / x_step) * x_step; x <= x1_ + 1e-9 * x_step; x += x_step) {
      const int px = static_cast<int>(std::lround(X(x)));
      cv::line(canvas_, {px, box_.y + box_.height}, {px, box_.y + box_.height + 5}, kInk, 1);
      const std::string label = TickLabel(x, x_step);
      Text(canvas_, label, {px - TextSize(label).width / 2, box_.y + box_.height + 20});
    }
    cv::rectangle(canvas_, box_, kInk, 1);
    Text(canvas_, x_label,
         {box_.x + box_.width / 2 - TextSize(x_label).width / 2, box_.y + box_.height + 42});
    Text(canvas_, y_label, {box_.x - 60 > 2 ? box_.x - 60 : 2, box_.y - 10});
    Text(canvas_, title, {box_.x + box_.width / 2 - TextSize(title, 0.6).width / 2, box_.y - 30},
         0.6);
  }

  void Bar(double x_left, double x_right, double height, const cv::Scalar& ink = kBarInk) {
    if (height <= 0) return;
    // At least one row high, and never over the x axis line.
    const cv::Point b(static_cast<int>(std::lround(X(x_right))) - 1,
                      static_cast<int>(std::lround(Y(y0_))) - 1);
    const cv::Point a(static_cast<int>(std::lround(X(x_left))) + 1,
                      std::min(b.y, static_cast<int>(std::lround(Y(height)))));
    cv::rectangle(canvas_, a, cv::Point(std::max(a.x, b.x), b.y), ink, cv::FILLED);
  }

 private:
  cv::Mat& canvas_;
  cv::Rect box_;
  double x0_, x1_, y0_, y1_;
};

ImageRgb8 ToImage(const cv::Mat& bgr) {
  ImageRgb8 out(bgr.cols, bgr.rows);
  for (int v = 0; v < bgr.rows; ++v) {
    const auto* src = bgr.ptr<cv::Vec3b>(v);
    for (int u = 0; u < bgr.cols; ++u) out(u, v) = Rgb8{src[u][2], src[u][1], src[u][0]};
  }
  return out;
}

cv::Mat WhiteCanvas(int width, int height) {
  return cv::Mat(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
}

void CheckObservationShape(const Reconstruction& rec, const MeasurementMatrix& observations) {
  const long frames = static_cast<long>(rec.frames.size());
  const long points = static_cast<long>(rec.points.size());
  SEMVIS_CHECK(observations.m.rows() == 2 * frames && observations.m.cols() == points &&
                   observations.w.rows() == observations.m.rows() &&
                   observations.w.cols() == observations.m.cols(),
               "report: observations are " << observations.m.rows() << "x"
                   << observations.m.cols() << ", the reconstruction needs " << 2 * frames << "x"
                   << points << " (2 rows per frame, one column per point)");
}

// What a frame at `angle_deg` about the fitted axis would see: R_f = Exp(angle axis) R_0 with
// R_0 = I (the world is the first camera's frame; reconstruction.h, FitRotationAxis).
Eigen::Matrix3d ViewAbout(const Eigen::Vector3d& axis, double angle_deg) {
  return Eigen::AngleAxisd(angle_deg / kDeg, axis.normalized()).toRotationMatrix();
}

std::string Fixed(double value, int decimals) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  return text;
}

std::string ImageName(const ReportExtras& extras, int index) {
  if (index >= 0 && index < static_cast<int>(extras.image_names.size())) {
    return std::filesystem::path(extras.image_names[index]).filename().string();
  }
  return std::to_string(index);
}

}  // namespace

bool ReportOptions::Check() const {
  return histogram_bins >= 2 && histogram_bins <= 1000 && histogram_max_px >= 0 &&
         std::isfinite(histogram_max_px) && plot_width >= 320 && plot_height >= 240 &&
         visibility_max_columns >= 16 && render_size >= 64 && render_size <= 8192 &&
         std::all_of(view_angles_deg.begin(), view_angles_deg.end(),
                     [](double a) { return std::isfinite(a); });
}

std::vector<double> ReprojectionErrors(const Reconstruction& rec,
                                       const MeasurementMatrix& observations) {
  CheckObservationShape(rec, observations);
  std::vector<double> errors;
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    const ReconstructedFrame& frame = rec.frames[f];
    for (std::size_t p = 0; p < rec.points.size(); ++p) {
      if (observations.w(2 * f, p) == 0) continue;
      const Eigen::Vector2d projected = frame.Project(rec.points[p].position);
      const Eigen::Vector2d observed(observations.m(2 * f, p), observations.m(2 * f + 1, p));
      errors.push_back((observed - projected).norm());
    }
  }
  return errors;
}

ImageRgb8 DrawErrorHistogram(const std::vector<double>& errors_px, const std::string& title,
                             const ReportOptions& options) {
  SEMVIS_CHECK(options.Check(), "DrawErrorHistogram: invalid ReportOptions");
  double max_px = options.histogram_max_px;
  if (max_px <= 0) {
    std::vector<double> sorted = errors_px;
    std::sort(sorted.begin(), sorted.end());
    max_px = sorted.empty() ? 1.0 : sorted[static_cast<std::size_t>(0.995 * (sorted.size() - 1))];
    if (!(max_px > 0)) max_px = 1.0;
  }
  const int bins = options.histogram_bins;
  std::vector<long> counts(bins, 0);
  for (double e : errors_px) {
    if (!std::isfinite(e)) continue;
    ++counts[std::clamp(static_cast<int>(e / max_px * bins), 0, bins - 1)];
  }
  const long tallest = counts.empty() ? 1 : std::max(1L, *std::max_element(counts.begin(), counts.end()));
  cv::Mat canvas = WhiteCanvas(options.plot_width, options.plot_height);
  const cv::Rect box(90, 70, options.plot_width - 120, options.plot_height - 140);
  Axes axes(canvas, box, 0.0, max_px, 0.0, 1.08 * tallest);
  axes.Draw(title, "reprojection error (px)", "count");
  for (int b = 0; b < bins; ++b) {
    axes.Bar(max_px * b / bins, max_px * (b + 1) / bins, static_cast<double>(counts[b]));
  }
  double sum_sq = 0;
  for (double e : errors_px) sum_sq += e * e;
  const double rms = errors_px.empty() ? 0.0 : std::sqrt(sum_sq / errors_px.size());
  const std::string note = std::to_string(errors_px.size()) + " values, RMS " + Fixed(rms, 3) +
                           " px (last bar: >= " + Fixed(max_px * (bins - 1) / bins, 2) + " px)";
  Text(canvas, note, {box.x + box.width - TextSize(note).width - 10, box.y + 20});
  return ToImage(canvas);
}

ImageRgb8 DrawVisibility(const Eigen::MatrixXd& w, const ReportOptions& options) {
  SEMVIS_CHECK(options.Check(), "DrawVisibility: invalid ReportOptions");
  SEMVIS_CHECK(w.rows() >= 2 && w.rows() % 2 == 0 && w.cols() >= 1,
               "DrawVisibility: the mask is " << w.rows() << "x" << w.cols()
                                              << ", needs an even number of rows and a column");
  const int frames = static_cast<int>(w.rows() / 2);
  const int points = static_cast<int>(w.cols());
  std::vector<int> first(points, frames), last(points, -1);
  for (int p = 0; p < points; ++p) {
    for (int f = 0; f < frames; ++f) {
      if (w(2 * f, p) == 0) continue;
      first[p] = std::min(first[p], f);
      last[p] = std::max(last[p], f);
    }
  }
  std::vector<int> order(points);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return first[a] != first[b] ? first[a] < first[b] : last[a] < last[b];
  });
  const int columns = std::min(points, options.visibility_max_columns);
  const int row_px = std::clamp(600 / frames, 2, 24);
  const cv::Rect box(90, 70, std::max(columns, 400), frames * row_px);
  cv::Mat canvas = WhiteCanvas(box.width + 130, box.height + 140);
  // Column c of the plot covers sorted points [c * points / width, (c + 1) * points / width).
  for (int c = 0; c < box.width; ++c) {
    const long p0 = static_cast<long>(c) * points / box.width;
    const long p1 = std::max(p0 + 1, static_cast<long>(c + 1) * points / box.width);
    for (int f = 0; f < frames; ++f) {
      double seen = 0;
      for (long k = p0; k < p1; ++k) seen += w(2 * f, order[k]) != 0;
      if (seen == 0) continue;
      // White blended toward kSeenInk by the fraction of the column's points observed.
      const double a = seen / static_cast<double>(p1 - p0);
      const cv::Scalar ink = (1.0 - a) * cv::Scalar(255, 255, 255) + a * kSeenInk;
      cv::line(canvas, {box.x + c, box.y + f * row_px}, {box.x + c, box.y + (f + 1) * row_px - 1},
               ink, 1);
    }
  }
  // Frames grow downwards, as the rows of W do (Fig. 5.1): tick labels by hand.
  cv::rectangle(canvas, box, kInk, 1);
  const double f_step = std::max(1.0, NiceStep(frames, 8));
  for (double f = 0; f < frames; f += f_step) {
    const int py = box.y + static_cast<int>(f) * row_px + row_px / 2;
    cv::line(canvas, {box.x - 5, py}, {box.x, py}, kInk, 1);
    const std::string label = TickLabel(f, f_step);
    Text(canvas, label, {box.x - 8 - TextSize(label).width, py + 5});
  }
  const double p_step = NiceStep(points, 8);
  for (double p = 0; p <= points; p += p_step) {
    const int px = box.x + static_cast<int>(std::lround(p / points * box.width));
    cv::line(canvas, {px, box.y + box.height}, {px, box.y + box.height + 5}, kInk, 1);
    const std::string label = TickLabel(p, p_step);
    Text(canvas, label, {px - TextSize(label).width / 2, box.y + box.height + 20});
  }
  const std::string x_label = "point (sorted by first frame)";
  Text(canvas, x_label,
       {box.x + box.width / 2 - TextSize(x_label).width / 2, box.y + box.height + 42});
  Text(canvas, "frame", {20, box.y - 10});
  const std::string title = "visibility: " + std::to_string(frames) + " frames x " +
                            std::to_string(points) + " points (blue = observed)";
  Text(canvas, title, {box.x + box.width / 2 - TextSize(title, 0.6).width / 2, box.y - 30}, 0.6);
  return ToImage(canvas);
}

ImageRgb8 DrawMatchCounts(const std::vector<int>& per_frame, const std::vector<int>& per_pair,
                          const ReportOptions& options) {
  SEMVIS_CHECK(options.Check(), "DrawMatchCounts: invalid ReportOptions");
  SEMVIS_CHECK(!per_frame.empty(), "DrawMatchCounts: no frames");
  const int height = options.plot_height;
  cv::Mat canvas = WhiteCanvas(options.plot_width, 2 * height);
  const auto panel = [&](const std::vector<int>& counts, int top, const std::string& title,
                         const std::string& x_label) {
    const int tallest = counts.empty() ? 1 : std::max(1, *std::max_element(counts.begin(), counts.end()));
    const cv::Rect box(90, top + 70, options.plot_width - 120, height - 140);
    const double n = std::max<double>(1.0, static_cast<double>(counts.size()));
    Axes axes(canvas, box, -0.5, n - 0.5, 0.0, 1.08 * tallest);
    axes.Draw(title, x_label, "points", true);
    for (std::size_t i = 0; i < counts.size(); ++i) {
      axes.Bar(i - 0.45, i + 0.45, counts[i]);
    }
  };
  panel(per_frame, 0, "matched points per frame", "frame");
  panel(per_pair, height, "points shared by consecutive frames", "frame pair (f, f + 1)");
  return ToImage(canvas);
}

PointCloudView RenderPointCloud(const std::vector<Eigen::Vector3d>& points,
                                const std::vector<std::uint8_t>& grey,
                                const Eigen::Matrix3d& view_from_world, int size_px) {
  SEMVIS_CHECK(!points.empty(), "RenderPointCloud: no points");
  SEMVIS_CHECK(grey.empty() || grey.size() == points.size(),
               "RenderPointCloud: " << grey.size() << " grey values for " << points.size()
                                    << " points");
  SEMVIS_CHECK(size_px >= 16, "RenderPointCloud: size " << size_px << " px is too small");
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) {
    SEMVIS_CHECK(p.allFinite(), "RenderPointCloud: a point is not finite");
    centre += p;
  }
  centre /= static_cast<double>(points.size());
  std::vector<Eigen::Vector3d> in_view(points.size());
  PointCloudView view;
  view.centre = centre;
  double z_min = std::numeric_limits<double>::infinity(), z_max = -z_min;
  std::vector<double> radii(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    in_view[i] = view_from_world * (points[i] - centre);
    radii[i] = in_view[i].head<2>().norm();
    z_min = std::min(z_min, in_view[i].z());
    z_max = std::max(z_max, in_view[i].z());
  }
  // The 99.5th percentile of the projected radii frames the view: a few stray points far out
  // would otherwise shrink the object (they are clipped at the border instead).
  const auto rank = static_cast<std::ptrdiff_t>(0.995 * (radii.size() - 1));
  std::nth_element(radii.begin(), radii.begin() + rank, radii.end());
  const double extent = radii[rank];
  view.image = ImageRgb8(size_px, size_px, kViewBackground);
  view.centre_px = Eigen::Vector2d::Constant(0.5 * (size_px - 1));
  view.pixels_per_unit = extent > 0 ? 0.45 * size_px / extent : 1.0;
  // Disc splats of radius 1.25 x the mean spacing of the front half of the cloud over the area it
  // covers (occupied 4 x 4 px cells): on a closed surface front and back splats together then
  // leave well under 1% uncovered, and an open one (all points in front) renders closed too.
  constexpr int kCell = 4;
  const int cells = (size_px + kCell - 1) / kCell;
  std::vector<char> occupied(static_cast<std::size_t>(cells) * cells, 0);
  std::vector<Eigen::Vector2i> pixel(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d uv = view.centre_px + view.pixels_per_unit * in_view[i].head<2>();
    pixel[i] = Eigen::Vector2i(static_cast<int>(std::lround(uv.x())), static_cast<int>(std::lround(uv.y())));
    const int cu = std::clamp(pixel[i].x() / kCell, 0, cells - 1);
    const int cv = std::clamp(pixel[i].y() / kCell, 0, cells - 1);
    occupied[static_cast<std::size_t>(cv) * cells + cu] = 1;
  }
  const double area_px = kCell * kCell * static_cast<double>(std::count(occupied.begin(), occupied.end(), 1));
  const double spacing_px = std::sqrt(area_px / std::max<std::size_t>(1, points.size() / 2));
  view.splat_radius_px = std::clamp(static_cast<int>(std::lround(1.25 * spacing_px)), 1, 12);
  const int r = view.splat_radius_px;
  std::vector<float> depth(static_cast<std::size_t>(size_px) * size_px,
                           std::numeric_limits<float>::infinity());
  const double z_range = z_max > z_min ? z_max - z_min : 1.0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int u0 = pixel[i].x(), v0 = pixel[i].y();
    const double near = 1.0 - (in_view[i].z() - z_min) / z_range;  // 1 nearest, 0 farthest
    const double g = grey.empty() ? 200.0 : grey[i];
    const auto value = static_cast<std::uint8_t>(std::clamp(
        std::lround((0.25 + 0.75 * near) * (40.0 + 0.85 * g)), 1L, 255L));
    for (int v = v0 - r; v <= v0 + r; ++v) {
      for (int u = u0 - r; u <= u0 + r; ++u) {
        if ((u - u0) * (u - u0) + (v - v0) * (v - v0) > r * r || !view.image.Contains(u, v)) continue;
        float& d = depth[static_cast<std::size_t>(v) * size_px + u];
        if (in_view[i].z() >= d) continue;
        d = static_cast<float>(in_view[i].z());
        view.image(u, v) = Rgb8{value, value, value};
      }
    }
  }
  return view;
}

ImageRgb8 RenderMeshView(const TriangleMesh& mesh, const Eigen::Matrix3d& view_from_world,
                         const PointCloudView& framing) {
  SEMVIS_CHECK(!mesh.empty(), "RenderMeshView: empty mesh");
  SEMVIS_CHECK(framing.pixels_per_unit > 0 && !framing.image.empty(),
               "RenderMeshView: the framing view is empty");
  ParallelCamera camera;
  camera.k = framing.pixels_per_unit;
  camera.u0 = framing.centre_px.x();
  camera.v0 = framing.centre_px.y();
  camera.width = framing.image.width();
  camera.height = framing.image.height();
  const SO3 rotation = SO3::FromMatrix(view_from_world);
  const std::vector<RenderBody> bodies = {
      {&mesh, SE3(rotation, -(view_from_world * framing.centre)), 0}};
  RenderBuffers buffers;
  Rasterize(camera, bodies, RasterOptions{}, &buffers);
  Image<Eigen::Vector3f> normals;
  RenderNormals(camera, bodies, buffers, 0, buffers.height(), &normals);
  ImageRgb8 image(camera.width, camera.height, kViewBackground);
  for (int v = 0; v < camera.height; ++v) {
    for (int u = 0; u < camera.width; ++u) {
      if (buffers.IsBackground(u, v)) continue;
      const auto grey = static_cast<std::uint8_t>(
          std::lround(30.0 + 210.0 * std::min(1.0f, std::abs(normals(u, v).z()))));
      image(u, v) = Rgb8{grey, grey, grey};
    }
  }
  return image;
}

std::string ReportMarkdown(const Reconstruction& rec, const ReportExtras& extras,
                           const std::vector<double>& errors_px, bool per_observation,
                           const std::vector<std::filesystem::path>& files) {
  std::ostringstream md;
  const std::string unit = rec.units == "m" ? "m" : "px (pixels at the mean magnification)";
  md << "# Reconstruction report\n\n";
  md << "| quantity | value |\n|---|---|\n";
  md << "| frames | " << rec.frames.size() << " |\n";
  md << "| points | " << rec.points.size() << " |\n";
  md << "| RMS reprojection error (metric cameras) | " << Fixed(rec.rms_px, 3) << " px |\n";
  md << "| RMS after the affine factorization | " << Fixed(rec.affine_rms_px, 3) << " px |\n";
  md << "| world units | " << unit << " |\n";
  if (rec.world_unit_m > 0) md << "| metres per world unit | " << rec.world_unit_m << " |\n";
  md << "| rotation axis (first camera frame) | (" << Fixed(rec.axis.x(), 4) << ", "
     << Fixed(rec.axis.y(), 4) << ", " << Fixed(rec.axis.z(), 4) << ") |\n";
  md << "| RMS of relative rotations off the axis | " << Fixed(rec.axis_rms_rad * kDeg, 3)
     << " deg |\n";
  md << "| tracks / rejected (two keypoints in one frame) | " << rec.tracks << " / "
     << rec.tracks_rejected_conflicting << " |\n";
  md << "| missing fraction of the measurement matrix | " << Fixed(rec.missing_fraction, 3)
     << " |\n";
  if (!errors_px.empty()) {
    std::vector<double> sorted = errors_px;
    std::sort(sorted.begin(), sorted.end());
    md << "| " << (per_observation ? "observation" : "per-point RMS")
       << " error median / 95% / max | " << Fixed(sorted[sorted.size() / 2], 3) << " / "
       << Fixed(sorted[static_cast<std::size_t>(0.95 * (sorted.size() - 1))], 3) << " / "
       << Fixed(sorted.back(), 3) << " px |\n";
  }
  if (!rec.left_out_frames.empty()) {
    md << "| images left out |";
    for (int i : rec.left_out_frames) md << " " << ImageName(extras, i);
    md << " |\n";
  }
  if (!rec.message.empty()) md << "\nNote: " << rec.message << "\n";

  md << "\n## Frames\n\nangle: about the fitted axis from the first frame; scale: pixels per "
        "world unit.\n\n| frame | image | angle (deg) | observations | RMS (px) | scale |\n"
        "|---|---|---|---|---|---|\n";
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    const ReconstructedFrame& frame = rec.frames[f];
    md << "| " << f << " | " << ImageName(extras, frame.image_index) << " | "
       << Fixed(frame.angle_rad * kDeg, 3) << " | " << frame.observations << " | "
       << Fixed(frame.rms_px, 3) << " | " << frame.scale << " |\n";
  }
  md << "\n## Relative rotations between consecutive frames\n\nR = R_{f+1} R_f^T: total angle, "
        "its component about the fitted axis, and the angle between its own axis and the fitted "
        "one.\n\n| from | to | angle (deg) | about the axis (deg) | axis deviation (deg) |\n"
        "|---|---|---|---|---|\n";
  for (std::size_t f = 0; f + 1 < rec.frames.size(); ++f) {
    const Eigen::AngleAxisd relative(rec.frames[f + 1].camera_from_world *
                                     rec.frames[f].camera_from_world.transpose());
    const Eigen::Vector3d rotation_vector = relative.angle() * relative.axis();
    const double along = rotation_vector.dot(rec.axis.normalized());
    const double deviation =
        relative.angle() > 1e-12
            ? std::acos(std::clamp(std::abs(along) / relative.angle(), 0.0, 1.0)) * kDeg
            : 0.0;
    md << "| " << f << " | " << f + 1 << " | " << Fixed(relative.angle() * kDeg, 3) << " | "
       << Fixed(along * kDeg, 3) << " | " << Fixed(deviation, 2) << " |\n";
  }
  if (!rec.rounds.empty()) {
    md << "\n## Outlier rounds (sec. 5.3)\n\n| threshold (px) | observations removed | points "
          "removed | affine RMS (px) |\n|---|---|---|---|\n";
    for (const OutlierRound& r : rec.rounds) {
      md << "| " << Fixed(r.threshold_px, 1) << " | " << r.observations_removed << " | "
         << r.points_removed << " | " << Fixed(r.rms_px, 3) << " |\n";
    }
  }
  if (!rec.pairs.empty()) {
    md << "\n## Image pairs\n\n| a | b | putative | after RANSAC | after distance filter | "
          "used |\n|---|---|---|---|---|---|\n";
    for (const PairMatches& p : rec.pairs) {
      md << "| " << ImageName(extras, p.frame_a) << " | " << ImageName(extras, p.frame_b) << " | "
         << p.putative << " | " << p.after_ransac << " | " << p.after_distance << " | "
         << (p.ok ? "yes" : "no") << " |\n";
    }
  }
  if (extras.mesh != nullptr) {
    const SurfaceMeshResult& m = *extras.mesh;
    md << "\n## Surface mesh (Poisson)\n\n";
    if (m.ok) {
      md << "| vertices | triangles | closed | area | volume | outliers removed |\n"
            "|---|---|---|---|---|---|\n| "
         << m.vertices << " | " << m.triangles << " | " << (m.watertight ? "yes" : "no") << " | "
         << m.area << " " << rec.units << "^2 | " << m.volume << " " << rec.units << "^3 | "
         << m.outliers_removed << " |\n";
    } else {
      md << "failed: " << m.message << "\n";
    }
  }
  if (extras.depth_order != nullptr && extras.depth_order->tested > 0) {
    const DepthOrder& d = *extras.depth_order;
    md << "\nDepth order: " << d.in_front << " of " << d.tested << " tested points ("
       << Fixed(100 * d.Fraction(), 1) << "%) lie on the mesh surface nearest their camera"
       << (d.Fraction() < 0.5 ? ": the reconstruction looks depth-reversed (the affine Necker "
                                "ambiguity; its mirror image fits the images equally well)"
                              : "") << ".\n";
  }
  md << "\n## Files\n\n";
  for (const std::filesystem::path& file : files) {
    const std::string name = file.filename().string();
    if (file.extension() == ".png") {
      md << "![" << name << "](" << name << ")\n\n";
    } else {
      md << "- " << name << "\n";
    }
  }
  return md.str();
}

ReportResult WriteReport(const std::filesystem::path& dir, const Reconstruction& rec,
                         const ReportOptions& options, const ReportExtras& extras) {
  SEMVIS_CHECK(options.Check(), "WriteReport: invalid ReportOptions");
  SEMVIS_CHECK(!rec.frames.empty() && !rec.points.empty(),
               "WriteReport: the reconstruction has " << rec.frames.size() << " frames and "
                                                      << rec.points.size() << " points");
  CreateDirectories(dir);
  ReportResult result;
  const auto write = [&](const std::string& name, const ImageRgb8& image) {
    WriteImage(dir / name, image);
    result.files.push_back(dir / name);
  };
  // A plot's data file, then the plot: by extras.draw_figure where it draws it, else the raster.
  const auto plot = [&](const std::string& kind, const std::string& stem, const nlohmann::json& data,
                        const std::function<ImageRgb8()>& raster) {
    WriteFileAtomic(dir / (stem + ".json"), data.dump() + "\n");
    result.files.push_back(dir / (stem + ".json"));
    const std::filesystem::path png = dir / (stem + ".png");
    if (extras.draw_figure && extras.draw_figure(kind, dir / (stem + ".json"), png)) {
      result.files.push_back(png);
    } else {
      write(stem + ".png", raster());
    }
  };
  const auto histogram = [&](const std::string& title) {
    double sum_sq = 0;
    for (double e : result.errors_px) sum_sq += e * e;
    const nlohmann::json data = {
        {"errors_px", result.errors_px}, {"per_observation", result.per_observation},
        {"bins", options.histogram_bins},
        {"rms_px", result.errors_px.empty() ? 0.0 : std::sqrt(sum_sq / result.errors_px.size())},
        {"title", title}};
    plot("reprojection", "reprojection_errors", data,
         [&] { return DrawErrorHistogram(result.errors_px, title, options); });
  };

  std::vector<int> per_frame, per_pair;
  for (const ReconstructedFrame& frame : rec.frames) per_frame.push_back(frame.observations);
  if (extras.observations != nullptr) {
    const MeasurementMatrix& obs = *extras.observations;
    result.errors_px = ReprojectionErrors(rec, obs);
    result.per_observation = true;
    histogram("reprojection error of every observation");
    write("visibility.png", DrawVisibility(obs.w, options));
    for (long f = 0; f + 1 < static_cast<long>(rec.frames.size()); ++f) {
      per_pair.push_back(static_cast<int>(
          ((obs.w.row(2 * f).array() != 0) && (obs.w.row(2 * f + 2).array() != 0)).count()));
    }
  } else {
    for (const ReconstructedPoint& p : rec.points) result.errors_px.push_back(p.reprojection_error_px);
    histogram("per-point RMS reprojection error");
    for (std::size_t f = 0; f + 1 < rec.frames.size(); ++f) {
      int shared = 0;
      for (const PairMatches& p : rec.pairs) {
        if (p.frame_a == rec.frames[f].image_index && p.frame_b == rec.frames[f + 1].image_index)
          shared = p.after_distance;
      }
      per_pair.push_back(shared);
    }
  }
  plot("matches", "matches",
       {{"per_frame", per_frame}, {"per_pair", per_pair},
        {"title", std::to_string(rec.frames.size()) + " frames, " + std::to_string(rec.points.size()) + " points"}},
       [&] { return DrawMatchCounts(per_frame, per_pair, options); });

  std::vector<Eigen::Vector3d> positions;
  std::vector<std::uint8_t> grey;
  for (const ReconstructedPoint& p : rec.points) {
    positions.push_back(p.position);
    grey.push_back(p.colour.r);
  }
  for (double angle : options.view_angles_deg) {
    const Eigen::Matrix3d view_from_world = ViewAbout(rec.axis, angle);
    const PointCloudView view =
        RenderPointCloud(positions, grey, view_from_world, options.render_size);
    const std::string suffix = std::to_string(static_cast<long>(std::lround(angle))) + ".png";
    write("view_" + suffix, view.image);
    if (extras.mesh != nullptr && extras.mesh->ok) {
      write("mesh_view_" + suffix, RenderMeshView(extras.mesh->mesh, view_from_world, view));
    }
  }
  result.files.push_back(dir / "report.md");
  WriteFileAtomic(dir / "report.md", ReportMarkdown(rec, extras, result.errors_px,
                                                    result.per_observation, result.files));
  return result;
}

}  // namespace semvis
