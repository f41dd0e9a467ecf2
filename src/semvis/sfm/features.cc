#include "semvis/sfm/features.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "semvis/core/check.h"

namespace semvis {

bool FeatureOptions::Check() const {
  return (sift || akaze) && max_sift >= 0 && max_akaze >= 0 && sift_contrast_threshold > 0 &&
         akaze_threshold > 0;
}

namespace {

void KeepStrongest(std::vector<cv::KeyPoint>& keypoints, int max_count) {
  if (max_count <= 0 || static_cast<int>(keypoints.size()) <= max_count) return;
  std::nth_element(
      keypoints.begin(), keypoints.begin() + max_count, keypoints.end(),
      [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
  keypoints.resize(max_count);
}

void Append(const std::vector<cv::KeyPoint>& cv_keypoints, FeatureType type,
            std::vector<Keypoint>& out) {
  for (const cv::KeyPoint& k : cv_keypoints) {
    Keypoint p;
    p.xy = Eigen::Vector2d(k.pt.x, k.pt.y);
    p.size = k.size;
    p.response = k.response;
    p.type = type;
    out.push_back(p);
  }
}

}  // namespace

FrameFeatures DetectFeatures(const ImageU8& image, const FeatureOptions& options) {
  SEMVIS_CHECK(!image.empty(), "DetectFeatures: empty image");
  SEMVIS_CHECK(options.Check(), "DetectFeatures: invalid FeatureOptions");
  const cv::Mat mat(image.height(), image.width(), CV_8UC1,
                    const_cast<std::uint8_t*>(image.data()));
  FrameFeatures features;
  features.width = image.width();
  features.height = image.height();

  if (options.sift) {
    cv::Ptr<cv::SIFT> sift = cv::SIFT::create(0, 3, options.sift_contrast_threshold);
    std::vector<cv::KeyPoint> keypoints;
    sift->detect(mat, keypoints);
    KeepStrongest(keypoints, options.max_sift);
    cv::Mat descriptors;
    if (!keypoints.empty()) sift->compute(mat, keypoints, descriptors);
    // compute() may drop keypoints; descriptors follow the surviving list.
    Append(keypoints, FeatureType::kSift, features.keypoints);
    features.num_sift = static_cast<int>(keypoints.size());
    features.sift_descriptors.resize(static_cast<std::size_t>(features.num_sift) *
                                     FrameFeatures::kSiftDims);
    for (int i = 0; i < features.num_sift; ++i) {
      const float* row = descriptors.ptr<float>(i);
      std::copy(row, row + FrameFeatures::kSiftDims,
                features.sift_descriptors.begin() +
                    static_cast<std::ptrdiff_t>(i) * FrameFeatures::kSiftDims);
    }
  }
  if (options.akaze) {
    cv::Ptr<cv::AKAZE> akaze = cv::AKAZE::create(cv::AKAZE::DESCRIPTOR_MLDB, 0, 3,
                                                 static_cast<float>(options.akaze_threshold));
    std::vector<cv::KeyPoint> keypoints;
    akaze->detect(mat, keypoints);
    KeepStrongest(keypoints, options.max_akaze);
    cv::Mat descriptors;
    if (!keypoints.empty()) akaze->compute(mat, keypoints, descriptors);
    SEMVIS_CHECK_RUNTIME(keypoints.empty() || descriptors.cols == FrameFeatures::kAkazeBytes,
                         "AKAZE descriptor has " << descriptors.cols << " bytes, expected "
                                                 << FrameFeatures::kAkazeBytes);
    Append(keypoints, FeatureType::kAkaze, features.keypoints);
    features.num_akaze = static_cast<int>(keypoints.size());
    features.akaze_descriptors.resize(static_cast<std::size_t>(features.num_akaze) *
                                      FrameFeatures::kAkazeBytes);
    for (int i = 0; i < features.num_akaze; ++i) {
      const std::uint8_t* row = descriptors.ptr<std::uint8_t>(i);
      std::copy(row, row + FrameFeatures::kAkazeBytes,
                features.akaze_descriptors.begin() +
                    static_cast<std::ptrdiff_t>(i) * FrameFeatures::kAkazeBytes);
    }
  }
  return features;
}

ImageU8 StretchToU8(const ImageU16& image, double low_percentile, double high_percentile) {
  SEMVIS_CHECK(!image.empty(), "StretchToU8: empty image");
  SEMVIS_CHECK(low_percentile >= 0 && high_percentile <= 100 && low_percentile < high_percentile,
               "StretchToU8: percentiles must satisfy 0 <= low < high <= 100, got "
                   << low_percentile << ", " << high_percentile);
  std::vector<std::uint16_t> sorted(image.data(), image.data() + image.size());
  const auto at = [&](double p) {
    const std::size_t k = std::min(sorted.size() - 1,
                                   static_cast<std::size_t>(p / 100.0 * (sorted.size() - 1) + 0.5));
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(k), sorted.end());
    return static_cast<double>(sorted[k]);
  };
  const double lo = at(low_percentile);
  const double hi = std::max(at(high_percentile), lo + 1.0);
  ImageU8 out(image.width(), image.height());
  const double gain = 255.0 / (hi - lo);
  for (std::size_t i = 0; i < image.size(); ++i) {
    const double value = (image.data()[i] - lo) * gain;
    out.data()[i] = static_cast<std::uint8_t>(std::clamp(std::lround(value), 0L, 255L));
  }
  return out;
}

}  // namespace semvis
