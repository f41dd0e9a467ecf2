// libFuzzer entry: ParseSemTiff (pixels and the Zeiss/FEI/semvis metadata tags) on arbitrary
// bytes, with a 4 Mpx limit. A read image must have the size its metadata records and values
// within its bit depth; IoError is the only accepted error.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/microscope/sem_tiff.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  semvis::SemImage image;
  try {
    image = semvis::ParseSemTiff(bytes, "fuzz.tif", std::int64_t{1} << 22);
  } catch (const semvis::IoError&) {
    return 0;
  }
  if (image.pixels.empty() || image.metadata.width != image.pixels.width() ||
      image.metadata.height != image.pixels.height()) {
    __builtin_trap();
  }
  if (image.bit_depth != 8 && image.bit_depth != 16) __builtin_trap();
  if (image.bit_depth == 8) {
    for (std::size_t i = 0; i < image.pixels.size(); ++i) {
      if (image.pixels.data()[i] > 255) __builtin_trap();
    }
  }
  const double pixel = image.metadata.pixel_size_m;
  if (!std::isnan(pixel) && !(std::isfinite(pixel) && pixel > 0)) __builtin_trap();
  return 0;
}
