#include "semvis/mesh/model_from_mask.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <opencv2/imgproc.hpp>

#include "semvis/core/check.h"
#include "semvis/core/image_io.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

// The outline of a filled component along pixel edges ("crack" boundary), as integer
// corner coordinates of the grid where pixel (u, v) spans [u, u+1] x [v, v+1]. Each object
// pixel side that faces background is a directed edge (the object on the same side for all
// of them); edges are linked into the loop that starts at the top-left corner. Where two
// object pixels touch only at a corner, the turn that goes on around the other pixel is
// taken, so the loop follows the 8-connected component that findContours found.
std::vector<cv::Point> CrackBoundary(const cv::Mat& component) {
  struct Edge {
    cv::Point from, to;
  };
  std::vector<Edge> edges;
  auto object = [&](int u, int v) {
    return u >= 0 && v >= 0 && u < component.cols && v < component.rows &&
           component.at<std::uint8_t>(v, u) != 0;
  };
  for (int v = 0; v < component.rows; ++v) {
    for (int u = 0; u < component.cols; ++u) {
      if (!object(u, v)) continue;
      if (!object(u, v - 1)) edges.push_back({{u, v}, {u + 1, v}});
      if (!object(u + 1, v)) edges.push_back({{u + 1, v}, {u + 1, v + 1}});
      if (!object(u, v + 1)) edges.push_back({{u + 1, v + 1}, {u, v + 1}});
      if (!object(u - 1, v)) edges.push_back({{u, v + 1}, {u, v}});
    }
  }
  // Outgoing edges per corner (at most two, at a diagonal touch).
  const int stride = component.cols + 1;
  auto key = [&](const cv::Point& p) { return static_cast<std::size_t>(p.y) * stride + p.x; };
  std::vector<int> first((component.rows + 1) * static_cast<std::size_t>(stride), -1);
  std::vector<int> second(first.size(), -1);
  for (int i = 0; i < static_cast<int>(edges.size()); ++i) {
    const std::size_t k = key(edges[i].from);
    (first[k] < 0 ? first[k] : second[k]) = i;
  }
  // edges[0] is the top side of the first object pixel in raster order: on the outline.
  std::vector<cv::Point> loop;
  std::vector<char> used(edges.size(), 0);
  int e = 0;
  while (!used[e]) {
    used[e] = 1;
    loop.push_back(edges[e].from);
    const std::size_t k = key(edges[e].to);
    int next = first[k];
    if (second[k] >= 0) {
      const cv::Point in = edges[e].to - edges[e].from;
      const cv::Point out = edges[first[k]].to - edges[first[k]].from;
      if (in.x * out.y - in.y * out.x > 0) next = second[k];
    }
    SEMVIS_CHECK_RUNTIME(next >= 0, "ModelFromMask: open pixel outline (internal error)");
    e = next;
  }
  // Keep the corners only.
  std::vector<cv::Point> corners;
  const std::size_t n = loop.size();
  for (std::size_t i = 0; i < n; ++i) {
    const cv::Point d0 = loop[i] - loop[(i + n - 1) % n], d1 = loop[(i + 1) % n] - loop[i];
    if (d0 != d1) corners.push_back(loop[i]);
  }
  return corners;
}

}  // namespace

bool ModelFromMaskOptions::Check() const {
  return std::isfinite(pixel_size_m) && pixel_size_m > 0 && std::isfinite(thickness_m) &&
         thickness_m > 0 && std::isfinite(tolerance_px) && tolerance_px >= 0;
}

namespace internal {

ModelFromMaskResult ModelFromMaskImpl(const ImageU8& mask, const ModelFromMaskOptions& options,
                                      const std::string& source) {
  SEMVIS_CHECK(options.Check(), source << ": need pixel_size > 0 and thickness > 0 (metres), "
                                "tolerance >= 0 px; got pixel size "
                                    << options.pixel_size_m << ", thickness " << options.thickness_m
                                    << ", tolerance " << options.tolerance_px);
  SEMVIS_CHECK(!mask.empty(), source << ": the mask image is empty");
  cv::Mat binary(mask.height(), mask.width(), CV_8UC1);
  for (int v = 0; v < mask.height(); ++v) {
    for (int u = 0; u < mask.width(); ++u) binary.at<std::uint8_t>(v, u) = mask(u, v) ? 255 : 0;
  }
  // A one-pixel frame of background, so that objects touching the image border still give
  // closed outer contours.
  cv::Mat padded;
  cv::copyMakeBorder(binary, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(padded, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  SEMVIS_CHECK(!contours.empty(), source << ": the mask has no object (nonzero) pixels");
  std::size_t best = 0;
  double best_area = -1;
  for (std::size_t i = 0; i < contours.size(); ++i) {
    const double area = std::abs(cv::contourArea(contours[i]));
    if (area > best_area) {
      best_area = area;
      best = i;
    }
  }
  ModelFromMaskResult result;
  result.components = static_cast<int>(contours.size());
  result.contour_points = static_cast<int>(contours[best].size());  // pixel-centre contour
  SEMVIS_CHECK(best_area > 0, source << ": the largest object is a line or a point (no area); "
                              "it cannot be extruded");
  // The contour runs through boundary pixel centres, half a pixel inside the outline and
  // cutting concave corners; the polygon is taken along the pixel edges of that component.
  cv::Mat component = cv::Mat::zeros(padded.size(), CV_8UC1);
  cv::drawContours(component, contours, static_cast<int>(best), cv::Scalar(255), cv::FILLED);
  std::vector<cv::Point2f> outline;
  for (const cv::Point& p : CrackBoundary(component)) outline.emplace_back(p.x, p.y);
  std::vector<cv::Point2f> simplified;
  cv::approxPolyDP(outline, simplified, options.tolerance_px, /*closed=*/true);
  SEMVIS_CHECK(simplified.size() >= 3, source << ": the simplified outline has fewer than 3 "
                                       "points; lower the tolerance ("
                                           << options.tolerance_px << " px)");
  std::vector<Eigen::Vector2d> polygon;
  // Corner (c, r) of the padded grid is pixel coordinate (c - 1.5, r - 1.5): one pixel of
  // padding, and pixel centres sit half a pixel inside their corners.
  for (const cv::Point2f& p : simplified) polygon.emplace_back(p.x - 1.5, p.y - 1.5);
  if (SignedArea2(polygon) < 0) std::reverse(polygon.begin(), polygon.end());
  result.polygon_px = polygon;
  result.area_px = 0.5 * std::abs(SignedArea2(polygon));
  if (options.centre_on_centroid) {
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    double a2 = 0;
    for (std::size_t i = 0; i < polygon.size(); ++i) {
      const Eigen::Vector2d& p = polygon[i];
      const Eigen::Vector2d& q = polygon[(i + 1) % polygon.size()];
      const double cross = p.x() * q.y() - p.y() * q.x();
      a2 += cross;
      c += (p + q) * cross;
    }
    result.origin_px = c / (3.0 * a2);
  }
  for (const Eigen::Vector2d& p : polygon) {
    result.polygon_m.push_back((p - result.origin_px) * options.pixel_size_m);
  }
  result.mesh = MakePrism(result.polygon_m, options.thickness_m);
  return result;
}

}  // namespace internal

ModelFromMaskResult ModelFromMaskFile(const std::filesystem::path& path,
                                      const ModelFromMaskOptions& options) {
  const GrayImage image = ReadGrayImage(path);
  ImageU8 mask(image.pixels.width(), image.pixels.height());
  for (int v = 0; v < mask.height(); ++v) {
    for (int u = 0; u < mask.width(); ++u) mask(u, v) = image.pixels(u, v) ? 1 : 0;
  }
  return internal::ModelFromMaskImpl(mask, options, path.string());
}

ModelFromMaskResult ModelFromMask(const ImageU8& mask, const ModelFromMaskOptions& options) {
  return internal::ModelFromMaskImpl(mask, options, "ModelFromMask");
}

}  // namespace semvis
