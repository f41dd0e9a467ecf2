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

namespace {

// Horizontal pass of one row over output columns [c0, c1] (inclusive), tap order as SmoothCounts.
void SmoothRowRange(const std::uint16_t* in, int w, std::span<const float> kernel, float scale, int c0, int c1,
                    float* padded, float* o) {
  const int radius = static_cast<int>(kernel.size() / 2);
  const int n = c1 - c0 + 1;
  for (int j = 0; j < n + 2 * radius; ++j) padded[j] = static_cast<float>(in[std::clamp(c0 + j - radius, 0, w - 1)]);
  float* out = o + c0;
  std::fill(out, out + n, 0.0f);
  for (std::size_t t = 0; t < kernel.size(); ++t) {
    const float kt = kernel[t];
    const float* p = padded + t;
    for (int u = 0; u < n; ++u) out[u] += kt * p[u];
  }
  for (int u = 0; u < n; ++u) out[u] *= scale;
}

}  // namespace

void SmoothCountsScanned(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask,
                         std::span<const float> kernel, float scale, std::vector<float>* row_scratch,
                         std::vector<int>* spans, ImageF32* scratch, ImageF32* out) {
  SEMVIS_CHECK(kernel.size() % 2 == 1, "smoothing kernel must have odd length");
  const int w = image.width(), h = image.height();
  SEMVIS_CHECK(mask.width() == w && mask.height() == h, "mask is " << mask.width() << " x " << mask.height()
                                                                   << " px, the image " << w << " x " << h);
  const int radius = static_cast<int>(kernel.size() / 2);
  EnsureSize(w, h, scratch);
  EnsureSize(w, h, out);
  if (w == 0 || h == 0) return;
  row_scratch->resize(static_cast<std::size_t>(w) + 2 * radius);
  // spans: [first, last] scanned column of each row (first > last: none), then the columns
  // each row's horizontal pass must cover: the union over the rows within the radius.
  spans->resize(2 * static_cast<std::size_t>(h));
  int* first = spans->data();
  int* last = first + h;
  for (int v = 0; v < h; ++v) {
    const std::uint8_t* m = mask.row(v);
    int a = 0;
    while (a < w && m[a] == 0) ++a;
    int b = w - 1;
    while (b >= a && m[b] == 0) --b;
    first[v] = a;
    last[v] = b;
  }
  for (int v = 0; v < h; ++v) {
    int a = w, b = -1;
    for (int d = -radius; d <= radius; ++d) {
      const int r = v + d;
      if (r < 0 || r >= h || first[r] > last[r]) continue;
      a = std::min(a, first[r]);
      b = std::max(b, last[r]);
    }
    if (a <= b) SmoothRowRange(image.row(v), w, kernel, scale, a, b, row_scratch->data(), scratch->row(v));
  }
  for (int v = 0; v < h; ++v) {
    if (first[v] > last[v]) continue;
    const int c0 = first[v], n = last[v] - first[v] + 1;
    float* o = out->row(v) + c0;
    std::fill(o, o + n, 0.0f);
    for (std::size_t t = 0; t < kernel.size(); ++t) {
      const float kt = kernel[t];
      const float* p = scratch->row(std::clamp(v + static_cast<int>(t) - radius, 0, h - 1)) + c0;
      for (int u = 0; u < n; ++u) o[u] += kt * p[u];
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
