// Reading and writing plain image files (PNG, PGM, TIFF, JPEG) through OpenCV.
//
// Colour and palette files are converted to one grey channel (vendor TIFFs are often
// palette or RGB images of grey data). SEM metadata in TIFF tags is read by
// semvis/microscope/sem_tiff.h, not here. Writes are atomic (temp file plus rename).
#pragma once

#include <filesystem>

#include "semvis/core/image.h"

namespace semvis {

struct GrayImage {
  ImageU16 pixels;    // grey values, 8-bit files keep their 0..255 range
  int bit_depth = 8;  // 8 or 16: the file's own depth
};

// Throws IoError naming the file when it is missing, unreadable or empty.
GrayImage ReadGrayImage(const std::filesystem::path& path);

// Scales a grey image to float, 0..1 over the file's bit depth.
ImageF32 ToFloat(const GrayImage& image);

// The format follows the extension (.png, .pgm, .tif, .tiff, .jpg).
void WriteImage(const std::filesystem::path& path, const ImageU8& image);
void WriteImage(const std::filesystem::path& path, const ImageU16& image);
void WriteImage(const std::filesystem::path& path, const ImageRgb8& image);

}  // namespace semvis
