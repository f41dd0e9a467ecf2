#include "semvis/track/smoothing.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace semvis {
namespace {

ImageU16 RandomImage(int w, int h, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> grey(0, 65535);
  ImageU16 image(w, h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) image(u, v) = static_cast<std::uint16_t>(grey(rng));
  }
  return image;
}

TEST(GaussianKernel, NormalisedSymmetricThreeSigma) {
  const std::vector<float> k = GaussianKernel(1.0);
  ASSERT_EQ(k.size(), 7u);
  double sum = 0;
  for (float x : k) sum += x;
  EXPECT_NEAR(sum, 1.0, 1e-6);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(k[i], k[6 - i]);
  EXPECT_NEAR(k[3] / k[4], std::exp(0.5), 1e-5);
  EXPECT_EQ(GaussianKernel(0.0).size(), 1u);
  EXPECT_THROW(GaussianKernel(-1.0), InvalidArgument);
}

// The fast path sums the same products in the same order as the clamped textbook loop, so
// the two agree bit for bit, at the borders too, for images narrower than the kernel as well.
TEST(SmoothCounts, EqualsClampedReference) {
  for (double sigma : {0.0, 0.7, 1.0, 2.5}) {
    const std::vector<float> k = GaussianKernel(sigma);
    for (auto [w, h] : {std::pair{64, 48}, std::pair{5, 3}, std::pair{1, 9}, std::pair{513, 2}}) {
      const ImageU16 image = RandomImage(w, h, 17 + w);
      ImageF32 fast, scratch, reference;
      std::vector<float> row;
      SmoothCounts(image.view(), k, 1.0f / 65535.0f, &row, &scratch, &fast);
      SmoothCountsReference(image.view(), k, 1.0f / 65535.0f, &reference);
      ASSERT_EQ(fast.width(), w);
      ASSERT_EQ(fast.height(), h);
      for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
          ASSERT_EQ(fast(u, v), reference(u, v)) << "sigma " << sigma << " at " << u << "," << v;
        }
      }
    }
  }
}

// On a partial scan: bit-equal to the full smoothing at every scanned pixel (regions at the
// borders, side by side on a row, one pixel wide), the rest untouched.
TEST(SmoothCountsScanned, EqualsFullSmoothingOnScannedSpans) {
  const int w = 97, h = 61;
  ImageU16 image = RandomImage(w, h, 5);
  ImageU8 mask(w, h);
  auto region = [&](int u0, int v0, int rw, int rh) {
    for (int v = v0; v < v0 + rh; ++v) {
      for (int u = u0; u < u0 + rw; ++u) mask(u, v) = 1;
    }
  };
  region(0, 0, 20, 9), region(40, 5, 30, 20), region(80, 15, 17, 46), region(10, 50, 1, 1);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      if (!mask(u, v)) image(u, v) = 0;  // as ScanResult::image
    }
  }
  for (double sigma : {0.0, 1.0, 2.5}) {
    const std::vector<float> k = GaussianKernel(sigma);
    ImageF32 full, scratch, partial(w, h), scratch2;
    std::vector<float> row;
    std::vector<int> spans;
    SmoothCounts(image.view(), k, 1.0f / 65535.0f, &row, &scratch, &full);
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) partial(u, v) = -7.0f;
    }
    SmoothCountsScanned(image.view(), mask.view(), k, 1.0f / 65535.0f, &row, &spans, &scratch2, &partial);
    int computed = 0;
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        if (mask(u, v)) {
          ASSERT_EQ(partial(u, v), full(u, v)) << "sigma " << sigma << " at " << u << "," << v;
          ++computed;
        } else {
          ASSERT_EQ(partial(u, v), -7.0f) << "sigma " << sigma << " at " << u << "," << v;
        }
      }
    }
    EXPECT_GT(computed, 1000);
  }
  ImageU8 wrong(w - 1, h);
  ImageF32 scratch, out;
  std::vector<float> row;
  std::vector<int> spans;
  EXPECT_THROW(SmoothCountsScanned(image.view(), wrong.view(), GaussianKernel(1.0), 1.0f, &row, &spans, &scratch, &out),
               InvalidArgument);
}

TEST(SmoothCounts, ConstantImageStaysConstantAndBuffersAreReused) {
  ImageU16 image(40, 30, 30000);
  ImageF32 out, scratch;
  std::vector<float> row;
  SmoothCounts(image.view(), GaussianKernel(1.0), 1.0f / 65535.0f, &row, &scratch, &out);
  const float* before = out.data();
  SmoothCounts(image.view(), GaussianKernel(1.0), 1.0f / 65535.0f, &row, &scratch, &out);
  EXPECT_EQ(out.data(), before);
  for (int v = 0; v < 30; ++v) {
    for (int u = 0; u < 40; ++u) EXPECT_NEAR(out(u, v), 30000.0 / 65535.0, 1e-6);
  }
}

}  // namespace
}  // namespace semvis
