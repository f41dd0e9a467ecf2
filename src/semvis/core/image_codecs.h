// PNG and JPEG decoding with libpng and libjpeg directly, and the size of any image file we read
// from its header alone (issue 16, item 7).
//
// Why not cv::imdecode for these two: it allocates the claimed size before it looks at the data
// (a 4 KB file claiming 30,000 x 30,000 px takes gigabytes), it prints libpng's and libjpeg's
// own lines to stderr beside ours, and it returns a grey-filled image for a truncated JPEG.
// Here the size is checked on the header first, every library message is captured and folded
// into one IoError line naming the file, and a JPEG warning (truncation, corrupt data) is an
// error. The decoded values are those of cv::imdecode(IMREAD_ANYDEPTH | IMREAD_ANYCOLOR) with
// the EXIF orientation applied (core/image_test checks this on the real series).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace semvis {

enum class ImageFormat { kPng, kJpeg, kPnm, kTiff };

struct ImageHeader {
  ImageFormat format = ImageFormat::kPng;
  std::int64_t width = 0, height = 0;
  int exif_orientation = 1;  // JPEG only: the EXIF orientation tag (1-8), 1 when absent
};

// The format from the magic bytes and the size from the header. Throws IoError naming
// `source` for an unknown format or a header that is cut short or malformed.
ImageHeader PeekImageHeader(std::string_view bytes, std::string_view source);

// A decoded file: 1 channel (grey) or 3 (RGB, in that order), 8 or 16 bits a sample, rows
// packed. Alpha is dropped, palettes and low bit depths expanded, as cv::imdecode does.
struct DecodedImage {
  int width = 0, height = 0, channels = 1, bit_depth = 8;
  std::string samples;  // height * width * channels * bit_depth / 8 bytes, native endianness
};

// Throw IoError "source: <what libpng / libjpeg said>" for any error and (JPEG) any warning.
DecodedImage DecodePng(std::string_view bytes, std::string_view source);
DecodedImage DecodeJpeg(std::string_view bytes, std::string_view source);

}  // namespace semvis
