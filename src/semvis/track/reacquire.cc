#include "semvis/track/reacquire.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <Eigen/LU>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kRadPerDeg = kPi / 180.0;
// Distance given to every pixel of an orientation bin without edges: beyond any truncation.
constexpr float kNoEdgeDistancePx = 1e6f;
// Sobel 3x3 answers a unit step with a gradient of 4 (OpenCV's kernel [1 2 1] x [-1 0 1]).
constexpr double kSobelStepGain = 4.0;
constexpr int kMaxRefineIterations = 200;

// Per orientation bin, the distance (px) from each pixel to the nearest image edge of that bin
// or a neighbouring one; -1 on unscanned pixels.
struct EdgeMaps {
  int width = 0, height = 0, bins = 0;
  std::vector<float> distance;  // bins x height x width
  int edges = 0;
  int scanned = 0;
  float At(int bin, int u, int v) const {
    return distance[(static_cast<std::size_t>(bin) * height + v) * width + u];
  }
};

int OrientationBin(double angle_rad, int bins) {
  double a = std::fmod(angle_rad, kPi);
  if (a < 0) a += kPi;
  return std::min(static_cast<int>(a / kPi * bins), bins - 1);
}

cv::Mat ScannedMask(const ImageView<std::uint8_t>& mask, int width, int height) {
  cv::Mat scanned(height, width, CV_8U, cv::Scalar(255));
  if (mask.empty()) return scanned;
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) scanned.at<std::uint8_t>(v, u) = mask(u, v) ? 255 : 0;
  }
  return scanned;
}

// Grey levels stretched from the 1 and 99 % points of the scanned pixels to [0, 255] and
// smoothed, as 8 bits for Canny; unscanned pixels hold the median so they add no edges.
cv::Mat StretchedGrey(const ImageView<std::uint16_t>& image, const cv::Mat& scanned, double sigma_px) {
  std::vector<std::uint16_t> values;
  for (int v = 0; v < image.height(); ++v) {
    for (int u = 0; u < image.width(); ++u) {
      if (scanned.at<std::uint8_t>(v, u)) values.push_back(image(u, v));
    }
  }
  auto percentile = [&values](double p) {
    auto it = values.begin() + static_cast<std::ptrdiff_t>(p * (values.size() - 1));
    std::nth_element(values.begin(), it, values.end());
    return static_cast<double>(*it);
  };
  const double lo = percentile(0.01);
  const double hi = std::max(percentile(0.99), lo + 1.0);
  const double median = percentile(0.5);
  cv::Mat grey(image.height(), image.width(), CV_32F);
  for (int v = 0; v < image.height(); ++v) {
    for (int u = 0; u < image.width(); ++u) {
      const double x = scanned.at<std::uint8_t>(v, u) ? image(u, v) : median;
      grey.at<float>(v, u) = static_cast<float>(std::clamp((x - lo) / (hi - lo), 0.0, 1.0) * 255.0);
    }
  }
  if (sigma_px > 0) cv::GaussianBlur(grey, grey, cv::Size(0, 0), sigma_px);
  cv::Mat grey8;
  grey.convertTo(grey8, CV_8U);
  return grey8;
}

double MedianGradient(const cv::Mat& dx, const cv::Mat& dy, const cv::Mat& inner) {
  std::vector<float> magnitude;
  for (int v = 0; v < dx.rows; ++v) {
    for (int u = 0; u < dx.cols; ++u) {
      if (!inner.at<std::uint8_t>(v, u)) continue;
      magnitude.push_back(std::hypot(static_cast<float>(dx.at<std::int16_t>(v, u)),
                                     static_cast<float>(dy.at<std::int16_t>(v, u))));
    }
  }
  if (magnitude.empty()) return 0.0;
  auto mid = magnitude.begin() + static_cast<std::ptrdiff_t>(magnitude.size() / 2);
  std::nth_element(magnitude.begin(), mid, magnitude.end());
  return *mid;
}

// Canny edges of the scanned area away from its border (a scan border is no body edge).
cv::Mat DetectEdges(const cv::Mat& grey8, const cv::Mat& scanned, const ReacquireEdgeOptions& options,
                    cv::Mat* dx, cv::Mat* dy) {
  cv::Sobel(grey8, *dx, CV_16S, 1, 0, 3);
  cv::Sobel(grey8, *dy, CV_16S, 0, 1, 3);
  cv::Mat inner;
  cv::erode(scanned, inner, cv::Mat(), cv::Point(-1, -1), 2, cv::BORDER_CONSTANT, cv::Scalar(255));
  const double median = MedianGradient(*dx, *dy, inner);
  const double floor = options.min_contrast * 255.0 * kSobelStepGain;
  const double high = std::max(options.high_threshold * median, floor);
  const double low = std::max(options.low_threshold * median, floor * options.low_threshold / options.high_threshold);
  cv::Mat edges;
  cv::Canny(*dx, *dy, edges, low, high, true);
  edges &= inner;
  return edges;
}

EdgeMaps BuildEdgeMaps(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask,
                       const ReacquireEdgeOptions& options) {
  EdgeMaps maps;
  maps.width = image.width();
  maps.height = image.height();
  maps.bins = options.orientation_bins;
  const std::size_t plane = static_cast<std::size_t>(maps.width) * maps.height;
  maps.distance.assign(plane * maps.bins, -1.0f);
  const cv::Mat scanned = ScannedMask(mask, maps.width, maps.height);
  maps.scanned = cv::countNonZero(scanned);
  if (maps.scanned == 0) return maps;
  cv::Mat dx, dy;
  const cv::Mat edges = DetectEdges(StretchedGrey(image, scanned, options.smoothing_sigma_px), scanned, options, &dx, &dy);
  std::vector<cv::Mat> binned(maps.bins, cv::Mat(maps.height, maps.width, CV_8U, cv::Scalar(255)));
  for (cv::Mat& b : binned) b = b.clone();
  std::vector<int> counts(maps.bins, 0);
  for (int v = 0; v < maps.height; ++v) {
    for (int u = 0; u < maps.width; ++u) {
      if (!edges.at<std::uint8_t>(v, u)) continue;
      const int b = OrientationBin(std::atan2(dy.at<std::int16_t>(v, u), dx.at<std::int16_t>(v, u)), maps.bins);
      binned[b].at<std::uint8_t>(v, u) = 0;
      ++counts[b];
      ++maps.edges;
    }
  }
  std::vector<cv::Mat> dt(maps.bins);
  for (int b = 0; b < maps.bins; ++b) {
    if (counts[b] == 0) dt[b] = cv::Mat(maps.height, maps.width, CV_32F, cv::Scalar(kNoEdgeDistancePx));
    else cv::distanceTransform(binned[b], dt[b], cv::DIST_L2, cv::DIST_MASK_PRECISE);
  }
  for (int b = 0; b < maps.bins; ++b) {
    const cv::Mat& before = dt[(b + maps.bins - 1) % maps.bins];
    const cv::Mat& after = dt[(b + 1) % maps.bins];
    float* out = maps.distance.data() + plane * b;
    for (int v = 0; v < maps.height; ++v) {
      for (int u = 0; u < maps.width; ++u, ++out) {
        if (!scanned.at<std::uint8_t>(v, u)) continue;
        *out = std::min({before.at<float>(v, u), dt[b].at<float>(v, u), after.at<float>(v, u)});
      }
    }
  }
  return maps;
}

struct TemplatePoint {
  Eigen::Vector3d p_in_camera;  // at the reference
  Eigen::Vector2d pixel;        // at the reference, in the image searched
  double normal_rad = 0.0;      // image normal's angle at the reference
};

struct Template {
  std::vector<TemplatePoint> points;
  Eigen::Vector3d centre_in_camera = Eigen::Vector3d::Zero();  // C
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  Eigen::Matrix2d m_per_px = Eigen::Matrix2d::Identity();  // camera x-y motion of C per image px
  double radius_px = 1.0;  // farthest sample from C's image (in view, if any is)
  int in_view = 0;
};

// The camera with `pad` pixels more on every side, so edges outside the image are sampled too.
Camera PaddedCamera(const Camera& camera, int pad) {
  return std::visit(
      [pad](auto c) -> Camera {
        c.u0 += pad;
        c.v0 += pad;
        c.width += 2 * pad;
        c.height += 2 * pad;
        return c;
      },
      camera);
}

bool InView(const EdgeMaps& maps, const Eigen::Vector2d& pixel) {
  const long u = std::lround(pixel.x()), v = std::lround(pixel.y());
  return u >= 0 && v >= 0 && u < maps.width && v < maps.height && maps.At(0, static_cast<int>(u), static_cast<int>(v)) >= 0;
}

Template BuildTemplate(const Camera& camera, std::span<const EdgeModel> models, std::span<const SE3> poses,
                       const EdgeMaps& maps, const ReacquireOptions& options) {
  const int pad = std::max(Width(camera), Height(camera));
  SamplingOptions sampling;
  sampling.spacing_px = options.template_spacing_px;
  sampling.min_spacing_px = std::min(sampling.min_spacing_px, options.template_spacing_px);
  sampling.border_px = 0.0;
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  SampleVisibleEdges(PaddedCamera(camera, pad), models, poses, sampling, &spacing, &samples);
  Template t;
  Eigen::Vector3d sum_in_view = Eigen::Vector3d::Zero(), sum_all = Eigen::Vector3d::Zero();
  for (const EdgeSample& s : samples) {
    TemplatePoint p;
    p.p_in_camera = poses[s.body] * s.p_in_model;
    p.pixel = s.pixel - Eigen::Vector2d(pad, pad);
    p.normal_rad = std::atan2(s.normal.y(), s.normal.x());
    sum_all += p.p_in_camera;
    if (InView(maps, p.pixel)) sum_in_view += p.p_in_camera, ++t.in_view;
    t.points.push_back(p);
  }
  if (t.points.empty()) return t;
  t.centre_in_camera = t.in_view > 0 ? Eigen::Vector3d(sum_in_view / t.in_view) : Eigen::Vector3d(sum_all / t.points.size());
  Eigen::Matrix<double, 2, 3> J_pixel_point = Eigen::Matrix<double, 2, 3>::Zero();
  t.centre_px = Project(camera, t.centre_in_camera, &J_pixel_point);
  t.m_per_px = J_pixel_point.leftCols<2>().inverse();
  for (const TemplatePoint& p : t.points) {
    if (t.in_view == 0 || InView(maps, p.pixel)) t.radius_px = std::max(t.radius_px, (p.pixel - t.centre_px).norm());
  }
  return t;
}

// A hypothesis: rotation theta about C, then C's image moved by t (file comment).
struct Hypothesis {
  double theta = 0.0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
};

SE3 GroupMotion(const Template& tmpl, const Hypothesis& h) {
  const SO3 rz = SO3::Exp(Eigen::Vector3d(0.0, 0.0, h.theta));
  const Eigen::Vector2d t_m = tmpl.m_per_px * h.t;
  const Eigen::Vector3d& c = tmpl.centre_in_camera;
  return SE3(rz, c + Eigen::Vector3d(t_m.x(), t_m.y(), 0.0) - rz.matrix() * c);
}

// Template displacement between two hypotheses: translation plus the farthest sample's arc.
double DistancePx(const Template& tmpl, const Hypothesis& a, const Hypothesis& b) {
  return (a.t - b.t).norm() + tmpl.radius_px * std::abs(a.theta - b.theta);
}

struct Score {
  double score = 0.0;
  double supported = 0.0;
};

// The file comment's score from the in-view count, the summed truncated distances and the
// supported count.
double ChamferScore(int in_view, double cost_px, double tau_px, int expected, double min_visible_fraction) {
  const double d = std::max(static_cast<double>(in_view), min_visible_fraction * expected);
  if (d <= 0.0) return 0.0;
  return 1.0 - (cost_px / tau_px + (d - in_view)) / d;
}

// Bilinear distance at a real pixel; negative when any neighbour is unscanned or outside.
float DistanceAt(const EdgeMaps& maps, int bin, const Eigen::Vector2d& px) {
  if (!(px.x() >= 0 && px.y() >= 0 && px.x() <= maps.width - 1 && px.y() <= maps.height - 1)) return -1.0f;
  const int u0 = std::min(static_cast<int>(px.x()), maps.width - 2);
  const int v0 = std::min(static_cast<int>(px.y()), maps.height - 2);
  const float d00 = maps.At(bin, u0, v0), d10 = maps.At(bin, u0 + 1, v0);
  const float d01 = maps.At(bin, u0, v0 + 1), d11 = maps.At(bin, u0 + 1, v0 + 1);
  if (d00 < 0 || d10 < 0 || d01 < 0 || d11 < 0) return -1.0f;
  const float a = static_cast<float>(px.x() - u0), b = static_cast<float>(px.y() - v0);
  return (1 - b) * ((1 - a) * d00 + a * d10) + b * ((1 - a) * d01 + a * d11);
}

// Exact score: every template point moved in 3D and projected through the camera.
Score Evaluate(const Camera& camera, const Template& tmpl, const EdgeMaps& maps, const Hypothesis& h,
               int expected, const ReacquireOptions& options) {
  const SE3 motion = GroupMotion(tmpl, h);
  const double tau = options.truncation_px;
  int in_view = 0, supported = 0;
  double cost = 0.0;
  for (const TemplatePoint& p : tmpl.points) {
    const Eigen::Vector2d px = Project(camera, motion * p.p_in_camera);
    const float d = DistanceAt(maps, OrientationBin(p.normal_rad + h.theta, maps.bins), px);
    if (d < 0) continue;
    ++in_view;
    cost += std::min<double>(d, tau);
    if (d <= options.support_px) ++supported;
  }
  Score s;
  s.score = ChamferScore(in_view, cost, tau, expected, options.min_visible_fraction);
  const double denominator = std::max(static_cast<double>(in_view), options.min_visible_fraction * expected);
  s.supported = denominator > 0 ? supported / denominator : 0.0;
  return s;
}

struct Candidate {
  Hypothesis h;
  Score s;
};

struct GridPoint {
  int v = 0, u = 0, bin = 0;
};

// Every `stride`-th template point rotated by theta about C's image, rounded to whole pixels,
// sorted by row so that the points in view at a row shift form one range.
void RotatedGridPoints(const Template& tmpl, double theta, int stride, int bins, std::vector<GridPoint>* points) {
  Eigen::Matrix2d r;
  r << std::cos(theta), -std::sin(theta), std::sin(theta), std::cos(theta);
  points->clear();
  for (std::size_t i = 0; i < tmpl.points.size(); i += stride) {
    const Eigen::Vector2d q = tmpl.centre_px + r * (tmpl.points[i].pixel - tmpl.centre_px);
    points->push_back({static_cast<int>(std::lround(q.y())), static_cast<int>(std::lround(q.x())),
                       OrientationBin(tmpl.points[i].normal_rad + theta, bins)});
  }
  std::sort(points->begin(), points->end(), [](const GridPoint& a, const GridPoint& b) { return a.v < b.v; });
}

// Scores of the grid's translations for one rotation, appended to `nodes`.
void ScoreTranslations(const std::vector<GridPoint>& points, double theta, const EdgeMaps& maps, const Eigen::Vector2d& centre_px,
                       int expected, const ReacquireOptions& options, std::vector<Candidate>* nodes) {
  const double tau = options.grid_truncation_px;
  const int step = std::max(1, static_cast<int>(std::lround(options.grid_step_px)));
  const int tx0 = static_cast<int>(std::ceil(-centre_px.x())), tx1 = static_cast<int>(std::floor(maps.width - 1 - centre_px.x()));
  const int ty0 = static_cast<int>(std::ceil(-centre_px.y())), ty1 = static_cast<int>(std::floor(maps.height - 1 - centre_px.y()));
  auto row_below = [&points](int v) {
    return std::lower_bound(points.begin(), points.end(), v, [](const GridPoint& p, int x) { return p.v < x; });
  };
  for (int ty = ty0; ty <= ty1; ty += step) {
    const auto begin = row_below(-ty), end = row_below(maps.height - ty);
    for (int tx = tx0; tx <= tx1; tx += step) {
      int in_view = 0;
      double cost = 0.0;
      for (auto p = begin; p != end; ++p) {
        const unsigned u = static_cast<unsigned>(p->u + tx);
        if (u >= static_cast<unsigned>(maps.width)) continue;
        const float d = maps.At(p->bin, static_cast<int>(u), p->v + ty);
        if (d < 0) continue;
        ++in_view;
        cost += std::min<double>(d, tau);
      }
      Candidate c;
      c.h.theta = theta;
      c.h.t = Eigen::Vector2d(tx, ty);
      c.s.score = ChamferScore(in_view, cost, tau, expected, options.min_visible_fraction);
      nodes->push_back(c);
    }
  }
}

// The grid of the file comment on every `stride`-th template point, in 2D: rotations about C's
// image, shifts by whole pixels.
std::vector<Candidate> GridSearch(const Template& tmpl, const EdgeMaps& maps, const ReacquireOptions& options,
                                  long* hypotheses) {
  const int stride = std::max(1, tmpl.in_view / std::max(1, options.grid_samples));
  const int expected = std::max(tmpl.in_view, options.min_template_samples) / stride;
  const double dtheta = options.grid_step_px / tmpl.radius_px;
  const int n_theta = static_cast<int>(options.rotation_range_deg * kRadPerDeg / dtheta);
  std::vector<Candidate> nodes;
  std::vector<GridPoint> points;
  for (int k = -n_theta; k <= n_theta; ++k) {
    RotatedGridPoints(tmpl, k * dtheta, stride, maps.bins, &points);
    ScoreTranslations(points, k * dtheta, maps, tmpl.centre_px, expected, options, &nodes);
  }
  *hypotheses += static_cast<long>(nodes.size());
  return nodes;
}

bool ByScore(const Candidate& a, const Candidate& b) { return a.s.score > b.s.score; }

// The best `count` candidates that are pairwise distinct.
std::vector<Candidate> BestDistinct(std::vector<Candidate> all, int count, const Template& tmpl, double distinct_px) {
  // Each peak spreads over a few grid nodes in every direction; this many cover `count` peaks.
  const std::size_t keep = std::min(all.size(), static_cast<std::size_t>(count) * 256);
  std::partial_sort(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(keep), all.end(), ByScore);
  std::vector<Candidate> out;
  for (std::size_t i = 0; i < keep && static_cast<int>(out.size()) < count; ++i) {
    const bool distinct = std::all_of(out.begin(), out.end(), [&](const Candidate& o) {
      return DistancePx(tmpl, o.h, all[i].h) > distinct_px;
    });
    if (distinct) out.push_back(all[i]);
  }
  return out;
}

// Pattern search on (theta * radius, t), halving the step from half the grid step.
Candidate Refine(const Camera& camera, const Template& tmpl, const EdgeMaps& maps, Candidate c, int expected,
                 const ReacquireOptions& options, long* hypotheses) {
  c.s = Evaluate(camera, tmpl, maps, c.h, expected, options);
  ++*hypotheses;
  double step = 0.5 * options.grid_step_px;
  for (int it = 0; it < kMaxRefineIterations && step >= options.final_step_px; ++it) {
    Candidate best = c;
    for (int axis = 0; axis < 3; ++axis) {
      for (double sign : {-1.0, 1.0}) {
        Candidate trial = c;
        if (axis == 0) trial.h.theta += sign * step / tmpl.radius_px;
        else trial.h.t[axis - 1] += sign * step;
        trial.s = Evaluate(camera, tmpl, maps, trial.h, expected, options);
        ++*hypotheses;
        if (trial.s.score > best.s.score) best = trial;
      }
    }
    if (best.s.score > c.s.score) c = best;
    else step *= 0.5;
  }
  return c;
}

void CheckInputs(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask, const Camera& camera,
                 std::span<const EdgeModel> models, std::span<const SE3> poses, const ReacquireOptions& options) {
  const std::string problem = options.Problem();
  SEMVIS_CHECK(problem.empty(), "invalid reacquire options: " << problem);
  SEMVIS_CHECK(CheckCamera(camera), "invalid camera");
  SEMVIS_CHECK(!image.empty(), "reacquire: empty image");
  SEMVIS_CHECK(image.width() == Width(camera) && image.height() == Height(camera),
               "reacquire: image is " << image.width() << "x" << image.height() << ", camera " << Width(camera)
                                      << "x" << Height(camera));
  SEMVIS_CHECK(image.width() >= 2 && image.height() >= 2, "reacquire: image smaller than 2x2");
  SEMVIS_CHECK(mask.empty() || (mask.width() == image.width() && mask.height() == image.height()),
               "reacquire: mask is " << mask.width() << "x" << mask.height() << ", image " << image.width() << "x"
                                     << image.height());
  SEMVIS_CHECK(!models.empty(), "reacquire: no models");
  SEMVIS_CHECK(poses.size() == models.size(),
               "reacquire: " << poses.size() << " reference poses for " << models.size() << " models");
  for (std::size_t i = 0; i < poses.size(); ++i) {
    SEMVIS_CHECK(poses[i].rotation().allFinite() && poses[i].translation().allFinite(),
                 "reacquire: reference pose " << i << " is not finite");
  }
}

}  // namespace

const char* ReacquireStatusName(ReacquireStatus status) {
  return status == ReacquireStatus::kFound ? "found" : "not_found";
}

std::string ReacquireEdgeOptions::Problem() const {
  std::ostringstream p;
  if (!(std::isfinite(smoothing_sigma_px) && smoothing_sigma_px >= 0)) p << "edges.smoothing_sigma_px must be >= 0, got " << smoothing_sigma_px;
  else if (!(std::isfinite(low_threshold) && low_threshold > 0)) p << "edges.low_threshold must be > 0, got " << low_threshold;
  else if (!(std::isfinite(high_threshold) && high_threshold >= low_threshold)) p << "edges.high_threshold must be >= low_threshold, got " << high_threshold;
  else if (!(std::isfinite(min_contrast) && min_contrast >= 0 && min_contrast < 1)) p << "edges.min_contrast must be in [0, 1), got " << min_contrast;
  else if (orientation_bins < 1 || orientation_bins > 64) p << "edges.orientation_bins must be in [1, 64], got " << orientation_bins;
  return p.str();
}

std::string ReacquireOptions::Problem() const {
  std::ostringstream p;
  auto positive = [](double x) { return std::isfinite(x) && x > 0; };
  if (!(std::isfinite(rotation_range_deg) && rotation_range_deg >= 0 && rotation_range_deg <= 180)) p << "rotation_range_deg must be in [0, 180], got " << rotation_range_deg;
  else if (!positive(grid_step_px)) p << "grid_step_px must be > 0, got " << grid_step_px;
  else if (!positive(grid_truncation_px)) p << "grid_truncation_px must be > 0, got " << grid_truncation_px;
  else if (grid_samples < 1) p << "grid_samples must be >= 1, got " << grid_samples;
  else if (candidates < 1) p << "candidates must be >= 1, got " << candidates;
  else if (!positive(truncation_px)) p << "truncation_px must be > 0, got " << truncation_px;
  else if (!positive(final_step_px)) p << "final_step_px must be > 0, got " << final_step_px;
  else if (!positive(support_px)) p << "support_px must be > 0, got " << support_px;
  else if (!(std::isfinite(template_spacing_px) && template_spacing_px >= 0.25)) p << "template_spacing_px must be >= 0.25, got " << template_spacing_px;
  else if (!(std::isfinite(distinct_px) && distinct_px >= 0)) p << "distinct_px must be >= 0, got " << distinct_px;
  else if (!(std::isfinite(min_visible_fraction) && min_visible_fraction >= 0 && min_visible_fraction <= 1)) p << "min_visible_fraction must be in [0, 1], got " << min_visible_fraction;
  else if (min_template_samples < 1) p << "min_template_samples must be >= 1, got " << min_template_samples;
  else if (!(std::isfinite(min_score) && min_score >= 0 && min_score <= 1)) p << "min_score must be in [0, 1], got " << min_score;
  else if (!(std::isfinite(max_runner_up_ratio) && max_runner_up_ratio > 0 && max_runner_up_ratio <= 1)) p << "max_runner_up_ratio must be in (0, 1], got " << max_runner_up_ratio;
  else if (const std::string e = edges.Problem(); !e.empty()) p << e;
  return p.str();
}

ReacquireResult Reacquire(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask,
                          const Camera& camera, std::span<const EdgeModel> models,
                          std::span<const SE3> reference_camera_from_model, const ReacquireOptions& options) {
  CheckInputs(image, mask, camera, models, reference_camera_from_model, options);
  ReacquireResult result;
  const EdgeMaps maps = BuildEdgeMaps(image, mask, options.edges);
  result.image_edges = maps.edges;
  const Template tmpl = BuildTemplate(camera, models, reference_camera_from_model, maps, options);
  result.template_samples = static_cast<int>(tmpl.points.size());
  result.reference_in_view = tmpl.in_view;
  if (maps.scanned == 0) return result.reason = "nothing scanned", result;
  if (tmpl.points.empty()) return result.reason = "no visible model edges at the reference poses", result;
  if (maps.edges == 0) return result.reason = "no edges in the image", result;

  const int expected = std::max(tmpl.in_view, options.min_template_samples);
  std::vector<Candidate> refined;
  for (const Candidate& c : BestDistinct(GridSearch(tmpl, maps, options, &result.hypotheses), options.candidates,
                                         tmpl, options.distinct_px)) {
    refined.push_back(Refine(camera, tmpl, maps, c, expected, options, &result.hypotheses));
  }
  if (refined.empty()) return result.reason = "no hypothesis puts the group in view", result;
  std::sort(refined.begin(), refined.end(), ByScore);
  const Candidate& best = refined.front();
  for (const Candidate& c : refined) {
    if (DistancePx(tmpl, c.h, best.h) > options.distinct_px) {
      result.runner_up_score = c.s.score;
      break;
    }
  }
  const SE3 motion = GroupMotion(tmpl, best.h);
  for (const SE3& reference : reference_camera_from_model) result.camera_from_model.push_back(motion * reference);
  result.rotation_rad = best.h.theta;
  result.translation_px = best.h.t;
  result.score = best.s.score;
  result.supported_fraction = best.s.supported;
  result.runner_up_ratio = best.s.score > 0 ? result.runner_up_score / best.s.score : 0.0;
  std::ostringstream reason;
  if (result.score < options.min_score) {
    reason << "best score " << result.score << " below min_score " << options.min_score;
  } else if (result.runner_up_ratio > options.max_runner_up_ratio) {
    reason << "ambiguous: runner-up at " << result.runner_up_ratio << " of the best score, above max_runner_up_ratio "
           << options.max_runner_up_ratio;
  } else {
    result.status = ReacquireStatus::kFound;
  }
  result.reason = reason.str();
  return result;
}

}  // namespace semvis
