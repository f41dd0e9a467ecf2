#include "semvis/calib/tilt_matching.h"

#include <algorithm>
#include <cmath>
#include <Eigen/QR>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "semvis/core/check.h"
#include "semvis/features/features.h"
#include "semvis/features/matching.h"

namespace semvis {
namespace {

constexpr double kRadPerDeg = M_PI / 180.0;

cv::Mat Smoothed(const ImageU8& image, double sigma) {
  cv::Mat u8(image.height(), image.width(), CV_8UC1, const_cast<std::uint8_t*>(image.data()));
  cv::Mat f;
  u8.convertTo(f, CV_32F);
  if (sigma > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), sigma);
  return f;
}

std::vector<Eigen::Vector2d> HarrisCorners(const cv::Mat& image, const TiltMatchOptions& o) {
  std::vector<cv::Point2f> corners;
  cv::goodFeaturesToTrack(image, corners, o.max_corners, o.corner_quality,
                          o.corner_min_distance_px, cv::noArray(), o.corner_block_size, true,
                          o.harris_k);
  if (!corners.empty()) {
    cv::cornerSubPix(image, corners, cv::Size(o.subpix_half_window, o.subpix_half_window),
                     cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  }
  std::vector<Eigen::Vector2d> out;
  out.reserve(corners.size());
  for (const auto& c : corners) out.emplace_back(c.x, c.y);
  return out;
}

// Least-squares affine map x2 = A x1 + b and the RMS of its residuals.
PairPrediction FitAffine(const std::vector<Eigen::Vector2d>& x1,
                         const std::vector<Eigen::Vector2d>& x2) {
  Eigen::MatrixXd m(x1.size(), 3);
  Eigen::MatrixXd r(x1.size(), 2);
  for (std::size_t i = 0; i < x1.size(); ++i) {
    m.row(i) << x1[i].x(), x1[i].y(), 1.0;
    r.row(i) = x2[i].transpose();
  }
  const Eigen::MatrixXd sol = m.colPivHouseholderQr().solve(r);  // 3 x 2
  PairPrediction p;
  p.a = sol.topRows<2>().transpose();
  p.b = sol.row(2).transpose();
  double sum2 = 0;
  for (std::size_t i = 0; i < x1.size(); ++i) sum2 += (p.Apply(x1[i]) - x2[i]).squaredNorm();
  p.radius_px = std::sqrt(sum2 / std::max<std::size_t>(1, x1.size()));
  return p;
}

// Stage-tilt prediction: foreshortening across the tilt axis about the centre, then the
// phase-correlation shift that remains (eucentric error, drift).
PairPrediction PredictFromTilt(const cv::Mat& a, const cv::Mat& b, double tilt_a_deg,
                               double tilt_b_deg, const TiltMatchOptions& o) {
  const Eigen::Vector2d axis(std::cos(o.tilt_axis_deg * kRadPerDeg),
                             std::sin(o.tilt_axis_deg * kRadPerDeg));
  const Eigen::Vector2d across(-axis.y(), axis.x());
  const double s = std::cos(tilt_b_deg * kRadPerDeg) / std::cos(tilt_a_deg * kRadPerDeg);
  PairPrediction p;
  p.a = axis * axis.transpose() + s * across * across.transpose();
  const Eigen::Vector2d centre(0.5 * (a.cols - 1), 0.5 * (a.rows - 1));
  p.b = centre - p.a * centre;
  cv::Mat window;
  cv::createHanningWindow(window, a.size(), CV_32F);
  const cv::Point2d shift = cv::phaseCorrelate(a, b, window);
  p.b += Eigen::Vector2d(shift.x, shift.y);
  p.radius_px = o.search_radius_px;
  return p;
}

// Without tilts: an affine map fitted to the SIFT + AKAZE matches that pass the epipolar test.
PairPrediction PredictFromFeatures(const FrameFeatures& fa, const FrameFeatures& fb,
                                   const TiltMatchOptions& o) {
  MatchOptions mo;
  mo.threads = 1;
  const PairMatches pm = MatchPair(fa, fb, mo);
  SEMVIS_CHECK_RUNTIME(pm.matches.size() >= 12,
                       "too few SIFT/AKAZE matches (" << pm.matches.size()
                                                      << ") to predict the NCC windows");
  std::vector<Eigen::Vector2d> x1, x2;
  for (const auto& [ia, ib] : pm.matches) {
    x1.push_back(fa.keypoints[ia].xy);
    x2.push_back(fb.keypoints[ib].xy);
  }
  PairPrediction p = FitAffine(x1, x2);
  // Residuals of an affine map are the parallax of the relief: the window must hold them.
  p.radius_px = std::max(o.search_radius_px, 3.0 * p.radius_px + 2.0);
  return p;
}

// Parabola through three samples: offset of its vertex from the middle one, in [-0.5, 0.5].
double ParabolaPeak(float left, float centre, float right) {
  const double denom = left - 2.0 * centre + right;
  if (denom >= 0) return 0;
  return std::clamp(0.5 * (left - right) / denom, -0.5, 0.5);
}

// Least-squares matching (Gauss-Newton on the translation, with gain and offset): minimises
// sum (b(y + d) - g t - o)^2 over the template t, starting at the NCC peak. The parabola on
// the NCC surface is biased toward whole pixels ("pixel locking"); this is not.
std::optional<Eigen::Vector2d> RefineLeastSquares(const cv::Mat& templ, const cv::Mat& b,
                                                  const cv::Mat& b_gx, const cv::Mat& b_gy,
                                                  Eigen::Vector2d y) {
  const cv::Size size = templ.size();
  cv::Scalar t_mean, t_std;
  cv::meanStdDev(templ, t_mean, t_std);
  if (t_std[0] <= 0) return std::nullopt;
  const Eigen::Vector2d start = y;
  for (int iteration = 0; iteration < 10; ++iteration) {
    cv::Mat patch, gx, gy;
    const cv::Point2f at(static_cast<float>(y.x()), static_cast<float>(y.y()));
    cv::getRectSubPix(b, size, at, patch, CV_32F);
    cv::getRectSubPix(b_gx, size, at, gx, CV_32F);
    cv::getRectSubPix(b_gy, size, at, gy, CV_32F);
    // Unknowns (du, dv, gain, offset): patch + gx du + gy dv = gain t + offset.
    Eigen::Matrix4d h = Eigen::Matrix4d::Zero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    for (int r = 0; r < size.height; ++r) {
      const float* pp = patch.ptr<float>(r);
      const float* px = gx.ptr<float>(r);
      const float* py = gy.ptr<float>(r);
      const float* pt = templ.ptr<float>(r);
      for (int c = 0; c < size.width; ++c) {
        const Eigen::Vector4d j(px[c], py[c], -(pt[c] - t_mean[0]), -1.0);
        h += j * j.transpose();
        g -= j * pp[c];
      }
    }
    const Eigen::Vector4d step = h.ldlt().solve(g);
    if (!step.allFinite()) return std::nullopt;
    y += step.head<2>();
    if ((y - start).norm() > 1.5) return std::nullopt;
    if (step.head<2>().norm() < 1e-3) break;
  }
  return y;
}

// NCC search for the template around `x` of frame a inside the window around `predicted` of
// frame b; nullopt when the peak is weak, ambiguous, or on the window's border.
std::optional<Eigen::Vector2d> MatchOne(const cv::Mat& a, const cv::Mat& b,
                                        const Eigen::Vector2d& x, const Eigen::Vector2d& predicted,
                                        int radius, const TiltMatchOptions& o,
                                        const std::pair<cv::Mat, cv::Mat>* gradients) {
  const int h = o.ncc_half_window;
  const int cu = static_cast<int>(std::lround(predicted.x()));
  const int cv = static_cast<int>(std::lround(predicted.y()));
  if (cu - h - radius < 0 || cv - h - radius < 0 || cu + h + radius >= b.cols ||
      cv + h + radius >= b.rows) {
    return std::nullopt;
  }
  if (x.x() < h + 1 || x.y() < h + 1 || x.x() > a.cols - h - 2 || x.y() > a.rows - h - 2) {
    return std::nullopt;
  }
  cv::Mat templ;
  cv::getRectSubPix(a, cv::Size(2 * h + 1, 2 * h + 1), cv::Point2f(x.x(), x.y()), templ, CV_32F);
  const cv::Mat region = b(cv::Rect(cu - h - radius, cv - h - radius, 2 * (h + radius) + 1,
                                    2 * (h + radius) + 1));
  cv::Mat ncc;
  cv::matchTemplate(region, templ, ncc, cv::TM_CCOEFF_NORMED);
  cv::Point best;
  double best_value = 0;
  cv::minMaxLoc(ncc, nullptr, &best_value, nullptr, &best);
  if (best_value < o.ncc_min) return std::nullopt;
  if (best.x == 0 || best.y == 0 || best.x == ncc.cols - 1 || best.y == ncc.rows - 1) {
    return std::nullopt;
  }
  double second = -1;
  for (int r = 0; r < ncc.rows; ++r) {
    const float* row = ncc.ptr<float>(r);
    for (int c = 0; c < ncc.cols; ++c) {
      if (std::abs(c - best.x) <= 2 && std::abs(r - best.y) <= 2) continue;
      second = std::max(second, static_cast<double>(row[c]));
    }
  }
  if (best_value - second < o.ncc_margin) return std::nullopt;
  const auto at = [&](int c, int r) { return ncc.at<float>(r, c); };
  const double du = ParabolaPeak(at(best.x - 1, best.y), at(best.x, best.y), at(best.x + 1, best.y));
  const double dv = ParabolaPeak(at(best.x, best.y - 1), at(best.x, best.y), at(best.x, best.y + 1));
  const Eigen::Vector2d peak(cu - radius + best.x + du, cv - radius + best.y + dv);
  if (!gradients) return peak;
  return RefineLeastSquares(templ, b, gradients->first, gradients->second, peak);
}

// Bucketed corner positions for nearest-corner queries.
struct CornerGrid {
  double cell = 4;
  int cols = 0, rows = 0;
  std::vector<std::vector<int>> buckets;
};

CornerGrid MakeCornerGrid(const std::vector<Eigen::Vector2d>& corners, int width, int height) {
  CornerGrid g;
  g.cols = static_cast<int>(width / g.cell) + 1;
  g.rows = static_cast<int>(height / g.cell) + 1;
  g.buckets.resize(g.cols * g.rows);
  for (int i = 0; i < static_cast<int>(corners.size()); ++i) {
    const int c = std::clamp(static_cast<int>(corners[i].x() / g.cell), 0, g.cols - 1);
    const int r = std::clamp(static_cast<int>(corners[i].y() / g.cell), 0, g.rows - 1);
    g.buckets[r * g.cols + c].push_back(i);
  }
  return g;
}

std::optional<Eigen::Vector2d> NearestCorner(const CornerGrid& g,
                                             const std::vector<Eigen::Vector2d>& corners,
                                             const Eigen::Vector2d& p, double radius) {
  const int c0 = static_cast<int>(p.x() / g.cell), r0 = static_cast<int>(p.y() / g.cell);
  const int reach = static_cast<int>(std::ceil(radius / g.cell));
  double best = radius * radius;
  std::optional<Eigen::Vector2d> out;
  for (int r = r0 - reach; r <= r0 + reach; ++r) {
    for (int c = c0 - reach; c <= c0 + reach; ++c) {
      if (r < 0 || c < 0 || r >= g.rows || c >= g.cols) continue;
      for (int i : g.buckets[r * g.cols + c]) {
        const double d2 = (corners[i] - p).squaredNorm();
        if (d2 <= best) {
          best = d2;
          out = corners[i];
        }
      }
    }
  }
  return out;
}

// Corners of frame k not within min_distance / 2 of a position already tracked there.
std::vector<Eigen::Vector2d> NewCorners(const std::vector<Eigen::Vector2d>& corners,
                                        const std::vector<Eigen::Vector2d>& tracked, int width,
                                        int height, double min_distance) {
  const double cell = std::max(1.0, min_distance);
  const int cols = static_cast<int>(width / cell) + 1, rows = static_cast<int>(height / cell) + 1;
  std::vector<std::vector<int>> grid(cols * rows);
  const auto cell_of = [&](const Eigen::Vector2d& p) {
    return std::pair<int, int>(std::clamp(static_cast<int>(p.x() / cell), 0, cols - 1),
                               std::clamp(static_cast<int>(p.y() / cell), 0, rows - 1));
  };
  for (int i = 0; i < static_cast<int>(tracked.size()); ++i) {
    const auto [c, r] = cell_of(tracked[i]);
    grid[r * cols + c].push_back(i);
  }
  std::vector<Eigen::Vector2d> out;
  const double limit2 = 0.25 * min_distance * min_distance;
  for (const auto& p : corners) {
    const auto [c, r] = cell_of(p);
    bool near = false;
    for (int dr = -1; dr <= 1 && !near; ++dr) {
      for (int dc = -1; dc <= 1 && !near; ++dc) {
        const int cc = c + dc, rr = r + dr;
        if (cc < 0 || rr < 0 || cc >= cols || rr >= rows) continue;
        for (int i : grid[rr * cols + cc]) {
          if ((tracked[i] - p).squaredNorm() < limit2) {
            near = true;
            break;
          }
        }
      }
    }
    if (!near) out.push_back(p);
  }
  return out;
}

}  // namespace

bool TiltMatchOptions::Check() const {
  SEMVIS_CHECK(smoothing_sigma_px >= 0 && smoothing_sigma_px <= 10,
               "smoothing_sigma_px must be in [0, 10], got " << smoothing_sigma_px);
  SEMVIS_CHECK(max_corners > 0, "max_corners must be positive, got " << max_corners);
  SEMVIS_CHECK(corner_quality > 0 && corner_quality < 1,
               "corner_quality must be in (0, 1), got " << corner_quality);
  SEMVIS_CHECK(corner_min_distance_px >= 1,
               "corner_min_distance_px must be >= 1, got " << corner_min_distance_px);
  SEMVIS_CHECK(corner_block_size >= 3 && corner_block_size % 2 == 1,
               "corner_block_size must be odd and >= 3, got " << corner_block_size);
  SEMVIS_CHECK(subpix_half_window >= 2, "subpix_half_window must be >= 2, got " << subpix_half_window);
  SEMVIS_CHECK(ncc_half_window >= 3 && ncc_half_window <= 30,
               "ncc_half_window must be in [3, 30], got " << ncc_half_window);
  SEMVIS_CHECK(ncc_min > 0 && ncc_min < 1, "ncc_min must be in (0, 1), got " << ncc_min);
  SEMVIS_CHECK(ncc_margin >= 0 && ncc_margin < 1, "ncc_margin must be in [0, 1), got " << ncc_margin);
  SEMVIS_CHECK(search_radius_px >= 2 && search_radius_px <= 200,
               "search_radius_px must be in [2, 200], got " << search_radius_px);
  SEMVIS_CHECK(epipolar_threshold_px > 0,
               "epipolar_threshold_px must be positive, got " << epipolar_threshold_px);
  SEMVIS_CHECK(std::isfinite(tilt_axis_deg), "tilt_axis_deg must be finite");
  return true;
}

double GreyStd(const ImageU8& image) {
  if (image.empty()) return 0;
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < image.size(); ++i) {
    const double v = image.data()[i];
    sum += v;
    sum2 += v * v;
  }
  const double n = static_cast<double>(image.size());
  return std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
}

TiltTracks TrackTiltSeries(const std::vector<ImageU8>& images,
                           const std::vector<double>& tilts_deg, const TiltMatchOptions& o) {
  o.Check();
  SEMVIS_CHECK(images.size() >= 2, "TrackTiltSeries: need at least 2 images, got " << images.size());
  SEMVIS_CHECK(tilts_deg.empty() || tilts_deg.size() == images.size(),
               "TrackTiltSeries: " << tilts_deg.size() << " tilts for " << images.size()
                                   << " images");
  const int n = static_cast<int>(images.size());
  const int width = images[0].width(), height = images[0].height();
  std::vector<cv::Mat> smooth(n);
  std::vector<std::pair<cv::Mat, cv::Mat>> gradients(n);
  TiltTracks out;
  std::vector<std::vector<Eigen::Vector2d>> corners(n);
  for (int k = 0; k < n; ++k) {
    SEMVIS_CHECK(images[k].width() == width && images[k].height() == height,
                 "TrackTiltSeries: image " << k << " is " << images[k].width() << "x"
                                           << images[k].height() << ", image 0 " << width << "x"
                                           << height);
    smooth[k] = Smoothed(images[k], o.smoothing_sigma_px);
    if (o.least_squares_refinement) {
      // Central differences (Scharr would weight a 3x3 neighbourhood): d/du, d/dv in counts/px.
      cv::Sobel(smooth[k], gradients[k].first, CV_32F, 1, 0, 1, 0.5);
      cv::Sobel(smooth[k], gradients[k].second, CV_32F, 0, 1, 1, 0.5);
    }
    corners[k] = HarrisCorners(smooth[k], o);
    out.corners_per_frame.push_back(static_cast<int>(corners[k].size()));
  }
  std::vector<CornerGrid> corner_grids;
  for (int k = 0; k < n; ++k) corner_grids.push_back(MakeCornerGrid(corners[k], width, height));
  std::vector<FrameFeatures> features;
  if (tilts_deg.empty()) {
    FeatureOptions fo;
    fo.max_sift = 3000;
    fo.max_akaze = 3000;
    features = DetectSeriesFeatures(images, fo);
  }
  // Active tracks: index into out.tracks.
  std::vector<int> active;
  for (int k = 0; k + 1 < n; ++k) {
    std::vector<Eigen::Vector2d> tracked;
    for (int t : active) tracked.push_back(out.tracks[t].pixels.back());
    for (const auto& p : NewCorners(corners[k], tracked, width, height, o.corner_min_distance_px)) {
      PointTrack t;
      t.first_frame = k;
      t.pixels.push_back(p);
      active.push_back(static_cast<int>(out.tracks.size()));
      out.tracks.push_back(std::move(t));
    }
    const PairPrediction pred =
        tilts_deg.empty() ? PredictFromFeatures(features[k], features[k + 1], o)
                          : PredictFromTilt(smooth[k], smooth[k + 1], tilts_deg[k],
                                            tilts_deg[k + 1], o);
    out.predictions.push_back(pred);
    const int radius = static_cast<int>(std::ceil(pred.radius_px));
    std::vector<int> linked;
    std::vector<Eigen::Vector2d> x1, x2;
    for (int t : active) {
      const PointTrack& track = out.tracks[t];
      const Eigen::Vector2d x = track.pixels.back();
      const int ref = o.match_to_first_frame ? track.first_frame : k;
      const Eigen::Vector2d x_ref = o.match_to_first_frame ? track.pixels.front() : x;
      auto y = MatchOne(smooth[ref], smooth[k + 1], x_ref, pred.Apply(x), radius, o,
                        o.least_squares_refinement ? &gradients[k + 1] : nullptr);
      if (!y) continue;
      if (o.snap_to_corner_px > 0) {
        y = NearestCorner(corner_grids[k + 1], corners[k + 1], *y, o.snap_to_corner_px);
        if (!y) continue;
      }
      linked.push_back(t);
      x1.push_back(x);
      x2.push_back(*y);
    }
    std::vector<char> inlier(linked.size(), 1);
    Eigen::Vector2d normal(0, 1);
    if (linked.size() >= 8) {
      const RobustFitResult fit =
          RansacAffineFundamental(x1, x2, o.epipolar_threshold_px, 0.999, 2000, 1 + k);
      if (fit.ok) {
        inlier = fit.inliers;
        normal = Eigen::Vector2d(fit.f(2, 0), fit.f(2, 1));
        if (normal.norm() > 0) normal.normalize();
      }
    }
    std::vector<int> next_active;
    int rejected = 0;
    for (std::size_t i = 0; i < linked.size(); ++i) {
      if (!inlier[i]) {
        ++rejected;
        continue;
      }
      out.tracks[linked[i]].pixels.push_back(x2[i]);
      next_active.push_back(linked[i]);
    }
    out.links_per_pair.push_back(static_cast<int>(next_active.size()));
    out.epipolar_rejected_per_pair.push_back(rejected);
    out.epipolar_normal.push_back(normal);
    active = std::move(next_active);
  }
  std::erase_if(out.tracks, [](const PointTrack& t) { return t.pixels.size() < 2; });
  return out;
}

}  // namespace semvis
