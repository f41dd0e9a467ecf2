// Light Gaussian pre-smoothing of the tracker's input image ("lightly smoothed image", thesis
// sec. 4.2): a separable, normalised kernel, borders clamped, counts scaled to 0..1.
//
// SmoothCounts is the per-frame cost of the tracker (a 512x512 image per Track call), so it
// is written for speed: each row is widened to float once with `radius` clamped pixels on
// either side, then both passes run tap by tap over whole rows (loops the compiler
// vectorises) with no clamping inside. Every output is summed in the same tap order as the
// plain clamped convolution, so it equals SmoothCountsReference exactly.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "semvis/core/image.h"

namespace semvis {

// Normalised taps k[-r..r], r = ceil(3 sigma); sigma == 0 gives the single tap {1}.
std::vector<float> GaussianKernel(double sigma_px);

// out = scale * (K_v * (K_h * image)), clamped borders. `row_scratch` and `scratch` are reused
// (no allocation once they have grown to the image's size). The kernel has odd length.
void SmoothCounts(const ImageView<std::uint16_t>& image, std::span<const float> kernel,
                  float scale, std::vector<float>* row_scratch, ImageF32* scratch, ImageF32* out);

// The same on a partial scan (ScanResult::mask, non-zero where scanned): outputs are computed
// only at scanned pixels, and equal SmoothCounts's there (same inputs, unscanned pixels
// included, same tap order); the rest of `out` keeps what it held. Kernels up to 63 taps.
// An ROI frame scans a few percent of the image, and smoothing all of it was most of the
// tracker's time per ROI frame. `spans` is reused scratch.
void SmoothCountsScanned(const ImageView<std::uint16_t>& image, const ImageView<std::uint8_t>& mask,
                         std::span<const float> kernel, float scale, std::vector<float>* row_scratch,
                         std::vector<int>* spans, ImageF32* scratch, ImageF32* out);

// The same by the textbook loop (clamp every tap); for tests.
void SmoothCountsReference(const ImageView<std::uint16_t>& image, std::span<const float> kernel,
                           float scale, ImageF32* out);

}  // namespace semvis
