// libFuzzer entry: DecodeGrayImage (the PNG / JPEG decoders of core/image_codecs.h, PNM and plain
// TIFF through OpenCV) on arbitrary bytes, with a 1 Mpx limit so that a header may claim any
// size without the fuzzer running out of memory. A decoded image must lie within the limit and
// its bit depth; IoError is the only accepted error.
#include <cstddef>
#include <cstdint>
#include <string>

#include "semvis/core/check.h"
#include "semvis/core/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  constexpr std::int64_t kLimit = std::int64_t{1} << 20;
  semvis::GrayImage image;
  try {
    image = semvis::DecodeGrayImage(std::string(reinterpret_cast<const char*>(data), size),
                                    "fuzz.img", kLimit);
  } catch (const semvis::IoError&) {
    return 0;
  }
  if (image.pixels.empty() || static_cast<std::int64_t>(image.pixels.size()) > kLimit) {
    __builtin_trap();
  }
  if (image.bit_depth != 8 && image.bit_depth != 16) __builtin_trap();
  if (image.bit_depth == 8) {
    for (std::size_t i = 0; i < image.pixels.size(); ++i) {
      if (image.pixels.data()[i] > 255) __builtin_trap();
    }
  }
  return 0;
}
