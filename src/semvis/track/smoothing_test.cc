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
