#include "semvis/track/smoothing.h"

#include <algorithm>
#include <cmath>
#include <cstring>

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

// The first index >= u of row m[0, w) whose byte is zero (nonzero == true) or non-zero, 8 bytes
// at a time: on an ROI frame most of the mask is long runs, and the byte loop was 45% of the
// partial smoothing.
int SkipBytes(const std::uint8_t* m, int u, int w, bool nonzero) {
  constexpr std::uint64_t kOnes = 0x0101010101010101ull, kHigh = 0x8080808080808080ull;
  while (u + 8 <= w) {
    std::uint64_t x;
    std::memcpy(&x, m + u, 8);
    const bool has_zero = ((x - kOnes) & ~x & kHigh) != 0;
    if (nonzero ? has_zero : x != 0) break;
    u += 8;
  }
  while (u < w && (m[u] != 0) == nonzero) ++u;
  return u;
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
  // spans: row v's runs of scanned pixels [a, b] (inclusive) start at offset[v] (h + 1 offsets
  // first, then the runs as pairs). Regions side by side on a row are separate runs, so the gap
  // between them is not smoothed.
  spans->assign(static_cast<std::size_t>(h) + 1, 0);
  for (int v = 0; v < h; ++v) {
    (*spans)[v] = static_cast<int>(spans->size());
    const std::uint8_t* m = mask.row(v);
    for (int u = 0; u < w;) {
      u = SkipBytes(m, u, w, false);
      if (u == w) break;
      const int a = u;
      u = SkipBytes(m, u, w, true);
      spans->push_back(a);
      spans->push_back(u - 1);
    }
  }
  (*spans)[h] = static_cast<int>(spans->size());
  const int* runs = spans->data();
  // Horizontal pass of row v over the union of the runs of the rows within the radius (the
  // vertical pass reads exactly those columns), merged by smallest start.
  SEMVIS_CHECK(2 * radius + 1 <= 64, "smoothing kernel of " << kernel.size() << " taps is too long for a partial scan");
  for (int v = 0; v < h; ++v) {
    int done_to = -1;  // columns <= done_to of this row are computed
    // Merge the runs of rows v - r .. v + r by repeated minimum start (few rows, few runs).
    int next[64];
    const int r0 = std::max(0, v - radius), r1 = std::min(h - 1, v + radius);
    const int nrows = r1 - r0 + 1;
    for (int k = 0; k < nrows; ++k) next[k] = runs[r0 + k];
    for (;;) {
      int best = -1;
      for (int k = 0; k < nrows; ++k) {
        if (next[k] < runs[r0 + k + 1] && (best < 0 || runs[next[k]] < runs[next[best]])) best = k;
      }
      if (best < 0) break;
      int a = runs[next[best]], b = runs[next[best] + 1];
      next[best] += 2;
      a = std::max(a, done_to + 1);
      if (a > b) continue;
      SmoothRowRange(image.row(v), w, kernel, scale, a, b, row_scratch->data(), scratch->row(v));
      done_to = b;
    }
  }
  for (int v = 0; v < h; ++v) {
    for (int k = runs[v]; k < runs[v + 1]; k += 2) {
      const int c0 = runs[k], n = runs[k + 1] - runs[k] + 1;
      float* o = out->row(v) + c0;
      std::fill(o, o + n, 0.0f);
      for (std::size_t t = 0; t < kernel.size(); ++t) {
        const float kt = kernel[t];
        const float* p = scratch->row(std::clamp(v + static_cast<int>(t) - radius, 0, h - 1)) + c0;
        for (int u = 0; u < n; ++u) o[u] += kt * p[u];
      }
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
