#include "semvis/sfm/features.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <thread>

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

namespace {

// One detector's keypoints and descriptor rows (row-major, `width` per row).
template <class T>
struct DetectorOutput {
  std::vector<cv::KeyPoint> keypoints;
  std::vector<T> descriptors;
};

template <class T>
DetectorOutput<T> Detect(const cv::Ptr<cv::Feature2D>& detector, const cv::Mat& mat,
                         int max_count, int width) {
  DetectorOutput<T> out;
  detector->detect(mat, out.keypoints);
  KeepStrongest(out.keypoints, max_count);
  cv::Mat descriptors;
  // compute() may drop keypoints; descriptors follow the surviving list.
  if (!out.keypoints.empty()) detector->compute(mat, out.keypoints, descriptors);
  SEMVIS_CHECK_RUNTIME(out.keypoints.empty() || descriptors.cols == width,
                       "descriptor has " << descriptors.cols << " columns, expected " << width);
  out.descriptors.resize(out.keypoints.size() * static_cast<std::size_t>(width));
  for (int i = 0; i < static_cast<int>(out.keypoints.size()); ++i) {
    const T* row = descriptors.ptr<T>(i);
    std::copy(row, row + width, out.descriptors.begin() + static_cast<std::ptrdiff_t>(i) * width);
  }
  return out;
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

  DetectorOutput<float> sift;
  DetectorOutput<std::uint8_t> akaze;
  const auto run_sift = [&] {
    sift = Detect<float>(cv::SIFT::create(0, 3, options.sift_contrast_threshold), mat,
                         options.max_sift, FrameFeatures::kSiftDims);
  };
  std::exception_ptr akaze_error;
  const auto run_akaze = [&] {
    try {
      akaze = Detect<std::uint8_t>(
          cv::AKAZE::create(cv::AKAZE::DESCRIPTOR_MLDB, 0, 3,
                            static_cast<float>(options.akaze_threshold)),
          mat, options.max_akaze, FrameFeatures::kAkazeBytes);
    } catch (...) {
      akaze_error = std::current_exception();
    }
  };
  // The two detectors are independent: with both on, AKAZE runs on a second thread.
  if (options.sift && options.akaze && options.parallel) {
    std::thread akaze_thread(run_akaze);
    try {
      run_sift();
    } catch (...) {
      akaze_thread.join();
      throw;
    }
    akaze_thread.join();
  } else {
    if (options.sift) run_sift();
    if (options.akaze) run_akaze();
  }
  if (akaze_error) std::rethrow_exception(akaze_error);

  Append(sift.keypoints, FeatureType::kSift, features.keypoints);
  Append(akaze.keypoints, FeatureType::kAkaze, features.keypoints);
  features.num_sift = static_cast<int>(sift.keypoints.size());
  features.num_akaze = static_cast<int>(akaze.keypoints.size());
  features.sift_descriptors = std::move(sift.descriptors);
  features.akaze_descriptors = std::move(akaze.descriptors);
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
