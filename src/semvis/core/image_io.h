// Reading and writing plain image files (PNG, PGM, TIFF, JPEG) through OpenCV.
//
// Colour and palette files are converted to one grey channel (vendor TIFFs are often
// palette or RGB images of grey data). SEM metadata in TIFF tags is read by
// semvis/microscope/sem_tiff.h, not here. Writes are atomic (temp file plus rename).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "semvis/core/image.h"

namespace semvis {

// Size limits for reading any image file, checked on the header before any pixel is decoded:
// at most max_pixels pixels (default kDefaultMaxImagePixels = 16384 x 16384, 512 MB as 16-bit;
// the environment variable SEMVIS_MAX_IMAGE_PIXELS sets another, read once) and
// kMaxSemImageSide pixels a side.
inline constexpr std::int64_t kDefaultMaxImagePixels = std::int64_t{1} << 28;
inline constexpr std::uint32_t kMaxSemImageSide = 1u << 16;
// SEMVIS_MAX_IMAGE_PIXELS when set (InvalidArgument unless a positive integer), else the default.
std::int64_t DefaultMaxImagePixels();
// Throws IoError naming `source` when width x height is empty or over the limits.
void CheckImageSize(std::int64_t width, std::int64_t height, std::int64_t max_pixels,
                    std::string_view source);

struct GrayImage {
  ImageU16 pixels;    // grey values, 8-bit files keep their 0..255 range
  int bit_depth = 8;  // 8 or 16: the file's own depth
};

// Throws IoError naming the file when it is missing, unreadable, empty, over the size limits
// (from its header, before decoding), truncated or corrupt; libpng's and libjpeg's messages are
// folded into that one line (core/image_codecs.h).
GrayImage ReadGrayImage(const std::filesystem::path& path,
                        std::int64_t max_pixels = DefaultMaxImagePixels());
// ReadGrayImage on a file's bytes in memory; `source` names them in messages.
GrayImage DecodeGrayImage(std::string bytes, std::string_view source,
                          std::int64_t max_pixels = DefaultMaxImagePixels());

// Scales a grey image to float, 0..1 over the file's bit depth.
ImageF32 ToFloat(const GrayImage& image);

// The format follows the extension (.png, .pgm, .tif, .tiff, .jpg).
void WriteImage(const std::filesystem::path& path, const ImageU8& image);
void WriteImage(const std::filesystem::path& path, const ImageU16& image);
void WriteImage(const std::filesystem::path& path, const ImageRgb8& image);

}  // namespace semvis
