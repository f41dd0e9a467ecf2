#include "semvis/core/image_io.h"

#include <algorithm>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "semvis/core/file.h"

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

GrayImage ReadGrayImage(const std::filesystem::path& path) {
  const std::string bytes = ReadFile(path, 1ull << 30);
  SEMVIS_CHECK_IO(!bytes.empty(), path.string() << ": empty file");
  cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
  cv::Mat mat;
  try {
    mat = cv::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
  } catch (const cv::Exception& e) {
    SEMVIS_CHECK_IO(false, path.string() << ": cannot decode image: " << e.what());
  }
  SEMVIS_CHECK_IO(!mat.empty(), path.string() << ": not a readable image (PNG, PGM, TIFF, JPEG)");
  if (mat.channels() == 3) {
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
    SEMVIS_CHECK_IO(false, path.string() << ": unsupported pixel type (expected 8 or 16 bit)");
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
