#include "semvis/core/image_codecs.h"

#include <cctype>
#include <csetjmp>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <vector>

// libjpeg's header needs FILE and size_t declared first.
#include <jpeglib.h>
#include <png.h>

#include "semvis/core/check.h"

namespace semvis {
namespace {

std::uint32_t Be32(std::string_view b, std::size_t at) {
  return (std::uint32_t(std::uint8_t(b[at])) << 24) | (std::uint32_t(std::uint8_t(b[at + 1])) << 16) |
         (std::uint32_t(std::uint8_t(b[at + 2])) << 8) | std::uint32_t(std::uint8_t(b[at + 3]));
}
std::uint16_t Be16(std::string_view b, std::size_t at) {
  return std::uint16_t((std::uint8_t(b[at]) << 8) | std::uint8_t(b[at + 1]));
}

// TIFF words in either byte order (EXIF blocks are TIFF structures too).
struct TiffWords {
  std::string_view b;
  bool little = true;
  bool Has(std::size_t at, std::size_t n) const { return at <= b.size() && n <= b.size() - at; }
  std::uint16_t U16(std::size_t at) const {
    const std::uint8_t x = std::uint8_t(b[at]), y = std::uint8_t(b[at + 1]);
    return little ? std::uint16_t(x | (y << 8)) : std::uint16_t((x << 8) | y);
  }
  std::uint32_t U32(std::size_t at) const {
    return little ? std::uint32_t(U16(at)) | (std::uint32_t(U16(at + 2)) << 16)
                  : (std::uint32_t(U16(at)) << 16) | std::uint32_t(U16(at + 2));
  }
};

// The value of a SHORT or LONG tag of the first IFD of a TIFF structure; 0 when absent.
std::uint32_t FirstIfdTag(std::string_view tiff, std::uint16_t tag) {
  if (tiff.size() < 8) return 0;
  TiffWords w{tiff, tiff[0] == 'I'};
  const std::uint32_t ifd = w.U32(4);
  if (!w.Has(ifd, 2)) return 0;
  const int count = w.U16(ifd);
  for (int i = 0; i < count; ++i) {
    const std::size_t entry = ifd + 2 + 12 * std::size_t(i);
    if (!w.Has(entry, 12)) return 0;
    if (w.U16(entry) != tag) continue;
    const std::uint16_t type = w.U16(entry + 2);
    if (type == 3) return w.U16(entry + 8);  // SHORT
    if (type == 4) return w.U32(entry + 8);  // LONG
    return 0;
  }
  return 0;
}

ImageHeader PngHeader(std::string_view b, std::string_view source) {
  SEMVIS_CHECK_IO(b.size() >= 24 && b.substr(12, 4) == "IHDR",
                  source << ": PNG header is cut short or has no IHDR chunk");
  return {ImageFormat::kPng, Be32(b, 16), Be32(b, 20), 1};
}

bool IsJpegFrameMarker(int m) {
  return m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
}

// Walks the JPEG markers up to the first scan: the frame header's size and the EXIF
// orientation. A scan before a frame header, or a file that ends first, is an error.
ImageHeader JpegHeader(std::string_view b, std::string_view source) {
  ImageHeader h{ImageFormat::kJpeg, 0, 0, 1};
  bool have_frame = false;
  std::size_t pos = 2;
  while (true) {
    while (pos < b.size() && std::uint8_t(b[pos]) == 0xFF) ++pos;  // fill bytes
    SEMVIS_CHECK_IO(pos < b.size() && pos >= 3 && std::uint8_t(b[pos - 1]) == 0xFF,
                    source << ": JPEG ends or breaks off before its first scan");
    const int marker = std::uint8_t(b[pos++]);
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD8)) continue;  // no length
    SEMVIS_CHECK_IO(marker != 0xD9, source << ": JPEG ends before its first scan");
    SEMVIS_CHECK_IO(pos + 2 <= b.size(), source << ": JPEG ends inside a marker");
    const std::size_t length = Be16(b, pos);
    SEMVIS_CHECK_IO(length >= 2 && pos + length <= b.size(),
                    source << ": JPEG marker 0x" << std::hex << marker << " runs past the end");
    const std::string_view segment = b.substr(pos + 2, length - 2);
    if (IsJpegFrameMarker(marker) && !have_frame) {
      SEMVIS_CHECK_IO(segment.size() >= 5, source << ": JPEG frame header is cut short");
      h.height = Be16(segment, 1);
      h.width = Be16(segment, 3);
      SEMVIS_CHECK_IO(h.height > 0, source << ": JPEG gives its height later (DNL), not supported");
      have_frame = true;
    } else if (marker == 0xE1 && segment.substr(0, 6) == std::string_view("Exif\0\0", 6)) {
      const std::uint32_t orientation = FirstIfdTag(segment.substr(6), 0x0112);
      if (orientation >= 1 && orientation <= 8) h.exif_orientation = int(orientation);
    } else if (marker == 0xDA) {
      SEMVIS_CHECK_IO(have_frame, source << ": JPEG scan before its frame header");
      return h;
    }
    pos += length;
  }
}

// "P5 <w> <h> ..." with whitespace and # comments between the fields.
ImageHeader PnmHeader(std::string_view b, std::string_view source) {
  std::size_t pos = 2;
  std::int64_t fields[2] = {0, 0};
  for (std::int64_t& field : fields) {
    while (pos < b.size() && (std::isspace(std::uint8_t(b[pos])) || b[pos] == '#')) {
      if (b[pos] == '#') {
        while (pos < b.size() && b[pos] != '\n') ++pos;
      } else {
        ++pos;
      }
    }
    const std::size_t start = pos;
    while (pos < b.size() && std::isdigit(std::uint8_t(b[pos])) && pos - start < 10) {
      field = 10 * field + (b[pos++] - '0');
    }
    SEMVIS_CHECK_IO(pos > start && (pos == b.size() || !std::isdigit(std::uint8_t(b[pos]))),
                    source << ": PNM header has no valid width and height");
  }
  return {ImageFormat::kPnm, fields[0], fields[1], 1};
}

ImageHeader TiffHeader(std::string_view b, std::string_view source) {
  SEMVIS_CHECK_IO(b.size() >= 8, source << ": TIFF header is cut short");
  SEMVIS_CHECK_IO(b[2] != '+' && b[3] != '+', source << ": BigTIFF is not supported");
  const std::int64_t width = FirstIfdTag(b, 256), height = FirstIfdTag(b, 257);
  SEMVIS_CHECK_IO(width > 0 && height > 0,
                  source << ": TIFF has no image width and length in its first directory");
  return {ImageFormat::kTiff, width, height, 1};
}

// ---- libpng ---------------------------------------------------------------------------------

struct PngInput {
  std::string_view bytes;
  std::size_t pos = 0;
  std::string error;
};

void PngOnError(png_structp png, png_const_charp message) {
  static_cast<PngInput*>(png_get_error_ptr(png))->error = message;
  png_longjmp(png, 1);
}
// Warnings (an unknown chunk, a bad sRGB profile) do not change the pixels: dropped, so that
// libpng prints nothing of its own.
void PngOnWarning(png_structp, png_const_charp) {}

void PngRead(png_structp png, png_bytep out, png_size_t n) {
  auto* in = static_cast<PngInput*>(png_get_io_ptr(png));
  if (n > in->bytes.size() - in->pos) png_error(png, "file ends early (truncated)");
  std::memcpy(out, in->bytes.data() + in->pos, n);
  in->pos += n;
}

// ---- libjpeg --------------------------------------------------------------------------------

struct JpegErrors {
  jpeg_error_mgr manager;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {};
};

[[noreturn]] void JpegOnError(j_common_ptr info) {
  auto* errors = reinterpret_cast<JpegErrors*>(info->err);
  errors->manager.format_message(info, errors->message);
  std::longjmp(errors->jump, 1);
}
// Level -1 is a warning: corrupt data or a premature end, after which libjpeg would go on and
// return invented pixels. For a measuring instrument that is an error. Trace levels are dropped.
void JpegOnMessage(j_common_ptr info, int level) {
  if (level < 0) JpegOnError(info);
}

}  // namespace

ImageHeader PeekImageHeader(std::string_view b, std::string_view source) {
  if (b.size() >= 8 && b.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8)) {
    return PngHeader(b, source);
  }
  if (b.size() >= 3 && std::uint8_t(b[0]) == 0xFF && std::uint8_t(b[1]) == 0xD8 &&
      std::uint8_t(b[2]) == 0xFF) {
    return JpegHeader(b, source);
  }
  if (b.size() >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') return PnmHeader(b, source);
  if (b.size() >= 4 && (b.substr(0, 4) == std::string_view("II*\0", 4) ||
                        b.substr(0, 4) == std::string_view("MM\0*", 4) ||
                        b.substr(0, 4) == std::string_view("II+\0", 4) ||
                        b.substr(0, 4) == std::string_view("MM\0+", 4))) {
    return TiffHeader(b, source);
  }
  SEMVIS_CHECK_IO(false, source << ": not a PNG, JPEG, PGM/PPM or TIFF file");
  return {};
}

// Every chunk's claimed length against the bytes that follow it: libpng allocates a chunk's
// length before it reads the data, and Debian's build sets no limit on that.
static void CheckPngChunks(std::string_view b, std::string_view source) {
  std::size_t pos = 8;
  while (pos + 8 <= b.size()) {
    const std::uint32_t length = Be32(b, pos);
    const std::string_view type = b.substr(pos + 4, 4);
    SEMVIS_CHECK_IO(length <= b.size() - pos - 8 && b.size() - pos - 8 - length >= 4,
                    source << ": corrupt PNG (chunk '" << type << "' claims " << length
                           << " bytes, past the end of the file)");
    if (type == "IEND") return;
    pos += 12 + std::size_t(length);
  }
  SEMVIS_CHECK_IO(false, source << ": corrupt PNG (file ends early (truncated))");
}

DecodedImage DecodePng(std::string_view bytes, std::string_view source) {
  CheckPngChunks(bytes, source);
  PngInput input{bytes, 0, {}};
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &input, PngOnError, PngOnWarning);
  SEMVIS_CHECK_IO(png, source << ": libpng cannot start");
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    SEMVIS_CHECK_IO(false, source << ": libpng cannot start");
  }
  DecodedImage out;
  std::vector<png_bytep> rows;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    SEMVIS_CHECK_IO(false, source << ": corrupt PNG (" << input.error << ")");
  }
  png_set_read_fn(png, &input, PngRead);
  // Decompressed text and ICC profiles need no more than 8 MB.
  png_set_chunk_malloc_max(png, 8u << 20);
  png_read_info(png, info);
  const int color_type = png_get_color_type(png, info);
  const int bit_depth = png_get_bit_depth(png, info);
  // The transforms of OpenCV's PNG decoder for IMREAD_ANYDEPTH | IMREAD_ANYCOLOR: alpha
  // stripped, palettes to RGB, grey below 8 bits widened, 16-bit samples in host order.
  if (color_type & PNG_COLOR_MASK_ALPHA) png_set_strip_alpha(png);
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((color_type & PNG_COLOR_MASK_COLOR) == 0 && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (bit_depth == 16) png_set_swap(png);
  png_read_update_info(png, info);
  out.width = int(png_get_image_width(png, info));
  out.height = int(png_get_image_height(png, info));
  out.channels = png_get_channels(png, info);
  out.bit_depth = png_get_bit_depth(png, info);
  const std::size_t row_bytes = png_get_rowbytes(png, info);
  if (out.channels != 1 && out.channels != 3) png_error(png, "unexpected channel count");
  out.samples.resize(row_bytes * std::size_t(out.height));
  rows.resize(std::size_t(out.height));
  for (int v = 0; v < out.height; ++v) {
    rows[std::size_t(v)] = reinterpret_cast<png_bytep>(out.samples.data()) + row_bytes * std::size_t(v);
  }
  png_read_image(png, rows.data());
  png_read_end(png, nullptr);
  png_destroy_read_struct(&png, &info, nullptr);
  return out;
}

DecodedImage DecodeJpeg(std::string_view bytes, std::string_view source) {
  jpeg_decompress_struct info;
  JpegErrors errors;
  info.err = jpeg_std_error(&errors.manager);
  errors.manager.error_exit = JpegOnError;
  errors.manager.emit_message = JpegOnMessage;
  DecodedImage out;
  if (setjmp(errors.jump)) {
    jpeg_destroy_decompress(&info);
    SEMVIS_CHECK_IO(false, source << ": corrupt JPEG (" << errors.message << ")");
  }
  jpeg_create_decompress(&info);
  jpeg_mem_src(&info, reinterpret_cast<const unsigned char*>(bytes.data()),
               static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&info, TRUE);
  if (info.num_components == 1) {
    info.out_color_space = JCS_GRAYSCALE;
  } else if (info.jpeg_color_space == JCS_CMYK || info.jpeg_color_space == JCS_YCCK) {
    jpeg_destroy_decompress(&info);
    SEMVIS_CHECK_IO(false, source << ": CMYK JPEG is not supported (save it as grey or RGB)");
  } else {
    info.out_color_space = JCS_RGB;
  }
  jpeg_start_decompress(&info);
  out.width = int(info.output_width);
  out.height = int(info.output_height);
  out.channels = info.output_components;
  out.bit_depth = 8;
  const std::size_t row_bytes = std::size_t(out.width) * std::size_t(out.channels);
  out.samples.resize(row_bytes * std::size_t(out.height));
  while (info.output_scanline < info.output_height) {
    JSAMPROW row = reinterpret_cast<JSAMPROW>(out.samples.data()) + row_bytes * info.output_scanline;
    jpeg_read_scanlines(&info, &row, 1);
  }
  jpeg_finish_decompress(&info);
  jpeg_destroy_decompress(&info);
  return out;
}

}  // namespace semvis
