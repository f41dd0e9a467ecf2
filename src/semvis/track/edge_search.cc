#include "semvis/track/edge_search.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/track/visible_edges.h"

namespace semvis {

bool EdgeSearchOptions::Check() const {
  return half_length_px >= 1 && half_length_px <= kMaxHalfLength && std::isfinite(threshold) &&
         threshold >= 0.0 && multiple_edge_ratio > 0.0 && multiple_edge_ratio <= 1.0;
}

EdgeObservation SearchAlongNormal(const ImageView<float>& image, const Eigen::Vector2d& pixel,
                                  const Eigen::Vector2d& normal, const EdgeSearchOptions& options) {
  EdgeObservation out;
  const int L = options.half_length_px;
  const double umax = image.width() - 1.0;
  const double vmax = image.height() - 1.0;
  // Both ends of the line inside the image means every sample is (the line is straight).
  const Eigen::Vector2d first = pixel - (L + 1) * normal;
  const Eigen::Vector2d last = pixel + (L + 1) * normal;
  if (image.width() < 2 || image.height() < 2 || !(first.x() >= 0 && first.x() <= umax) ||
      !(first.y() >= 0 && first.y() <= vmax) || !(last.x() >= 0 && last.x() <= umax) ||
      !(last.y() >= 0 && last.y() <= vmax)) {
    return out;
  }
  constexpr int kMaxSamples = 2 * EdgeSearchOptions::kMaxHalfLength + 3;
  float samples[kMaxSamples];
  float gradient[2 * EdgeSearchOptions::kMaxHalfLength + 1];
  const int n = 2 * L + 3;
  // Bilinear() along the line, split into loops the compiler vectorises (positions and
  // weights, then the four taps, then the blend); every element is computed with the same
  // operations in the same order as Bilinear(), so the values are identical.
  {
    float fa[kMaxSamples], fb[kMaxSamples];
    float c00[kMaxSamples], c01[kMaxSamples], c10[kMaxSamples], c11[kMaxSamples];
    std::ptrdiff_t offset[kMaxSamples];
    const int ulast = image.width() - 1, vlast = image.height() - 1;
    const std::ptrdiff_t stride = image.stride();
    for (int i = 0; i < n; ++i) {
      const double u = first.x() + static_cast<double>(i) * normal.x();
      const double v = first.y() + static_cast<double>(i) * normal.y();
      int u0 = static_cast<int>(u);
      int v0 = static_cast<int>(v);
      if (u0 >= ulast) u0 = ulast - 1;
      if (v0 >= vlast) v0 = vlast - 1;
      fa[i] = static_cast<float>(u - u0);
      fb[i] = static_cast<float>(v - v0);
      offset[i] = v0 * stride + u0;
    }
    const float* data = image.row(0);
    for (int i = 0; i < n; ++i) {
      const float* r0 = data + offset[i];
      c00[i] = r0[0];
      c01[i] = r0[1];
      c10[i] = r0[stride];
      c11[i] = r0[stride + 1];
    }
    for (int i = 0; i < n; ++i) {
      const float a = fa[i], b = fb[i];
      samples[i] = (1 - b) * ((1 - a) * c00[i] + a * c01[i]) + b * ((1 - a) * c10[i] + a * c11[i]);
    }
  }
  // gradient[j] is at offset k = j - L; the [-1 0 1] kernel spans samples j and j + 2.
  int best = -1;
  float best_strength = 0.0f;
  const int m = 2 * L + 1;
  double gradient_sum = 0.0;
  for (int j = 0; j < m; ++j) {
    gradient[j] = std::abs(samples[j + 2] - samples[j]);
    gradient_sum += gradient[j];
    if (gradient[j] > best_strength) {
      best_strength = gradient[j];
      best = j;
    }
  }
  if (best < 0 || best_strength <= options.threshold) return out;

  const float level =
      std::max(static_cast<float>(options.threshold),
               static_cast<float>(options.multiple_edge_ratio) * best_strength);
  int chosen = best;
  int nearest_offset = m;
  int edge_count = 0;
  for (int j = 0; j < m; ++j) {
    const float g = gradient[j];
    // Most of the line is below the level: test that first, the peak shape only then.
    if (g < level) continue;
    const bool peak = (j == 0 || g >= gradient[j - 1]) && (j == m - 1 || g > gradient[j + 1]);
    if (!peak) continue;
    ++edge_count;
    const int offset = std::abs(j - L);
    if (options.selection == EdgeSelection::kNearestAboveThreshold && offset < nearest_offset) {
      nearest_offset = offset;
      chosen = j;
    }
  }
  double sub = 0.0;
  if (chosen > 0 && chosen < m - 1) {
    const double a = gradient[chosen - 1], b = gradient[chosen], c = gradient[chosen + 1];
    const double denom = a - 2.0 * b + c;
    if (denom < 0.0) sub = 0.5 * (a - c) / denom;
  }
  {
    const int w = EdgeObservation::kPeakHalfWidth;
    const int lo = std::max(0, chosen - w), hi = std::min(m - 1, chosen + w);
    double peak_sum = 0.0;
    for (int j = lo; j <= hi; ++j) peak_sum += gradient[j];
    const int rest = m - (hi - lo + 1);
    out.background = rest > 0 ? std::max(0.0, gradient_sum - peak_sum) / rest : 0.0;
  }
  out.distance_px = (chosen - L) + sub;
  out.strength = gradient[chosen];
  out.found = true;
  out.edge_count = edge_count == 0 ? 1 : edge_count;
  return out;
}

std::string EdgeProfileOptions::Problem() const {
  std::ostringstream out;
  if (!(std::isfinite(window_px) && window_px >= 2 && window_px <= EdgeSearchOptions::kMaxHalfLength)) {
    out << "window_px " << window_px;
  } else if (!(std::isfinite(bin_px) && bin_px >= 0.05 && bin_px <= 1)) {
    out << "bin_px " << bin_px;
  } else if (min_samples < 1) {
    out << "min_samples " << min_samples;
  } else if (!(std::isfinite(min_feature_ratio) && min_feature_ratio >= 0)) {
    out << "min_feature_ratio " << min_feature_ratio;
  } else if (!(std::isfinite(max_fit_rms) && max_fit_rms > 0)) {
    out << "max_fit_rms " << max_fit_rms;
  } else if (!(std::isfinite(max_offset_px) && max_offset_px > 0 && max_offset_px < window_px)) {
    out << "max_offset_px " << max_offset_px;
  }
  return out.str();
}

namespace {

constexpr double kSqrt1_2 = 0.70710678118654752440;

// Phi, the standard normal CDF.
double NormalCdf(double z) { return 0.5 * std::erfc(-z * kSqrt1_2); }

// The four basis functions of the profile model (edge_search.h) at u = t - offset.
std::array<double, 4> ProfileBasis(double u, double sigma, double lambda) {
  const double z = u / sigma;
  const double rim = std::exp(0.5 * (sigma / lambda) * (sigma / lambda) - u / lambda) * NormalCdf(z - sigma / lambda);
  return {1.0, NormalCdf(z), rim, std::exp(-0.5 * z * z)};
}

struct ProfileSolution {
  double sse = INFINITY;
  Eigen::Vector4d coefficients = Eigen::Vector4d::Zero();
};

// Variable projection: the linear coefficients (c, s, r, a) in closed form for fixed
// (offset, sigma, lambda), with r, a >= 0 (the edge effect and a grazing wall brighten: a
// negative rim of short decay plus a line mimics a shifted step), and the weighted residual
// sum of squares. The bound-constrained optimum is the best feasible solution on the four faces
// {r, a free or 0}.
ProfileSolution SolveLinear(std::span<const double> t, std::span<const double> y, std::span<const double> w,
                            double offset, double sigma, double lambda, bool with_line) {
  Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
  Eigen::Vector4d b = Eigen::Vector4d::Zero();
  double yy = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const std::array<double, 4> f = ProfileBasis(t[i] - offset, sigma, lambda);
    const Eigen::Vector4d v(f[0], f[1], f[2], f[3]);
    a.noalias() += w[i] * v * v.transpose();
    b += w[i] * y[i] * v;
    yy += w[i] * y[i] * y[i];
  }
  a.diagonal().array() += 1e-12 * a.trace();
  ProfileSolution out;
  for (int face = 0; face < 4; ++face) {
    const bool rim = (face & 1) == 0, line = (face & 2) == 0;
    if (line && !with_line) continue;
    Eigen::Matrix4d af = a;
    Eigen::Vector4d bf = b;
    for (int k : {2, 3}) {
      if ((k == 2 && rim) || (k == 3 && line)) continue;
      af.row(k).setZero();
      af.col(k).setZero();
      af(k, k) = 1.0;
      bf[k] = 0.0;
    }
    const Eigen::LDLT<Eigen::Matrix4d> ldlt(af);
    if (ldlt.info() != Eigen::Success) continue;
    const Eigen::Vector4d x = ldlt.solve(bf);
    if (!x.allFinite() || x[2] < 0 || x[3] < 0) continue;
    const double sse = std::max(0.0, yy - bf.dot(x));
    if (sse < out.sse) out.sse = sse, out.coefficients = x;
  }
  return out;
}

constexpr double kMinDecayOverSigma = 0.5;
// A rim much shorter than the blur is a line (the line term); lambda >= 0.3 sigma also keeps
// exp(sigma^2 / (2 lambda^2)) far from overflow.
double ClampLambda(double lambda, double sigma) { return std::clamp(lambda, kMinDecayOverSigma * sigma, 8.0); }

}  // namespace

EdgeProfileFit FitEdgeProfile(std::span<const double> t, std::span<const double> value,
                              std::span<const double> weight, const EdgeProfileOptions& options) {
  SEMVIS_CHECK(t.size() == value.size() && t.size() == weight.size(),
               "edge profile: " << t.size() << " positions, " << value.size() << " values, " << weight.size() << " weights");
  SEMVIS_CHECK(options.Check(), "edge profile options: " << options.Problem());
  EdgeProfileFit fit;
  if (t.size() < 12) return fit;
  double best_offset = 0, best_sigma = 1, best_lambda = 1, best = INFINITY;
  // A grid first: the objective has a valley along the line-versus-offset direction.
  constexpr double kSigmas[] = {0.5, 0.7, 0.9, 1.1, 1.3, 1.6, 2.0, 2.5};
  constexpr double kLambdas[] = {0.2, 0.35, 0.6, 1.0, 1.6, 2.5, 4.0};
  const int steps = static_cast<int>(std::ceil(options.max_offset_px / 0.1));
  for (double sigma : kSigmas) {
    for (double lambda : kLambdas) {
      const double l = ClampLambda(lambda, sigma);
      for (int k = -steps; k <= steps; ++k) {
        const double offset = 0.1 * k;
        const double sse = SolveLinear(t, value, weight, offset, sigma, l, options.line).sse;
        if (sse < best) best = sse, best_offset = offset, best_sigma = sigma, best_lambda = l;
      }
    }
  }
  // Then a pattern search in (offset, sigma, log lambda), halving the steps until 1e-4 px.
  double step[3] = {0.05, 0.1, 0.25};
  while (step[0] > 1e-4) {
    bool improved = false;
    for (int d = 0; d < 3; ++d) {
      for (double sign : {-1.0, 1.0}) {
        double x[3] = {best_offset, best_sigma, std::log(best_lambda)};
        x[d] += sign * step[d];
        x[1] = std::clamp(x[1], 0.3, 4.0);
        const double l = ClampLambda(std::exp(x[2]), x[1]);
        if (std::abs(x[0]) > options.window_px - 1) continue;
        const double sse = SolveLinear(t, value, weight, x[0], x[1], l, options.line).sse;
        if (sse < best) best = sse, best_offset = x[0], best_sigma = x[1], best_lambda = l, improved = true;
      }
    }
    if (!improved) {
      for (double& s : step) s *= 0.5;
    }
  }
  const ProfileSolution solution = SolveLinear(t, value, weight, best_offset, best_sigma, best_lambda, options.line);
  double weight_sum = 0.0;
  for (double w : weight) weight_sum += w;
  fit.offset_px = best_offset;
  fit.sigma_px = best_sigma;
  fit.rim_decay_px = best_lambda;
  fit.base = solution.coefficients[0];
  fit.step = solution.coefficients[1];
  fit.rim = solution.coefficients[2];
  fit.line = solution.coefficients[3] * best_sigma * 2.5066282746310002;  // area of the line
  fit.rms = weight_sum > 0 ? std::sqrt(solution.sse / weight_sum) : INFINITY;
  fit.fitted = std::isfinite(solution.sse);
  const double s = std::abs(fit.step);
  const bool feature = fit.rim >= options.min_feature_ratio * s ||
                       std::abs(fit.line) >= options.min_feature_ratio * s * fit.sigma_px;
  fit.sem_profile = fit.fitted && s > 0 && fit.rms <= options.max_fit_rms * s && feature &&
                    std::abs(fit.offset_px) <= options.max_offset_px;
  return fit;
}

double EvaluateEdgeProfile(const EdgeProfileFit& fit, double t) {
  const std::array<double, 4> f = ProfileBasis(t - fit.offset_px, fit.sigma_px, fit.rim_decay_px);
  return fit.base * f[0] + fit.step * f[1] + fit.rim * f[2] + fit.line / (fit.sigma_px * 2.5066282746310002) * f[3];
}

EdgeProfileAccumulator::EdgeProfileAccumulator(const EdgeProfileOptions& options) : options_(options) {
  const int half = static_cast<int>(std::lround(options.window_px / options.bin_px));
  sum_.assign(3 * (2 * half + 1), 0.0);  // per bin: sum of values, of positions, count
}

void EdgeProfileAccumulator::AddPixels(const ImageView<float>& image, const Eigen::Vector2d& pixel,
                                       const Eigen::Vector2d& normal, double peak_px, int body_side,
                                       bool grazing_wall) {
  if (body_side == 0) return;
  const int bins = static_cast<int>(sum_.size() / 3);
  const int half = bins / 2;
  const double window = options_.window_px;
  const double reach = window + std::abs(peak_px) + 1.0;
  const int u0 = static_cast<int>(std::floor(pixel.x() - reach));
  const int u1 = static_cast<int>(std::ceil(pixel.x() + reach));
  const int v0 = static_cast<int>(std::floor(pixel.y() - reach));
  const int v1 = static_cast<int>(std::ceil(pixel.y() + reach));
  if (u0 < 0 || v0 < 0 || u1 >= image.width() || v1 >= image.height()) return;
  // This sample's pixels, then its own far levels on either side: the substrate's texture and
  // the body's shading change the levels from sample to sample, and samples at different
  // sub-pixel phases fill different bins, so unnormalised means would mix levels into the shape.
  points_.clear();
  double lo = 0, hi = 0;
  int n_lo = 0, n_hi = 0;
  for (int v = v0; v <= v1; ++v) {
    for (int u = u0; u <= u1; ++u) {
      const double du = u - pixel.x(), dv = v - pixel.y();
      if (std::abs(-du * normal.y() + dv * normal.x()) > 0.5) continue;  // along the edge
      const double t = body_side * (du * normal.x() + dv * normal.y() - peak_px);
      if (std::abs(t) > window + 0.5 * options_.bin_px) continue;
      const double value = image(u, v);
      points_.push_back({t, value});
      if (t < -0.5 * window) lo += value, ++n_lo;
      if (t > 0.5 * window) hi += value, ++n_hi;
    }
  }
  if (n_lo < 2 || n_hi < 2) return;
  lo /= n_lo;
  hi /= n_hi;
  if (!(std::abs(hi - lo) > 1e-6)) return;
  for (const std::pair<double, double>& p : points_) {
    const long b = std::lround(p.first / options_.bin_px) + half;
    if (b < 0 || b >= bins) continue;
    sum_[3 * b] += (p.second - lo) / (hi - lo);
    sum_[3 * b + 1] += p.first;
    sum_[3 * b + 2] += 1.0;
  }
  ++samples_;
  grazing_ += grazing_wall ? 1 : 0;
}

void EdgeProfileAccumulator::Merge(const EdgeProfileAccumulator& other) {
  SEMVIS_CHECK(other.sum_.size() == sum_.size(), "edge profiles of different windows");
  for (std::size_t i = 0; i < sum_.size(); ++i) sum_[i] += other.sum_[i];
  samples_ += other.samples_;
  grazing_ += other.grazing_;
}

void EdgeProfileAccumulator::MeanProfile(std::vector<double>* t, std::vector<double>* value,
                                         std::vector<double>* weight) const {
  t->clear();
  value->clear();
  weight->clear();
  for (std::size_t b = 0; b + 2 < sum_.size(); b += 3) {
    if (sum_[b + 2] == 0) continue;
    value->push_back(sum_[b] / sum_[b + 2]);
    t->push_back(sum_[b + 1] / sum_[b + 2]);
    weight->push_back(sum_[b + 2]);
  }
}

EdgeProfileFit EdgeProfileAccumulator::Fit() const {
  std::vector<double> t, y, w;
  MeanProfile(&t, &y, &w);
  EdgeProfileFit fit;
  EdgeProfileOptions options = options_;
  options.line = options_.line && 2 * grazing_ > samples_;
  if (samples_ >= options_.min_samples) fit = FitEdgeProfile(t, y, w, options);
  if (!fit.fitted) fit = EdgeProfileFit{};
  fit.samples = samples_;
  return fit;
}

void EdgeProfileCalibration::Reset(std::span<const int> edges_per_body, const EdgeProfileOptions& options) {
  SEMVIS_CHECK(options.Check(), "edge profile options: " << options.Problem());
  options_ = options;
  edges_.assign(edges_per_body.size(), {});
  fits_.assign(edges_per_body.size(), {});
  for (std::size_t b = 0; b < edges_per_body.size(); ++b) {
    edges_[b].assign(edges_per_body[b], EdgeProfileAccumulator(options));
    fits_[b].assign(edges_per_body[b], EdgeProfileFit{});
  }
  calibrated_ = false;
}

void EdgeProfileCalibration::Add(const ImageView<float>& image, const EdgeSample& sample,
                                 const EdgeObservation& observation) {
  if (!observation.found || sample.body_side == 0 || sample.edge < 0) return;
  edges_[sample.body][sample.edge].AddPixels(image, sample.pixel, sample.normal, observation.distance_px,
                                             sample.body_side, sample.grazing_wall);
}

void EdgeProfileCalibration::Fit() {
  for (std::size_t b = 0; b < edges_.size(); ++b) {
    // The body's pooled profile stands in for edges with too few samples of their own.
    EdgeProfileAccumulator pooled(options_);
    bool small = false;
    for (std::size_t e = 0; e < edges_[b].size(); ++e) {
      const EdgeProfileAccumulator& a = edges_[b][e];
      if (a.samples() >= options_.min_samples) fits_[b][e] = a.Fit();
      small = small || (a.samples() > 0 && a.samples() < options_.min_samples);
      pooled.Merge(a);
    }
    if (!small) continue;
    const EdgeProfileFit fit = pooled.Fit();
    for (std::size_t e = 0; e < edges_[b].size(); ++e) {
      const int n = edges_[b][e].samples();
      if (n > 0 && n < options_.min_samples) fits_[b][e] = fit;
    }
  }
  calibrated_ = true;
}

double EdgeProfileCalibration::Offset(const EdgeSample& sample) const {
  if (!calibrated_ || sample.body_side == 0 || sample.edge < 0) return 0.0;
  const EdgeProfileFit& fit = fits_[sample.body][sample.edge];
  return fit.sem_profile ? sample.body_side * fit.offset_px : 0.0;
}

}  // namespace semvis
