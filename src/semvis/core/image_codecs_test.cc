// Our PNG / JPEG decoding (core/image_codecs.h) against cv::imdecode, and the checks it adds:
// sizes from the header before decoding, truncated and corrupt files, one-line messages.
#include "semvis/core/image_codecs.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

// What ReadGrayImage returned before it decoded PNG and JPEG itself.
cv::Mat OpenCvGrey(const std::string& bytes) {
  cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
  cv::Mat mat = cv::imdecode(raw, cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
  if (mat.channels() == 3) cv::cvtColor(mat, mat, cv::COLOR_BGR2GRAY);
  if (mat.channels() == 4) cv::cvtColor(mat, mat, cv::COLOR_BGRA2GRAY);
  return mat;
}

// Number of pixels where ours and OpenCV's differ (-1 for a size or depth mismatch).
long Differences(const std::string& bytes, const std::string& name) {
  const GrayImage ours = DecodeGrayImage(bytes, name);
  const cv::Mat theirs = OpenCvGrey(bytes);
  if (theirs.cols != ours.pixels.width() || theirs.rows != ours.pixels.height()) return -1;
  if ((theirs.depth() == CV_16U) != (ours.bit_depth == 16)) return -1;
  long differ = 0;
  for (int v = 0; v < theirs.rows; ++v) {
    for (int u = 0; u < theirs.cols; ++u) {
      const int t = theirs.depth() == CV_16U ? theirs.at<std::uint16_t>(v, u) : theirs.at<std::uint8_t>(v, u);
      differ += t != ours.pixels(u, v);
    }
  }
  return differ;
}

std::string Encode(const cv::Mat& mat, const std::string& ext, std::vector<int> params = {}) {
  std::vector<unsigned char> buffer;
  EXPECT_TRUE(cv::imencode(ext, mat, buffer, params));
  return std::string(buffer.begin(), buffer.end());
}

cv::Mat Noise(int rows, int cols, int type, unsigned seed) {
  cv::Mat mat(rows, cols, type);
  cv::theRNG().state = seed;
  cv::randu(mat, 0, type == CV_16UC1 ? 65536 : 256);
  return mat;
}

// The message of the IoError that decoding `bytes` throws ("" when none).
std::string ErrorOf(const std::string& bytes, const std::string& name) {
  try {
    DecodeGrayImage(bytes, name);
  } catch (const IoError& e) {
    return e.what();
  }
  return "";
}

TEST(ImageCodecs, RealSeriesDecodeAsOpenCvDoes) {
  int files = 0;
  for (const char* series : {"brassica", "pollen-a"}) {
    const fs::path dir = fs::path(SEMVIS_SHARED_DIR) / "data" / "real" / series;
    if (!fs::exists(dir)) continue;
    for (const auto& entry : fs::directory_iterator(dir)) {
      if (entry.path().extension() != ".jpg") continue;
      const std::string bytes = ReadFile(entry.path(), 1 << 26);
      EXPECT_EQ(Differences(bytes, entry.path().string()), 0) << entry.path();
      ++files;
    }
  }
  if (files == 0) GTEST_SKIP() << "no real series under " << SEMVIS_SHARED_DIR;
  EXPECT_GE(files, 8);
}

TEST(ImageCodecs, SyntheticPngAndJpegDecodeAsOpenCvDoes) {
  const cv::Mat grey8 = Noise(37, 53, CV_8UC1, 1);
  const cv::Mat grey16 = Noise(37, 53, CV_16UC1, 2);
  const cv::Mat bgr = Noise(37, 53, CV_8UC3, 3);
  const cv::Mat bgra = Noise(37, 53, CV_8UC4, 4);
  cv::Mat bgr16;
  Noise(37, 53, CV_16UC1, 5).copyTo(bgr16);
  cv::merge(std::vector<cv::Mat>{bgr16, Noise(37, 53, CV_16UC1, 6), Noise(37, 53, CV_16UC1, 7)}, bgr16);
  const cv::Mat smooth = [] {
    cv::Mat m(64, 80, CV_8UC3);
    for (int v = 0; v < m.rows; ++v)
      for (int u = 0; u < m.cols; ++u) m.at<cv::Vec3b>(v, u) = cv::Vec3b(3 * u, 4 * v, u + v);
    return m;
  }();
  EXPECT_EQ(Differences(Encode(grey8, ".png"), "grey8.png"), 0);
  EXPECT_EQ(Differences(Encode(grey16, ".png"), "grey16.png"), 0);
  EXPECT_EQ(Differences(Encode(bgr, ".png"), "rgb.png"), 0);
  EXPECT_EQ(Differences(Encode(bgra, ".png"), "rgba.png"), 0);
  EXPECT_EQ(Differences(Encode(bgr16, ".png"), "rgb16.png"), 0);
  EXPECT_EQ(Differences(Encode(grey8 > 128, ".png", {cv::IMWRITE_PNG_BILEVEL, 1}), "bilevel.png"), 0);
  EXPECT_EQ(Differences(Encode(grey8, ".jpg", {cv::IMWRITE_JPEG_QUALITY, 90}), "grey.jpg"), 0);
  EXPECT_EQ(Differences(Encode(smooth, ".jpg", {cv::IMWRITE_JPEG_QUALITY, 80}), "rgb.jpg"), 0);
  EXPECT_EQ(Differences(Encode(smooth, ".jpg", {cv::IMWRITE_JPEG_PROGRESSIVE, 1}), "progressive.jpg"), 0);
}

TEST(ImageCodecs, HeadersGiveTheSizeWithoutDecoding) {
  const cv::Mat grey8 = Noise(37, 53, CV_8UC1, 8);
  for (const char* ext : {".png", ".jpg", ".pgm", ".tif"}) {
    const ImageHeader h = PeekImageHeader(Encode(grey8, ext), ext);
    EXPECT_EQ(h.width, 53) << ext;
    EXPECT_EQ(h.height, 37) << ext;
  }
  EXPECT_EQ(PeekImageHeader(Encode(grey8, ".png"), "a").format, ImageFormat::kPng);
  EXPECT_EQ(PeekImageHeader(Encode(grey8, ".jpg"), "a").format, ImageFormat::kJpeg);
}

// A PNG header claiming 65,000 x 65,000 px in a file of a few bytes.
std::string PngBomb() {
  std::string png = Encode(Noise(4, 4, CV_8UC1, 9), ".png");
  for (int at : {16, 20}) {
    png[at] = 0;
    png[at + 1] = 0;
    png[at + 2] = char(0xFD);
    png[at + 3] = char(0xE8);
  }
  return png;
}

// A JPEG whose frame header claims 30,000 x 30,000 px.
std::string JpegBomb() {
  std::string jpg = Encode(Noise(8, 8, CV_8UC1, 10), ".jpg");
  const std::size_t sof = jpg.find("\xFF\xC0");
  EXPECT_NE(sof, std::string::npos);
  for (std::size_t at : {sof + 5, sof + 7}) {
    jpg[at] = char(30000 >> 8);
    jpg[at + 1] = char(30000 & 0xFF);
  }
  return jpg;
}

TEST(ImageCodecs, SizesOverTheLimitAreRefusedBeforeDecoding) {
  EXPECT_THAT(ErrorOf(PngBomb(), "bomb.png"),
              HasSubstr("bomb.png: image of 65000x65000 px is over the limit"));
  EXPECT_THAT(ErrorOf(JpegBomb(), "bomb.jpg"),
              HasSubstr("bomb.jpg: image of 30000x30000 px is over the limit"));
  // A limit given by the caller applies too: 53 x 37 = 1961 px.
  const std::string png = Encode(Noise(37, 53, CV_8UC1, 11), ".png");
  EXPECT_THROW(DecodeGrayImage(png, "small.png", 1960), IoError);
  EXPECT_NO_THROW(DecodeGrayImage(png, "small.png", 1961));
}

TEST(ImageCodecs, TruncatedAndCorruptFilesAreOneLineErrorsNamingTheFile) {
  const cv::Mat smooth = Noise(64, 64, CV_8UC1, 12);
  const std::string jpg = Encode(smooth, ".jpg");
  const std::string png = Encode(smooth, ".png");
  const std::string cut_jpg = ErrorOf(jpg.substr(0, jpg.size() * 6 / 10), "cut.jpg");
  EXPECT_THAT(cut_jpg, HasSubstr("cut.jpg: corrupt JPEG (Premature end of JPEG file)"));
  const std::string cut_png = ErrorOf(png.substr(0, png.size() * 6 / 10), "cut.png");
  EXPECT_THAT(cut_png, HasSubstr("cut.png: corrupt PNG ("));
  std::string flipped = png;
  flipped[png.size() / 2] ^= 0x5A;  // inside IDAT: a CRC or zlib error
  const std::string bad_png = ErrorOf(flipped, "bad.png");
  EXPECT_THAT(bad_png, HasSubstr("bad.png: corrupt PNG ("));
  for (const std::string& m : {cut_jpg, cut_png, bad_png}) {
    EXPECT_THAT(m, Not(HasSubstr("\n"))) << m;
  }
  EXPECT_THAT(ErrorOf(std::string("BM\x10\0\0\0", 6), "x.bmp"),
              HasSubstr("x.bmp: not a PNG, JPEG, PGM/PPM or TIFF file"));
  EXPECT_THAT(ErrorOf(std::string("\xFF\xD8\xFF", 3), "stub.jpg"), HasSubstr("stub.jpg: JPEG"));
  EXPECT_THAT(ErrorOf(png.substr(0, 20), "stub.png"), HasSubstr("stub.png: PNG header is cut short"));
}

TEST(ImageCodecs, RandomBytesNeverCrash) {
  std::mt19937 rng(13);
  const std::string png = Encode(Noise(16, 16, CV_8UC1, 14), ".png");
  const std::string jpg = Encode(Noise(16, 16, CV_8UC1, 15), ".jpg");
  int errors = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string bytes = trial % 2 ? png : jpg;
    for (int k = 0; k < 1 + trial % 7; ++k) bytes[rng() % bytes.size()] = char(rng());
    try {
      DecodeGrayImage(bytes, "mutated");
    } catch (const IoError&) {
      ++errors;
    }
  }
  EXPECT_GT(errors, 100);  // most single-byte changes are caught (CRC, markers, entropy data)
}

}  // namespace
}  // namespace semvis
