#include "semvis/track/smoothing.h"

#include <algorithm>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

void EnsureSize(int width, int height, ImageF32* image) {
  // Resize() refills every pixel; a steady stream of same-sized frames needs no refill.
  if (image->width() != width || image->height() != height) image->Resize(width, height);
}

}  // namespace

std::vector<float> GaussianKernel(double sigma_px) {
  SEMVIS_CHECK(std::isfinite(sigma_px) && sigma_px >= 0, "smoothing sigma must be >= 0, got " << sigma_px);
  const int radius = static_cast<int>(std::ceil(3.0 * sigma_px));
  std::vector<float> kernel(2 * radius + 1, 0.0f);
  double sum = 0.0;
  for (int i = -radius; i <= radius; ++i) {
    const double w = sigma_px > 0 ? std::exp(-0.5 * i * i / (sigma_px * sigma_px)) : 1.0;
    kernel[i + radius] = static_cast<float>(w);
    sum += w;
  }
  for (float& k : kernel) k = static_cast<float>(k / sum);
  return kernel;
}

void SmoothCounts(const ImageView<std::uint16_t>& image, std::span<const float> kernel,
                  float scale, std::vector<float>* row_scratch, ImageF32* scratch, ImageF32* out) {
  SEMVIS_CHECK(kernel.size() % 2 == 1, "smoothing kernel must have odd length");
  const int w = image.width(), h = image.height();
  const int radius = static_cast<int>(kernel.size() / 2);
  const int taps = static_cast<int>(kernel.size());
  EnsureSize(w, h, scratch);
  EnsureSize(w, h, out);
  if (w == 0 || h == 0) return;
  row_scratch->resize(static_cast<std::size_t>(w) + 2 * radius);
  float* padded = row_scratch->data();
  for (int v = 0; v < h; ++v) {
    const std::uint16_t* in = image.row(v);
    for (int j = 0; j < w + 2 * radius; ++j) padded[j] = static_cast<float>(in[std::clamp(j - radius, 0, w - 1)]);
    float* o = scratch->row(v);
    std::fill(o, o + w, 0.0f);
    for (int t = 0; t < taps; ++t) {
      const float kt = kernel[t];
      const float* p = padded + t;
      for (int u = 0; u < w; ++u) o[u] += kt * p[u];
    }
    for (int u = 0; u < w; ++u) o[u] *= scale;
  }
  for (int v = 0; v < h; ++v) {
    float* o = out->row(v);
    std::fill(o, o + w, 0.0f);
    for (int t = 0; t < taps; ++t) {
      const float kt = kernel[t];
      const float* p = scratch->row(std::clamp(v + t - radius, 0, h - 1));
      for (int u = 0; u < w; ++u) o[u] += kt * p[u];
    }
  }
}

void SmoothCountsReference(const ImageView<std::uint16_t>& image, std::span<const float> kernel,
                           float scale, ImageF32* out) {
  const int w = image.width(), h = image.height();
  const int radius = static_cast<int>(kernel.size() / 2);
  ImageF32 tmp(w, h);
  out->Resize(w, h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      float acc = 0.0f;
      for (int i = -radius; i <= radius; ++i) {
        acc += kernel[i + radius] * static_cast<float>(image(std::clamp(u + i, 0, w - 1), v));
      }
      tmp(u, v) = acc * scale;
    }
  }
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      float acc = 0.0f;
      for (int i = -radius; i <= radius; ++i) acc += kernel[i + radius] * tmp(u, std::clamp(v + i, 0, h - 1));
      (*out)(u, v) = acc;
    }
  }
}

}  // namespace semvis
