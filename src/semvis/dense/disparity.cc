#include "semvis/dense/disparity.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {

namespace {

cv::Mat Wrap(const ImageU8& image) {
  return cv::Mat(image.height(), image.width(), CV_8U, const_cast<std::uint8_t*>(image.data()));
}
cv::Mat Wrap(const ImageF32& image) {
  return cv::Mat(image.height(), image.width(), CV_32F, const_cast<float*>(image.data()));
}
template <typename T>
Image<T> ToImage(const cv::Mat& mat) {
  Image<T> image(mat.cols, mat.rows);
  mat.copyTo(cv::Mat(mat.rows, mat.cols, mat.type(), image.data()));
  return image;
}

cv::Mat Warp(const cv::Mat& image, const Eigen::Matrix3d& h, cv::Size size, int interpolation) {
  cv::Mat m(3, 3, CV_64F);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m.at<double>(i, j) = h(i, j);
  cv::Mat out;
  if (h(2, 0) == 0 && h(2, 1) == 0 && h(2, 2) == 1) {
    cv::warpAffine(image, out, m.rowRange(0, 2), size, interpolation, cv::BORDER_CONSTANT, 0);
  } else {
    cv::warpPerspective(image, out, m, size, interpolation, cv::BORDER_CONSTANT, 0);
  }
  return out;
}

cv::Mat BoxSum(const cv::Mat& x, int radius) {
  cv::Mat out;
  cv::boxFilter(x, out, CV_32F, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1), false,
                cv::BORDER_CONSTANT);
  return out;
}

// SGBM disparities (float pixels, NaN none) of left against right.
cv::Mat Sgbm(const cv::Mat& left, const cv::Mat& right, int min_disparity, int num_disparities,
             const DenseOptions& o) {
  const int area = o.block_size * o.block_size;
  cv::Ptr<cv::StereoSGBM> sgbm = cv::StereoSGBM::create(
      min_disparity, num_disparities, o.block_size, o.p1 * area, o.p2 * area, -1, 63,
      o.uniqueness_ratio, o.speckle_window, o.speckle_range_px, cv::StereoSGBM::MODE_SGBM);
  cv::Mat raw;
  sgbm->compute(left, right, raw);
  cv::Mat d(raw.size(), CV_32F);
  const short invalid = static_cast<short>((min_disparity - 1) * 16);
  for (int y = 0; y < raw.rows; ++y) {
    const short* in = raw.ptr<short>(y);
    float* out = d.ptr<float>(y);
    for (int x = 0; x < raw.cols; ++x)
      out[x] = in[x] <= invalid ? std::numeric_limits<float>::quiet_NaN() : in[x] / 16.0f;
  }
  return d;
}

struct Sums {
  cv::Mat ge, gg, ee, n;
};

// Window sums of the linearised residual at disparities d (NaN: not counted).
Sums ResidualSums(const cv::Mat& a, const cv::Mat& b, const cv::Mat& gx_b, const cv::Mat& d,
                  int radius) {
  cv::Mat map_x(d.size(), CV_32F), map_y(d.size(), CV_32F), w(d.size(), CV_32F);
  for (int y = 0; y < d.rows; ++y) {
    const float* dd = d.ptr<float>(y);
    float* mx = map_x.ptr<float>(y);
    float* my = map_y.ptr<float>(y);
    float* ww = w.ptr<float>(y);
    for (int x = 0; x < d.cols; ++x) {
      const bool ok = std::isfinite(dd[x]);
      mx[x] = ok ? x - dd[x] : -1e4f;
      my[x] = static_cast<float>(y);
      ww[x] = ok ? 1.0f : 0.0f;
    }
  }
  cv::Mat bw, gw;
  cv::remap(b, bw, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_CONSTANT, 0);
  cv::remap(gx_b, gw, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_CONSTANT, 0);
  cv::Mat e = (a - bw).mul(w);
  cv::Mat g = gw.mul(w);
  return {BoxSum(g.mul(e), radius), BoxSum(g.mul(g), radius), BoxSum(e.mul(e), radius),
          BoxSum(w, radius)};
}

}  // namespace

ImageF32 LocalNormalize(const ImageU8& image, int radius_px) {
  SEMVIS_CHECK(radius_px >= 1, "normalisation radius must be >= 1, got " << radius_px);
  cv::Mat f;
  Wrap(image).convertTo(f, CV_32F);
  const cv::Size k(2 * radius_px + 1, 2 * radius_px + 1);
  cv::Mat mean, sq;
  cv::boxFilter(f, mean, CV_32F, k, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  cv::boxFilter(f.mul(f), sq, CV_32F, k, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  cv::Mat var = cv::max(sq - mean.mul(mean), 0.0) + 1.0;
  cv::Mat sd;
  cv::sqrt(var, sd);
  return ToImage<float>((f - mean) / sd);
}

ImageU8 RankTransform(const ImageU8& image, int radius_px) {
  SEMVIS_CHECK(radius_px >= 1 && radius_px <= 7, "rank radius must be in [1, 7], got " << radius_px);
  const cv::Mat src = Wrap(image);
  cv::Mat padded;
  cv::copyMakeBorder(src, padded, radius_px, radius_px, radius_px, radius_px, cv::BORDER_REFLECT);
  cv::Mat count = cv::Mat::zeros(src.size(), CV_8U), less;
  for (int dy = -radius_px; dy <= radius_px; ++dy) {
    for (int dx = -radius_px; dx <= radius_px; ++dx) {
      if (dx == 0 && dy == 0) continue;
      const cv::Mat shifted = padded(cv::Rect(radius_px + dx, radius_px + dy, src.cols, src.rows));
      cv::compare(shifted, src, less, cv::CMP_LT);  // 255 where darker
      cv::add(count, cv::Scalar(1), count, less);
    }
  }
  return ToImage<std::uint8_t>(count);
}

FilteredImage FilterImage(const ImageU8& image, const DenseOptions& options) {
  FilteredImage out;
  out.normalized = LocalNormalize(image, options.prefilter_radius_px);
  switch (options.prefilter) {
    case DensePrefilter::kNone:
      out.sgbm = image;
      break;
    case DensePrefilter::kLocalNormalization: {
      cv::Mat u8;
      Wrap(out.normalized).convertTo(u8, CV_8U, 32.0, 128.0);  // +-4 sigma, saturating
      out.sgbm = ToImage<std::uint8_t>(u8);
      break;
    }
    case DensePrefilter::kRank:
      out.sgbm = RankTransform(image, std::min(options.prefilter_radius_px, 7));
      break;
  }
  return out;
}

RectifiedPair WarpPair(const FilteredImage& a, const FilteredImage& b,
                       const Rectification& rectification) {
  const cv::Size size(rectification.width, rectification.height);
  RectifiedPair out;
  const auto mask = [&](const FilteredImage& f, const Eigen::Matrix3d& h) {
    cv::Mat inside(f.sgbm.height(), f.sgbm.width(), CV_8U, cv::Scalar(255));
    cv::Mat warped = Warp(inside, h, size, cv::INTER_NEAREST);
    // Two pixels off the border: the linear interpolation there mixes in the black outside.
    cv::erode(warped, warped, cv::Mat::ones(5, 5, CV_8U));
    return ToImage<std::uint8_t>(warped);
  };
  out.a = ToImage<std::uint8_t>(Warp(Wrap(a.sgbm), rectification.rectified_from_a, size, cv::INTER_LINEAR));
  out.b = ToImage<std::uint8_t>(Warp(Wrap(b.sgbm), rectification.rectified_from_b, size, cv::INTER_LINEAR));
  out.a_normalized =
      ToImage<float>(Warp(Wrap(a.normalized), rectification.rectified_from_a, size, cv::INTER_LINEAR));
  out.b_normalized =
      ToImage<float>(Warp(Wrap(b.normalized), rectification.rectified_from_b, size, cv::INTER_LINEAR));
  out.a_mask = mask(a, rectification.rectified_from_a);
  out.b_mask = mask(b, rectification.rectified_from_b);
  return out;
}

DisparityMap MatchPair(const RectifiedPair& pair, int min_disparity, int num_disparities,
                       const DenseOptions& o) {
  SEMVIS_CHECK(o.Check(), o.Problem());
  SEMVIS_CHECK(num_disparities > 0 && num_disparities % 16 == 0,
               "num_disparities must be a positive multiple of 16, got " << num_disparities);
  const cv::Mat a = Wrap(pair.a), b = Wrap(pair.b);
  const cv::Mat a_mask = Wrap(pair.a_mask), b_mask = Wrap(pair.b_mask);
  DisparityMap out;
  out.pixels = cv::countNonZero(a_mask);
  cv::Mat d_ab = Sgbm(a, b, min_disparity, num_disparities, o);
  // Right against left on the mirrored images: the mirrored pair has the same disparities.
  cv::Mat a_flip, b_flip, d_ba;
  cv::flip(a, a_flip, 1);
  cv::flip(b, b_flip, 1);
  cv::flip(Sgbm(b_flip, a_flip, min_disparity, num_disparities, o), d_ba, 1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int y = 0; y < d_ab.rows; ++y) {
    float* d = d_ab.ptr<float>(y);
    const float* dr = d_ba.ptr<float>(y);
    for (int x = 0; x < d_ab.cols; ++x) {
      if (!std::isfinite(d[x]) || !a_mask.at<std::uint8_t>(y, x)) {
        d[x] = nan;
        continue;
      }
      const int xb = static_cast<int>(std::lround(x - d[x]));
      if (xb < 0 || xb >= d_ab.cols || !b_mask.at<std::uint8_t>(y, xb)) {
        d[x] = nan;
        continue;
      }
      ++out.sgbm_valid;
      if (!std::isfinite(dr[xb]) || std::abs(dr[xb] - d[x]) > o.lr_max_diff_px) {
        d[x] = nan;
        continue;
      }
      ++out.lr_consistent;
    }
  }
  // Sub-pixel refinement on the normalised images.
  const cv::Mat an = Wrap(pair.a_normalized), bn = Wrap(pair.b_normalized);
  cv::Mat gx_b;
  cv::Sobel(bn, gx_b, CV_32F, 1, 0, 1, 0.5);  // (B(x+1) - B(x-1)) / 2
  const cv::Mat d_start = d_ab.clone();
  cv::Mat d = d_ab;
  for (int it = 0; it < o.refine_iterations; ++it) {
    const Sums s = ResidualSums(an, bn, gx_b, d, o.refine_radius_px);
    for (int y = 0; y < d.rows; ++y) {
      float* dd = d.ptr<float>(y);
      for (int x = 0; x < d.cols; ++x) {
        if (!std::isfinite(dd[x])) continue;
        const float gg = s.gg.at<float>(y, x);
        if (!(gg > 0)) {
          dd[x] = nan;
          continue;
        }
        dd[x] -= s.ge.at<float>(y, x) / gg;
      }
    }
  }
  const Sums s = ResidualSums(an, bn, gx_b, d, o.refine_radius_px);
  cv::Mat sigma(d.size(), CV_32F, cv::Scalar(nan));
  std::vector<float> sigmas;
  for (int y = 0; y < d.rows; ++y) {
    float* dd = d.ptr<float>(y);
    for (int x = 0; x < d.cols; ++x) {
      if (!std::isfinite(dd[x])) continue;
      const float gg = s.gg.at<float>(y, x), n = s.n.at<float>(y, x);
      const float ge = s.ge.at<float>(y, x), ee = s.ee.at<float>(y, x);
      const float var = n > 1 && gg > 0 ? std::max(ee - ge * ge / gg, 0.0f) / (n - 1) / gg : INFINITY;
      const float sd = std::sqrt(var);
      if (std::abs(dd[x] - d_start.at<float>(y, x)) > o.max_refine_step_px ||
          !(sd <= o.max_disparity_sigma_px)) {
        dd[x] = nan;
        continue;
      }
      sigma.at<float>(y, x) = sd;
      sigmas.push_back(sd);
    }
  }
  out.refined = static_cast<long>(sigmas.size());
  if (!sigmas.empty()) {
    std::nth_element(sigmas.begin(), sigmas.begin() + sigmas.size() / 2, sigmas.end());
    out.median_sigma_px = sigmas[sigmas.size() / 2];
  }
  out.disparity = ToImage<float>(d);
  out.sigma = ToImage<float>(sigma);
  return out;
}

}  // namespace semvis
