#include "semvis/microscope/sem_tiff.h"

#include <tiffio.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <limits>
#include <atomic>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <system_error>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/image_io.h"
#include "semvis/core/log.h"

namespace semvis {
namespace {

constexpr ttag_t kZeissTag = 34118;
constexpr ttag_t kFeiTag = 34682;

// libtiff reports through callbacks; collect the first error per handle, drop warnings
// (unknown vendor tags always warn).
struct TiffMessages {
  std::string error;
};

int OnTiffError(TIFF*, void* user_data, const char* module, const char* format, va_list args) {
  auto* messages = static_cast<TiffMessages*>(user_data);
  if (messages->error.empty()) {
    char buffer[512];
    std::vsnprintf(buffer, sizeof(buffer), format, args);
    messages->error = module ? std::string(module) + ": " + buffer : std::string(buffer);
  }
  return 1;
}

int OnTiffWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

struct TiffCloser {
  void operator()(TIFF* tif) const {
    if (tif) TIFFClose(tif);
  }
};
using TiffHandle = std::unique_ptr<TIFF, TiffCloser>;

// libtiff's own buffers (strips, tiles, tags) are capped too: a header claiming a huge strip
// fails in libtiff instead of allocating it.
TIFFOpenOptions* MakeOpenOptions(TiffMessages& messages, std::int64_t max_pixels) {
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(options, OnTiffError, &messages);
  TIFFOpenOptionsSetWarningHandlerExtR(options, OnTiffWarning, &messages);
  TIFFOpenOptionsSetMaxSingleMemAlloc(options, static_cast<tmsize_t>(8 * max_pixels + (16 << 20)));
  return options;
}

TiffHandle OpenTiff(const std::filesystem::path& path, const char* mode, TiffMessages& messages,
                    std::int64_t max_pixels = DefaultMaxImagePixels()) {
  TIFFOpenOptions* options = MakeOpenOptions(messages, max_pixels);
  TIFF* tif = TIFFOpenExt(path.string().c_str(), mode, options);
  TIFFOpenOptionsFree(options);
  return TiffHandle(tif);
}

// TIFF bytes in memory, read through libtiff's client callbacks (read-only).
struct MemoryFile {
  std::string_view bytes;
  toff_t pos = 0;
};

tmsize_t MemoryRead(thandle_t handle, void* buffer, tmsize_t size) {
  auto* file = static_cast<MemoryFile*>(handle);
  if (size < 0 || file->pos >= file->bytes.size()) return 0;
  const std::size_t n = std::min<std::size_t>(static_cast<std::size_t>(size),
                                              file->bytes.size() - file->pos);
  std::memcpy(buffer, file->bytes.data() + file->pos, n);
  file->pos += n;
  return static_cast<tmsize_t>(n);
}

tmsize_t MemoryWrite(thandle_t, void*, tmsize_t) { return 0; }

toff_t MemorySeek(thandle_t handle, toff_t offset, int whence) {
  auto* file = static_cast<MemoryFile*>(handle);
  const toff_t base = whence == SEEK_CUR ? file->pos : whence == SEEK_END ? file->bytes.size() : 0;
  if (whence != SEEK_SET && whence != SEEK_CUR && whence != SEEK_END) return static_cast<toff_t>(-1);
  if (offset > std::numeric_limits<toff_t>::max() - base) return static_cast<toff_t>(-1);
  file->pos = base + offset;
  return file->pos;
}

int MemoryClose(thandle_t) { return 0; }
toff_t MemorySize(thandle_t handle) { return static_cast<MemoryFile*>(handle)->bytes.size(); }
int MemoryMap(thandle_t, void**, toff_t*) { return 0; }
void MemoryUnmap(thandle_t, void*, toff_t) {}

bool HasTiffMagic(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[4] = {};
  if (!in.read(magic, 4)) return false;
  const bool little = magic[0] == 'I' && magic[1] == 'I' && (magic[2] == 42 || magic[2] == 43) &&
                      magic[3] == 0;
  const bool big = magic[0] == 'M' && magic[1] == 'M' && magic[2] == 0 &&
                   (magic[3] == 42 || magic[3] == 43);
  return little || big;
}

std::uint16_t Luma(double r, double g, double b) {
  return static_cast<std::uint16_t>(std::lround(0.299 * r + 0.587 * g + 0.114 * b));
}

std::string ReadTag(TIFF* tif, ttag_t tag) {
  // Vendor tags are unknown to libtiff, which reads them as anonymous fields: a uint32
  // count and the raw bytes.
  uint32_t count = 0;
  void* data = nullptr;
  if (!TIFFFindField(tif, tag, TIFF_ANY)) return {};
  if (TIFFGetField(tif, tag, &count, &data) != 1 || !data) return {};
  return std::string(static_cast<const char*>(data), count);
}

std::string Context(const std::string& source, const TiffMessages& messages) {
  return messages.error.empty() ? source : source + " (" + messages.error + ")";
}

// Pixels by scanline for the common layouts; nullopt-like false for anything else.
bool ReadScanlines(TIFF* tif, const std::string& path, TiffMessages& messages,
                   std::int64_t max_pixels, SemImage& image) {
  uint32_t width = 0, height = 0;
  uint16_t bits = 1, samples = 1, photometric = PHOTOMETRIC_MINISBLACK, planar = PLANARCONFIG_CONTIG;
  uint16_t format = SAMPLEFORMAT_UINT;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(tif, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(tif, TIFFTAG_PLANARCONFIG, &planar);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLEFORMAT, &format);
  if (!TIFFGetField(tif, TIFFTAG_PHOTOMETRIC, &photometric)) photometric = PHOTOMETRIC_MINISBLACK;
  if (TIFFIsTiled(tif) || planar != PLANARCONFIG_CONTIG || format != SAMPLEFORMAT_UINT) return false;
  if (bits != 8 && bits != 16) return false;
  const bool grey = photometric == PHOTOMETRIC_MINISBLACK || photometric == PHOTOMETRIC_MINISWHITE;
  const bool palette = photometric == PHOTOMETRIC_PALETTE && samples == 1;
  const bool rgb = photometric == PHOTOMETRIC_RGB && samples >= 3;
  if (!(grey && samples <= 2) && !palette && !rgb) return false;
  CheckImageSize(width, height, max_pixels, path);

  uint16_t *red = nullptr, *green = nullptr, *blue = nullptr;
  if (palette) {
    SEMVIS_CHECK_IO(TIFFGetField(tif, TIFFTAG_COLORMAP, &red, &green, &blue) == 1,
                    Context(path, messages) << ": palette image without a colour map");
  }
  // Palette entries are 16-bit; an 8-bit palette image becomes 8-bit grey.
  const double palette_scale = bits == 8 ? 1.0 / 257.0 : 1.0;
  std::vector<std::uint16_t> palette_grey;
  if (palette) {
    const std::size_t entries = std::size_t{1} << bits;
    palette_grey.resize(entries);
    for (std::size_t i = 0; i < entries; ++i) {
      palette_grey[i] = red[i] == green[i] && green[i] == blue[i]
                            ? static_cast<std::uint16_t>(std::lround(red[i] * palette_scale))
                            : Luma(red[i] * palette_scale, green[i] * palette_scale,
                                   blue[i] * palette_scale);
    }
  }

  image.bit_depth = bits;
  image.pixels.Resize(static_cast<int>(width), static_cast<int>(height));
  const tmsize_t line_bytes = TIFFScanlineSize(tif);
  SEMVIS_CHECK_IO(line_bytes >= static_cast<tmsize_t>(width) * samples * (bits / 8),
                  Context(path, messages) << ": bad scanline size");
  std::vector<std::uint8_t> buffer(static_cast<std::size_t>(line_bytes));
  const std::uint16_t max_value = bits == 8 ? 255 : 65535;
  for (uint32_t v = 0; v < height; ++v) {
    SEMVIS_CHECK_IO(TIFFReadScanline(tif, buffer.data(), v) == 1,
                    Context(path, messages) << ": truncated or corrupt at row " << v);
    std::uint16_t* out = image.pixels.row(static_cast<int>(v));
    const auto sample = [&](uint32_t u, uint32_t s) -> std::uint16_t {
      const std::size_t i = static_cast<std::size_t>(u) * samples + s;
      if (bits == 8) return buffer[i];
      std::uint16_t value;
      std::memcpy(&value, buffer.data() + 2 * i, 2);
      return value;
    };
    for (uint32_t u = 0; u < width; ++u) {
      if (palette) {
        out[u] = palette_grey[sample(u, 0)];
      } else if (rgb) {
        const std::uint16_t r = sample(u, 0), g = sample(u, 1), b = sample(u, 2);
        out[u] = (r == g && g == b) ? r : Luma(r, g, b);
      } else {
        const std::uint16_t value = sample(u, 0);
        out[u] = photometric == PHOTOMETRIC_MINISWHITE ? max_value - value : value;
      }
    }
  }
  return true;
}

// Everything else (tiled, planar, 1-bit, YCbCr, ...) through libtiff's RGBA reader: 8-bit.
void ReadRgba(TIFF* tif, const std::string& path, TiffMessages& messages, std::int64_t max_pixels,
              SemImage& image) {
  uint32_t width = 0, height = 0;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
  CheckImageSize(width, height, max_pixels, path);
  char reason[1024] = {};
  SEMVIS_CHECK_IO(TIFFRGBAImageOK(tif, reason) == 1,
                  path << ": unsupported TIFF layout (" << reason << ")");
  std::vector<uint32_t> raster(static_cast<std::size_t>(width) * height);
  SEMVIS_CHECK_IO(
      TIFFReadRGBAImageOriented(tif, width, height, raster.data(), ORIENTATION_TOPLEFT, 0) == 1,
      Context(path, messages) << ": truncated or corrupt image data");
  image.bit_depth = 8;
  image.pixels.Resize(static_cast<int>(width), static_cast<int>(height));
  for (uint32_t v = 0; v < height; ++v) {
    for (uint32_t u = 0; u < width; ++u) {
      const uint32_t p = raster[static_cast<std::size_t>(v) * width + u];
      const std::uint16_t r = TIFFGetR(p), g = TIFFGetG(p), b = TIFFGetB(p);
      image.pixels(static_cast<int>(u), static_cast<int>(v)) =
          (r == g && g == b) ? r : Luma(r, g, b);
    }
  }
}

// Our JSON, if the description is {"semvis": {...}}; false when it is something else.
bool ParseOwnMetadata(const std::string& description, SemMetadata& metadata) {
  if (description.find("\"semvis\"") == std::string::npos) return false;
  const nlohmann::json json = nlohmann::json::parse(description, nullptr, false);
  if (json.is_discarded() || !json.is_object() || !json.contains("semvis")) return false;
  metadata = json.at("semvis").get<SemMetadata>();
  if (metadata.vendor.empty()) metadata.vendor = "semvis";
  return true;
}

SemMetadata ReadMetadata(TIFF* tif) {
  SemMetadata metadata;
  char* description_c = nullptr;
  std::string description;
  if (TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &description_c) == 1 && description_c) {
    description = description_c;
  }
  if (!description.empty() && ParseOwnMetadata(description, metadata)) return metadata;
  if (const std::string zeiss = ReadTag(tif, kZeissTag); !zeiss.empty()) {
    metadata = ParseZeissMetadata(zeiss);
  } else if (const std::string fei = ReadTag(tif, kFeiTag); !fei.empty()) {
    metadata = ParseFeiMetadata(fei);
  }
  if (!description.empty()) metadata.raw["TIFF.ImageDescription"] = internal::ToUtf8(description);
  return metadata;
}

std::filesystem::path TempPathFor(const std::filesystem::path& path) {
  static std::atomic<unsigned> counter{0};
  return path.parent_path() / ("." + path.filename().string() + ".tmp-" +
                               std::to_string(::getpid()) + "-" + std::to_string(counter++));
}


SemImage ReadOpenTiff(TIFF* tif, const std::string& source, TiffMessages& messages,
                      std::int64_t max_pixels) {
  SemImage image;
  if (!ReadScanlines(tif, source, messages, max_pixels, image)) {
    ReadRgba(tif, source, messages, max_pixels, image);
  }
  image.metadata = ReadMetadata(tif);
  image.metadata.width = image.pixels.width();
  image.metadata.height = image.pixels.height();
  return image;
}

}  // namespace

SemImage ParseSemTiff(std::string_view bytes, std::string_view source, std::int64_t max_pixels) {
  SEMVIS_CHECK(max_pixels > 0, "ParseSemTiff: max_pixels must be positive, got " << max_pixels);
  const std::string name(source);
  TiffMessages messages;
  MemoryFile file{bytes, 0};
  TIFFOpenOptions* options = MakeOpenOptions(messages, max_pixels);
  TiffHandle tif(TIFFClientOpenExt(name.c_str(), "rm", &file, MemoryRead, MemoryWrite, MemorySeek,
                                   MemoryClose, MemorySize, MemoryMap, MemoryUnmap, options));
  TIFFOpenOptionsFree(options);
  SEMVIS_CHECK_IO(tif != nullptr, "cannot read TIFF " << Context(name, messages));
  return ReadOpenTiff(tif.get(), name, messages, max_pixels);
}

SemImage ReadSemImage(const std::filesystem::path& path) {
  std::error_code ec;
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(path, ec),
                  path.string() << ": no such file");
  if (!HasTiffMagic(path)) {
    GrayImage grey = ReadGrayImage(path);
    SemImage image;
    image.bit_depth = grey.bit_depth;
    image.pixels = std::move(grey.pixels);
    image.metadata.width = image.pixels.width();
    image.metadata.height = image.pixels.height();
    return image;
  }
  const std::int64_t max_pixels = DefaultMaxImagePixels();
  TiffMessages messages;
  TiffHandle tif = OpenTiff(path, "r", messages, max_pixels);
  SEMVIS_CHECK_IO(tif != nullptr, "cannot read TIFF " << Context(path.string(), messages));
  return ReadOpenTiff(tif.get(), path.string(), messages, max_pixels);
}

void WriteSemTiff(const std::filesystem::path& path, const ImageU16& image,
                  const SemMetadata& metadata, int bit_depth) {
  SEMVIS_CHECK(!image.empty(), "WriteSemTiff " << path.string() << ": empty image");
  SEMVIS_CHECK(bit_depth == 8 || bit_depth == 16,
               "WriteSemTiff " << path.string() << ": bit_depth must be 8 or 16, got " << bit_depth);
  if (bit_depth == 8) {
    const std::uint16_t max = *std::max_element(image.data(), image.data() + image.size());
    SEMVIS_CHECK(max <= 255, "WriteSemTiff " << path.string() << ": value " << max
                                             << " does not fit 8 bits");
  }
  SemMetadata stored = metadata;
  if (stored.vendor.empty()) stored.vendor = "semvis";
  stored.width = image.width();
  stored.height = image.height();
  nlohmann::json description;
  description["semvis"] = stored;
  const std::string text = description.dump(-1, ' ', /*ensure_ascii=*/true);

  const std::filesystem::path temp = TempPathFor(path);
  TiffMessages messages;
  bool ok = false;
  {
    TiffHandle tif = OpenTiff(temp, "w", messages);
    SEMVIS_CHECK_IO(tif != nullptr, "cannot write " << path.string() << " ("
                                                    << messages.error << ")");
    TIFF* t = tif.get();
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(image.width()));
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(image.height()));
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, static_cast<uint16_t>(bit_depth));
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, static_cast<uint16_t>(1));
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
    if (TIFFIsCODECConfigured(COMPRESSION_ADOBE_DEFLATE)) {
      TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
      TIFFSetField(t, TIFFTAG_PREDICTOR, PREDICTOR_HORIZONTAL);
    } else {
      TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_NONE);
    }
    TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, TIFFDefaultStripSize(t, 0));
    TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, text.c_str());
    TIFFSetField(t, TIFFTAG_SOFTWARE, "semvis");
    ok = true;
    std::vector<std::uint8_t> line8(bit_depth == 8 ? image.width() : 0);
    for (int v = 0; v < image.height() && ok; ++v) {
      void* data;
      std::vector<std::uint16_t> line16;
      if (bit_depth == 8) {
        std::transform(image.row(v), image.row(v) + image.width(), line8.begin(),
                       [](std::uint16_t x) { return static_cast<std::uint8_t>(x); });
        data = line8.data();
      } else {
        line16.assign(image.row(v), image.row(v) + image.width());
        data = line16.data();
      }
      ok = TIFFWriteScanline(t, data, static_cast<uint32_t>(v), 0) == 1;
    }
    ok = ok && TIFFFlush(t) == 1;
  }
  if (ok) {
    std::error_code ec;
    std::filesystem::rename(temp, path, ec);
    ok = !ec;
    if (ec) messages.error = ec.message();
  }
  if (!ok) {
    std::error_code ignored;
    std::filesystem::remove(temp, ignored);
    SEMVIS_CHECK_IO(false, "cannot write " << path.string() << " (" << messages.error << ")");
  }
}

}  // namespace semvis
