// Local features for structure from motion (thesis sec. 5.1.1, Table 5.1): SIFT (Lowe 2004,
// cv::SIFT) and AKAZE (Alcantarilla et al. 2013, cv::AKAZE), detected separately and combined as
// a union, since different region detectors find largely disjoint regions (Table 5.1).
//
// Keypoints are in pixels, (0, 0) the centre of the top-left pixel. Descriptors are kept per
// detector: SIFT as 128 floats (matched by L2), AKAZE as 61 bytes (matched by Hamming); a
// keypoint's descriptor row is its index minus the detector's first index.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "semvis/core/image.h"

namespace semvis {

enum class FeatureType : std::uint8_t { kSift = 0, kAkaze = 1 };

struct FeatureOptions {
  bool sift = true;
  bool akaze = true;
  int max_sift = 8000;  // strongest kept; 0: all
  double sift_contrast_threshold =
      0.02;                         // OpenCV's 0.04 misses much of the low-contrast SEM texture
  double akaze_threshold = 0.0005;  // detector response threshold
  int max_akaze = 8000;             // strongest kept; 0: all
  // Keypoints larger than this times their detector's median size in the frame are dropped;
  // 0 keeps all. Why: a keypoint's localisation error grows with its scale, and on a turning
  // relief a large region spans ridges whose SE shading follows the beam, not the surface, so
  // its centre slides as the grain turns. They are ~2-3% of the keypoints (simulated pollen,
  // SIFT median diameter 2.5 px) but the worst frame's rotation error falls from 0.25 to 0.13
  // degrees without them (docs/reconstruction_results.md).
  double max_size_ratio = 3.0;
  // Detect on a 2x decimated image (cv::pyrDown) and scale the keypoints back: 1 never, 2
  // always, 0 when the shorter image side has at least `decimate_min_side_px` pixels. SIFT
  // doubles its input before the first octave, so on a decimated frame it still starts at the
  // input resolution and skips only the finest, doubled octave (4x the pixels of all others
  // together); at 1024 px and 2000x the exine grain is ~9 px, far above that octave's scales.
  int sift_decimate = 0;
  // SIFT's base blur on a decimated image, in pixels of its doubled grid (= input pixels).
  // Lowe's 1.6 there would start the search at 1.6 input px instead of the 0.8 px of the
  // undecimated path; the pyrDown image holds no detail below ~1 input px, so 1.0 searches what
  // it has: on the 1024 px pollen bench, 2,900 SIFT keypoints per frame instead of 1,750 (4,170
  // undecimated) for the same time.
  double sift_decimated_sigma = 1.0;
  // Thresholds on a decimated image: SIFT's contrast times this, AKAZE's (a Hessian determinant,
  // quadratic in contrast) times its square. pyrDown averages the pixel noise down (its 5x5
  // kernel to 0.27 of the std), so the undecimated thresholds would discard structure that now
  // stands above the noise. 0.5 on the 1024 px pollen bench: 4,800 instead of 4,100 keypoints
  // per frame, 68,000 instead of 59,000 points, mean rotation error (vs frame 0) 0.018 instead
  // of 0.020 degrees, features time within 3%.
  double decimated_threshold_factor = 0.5;
  // AKAZE has no doubled octave; decimating drops its finest octave (scales 1.6-3.2 px).
  int akaze_decimate = 0;
  int decimate_min_side_px = 1024;
  bool parallel = true;  // DetectFeatures: SIFT and AKAZE on two threads (same result either way)
  // DetectSeriesFeatures: frames on this many worker threads (0: hardware concurrency), each
  // frame's detectors one after the other; the result does not depend on the count.
  int threads = 0;
  bool Check() const;
};

struct Keypoint {
  Eigen::Vector2d xy;  // pixels
  float size = 0;      // diameter of the region, pixels
  float response = 0;
  FeatureType type = FeatureType::kSift;
};

struct FrameFeatures {
  int width = 0;
  int height = 0;
  std::vector<Keypoint> keypoints;  // SIFT first (indices [0, num_sift)), then AKAZE
  int num_sift = 0;
  int num_akaze = 0;
  std::vector<float> sift_descriptors;          // num_sift x 128, row-major
  std::vector<std::uint8_t> akaze_descriptors;  // num_akaze x kAkazeBytes, row-major
  static constexpr int kSiftDims = 128;
  static constexpr int kAkazeBytes = 61;
  int size() const { return static_cast<int>(keypoints.size()); }
};

// Detects and describes features in one grey image. Throws InvalidArgument for an empty image
// or invalid options.
FrameFeatures DetectFeatures(const ImageU8& image, const FeatureOptions& options);

// DetectFeatures for every image, frames on `options.threads` workers; logs progress and one
// line with the keypoint counts and the time. Throws InvalidArgument for an empty image or
// invalid options.
std::vector<FrameFeatures> DetectSeriesFeatures(const std::vector<ImageU8>& images,
                                                const FeatureOptions& options);

// 16-bit grey to 8 bits by a linear stretch between the low and high percentiles (of the
// pixels), so feature thresholds see the same contrast whatever the detector gain.
ImageU8 StretchToU8(const ImageU16& image, double low_percentile = 0.5,
                    double high_percentile = 99.5);

}  // namespace semvis
