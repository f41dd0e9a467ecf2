// SEM image files: grey pixels plus the instrument metadata stored in TIFF tags.
//
// Metadata sources, first found wins: our own JSON ({"semvis": {...}} in ImageDescription,
// tag 270), Zeiss SmartSEM (tag 34118), FEI / Thermo Fisher (tag 34682); see sem_metadata.h
// for the parsing rules. Non-TIFF files (PNG, JPEG, PGM) are read through core/image_io.h with
// empty metadata. Palette and RGB(A) images are converted to one grey channel (palette entries
// and RGB by Rec. 601 luma, 0.299 R + 0.587 G + 0.114 B; equal channels are copied exactly).
// MinIsWhite files are inverted. 8-bit files keep their 0..255 range, 16-bit files 0..65535.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string_view>

#include "semvis/core/image.h"
#include "semvis/core/image_io.h"
#include "semvis/microscope/sem_metadata.h"

namespace semvis {

struct SemImage {
  ImageU16 pixels;
  int bit_depth = 8;     // 8 or 16: the file's own depth
  SemMetadata metadata;  // width/height are the stored image's
};

// Size limits for reading: those of core/image_io.h (kDefaultMaxImagePixels,
// SEMVIS_MAX_IMAGE_PIXELS, kMaxSemImageSide), checked on the header before any pixel is decoded;
// libtiff's own single allocations are capped at 8 bytes a pixel + 16 MB.

// Throws IoError naming the file when it is missing, not an image, over the size limits, or
// truncated / corrupt. Malformed metadata values are skipped (the field stays unknown, the
// raw text is kept).
SemImage ReadSemImage(const std::filesystem::path& path);

// The TIFF part of ReadSemImage on bytes in memory (`source` names them in messages); the
// same errors, IoError for bytes that are not a TIFF.
SemImage ParseSemTiff(std::string_view bytes, std::string_view source,
                      std::int64_t max_pixels = DefaultMaxImagePixels());

// Writes a grey TIFF (deflate-compressed when libtiff has it) with `metadata` as our JSON in
// ImageDescription, atomically (temp file in the same folder, then rename). An empty
// metadata.vendor is written as "semvis". bit_depth 8 requires every value <= 255.
// Throws InvalidArgument for an empty image or a bad bit depth, IoError when writing fails.
void WriteSemTiff(const std::filesystem::path& path, const ImageU16& image,
                  const SemMetadata& metadata, int bit_depth = 16);

}  // namespace semvis
