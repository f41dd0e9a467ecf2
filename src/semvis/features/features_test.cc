#include "semvis/features/features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {
namespace {

struct Blob {
  Eigen::Vector2d xy;
  double sigma_px;
};

// Gaussian blobs (bright on a dark ground, sigma 3-6 px) on a jittered 48 px grid, sub-pixel
// centres, plus a little Gaussian noise: every blob is one SIFT / AKAZE region at a known place.
ImageU8 BlobImage(int size, std::vector<Blob>* blobs) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-8.0, 8.0), sigma(3.0, 6.0);
  std::normal_distribution<double> noise(0.0, 2.0);
  std::vector<double> value(static_cast<std::size_t>(size) * size, 40.0);
  for (double y = 32; y < size - 32; y += 48) {
    for (double x = 32; x < size - 32; x += 48) {
      const Blob b{Eigen::Vector2d(x + jitter(rng), y + jitter(rng)), sigma(rng)};
      blobs->push_back(b);
      const int r = static_cast<int>(std::ceil(4 * b.sigma_px));
      for (int v = static_cast<int>(b.xy.y()) - r; v <= static_cast<int>(b.xy.y()) + r; ++v) {
        for (int u = static_cast<int>(b.xy.x()) - r; u <= static_cast<int>(b.xy.x()) + r; ++u) {
          const double d2 = (Eigen::Vector2d(u, v) - b.xy).squaredNorm();
          value[static_cast<std::size_t>(v) * size + u] +=
              160.0 * std::exp(-d2 / (2 * b.sigma_px * b.sigma_px));
        }
      }
    }
  }
  ImageU8 image(size, size);
  for (std::size_t i = 0; i < value.size(); ++i) {
    image.data()[i] =
        static_cast<std::uint8_t>(std::clamp(std::lround(value[i] + noise(rng)), 0L, 255L));
  }
  return image;
}

// Offsets (keypoint - blob centre) of the keypoints of `type` that lie within 2 px of a blob
// centre whose sigma is within a factor 1.5 of the keypoint's (size = diameter ~ 2 x 2.5 sigma
// for OpenCV's SIFT, so the ratio is loose).
std::vector<Eigen::Vector2d> OffsetsToBlobs(const FrameFeatures& f, FeatureType type,
                                            const std::vector<Blob>& blobs) {
  std::vector<Eigen::Vector2d> offsets;
  for (const Keypoint& k : f.keypoints) {
    if (k.type != type) continue;
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector2d offset = Eigen::Vector2d::Zero();
    for (const Blob& b : blobs) {
      const double d = (k.xy - b.xy).norm();
      if (d < best) {
        best = d;
        offset = k.xy - b.xy;
      }
    }
    if (best < 2.0) offsets.push_back(offset);
  }
  return offsets;
}

Eigen::Vector2d Median(std::vector<Eigen::Vector2d> v) {
  std::vector<double> x, y;
  for (const Eigen::Vector2d& p : v) {
    x.push_back(p.x());
    y.push_back(p.y());
  }
  std::nth_element(x.begin(), x.begin() + x.size() / 2, x.end());
  std::nth_element(y.begin(), y.begin() + y.size() / 2, y.end());
  return {x[x.size() / 2], y[y.size() / 2]};
}

FeatureOptions OneDetector(FeatureType type, int decimate) {
  FeatureOptions options;
  options.sift = type == FeatureType::kSift;
  options.akaze = type == FeatureType::kAkaze;
  options.sift_decimate = options.akaze_decimate = decimate;
  return options;
}

// Detection on the pyrDown image, keypoints scaled back, finds the blobs where the full
// resolution does: the median offset to the true centres agrees within 0.1 px, and most blobs
// are found within 2 px either way.
void ExpectDecimatedPositionsAgree(FeatureType type, double expected_offset_px) {
  std::vector<Blob> blobs;
  const ImageU8 image = BlobImage(1024, &blobs);
  const std::vector<Eigen::Vector2d> full =
      OffsetsToBlobs(DetectFeatures(image, OneDetector(type, 1)), type, blobs);
  const std::vector<Eigen::Vector2d> half =
      OffsetsToBlobs(DetectFeatures(image, OneDetector(type, 2)), type, blobs);
  ASSERT_GT(full.size(), blobs.size() * 8 / 10);
  ASSERT_GT(half.size(), blobs.size() * 8 / 10);
  const Eigen::Vector2d m_full = Median(full), m_half = Median(half);
  EXPECT_NEAR(m_full.x(), expected_offset_px, 0.1);
  EXPECT_NEAR(m_full.y(), expected_offset_px, 0.1);
  EXPECT_NEAR(m_half.x(), m_full.x(), 0.1);
  EXPECT_NEAR(m_half.y(), m_full.y(), 0.1);
  double rms = 0;
  for (const Eigen::Vector2d& o : half) rms += (o - m_half).squaredNorm();
  EXPECT_LT(std::sqrt(rms / half.size()), 0.3);
}

// OpenCV's SIFT reports positions 1/4 px right of and below the centres (its doubled image);
// the decimated path keeps that convention.
TEST(Features, SiftOnDecimatedImageFindsTheSamePositions) {
  ExpectDecimatedPositionsAgree(FeatureType::kSift, 0.25);
}

TEST(Features, AkazeOnDecimatedImageFindsTheSamePositions) {
  ExpectDecimatedPositionsAgree(FeatureType::kAkaze, 0.0);
}

void ExpectSame(const FrameFeatures& a, const FrameFeatures& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.num_sift, b.num_sift);
  for (int k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a.keypoints[k].xy, b.keypoints[k].xy);
    EXPECT_EQ(a.keypoints[k].size, b.keypoints[k].size);
  }
  EXPECT_EQ(a.sift_descriptors, b.sift_descriptors);
  EXPECT_EQ(a.akaze_descriptors, b.akaze_descriptors);
}

// Decimation by default from 1024 px on the shorter side, not below.
TEST(Features, AutomaticDecimationFollowsImageSize) {
  std::vector<Blob> blobs;
  const ImageU8 large = BlobImage(1024, &blobs);
  const ImageU8 small = BlobImage(512, &blobs);
  const FeatureOptions automatic;
  FeatureOptions off = automatic, on = automatic;
  off.sift_decimate = off.akaze_decimate = 1;
  on.sift_decimate = on.akaze_decimate = 2;
  ExpectSame(DetectFeatures(large, automatic), DetectFeatures(large, on));
  ExpectSame(DetectFeatures(small, automatic), DetectFeatures(small, off));
  EXPECT_GT(DetectFeatures(small, automatic).num_akaze, 0);
}

TEST(Features, SeriesDoesNotDependOnThreadCount) {
  std::vector<Blob> blobs;
  std::vector<ImageU8> images;
  for (int i = 0; i < 3; ++i) images.push_back(BlobImage(384 + 64 * i, &blobs));
  FeatureOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const std::vector<FrameFeatures> a = DetectSeriesFeatures(images, one);
  const std::vector<FrameFeatures> b = DetectSeriesFeatures(images, two);
  ASSERT_EQ(a.size(), 3u);
  ASSERT_EQ(b.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(a[i].num_sift, 50);
    ExpectSame(a[i], b[i]);
    ExpectSame(a[i], DetectFeatures(images[i], one));
  }
}

// matching.cc's exhaustive SIFT matcher relies on this: whole numbers in [0, 255], so float dot
// products of 128 of them are exact.
TEST(Features, SiftDescriptorsAreWholeNumbersBelow256) {
  std::vector<Blob> blobs;
  const FrameFeatures f = DetectFeatures(BlobImage(512, &blobs), FeatureOptions());
  ASSERT_GT(f.num_sift, 50);
  for (float v : f.sift_descriptors) {
    ASSERT_EQ(v, std::round(v));
    ASSERT_GE(v, 0.0f);
    ASSERT_LE(v, 255.0f);
  }
}

TEST(Features, RejectsBadInput) {
  FeatureOptions options;
  options.sift_decimate = 3;
  EXPECT_FALSE(options.Check());
  options.sift_decimate = 0;
  options.threads = -1;
  EXPECT_FALSE(options.Check());
  std::vector<Blob> blobs;
  EXPECT_THROW(DetectSeriesFeatures({BlobImage(128, &blobs), ImageU8()}, {}), InvalidArgument);
}

}  // namespace
}  // namespace semvis
