#include "semvis/track/overlay.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace semvis {
namespace {

cv::Mat ToDisplay(const ImageView<std::uint16_t>& image) {
  std::vector<std::uint16_t> values;
  values.reserve(static_cast<std::size_t>(image.width()) * image.height());
  for (int v = 0; v < image.height(); ++v)
    values.insert(values.end(), image.row(v), image.row(v) + image.width());
  auto quantile = [&](double q) {
    auto it = values.begin() + static_cast<std::ptrdiff_t>(q * (values.size() - 1));
    std::nth_element(values.begin(), it, values.end());
    return static_cast<double>(*it);
  };
  const double lo = quantile(0.005), hi = std::max(lo + 1.0, quantile(0.995));
  cv::Mat out(image.height(), image.width(), CV_8UC3);
  for (int v = 0; v < image.height(); ++v) {
    auto* dst = out.ptr<cv::Vec3b>(v);
    for (int u = 0; u < image.width(); ++u) {
      const auto g = static_cast<std::uint8_t>(std::clamp((image(u, v) - lo) / (hi - lo) * 255.0, 0.0, 255.0));
      dst[u] = cv::Vec3b(g, g, g);
    }
  }
  return out;
}

}  // namespace

ImageRgb8 DrawTrackerOverlay(const ImageView<std::uint16_t>& image, const Tracker& tracker) {
  cv::Mat canvas = ToDisplay(image);
  const Camera& camera = tracker.camera();
  const auto& models = tracker.models();
  const auto& poses = tracker.poses();
  // Visible parts of each trackable edge, tested every pixel along it.
  for (std::size_t b = 0; b < models.size(); ++b) {
    for (const MeshEdge& e : models[b].edges) {
      const Eigen::Vector3d a = poses[b] * models[b].mesh.vertices[e.v0];
      const Eigen::Vector3d c = poses[b] * models[b].mesh.vertices[e.v1];
      const Eigen::Vector2d pa = Project(camera, a), pc = Project(camera, c);
      if (!pa.allFinite() || !pc.allFinite()) continue;
      const int steps = std::clamp(static_cast<int>((pc - pa).norm()), 1, 4096);
      for (int i = 0; i < steps; ++i) {
        const double s0 = static_cast<double>(i) / steps, s1 = static_cast<double>(i + 1) / steps;
        const Eigen::Vector3d mid = a + 0.5 * (s0 + s1) * (c - a);
        if (!IsPointVisible(camera, models, poses, mid)) continue;
        const Eigen::Vector2d q0 = pa + s0 * (pc - pa), q1 = pa + s1 * (pc - pa);
        cv::line(canvas, cv::Point2d(q0.x(), q0.y()), cv::Point2d(q1.x(), q1.y()),
                 cv::Scalar(255, 255, 0), 1, cv::LINE_AA);
      }
    }
  }
  const auto& samples = tracker.last_samples();
  const auto& weights = tracker.last_weights();
  std::vector<double> max_weight(models.size(), 0.0);
  for (std::size_t i = 0; i < samples.size() && i < weights.size(); ++i)
    max_weight[samples[i].body] = std::max(max_weight[samples[i].body], weights[i]);
  for (std::size_t i = 0; i < samples.size() && i < weights.size(); ++i) {
    const double m = max_weight[samples[i].body];
    const double t = m > 0 ? weights[i] / m : 0.0;
    // BGR: red (0) -> yellow (0.5) -> green (1).
    const cv::Scalar colour(0, 255 * std::min(1.0, 2 * t), 255 * std::min(1.0, 2 * (1 - t)));
    cv::circle(canvas, cv::Point2d(samples[i].pixel.x(), samples[i].pixel.y()), 2, colour, -1, cv::LINE_AA);
  }
  ImageRgb8 out(canvas.cols, canvas.rows);
  for (int v = 0; v < canvas.rows; ++v) {
    const auto* src = canvas.ptr<cv::Vec3b>(v);
    for (int u = 0; u < canvas.cols; ++u) out(u, v) = Rgb8{src[u][2], src[u][1], src[u][0]};
  }
  return out;
}

}  // namespace semvis
