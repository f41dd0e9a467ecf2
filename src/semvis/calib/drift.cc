#include "semvis/calib/drift.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <ctime>
#include <iomanip>
#include <sstream>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kSecondsPerMinute = 60.0;

// A rectangle of pixels [u0, u0 + w) x [v0, v0 + h).
struct Region {
  int u0 = 0, v0 = 0, w = 0, h = 0;
};

// A frame prepared for matching: smoothed intensities and their central-difference gradients.
struct Prepared {
  cv::Mat intensity, gu, gv;  // CV_32F
};

Prepared Prepare(const ImageU16& image, double sigma_px) {
  Prepared p;
  cv::Mat(image.height(), image.width(), CV_16U, const_cast<std::uint16_t*>(image.data()))
      .convertTo(p.intensity, CV_32F);
  if (sigma_px > 0) cv::GaussianBlur(p.intensity, p.intensity, cv::Size(0, 0), sigma_px);
  cv::Sobel(p.intensity, p.gu, CV_32F, 1, 0, 1, 0.5);
  cv::Sobel(p.intensity, p.gv, CV_32F, 0, 1, 1, 0.5);
  return p;
}

// Bilinear sample of a CV_32F image at (u, v); the caller keeps (u, v) in [0, w-1) x [0, h-1).
double Sample(const cv::Mat& m, double u, double v) {
  const int u0 = static_cast<int>(u), v0 = static_cast<int>(v);
  const double fu = u - u0, fv = v - v0;
  const float* r0 = m.ptr<float>(v0);
  const float* r1 = m.ptr<float>(v0 + 1);
  return (1 - fv) * ((1 - fu) * r0[u0] + fu * r0[u0 + 1]) + fv * ((1 - fu) * r1[u0] + fu * r1[u0 + 1]);
}

double Hann(int i, int n) { return n <= 1 ? 1.0 : 0.5 - 0.5 * std::cos(2.0 * M_PI * i / (n - 1)); }

struct ShiftEstimate {
  Eigen::Vector2d shift_px = Eigen::Vector2d::Zero();
  double response = 0;
  double gain = 1, offset = 0;
  bool ok = false;
};

// Phase correlation of `region` of the reference with the same region moved by the integer
// part of `prior` in the moving frame: the shift, to within a pixel or so.
ShiftEstimate PhaseCorrelate(const Prepared& reference, const Prepared& moving, Region region,
                             const Eigen::Vector2d& prior) {
  const int du = static_cast<int>(std::lround(prior.x())), dv = static_cast<int>(std::lround(prior.y()));
  const int width = reference.intensity.cols, height = reference.intensity.rows;
  // Keep both the region and its moved copy inside the image.
  const int u0 = std::max({region.u0, -du, 0}), v0 = std::max({region.v0, -dv, 0});
  const int u1 = std::min({region.u0 + region.w, width - du, width});
  const int v1 = std::min({region.v0 + region.h, height - dv, height});
  ShiftEstimate e;
  if (u1 - u0 < 16 || v1 - v0 < 16) return e;
  const cv::Rect in_reference(u0, v0, u1 - u0, v1 - v0), in_moving(u0 + du, v0 + dv, u1 - u0, v1 - v0);
  cv::Mat window;
  cv::createHanningWindow(window, in_reference.size(), CV_32F);
  // phaseCorrelate wants continuous buffers.
  const cv::Mat a = reference.intensity(in_reference).clone(), b = moving.intensity(in_moving).clone();
  const cv::Point2d d = cv::phaseCorrelate(a, b, window, &e.response);
  e.shift_px = Eigen::Vector2d(du + d.x, dv + d.y);
  e.ok = true;
  return e;
}

// Gauss-Newton on the shift, gain and offset (file comment), Hann-weighted over the region.
ShiftEstimate Refine(const Prepared& reference, const Prepared& moving, Region region,
                     ShiftEstimate start, const DriftOptions& options) {
  const int width = reference.intensity.cols, height = reference.intensity.rows;
  std::vector<double> wu(region.w), wv(region.h);
  for (int i = 0; i < region.w; ++i) wu[i] = Hann(i + 1, region.w + 2);
  for (int j = 0; j < region.h; ++j) wv[j] = Hann(j + 1, region.h + 2);
  ShiftEstimate e = start;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    Eigen::Matrix4d H = Eigen::Matrix4d::Zero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    for (int j = 0; j < region.h; ++j) {
      const int v = region.v0 + j;
      const double q_v = v + e.shift_px.y();
      if (q_v < 0 || q_v >= height - 1) continue;
      const float* ref_row = reference.intensity.ptr<float>(v);
      for (int i = 0; i < region.w; ++i) {
        const int u = region.u0 + i;
        const double q_u = u + e.shift_px.x();
        if (q_u < 0 || q_u >= width - 1) continue;
        const double i0 = ref_row[u];
        const double r = Sample(moving.intensity, q_u, q_v) - e.gain * i0 - e.offset;
        const Eigen::Vector4d J(Sample(moving.gu, q_u, q_v), Sample(moving.gv, q_u, q_v), -i0, -1.0);
        const double w = wu[i] * wv[j];
        H.noalias() += w * J * J.transpose();
        g.noalias() += w * r * J;
      }
    }
    if (!(H.topLeftCorner<2, 2>().determinant() > 0)) return ShiftEstimate{};
    const Eigen::Vector4d delta = -H.ldlt().solve(g);
    if (!delta.allFinite()) return ShiftEstimate{};
    e.shift_px += delta.head<2>();
    e.gain += delta[2];
    e.offset += delta[3];
    if (delta.head<2>().norm() < options.convergence_px) break;
  }
  e.ok = e.shift_px.allFinite();
  return e;
}

// A weak tile's phase correlation can peak on noise far from the prior (17 px off, response
// 0.06, where its neighbours' frames gave 0.3); a peak farther than search_radius_px from the
// prior is not trusted, and the refinement starts from the prior instead.
ShiftEstimate MeasureShift(const Prepared& reference, const Prepared& moving, Region region,
                           const Eigen::Vector2d& prior, const DriftOptions& options) {
  ShiftEstimate coarse = PhaseCorrelate(reference, moving, region, prior);
  if (!coarse.ok || coarse.response < options.min_response) return coarse;
  if ((coarse.shift_px - prior).norm() > options.search_radius_px) coarse.shift_px = prior;
  ShiftEstimate fine = Refine(reference, moving, region, coarse, options);
  fine.response = coarse.response;
  return fine;
}

// Least-squares polynomial of `degree` in t through the values: the coefficients, lowest first.
Eigen::VectorXd FitPolynomial(const std::vector<double>& t, const std::vector<double>& y, int degree) {
  Eigen::MatrixXd A(t.size(), degree + 1);
  Eigen::VectorXd b(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    for (int d = 0; d <= degree; ++d) A(k, d) = std::pow(t[k], d);
    b[k] = y[k];
  }
  return A.colPivHouseholderQr().solve(b);
}

struct LineFit {
  Eigen::Vector2d slope = Eigen::Vector2d::Zero();
  Eigen::Vector2d slope_sigma = Eigen::Vector2d::Zero();
  double residual_rms = 0, residual_max = 0;
};

// Per axis, p_k = p_0 + slope t_k; residuals as vector lengths per sample.
LineFit FitLine(const std::vector<double>& t, const std::vector<Eigen::Vector2d>& p) {
  LineFit fit;
  const int n = static_cast<int>(t.size());
  std::vector<double> residual2(n, 0.0);
  double t_mean = 0;
  for (double x : t) t_mean += x / n;
  double stt = 0;
  for (double x : t) stt += (x - t_mean) * (x - t_mean);
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<double> y(n);
    for (int k = 0; k < n; ++k) y[k] = p[k][axis];
    const Eigen::VectorXd c = FitPolynomial(t, y, 1);
    fit.slope[axis] = c[1];
    double ss = 0;
    for (int k = 0; k < n; ++k) {
      const double r = y[k] - c[0] - c[1] * t[k];
      residual2[k] += r * r;
      ss += r * r;
    }
    fit.slope_sigma[axis] = n > 2 ? std::sqrt(ss / (n - 2) / stt) : 0.0;
  }
  double sum = 0;
  for (double r2 : residual2) {
    sum += r2;
    fit.residual_max = std::max(fit.residual_max, std::sqrt(r2));
  }
  fit.residual_rms = std::sqrt(sum / n);
  return fit;
}

struct AffineField {
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();
  Eigen::Matrix2d gradient = Eigen::Matrix2d::Zero();
  double rms = 0;
};

// v(x) = translation + gradient x, least squares over the (point, vector) pairs.
AffineField FitAffineField(const std::vector<Eigen::Vector2d>& x, const std::vector<Eigen::Vector2d>& v) {
  const int n = static_cast<int>(x.size());
  Eigen::MatrixXd A(n, 3);
  Eigen::MatrixXd b(n, 2);
  for (int i = 0; i < n; ++i) {
    A.row(i) << 1.0, x[i].x(), x[i].y();
    b.row(i) = v[i].transpose();
  }
  const Eigen::MatrixXd c = A.colPivHouseholderQr().solve(b);  // 3 x 2
  AffineField f;
  f.translation = c.row(0).transpose();
  f.gradient.col(0) = c.row(1).transpose();
  f.gradient.col(1) = c.row(2).transpose();
  double ss = 0;
  for (int i = 0; i < n; ++i) ss += (v[i] - f.translation - f.gradient * x[i]).squaredNorm();
  f.rms = std::sqrt(ss / n);
  return f;
}

void CheckInputs(const std::vector<ImageU16>& images, const std::vector<double>& times_s,
                 const DriftOptions& options) {
  SEMVIS_CHECK(options.Check(), "drift options: " << options.Problem());
  SEMVIS_CHECK(images.size() >= 3, "drift needs at least 3 images of one field, got " << images.size());
  SEMVIS_CHECK(times_s.size() == images.size(),
               "drift needs one time per image: " << images.size() << " images, " << times_s.size() << " times");
  const int width = images[0].width(), height = images[0].height();
  for (std::size_t k = 0; k < images.size(); ++k) {
    SEMVIS_CHECK(images[k].width() == width && images[k].height() == height,
                 "image " << k << " is " << images[k].width() << "x" << images[k].height()
                          << ", image 0 is " << width << "x" << height << ": drift needs one size");
    SEMVIS_CHECK(std::isfinite(times_s[k]), "time " << k << " is not finite");
    SEMVIS_CHECK(k == 0 || times_s[k] > times_s[k - 1],
                 "times must increase: time " << k << " is " << times_s[k] - times_s[k - 1] << " s after time " << k - 1);
    const auto [lo, hi] = std::minmax_element(images[k].data(), images[k].data() + images[k].size());
    SEMVIS_CHECK(*lo != *hi, "image " << k << " has no texture (every pixel is " << *lo << ")");
  }
  SEMVIS_CHECK(width / options.tiles_x >= options.min_tile_px && height / options.tiles_y >= options.min_tile_px,
               "images of " << width << "x" << height << " are too small for a " << options.tiles_x << "x"
                            << options.tiles_y << " tile grid of at least " << options.min_tile_px << " px tiles");
}

std::vector<Region> TileRegions(int width, int height, const DriftOptions& options) {
  std::vector<Region> tiles;
  for (int j = 0; j < options.tiles_y; ++j) {
    for (int i = 0; i < options.tiles_x; ++i) {
      const int u0 = i * width / options.tiles_x, u1 = (i + 1) * width / options.tiles_x;
      const int v0 = j * height / options.tiles_y, v1 = (j + 1) * height / options.tiles_y;
      tiles.push_back({u0, v0, u1 - u0, v1 - v0});
    }
  }
  return tiles;
}

// Whole-frame shifts: frame to frame first (small), then against frame 0 from their sum.
void MeasureFrames(const std::vector<Prepared>& frames, const std::vector<double>& times_s,
                   const DriftOptions& options, DriftResult* result) {
  const int width = frames[0].intensity.cols, height = frames[0].intensity.rows;
  const Region whole{0, 0, width, height};
  result->frames.resize(frames.size());
  result->frames[0].time_s = times_s[0];
  for (std::size_t k = 1; k < frames.size(); ++k) {
    DriftFrame& f = result->frames[k];
    f.time_s = times_s[k];
    const ShiftEstimate step = MeasureShift(frames[k - 1], frames[k], whole, Eigen::Vector2d::Zero(), options);
    SEMVIS_CHECK_RUNTIME(step.ok && step.response >= options.min_response,
                         "frame " << k << " does not correlate with frame " << k - 1 << " (response "
                                  << step.response << " < " << options.min_response
                                  << "): no texture, or the field changed");
    f.step_px = step.shift_px;
    const Eigen::Vector2d prior = result->frames[k - 1].shift_px + f.step_px;
    const ShiftEstimate shift = MeasureShift(frames[0], frames[k], whole, prior, options);
    SEMVIS_CHECK_RUNTIME(shift.ok && shift.response >= options.min_response,
                         "frame " << k << " does not correlate with frame 0 (response " << shift.response
                                  << " < " << options.min_response << "): no texture, or the field changed");
    f.shift_px = shift.shift_px;
    f.response = shift.response;
    f.gain = shift.gain;
    f.offset = shift.offset;
  }
}

// Per tile, the shifts against frame 0.
void MeasureTiles(const std::vector<Prepared>& frames, const DriftOptions& options, DriftResult* result) {
  const int width = frames[0].intensity.cols, height = frames[0].intensity.rows;
  for (const Region& r : TileRegions(width, height, options)) {
    DriftTile tile;
    tile.origin_px = Eigen::Vector2i(r.u0, r.v0);
    tile.size_px = Eigen::Vector2i(r.w, r.h);
    tile.centre_px = Eigen::Vector2d(r.u0 + 0.5 * (r.w - 1), r.v0 + 0.5 * (r.h - 1));
    tile.shifts_px.push_back(Eigen::Vector2d::Zero());
    tile.min_response = std::numeric_limits<double>::infinity();
    for (std::size_t k = 1; k < frames.size(); ++k) {
      // The tile's own previous shift plus the frame's step follows a non-uniform field.
      const Eigen::Vector2d prior = tile.shifts_px.back() + result->frames[k].step_px;
      const ShiftEstimate e = MeasureShift(frames[0], frames[k], r, prior, options);
      tile.min_response = std::min(tile.min_response, e.response);
      if (!e.ok || e.response < options.min_response) {  // too little texture there
        tile.matched = false;
        tile.outlier = true;
        break;
      }
      tile.shifts_px.push_back(e.shift_px);
    }
    result->tiles.push_back(tile);
  }
}

// Each frame's affine field from the shifts of the tiles that are not outliers.
void FitFrameFields(int width, int height, DriftResult* result) {
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  for (std::size_t k = 1; k < result->frames.size(); ++k) {
    std::vector<Eigen::Vector2d> offsets, shifts;
    for (const DriftTile& t : result->tiles) {
      if (t.outlier) continue;
      offsets.push_back(t.centre_px - centre);
      shifts.push_back(t.shifts_px[k]);
    }
    const AffineField f = FitAffineField(offsets, shifts);
    result->frames[k].field_translation_px = f.translation;
    result->frames[k].field_gradient = f.gradient;
  }
}

void FitRates(const DriftOptions& options, DriftResult* result) {
  std::vector<double> t_min;
  std::vector<Eigen::Vector2d> shifts;
  for (const DriftFrame& f : result->frames) {
    t_min.push_back((f.time_s - result->frames[0].time_s) / kSecondsPerMinute);
    shifts.push_back(f.shift_px);
  }
  result->duration_s = result->frames.back().time_s - result->frames[0].time_s;
  const LineFit line = FitLine(t_min, shifts);
  result->rate_px_per_min = line.slope;
  result->rate_sigma_px_per_min = line.slope_sigma;
  result->speed_px_per_min = line.slope.norm();
  result->line_residual_rms_px = line.residual_rms;
  result->line_residual_max_px = line.residual_max;
  result->linear = line.residual_rms <= options.linearity_tolerance_px;
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<double> y;
    for (const Eigen::Vector2d& s : shifts) y.push_back(s[axis]);
    result->acceleration_px_per_min2[axis] = 2.0 * FitPolynomial(t_min, y, 2)[2];
  }
  if (options.pixel_size_m) {
    result->pixel_size_m = options.pixel_size_m;
    result->rate_nm_per_min = Eigen::Vector2d(line.slope * *options.pixel_size_m * 1e9);
    result->speed_nm_per_min = result->rate_nm_per_min->norm();
  }
}

void FitUniformity(const DriftOptions& options, int width, int height, DriftResult* result) {
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  std::vector<double> t_min;
  for (const DriftFrame& f : result->frames) t_min.push_back((f.time_s - result->frames[0].time_s) / kSecondsPerMinute);
  std::vector<double> residuals;
  for (DriftTile& tile : result->tiles) {
    if (!tile.matched) continue;
    const LineFit line = FitLine(t_min, tile.shifts_px);
    tile.rate_px_per_min = line.slope;
    tile.residual_rms_px = line.residual_rms;
    residuals.push_back(line.residual_rms);
  }
  // A tile whose shifts leave its line by far more than the others' (a mismatch in one frame)
  // would tilt the field; it is flagged and left out of the fit.
  std::nth_element(residuals.begin(), residuals.begin() + residuals.size() / 2, residuals.end());
  SEMVIS_CHECK_RUNTIME(residuals.size() >= 3, "only " << residuals.size() << " of " << result->tiles.size()
                                                      << " tiles match in every frame: too little texture for the uniformity test");
  const double limit = std::max(options.tile_outlier_factor * residuals[residuals.size() / 2],
                                options.linearity_tolerance_px);
  std::vector<Eigen::Vector2d> offsets, rates;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (DriftTile& tile : result->tiles) {
    tile.outlier = !tile.matched || tile.residual_rms_px > limit;
    if (tile.outlier) continue;
    offsets.push_back(tile.centre_px - centre);
    rates.push_back(tile.rate_px_per_min);
  }
  SEMVIS_CHECK_RUNTIME(rates.size() >= 3, "only " << rates.size() << " of " << result->tiles.size()
                                                  << " tiles follow a line: too little texture for the uniformity test");
  for (const Eigen::Vector2d& r : rates) mean += r / static_cast<double>(rates.size());
  double ss = 0;
  for (const Eigen::Vector2d& r : rates) ss += (r - mean).squaredNorm();
  result->translation_only_rms_px_per_min = std::sqrt(ss / rates.size());
  const AffineField field = FitAffineField(offsets, rates);
  result->field_rate_px_per_min = field.translation;
  result->field_gradient_per_min = field.gradient;
  result->affine_rms_px_per_min = field.rms;
  result->rotation_rad_per_min = 0.5 * (field.gradient(1, 0) - field.gradient(0, 1));
  result->scale_per_min = 0.5 * field.gradient.trace();
  result->max_deviation_px_per_min = 0;
  for (const Eigen::Vector2d& x : offsets) {  // inlier tiles only
    result->max_deviation_px_per_min = std::max(result->max_deviation_px_per_min, (field.gradient * x).norm());
  }
  const double duration_min = result->duration_s / kSecondsPerMinute;
  result->uniformity_tolerance_px_per_min =
      std::max(options.uniformity_fraction * field.translation.norm(), options.uniformity_floor_px / duration_min);
  result->uniform = result->max_deviation_px_per_min <= result->uniformity_tolerance_px_per_min;
}

nlohmann::json Vec(const Eigen::Vector2d& v) { return {v.x(), v.y()}; }

}  // namespace

std::string DriftOptions::Problem() const {
  std::ostringstream p;
  auto finite_nonneg = [](double x) { return std::isfinite(x) && x >= 0; };
  if (tiles_x < 2 || tiles_x > 64) p << "tiles_x must be in [2, 64], got " << tiles_x;
  else if (tiles_y < 2 || tiles_y > 64) p << "tiles_y must be in [2, 64], got " << tiles_y;
  else if (min_tile_px < 16) p << "min_tile_px must be >= 16, got " << min_tile_px;
  else if (!(finite_nonneg(smoothing_sigma_px) && smoothing_sigma_px <= 10)) p << "smoothing_sigma_px must be in [0, 10], got " << smoothing_sigma_px;
  else if (max_iterations < 1) p << "max_iterations must be >= 1, got " << max_iterations;
  else if (!(std::isfinite(convergence_px) && convergence_px > 0)) p << "convergence_px must be > 0, got " << convergence_px;
  else if (!(finite_nonneg(min_response) && min_response < 1)) p << "min_response must be in [0, 1), got " << min_response;
  else if (!(std::isfinite(search_radius_px) && search_radius_px > 0)) p << "search_radius_px must be > 0, got " << search_radius_px;
  else if (!(std::isfinite(tile_outlier_factor) && tile_outlier_factor >= 1)) p << "tile_outlier_factor must be >= 1, got " << tile_outlier_factor;
  else if (!finite_nonneg(linearity_tolerance_px)) p << "linearity_tolerance_px must be >= 0, got " << linearity_tolerance_px;
  else if (!finite_nonneg(uniformity_fraction)) p << "uniformity_fraction must be >= 0, got " << uniformity_fraction;
  else if (!finite_nonneg(uniformity_floor_px)) p << "uniformity_floor_px must be >= 0, got " << uniformity_floor_px;
  else if (pixel_size_m && !(std::isfinite(*pixel_size_m) && *pixel_size_m > 0)) p << "pixel_size_m must be > 0, got " << *pixel_size_m;
  return p.str();
}

DriftResult MeasureDrift(const std::vector<ImageU16>& images, const std::vector<double>& times_s,
                         const DriftOptions& options) {
  CheckInputs(images, times_s, options);
  std::vector<Prepared> frames;
  frames.reserve(images.size());
  for (const ImageU16& image : images) frames.push_back(Prepare(image, options.smoothing_sigma_px));
  DriftResult result;
  MeasureFrames(frames, times_s, options, &result);
  MeasureTiles(frames, options, &result);
  FitRates(options, &result);
  FitUniformity(options, images[0].width(), images[0].height(), &result);
  FitFrameFields(images[0].width(), images[0].height(), &result);
  return result;
}

ImageU16 CorrectDrift(const ImageU16& image, const DriftResult& result, int k) {
  SEMVIS_CHECK(k >= 0 && k < static_cast<int>(result.frames.size()),
               "frame " << k << " is not in the drift result (" << result.frames.size() << " frames)");
  const DriftFrame& f = result.frames[k];
  const int width = image.width(), height = image.height();
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  const Eigen::Vector2d translation = result.uniform ? f.shift_px : f.field_translation_px;
  const Eigen::Matrix2d gradient = result.uniform ? Eigen::Matrix2d::Zero() : f.field_gradient;
  ImageU16 out(width, height, 0);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector2d x(u, v);
      const Eigen::Vector2d q = x + translation + gradient * (x - centre);
      if (!(q.x() >= 0 && q.y() >= 0 && q.x() <= width - 1 && q.y() <= height - 1)) continue;
      const int u0 = std::min(static_cast<int>(q.x()), width - 2), v0 = std::min(static_cast<int>(q.y()), height - 2);
      const double fu = q.x() - u0, fv = q.y() - v0;
      const double value = (1 - fv) * ((1 - fu) * image(u0, v0) + fu * image(u0 + 1, v0)) +
                           fv * ((1 - fu) * image(u0, v0 + 1) + fu * image(u0 + 1, v0 + 1));
      out(u, v) = static_cast<std::uint16_t>(std::lround(std::clamp(value, 0.0, 65535.0)));
    }
  }
  return out;
}

std::optional<double> AcquisitionTimeS(const SemMetadata& metadata) {
  const auto date = metadata.raw.find("AP_DATE"), time = metadata.raw.find("AP_TIME");
  if (date == metadata.raw.end() || time == metadata.raw.end()) return std::nullopt;
  // "Date :8 Mar 2016" and "Time :10:44:48": the text after the first ':' of each.
  auto value = [](const std::string& text) {
    const std::size_t colon = text.find(':');
    return colon == std::string::npos ? std::string() : text.substr(colon + 1);
  };
  std::tm tm{};
  std::istringstream in(value(date->second) + " " + value(time->second));
  in >> std::get_time(&tm, "%d %b %Y %H:%M:%S");
  if (in.fail()) return std::nullopt;
  return static_cast<double>(timegm(&tm));
}

std::string DriftResultToJson(const DriftResult& r) {
  nlohmann::json frames = nlohmann::json::array();
  for (const DriftFrame& f : r.frames) {
    frames.push_back({{"time_s", f.time_s},
                      {"shift_px", Vec(f.shift_px)},
                      {"step_px", Vec(f.step_px)},
                      {"response", f.response},
                      {"gain", f.gain},
                      {"offset", f.offset},
                      {"field_translation_px", Vec(f.field_translation_px)},
                      {"field_gradient", {Vec(f.field_gradient.row(0)), Vec(f.field_gradient.row(1))}}});
  }
  nlohmann::json tiles = nlohmann::json::array();
  for (const DriftTile& t : r.tiles) {
    nlohmann::json shifts = nlohmann::json::array();
    for (const Eigen::Vector2d& s : t.shifts_px) shifts.push_back(Vec(s));
    tiles.push_back({{"centre_px", Vec(t.centre_px)},
                     {"origin_px", {t.origin_px.x(), t.origin_px.y()}},
                     {"size_px", {t.size_px.x(), t.size_px.y()}},
                     {"rate_px_per_min", Vec(t.rate_px_per_min)},
                     {"residual_rms_px", t.residual_rms_px},
                     {"min_response", t.min_response},
                     {"matched", t.matched},
                     {"outlier", t.outlier},
                     {"shifts_px", shifts}});
  }
  nlohmann::json j = {
      {"frames", frames},
      {"duration_s", r.duration_s},
      {"rate_px_per_min", Vec(r.rate_px_per_min)},
      {"rate_sigma_px_per_min", Vec(r.rate_sigma_px_per_min)},
      {"speed_px_per_min", r.speed_px_per_min},
      {"pixel_size_m", r.pixel_size_m ? nlohmann::json(*r.pixel_size_m) : nlohmann::json(nullptr)},
      {"rate_nm_per_min", r.rate_nm_per_min ? Vec(*r.rate_nm_per_min) : nlohmann::json(nullptr)},
      {"speed_nm_per_min", r.speed_nm_per_min ? nlohmann::json(*r.speed_nm_per_min) : nlohmann::json(nullptr)},
      {"linear", r.linear},
      {"line_residual_rms_px", r.line_residual_rms_px},
      {"line_residual_max_px", r.line_residual_max_px},
      {"acceleration_px_per_min2", Vec(r.acceleration_px_per_min2)},
      {"uniform", r.uniform},
      {"field_rate_px_per_min", Vec(r.field_rate_px_per_min)},
      {"field_gradient_per_min", {Vec(r.field_gradient_per_min.row(0)), Vec(r.field_gradient_per_min.row(1))}},
      {"rotation_rad_per_min", r.rotation_rad_per_min},
      {"scale_per_min", r.scale_per_min},
      {"translation_only_rms_px_per_min", r.translation_only_rms_px_per_min},
      {"affine_rms_px_per_min", r.affine_rms_px_per_min},
      {"max_deviation_px_per_min", r.max_deviation_px_per_min},
      {"uniformity_tolerance_px_per_min", r.uniformity_tolerance_px_per_min},
      {"tiles", tiles}};
  return j.dump(1) + "\n";
}

}  // namespace semvis
