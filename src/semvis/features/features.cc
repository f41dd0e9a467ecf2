#include "semvis/features/features.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <iomanip>
#include <mutex>
#include <sstream>
#include <thread>

#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "semvis/core/check.h"
#include "semvis/core/log.h"

namespace semvis {

bool FeatureOptions::Check() const {
  const auto decimate_ok = [](int d) { return d == 0 || d == 1 || d == 2; };
  return (sift || akaze) && max_sift >= 0 && max_akaze >= 0 && sift_contrast_threshold > 0 &&
         akaze_threshold > 0 && decimate_ok(sift_decimate) && decimate_ok(akaze_decimate) &&
         decimate_min_side_px >= 1 && sift_decimated_sigma > 0 &&
         decimated_threshold_factor > 0 && threads >= 0 && max_size_ratio >= 0;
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

// Where a keypoint detected at x on the pyrDown image lies on the input: pyrDown's pixel i is
// centred on input pixel 2i, so x_in = 2 x + offset. SIFT reports positions on its doubled image
// (INTER_LINEAR_EXACT, pixel j centred on j / 2 - 1/4) divided by two, 1/4 px off the pixel
// centres; the offset keeps that convention of the undecimated path, so keypoints of both
// paths coincide (features_test.cc). AKAZE works on the image's own grid (offset 0).
constexpr float kSiftDecimatedOffsetPx = -0.25f;
// OpenCV's defaults (Lowe 2004).
constexpr double kSiftEdgeThreshold = 10.0;
constexpr double kSiftSigma = 1.6;

// Drops the keypoints (and descriptor rows) larger than max_ratio times the median size;
// FeatureOptions::max_size_ratio says why. The ratio is scale-free, so decimated sizes do.
template <class T>
void DropLarge(DetectorOutput<T>& out, double max_ratio, int width) {
  if (max_ratio <= 0 || out.keypoints.empty()) return;
  std::vector<float> sizes;
  for (const cv::KeyPoint& k : out.keypoints) sizes.push_back(k.size);
  std::nth_element(sizes.begin(), sizes.begin() + sizes.size() / 2, sizes.end());
  const double limit = max_ratio * sizes[sizes.size() / 2];
  std::size_t kept = 0;
  for (std::size_t i = 0; i < out.keypoints.size(); ++i) {
    if (out.keypoints[i].size > limit) continue;
    out.keypoints[kept] = out.keypoints[i];
    std::copy_n(out.descriptors.begin() + static_cast<std::ptrdiff_t>(i * width), width,
                out.descriptors.begin() + static_cast<std::ptrdiff_t>(kept * width));
    ++kept;
  }
  out.keypoints.resize(kept);
  out.descriptors.resize(kept * static_cast<std::size_t>(width));
}

template <class T>
DetectorOutput<T> Detect(const cv::Ptr<cv::Feature2D>& detector, const cv::Mat& full,
                         bool decimate, float offset_px, int max_count, double max_size_ratio,
                         int width) {
  DetectorOutput<T> out;
  cv::Mat mat = full;
  if (decimate) cv::pyrDown(full, mat);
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
  DropLarge(out, max_size_ratio, width);
  if (decimate) {
    for (cv::KeyPoint& k : out.keypoints) {
      k.pt = k.pt * 2.0f + cv::Point2f(offset_px, offset_px);
      k.size *= 2.0f;
    }
  }
  return out;
}

bool Decimate(int setting, const ImageU8& image, const FeatureOptions& options) {
  if (setting != 0) return setting == 2;
  return std::min(image.width(), image.height()) >= options.decimate_min_side_px;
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
    const bool decimate = Decimate(options.sift_decimate, image, options);
    const double factor = decimate ? options.decimated_threshold_factor : 1.0;
    sift = Detect<float>(cv::SIFT::create(0, 3, factor * options.sift_contrast_threshold,
                                          kSiftEdgeThreshold,
                                          decimate ? options.sift_decimated_sigma : kSiftSigma),
                         mat, decimate, kSiftDecimatedOffsetPx, options.max_sift, options.max_size_ratio,
                         FrameFeatures::kSiftDims);
  };
  std::exception_ptr akaze_error;
  const auto run_akaze = [&] {
    try {
      const bool decimate = Decimate(options.akaze_decimate, image, options);
      const double factor = decimate ? options.decimated_threshold_factor : 1.0;
      akaze = Detect<std::uint8_t>(
          cv::AKAZE::create(cv::AKAZE::DESCRIPTOR_MLDB, 0, 3,
                            static_cast<float>(factor * factor * options.akaze_threshold)),
          mat, decimate, 0.0f, options.max_akaze, options.max_size_ratio,
          FrameFeatures::kAkazeBytes);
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

std::vector<FrameFeatures> DetectSeriesFeatures(const std::vector<ImageU8>& images,
                                                const FeatureOptions& options) {
  SEMVIS_CHECK(options.Check(), "DetectSeriesFeatures: invalid FeatureOptions");
  const auto start = std::chrono::steady_clock::now();
  const int n = static_cast<int>(images.size());
  const int threads = std::max(
      1, std::min(n, options.threads > 0
                         ? options.threads
                         : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()))));
  // With frames in parallel the cores are busy already; a detector thread per frame would only
  // add switching.
  FeatureOptions frame_options = options;
  if (threads > 1) frame_options.parallel = false;
  std::vector<FrameFeatures> features(n);
  std::atomic<int> next{0};
  std::atomic<long> done{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  const auto work = [&] {
    for (int i = next++; i < n; i = next++) {
      try {
        features[i] = DetectFeatures(images[i], frame_options);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
      }
      LogProgress("features", ++done, n);
    }
  };
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
  EndProgress();
  if (error) std::rethrow_exception(error);
  long sift = 0, akaze = 0;
  for (const FrameFeatures& f : features) {
    sift += f.num_sift;
    akaze += f.num_akaze;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::ostringstream line;
  line << "features: " << n << " images, " << sift << " SIFT + " << akaze
       << " AKAZE keypoints, " << threads << " thread(s) in " << std::fixed
       << std::setprecision(2) << seconds << " s";
  LogInfo(line.str());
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
