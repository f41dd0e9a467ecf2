#include "semvis/core/image_io.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "semvis/core/file.h"
#include "semvis/core/image_codecs.h"

namespace semvis {
namespace {

void Encode(const std::filesystem::path& path, const cv::Mat& mat) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  SEMVIS_CHECK(ext == ".png" || ext == ".pgm" || ext == ".tif" || ext == ".tiff" ||
                   ext == ".jpg" || ext == ".jpeg",
               path.string() << ": unsupported image extension '" << ext
                             << "' (use .png, .pgm, .tif or .jpg)");
  std::vector<unsigned char> buffer;
  bool ok = false;
  try {
    ok = cv::imencode(ext, mat, buffer);
  } catch (const cv::Exception& e) {
    SEMVIS_CHECK_IO(false, path.string() << ": cannot encode image: " << e.what());
  }
  SEMVIS_CHECK_IO(ok, path.string() << ": cannot encode image");
  WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(buffer.data()), buffer.size()));
}

}  // namespace

std::int64_t DefaultMaxImagePixels() {
  static const std::int64_t limit = [] {
    const char* text = std::getenv("SEMVIS_MAX_IMAGE_PIXELS");
    if (!text || !*text) return kDefaultMaxImagePixels;
    std::int64_t value = 0;
    const char* end = text + std::strlen(text);
    const auto [ptr, ec] = std::from_chars(text, end, value);
    SEMVIS_CHECK(ec == std::errc() && ptr == end && value > 0,
                 "SEMVIS_MAX_IMAGE_PIXELS: expected a positive integer, got \"" << text << "\"");
    return value;
  }();
  return limit;
}

void CheckImageSize(std::int64_t width, std::int64_t height, std::int64_t max_pixels,
                    std::string_view source) {
  SEMVIS_CHECK_IO(width > 0 && height > 0, source << ": bad image size " << width << "x" << height);
  SEMVIS_CHECK_IO(width <= kMaxSemImageSide && height <= kMaxSemImageSide &&
                      width * height <= max_pixels,
                  source << ": image of " << width << "x" << height << " px is over the limit of "
                         << max_pixels << " px, " << kMaxSemImageSide
                         << " px a side (SEMVIS_MAX_IMAGE_PIXELS raises it)");
}

namespace {

// Our decoders' output as a Mat (RGB order for colour) with the EXIF orientation applied as
// cv::imdecode applies it.
cv::Mat ToMat(DecodedImage& decoded, int exif_orientation) {
  const int depth = decoded.bit_depth == 16 ? CV_16U : CV_8U;
  cv::Mat mat(decoded.height, decoded.width, CV_MAKETYPE(depth, decoded.channels),
              decoded.samples.data());
  cv::Mat turned;
  switch (exif_orientation) {
    case 2: cv::flip(mat, turned, 1); return turned;
    case 3: cv::flip(mat, turned, -1); return turned;
    case 4: cv::flip(mat, turned, 0); return turned;
    case 5: cv::transpose(mat, turned); return turned;
    default: break;
  }
  if (exif_orientation < 6 || exif_orientation > 8) return mat;
  cv::transpose(mat, turned);
  cv::Mat out;
  cv::flip(turned, out, exif_orientation == 6 ? 1 : exif_orientation == 7 ? -1 : 0);
  return out;
}

}  // namespace

GrayImage ReadGrayImage(const std::filesystem::path& path, std::int64_t max_pixels) {
  return DecodeGrayImage(ReadFile(path, 1ull << 30), path.string(), max_pixels);
}

GrayImage DecodeGrayImage(std::string bytes, std::string_view source, std::int64_t max_pixels) {
  SEMVIS_CHECK_IO(!bytes.empty(), source << ": empty file");
  const ImageHeader header = PeekImageHeader(bytes, source);
  CheckImageSize(header.width, header.height, max_pixels, source);
  cv::Mat mat;
  DecodedImage decoded;
  bool rgb_order = false;
  if (header.format == ImageFormat::kPng || header.format == ImageFormat::kJpeg) {
    decoded = header.format == ImageFormat::kPng ? DecodePng(bytes, source) : DecodeJpeg(bytes, source);
    mat = ToMat(decoded, header.format == ImageFormat::kJpeg ? header.exif_orientation : 1);
    rgb_order = true;
  } else {
    // PNM and plain TIFF (SEM TIFFs are read by microscope/sem_tiff.h), size checked above.
    cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, bytes.data());
    try {
      mat = cv::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
    } catch (const cv::Exception& e) {
      SEMVIS_CHECK_IO(false, source << ": cannot decode image: " << e.what());
    }
  }
  SEMVIS_CHECK_IO(!mat.empty(), source << ": not a readable image (PNG, PGM, TIFF, JPEG)");
  if (rgb_order && mat.channels() == 3) {
    cv::cvtColor(mat, mat, cv::COLOR_RGB2GRAY);
  } else if (mat.channels() == 3) {
    cv::cvtColor(mat, mat, cv::COLOR_BGR2GRAY);
  } else if (mat.channels() == 4) {
    cv::cvtColor(mat, mat, cv::COLOR_BGRA2GRAY);
  }
  GrayImage out;
  if (mat.depth() == CV_8U) {
    out.bit_depth = 8;
  } else if (mat.depth() == CV_16U) {
    out.bit_depth = 16;
  } else {
    SEMVIS_CHECK_IO(false, source << ": unsupported pixel type (expected 8 or 16 bit)");
  }
  out.pixels.Resize(mat.cols, mat.rows);
  for (int v = 0; v < mat.rows; ++v) {
    std::uint16_t* dst = out.pixels.row(v);
    if (out.bit_depth == 8) {
      const std::uint8_t* src = mat.ptr<std::uint8_t>(v);
      for (int u = 0; u < mat.cols; ++u) dst[u] = src[u];
    } else {
      std::memcpy(dst, mat.ptr<std::uint16_t>(v), sizeof(std::uint16_t) * mat.cols);
    }
  }
  return out;
}

ImageF32 ToFloat(const GrayImage& image) {
  const float scale = image.bit_depth == 16 ? 1.0f / 65535.0f : 1.0f / 255.0f;
  ImageF32 out(image.pixels.width(), image.pixels.height());
  for (std::size_t i = 0; i < image.pixels.size(); ++i) out.data()[i] = image.pixels.data()[i] * scale;
  return out;
}

void WriteImage(const std::filesystem::path& path, const ImageU8& image) {
  cv::Mat mat(image.height(), image.width(), CV_8UC1, const_cast<std::uint8_t*>(image.data()));
  Encode(path, mat);
}

void WriteImage(const std::filesystem::path& path, const ImageU16& image) {
  cv::Mat mat(image.height(), image.width(), CV_16UC1, const_cast<std::uint16_t*>(image.data()));
  Encode(path, mat);
}

void WriteImage(const std::filesystem::path& path, const ImageRgb8& image) {
  cv::Mat mat(image.height(), image.width(), CV_8UC3);
  for (int v = 0; v < image.height(); ++v) {
    auto* dst = mat.ptr<cv::Vec3b>(v);
    const Rgb8* src = image.row(v);
    for (int u = 0; u < image.width(); ++u) dst[u] = cv::Vec3b(src[u].b, src[u].g, src[u].r);
  }
  Encode(path, mat);
}

}  // namespace semvis
