#include "semvis/microscope/sem_tiff.h"

#include <gtest/gtest.h>
#include <tiffio.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/image_io.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

fs::path TestDir(const std::string& name) {
  const fs::path dir = fs::path(testing::TempDir()) / ("semvis_sem_tiff_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

ImageU16 Ramp(int width, int height, int scale) {
  ImageU16 image(width, height);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) image(u, v) = static_cast<std::uint16_t>((u + 3 * v) * scale);
  }
  return image;
}

// A TIFF as another program would write it: 8-bit samples, an optional vendor text tag.
void WriteForeignTiff(const fs::path& path, int width, int height, int samples,
                      uint16_t photometric, const std::vector<std::uint8_t>& pixels,
                      ttag_t vendor_tag = 0, const std::string& vendor_text = {}) {
  TIFF* tif = TIFFOpen(path.string().c_str(), "w");
  ASSERT_NE(tif, nullptr);
  if (vendor_tag) {
    static char name[] = "VendorText";
    const TIFFFieldInfo info[] = {{vendor_tag, TIFF_VARIABLE2, TIFF_VARIABLE2, TIFF_ASCII,
                                   FIELD_CUSTOM, 1, 1, name}};
    ASSERT_EQ(TIFFMergeFieldInfo(tif, info, 1), 0);
  }
  TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(width));
  TIFFSetField(tif, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(height));
  TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, static_cast<uint16_t>(8));
  TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, static_cast<uint16_t>(samples));
  TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, photometric);
  TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, static_cast<uint32_t>(height));
  if (photometric == PHOTOMETRIC_PALETTE) {
    static std::vector<uint16_t> r(256), g(256), b(256);
    for (int i = 0; i < 256; ++i) {  // an inverted grey ramp
      r[i] = g[i] = b[i] = static_cast<uint16_t>((255 - i) * 257);
    }
    TIFFSetField(tif, TIFFTAG_COLORMAP, r.data(), g.data(), b.data());
  }
  if (vendor_tag) {
    TIFFSetField(tif, vendor_tag, static_cast<uint32_t>(vendor_text.size() + 1), vendor_text.c_str());
  }
  for (int v = 0; v < height; ++v) {
    std::vector<std::uint8_t> line(pixels.begin() + static_cast<long>(v) * width * samples,
                                   pixels.begin() + static_cast<long>(v + 1) * width * samples);
    ASSERT_EQ(TIFFWriteScanline(tif, line.data(), static_cast<uint32_t>(v), 0), 1);
  }
  TIFFClose(tif);
}

TEST(ReadSemImage, ZeissSampleAcceptance) {
  const fs::path path = fs::path(SEMVIS_SHARED_DIR) / "data/real/zeiss-metadata-sample.tif";
  ASSERT_TRUE(fs::exists(path)) << path;
  const SemImage image = ReadSemImage(path);
  EXPECT_EQ(image.pixels.width(), 1536);
  EXPECT_EQ(image.pixels.height(), 2048);
  EXPECT_EQ(image.bit_depth, 8);  // a palette image of grey data
  const SemMetadata& m = image.metadata;
  EXPECT_EQ(m.vendor, "zeiss");
  EXPECT_EQ(m.width, 1536);
  EXPECT_EQ(m.height, 2048);
  EXPECT_NEAR(m.magnification, 1000, 1e-9);
  EXPECT_NEAR(m.working_distance_m, 6.2e-3, 1e-12);
  EXPECT_NEAR(m.pixel_size_m, 5.582e-8, 1e-12);
  EXPECT_NEAR(m.pixel_size_m, 114.3e-6 / 2048, 1e-11);  // the two rules agree within 0.02%
  EXPECT_NEAR(m.hfw_m, 114.3e-6, 1e-12);
  EXPECT_NEAR(m.stage_tilt_rad, 0, 1e-12);
  EXPECT_NEAR(m.dwell_s, 1e-7, 1e-18);
  EXPECT_NEAR(m.beam_energy_ev, 1000, 1e-9);
  EXPECT_NEAR(m.beam_current_a, 216e-12, 1e-20);
  EXPECT_EQ(m.detector, "SE2");
  EXPECT_EQ(m.instrument, "Auriga 60");
  EXPECT_GT(m.raw.size(), 600u);
  // Pixels look like an SEM image, not a constant: a broad spread of grey values.
  long sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < image.pixels.size(); ++i) {
    sum += image.pixels.data()[i];
    sum2 += static_cast<long>(image.pixels.data()[i]) * image.pixels.data()[i];
  }
  const double mean = static_cast<double>(sum) / image.pixels.size();
  const double stddev = std::sqrt(static_cast<double>(sum2) / image.pixels.size() - mean * mean);
  EXPECT_GT(stddev, 10.0);
  EXPECT_LE(*std::max_element(image.pixels.data(), image.pixels.data() + image.pixels.size()), 255);
}

TEST(WriteSemTiff, RoundTrip16And8Bit) {
  const fs::path dir = TestDir("roundtrip");
  SemMetadata m;
  m.magnification = 500;
  m.working_distance_m = 1e-2;
  m.pixel_size_m = 2e-7;
  m.dwell_s = 5e-7;
  m.stage_tilt_rad = -0.1;
  m.detector = "SE";
  m.raw["AP_MAG"] = "Mag = 500 X";
  const ImageU16 image16 = Ramp(37, 21, 700);
  WriteSemTiff(dir / "a16.tif", image16, m);
  const SemImage back16 = ReadSemImage(dir / "a16.tif");
  EXPECT_EQ(back16.bit_depth, 16);
  ASSERT_EQ(back16.pixels.width(), 37);
  ASSERT_EQ(back16.pixels.height(), 21);
  EXPECT_TRUE(std::equal(image16.data(), image16.data() + image16.size(), back16.pixels.data()));
  EXPECT_EQ(back16.metadata.vendor, "semvis");
  EXPECT_EQ(back16.metadata.magnification, 500);
  EXPECT_EQ(back16.metadata.pixel_size_m, 2e-7);
  EXPECT_EQ(back16.metadata.stage_tilt_rad, -0.1);
  EXPECT_TRUE(std::isnan(back16.metadata.hfw_m));
  EXPECT_EQ(back16.metadata.detector, "SE");
  EXPECT_EQ(back16.metadata.raw.at("AP_MAG"), "Mag = 500 X");

  const ImageU16 image8 = Ramp(16, 9, 5);
  WriteSemTiff(dir / "a8.tif", image8, m, 8);
  const SemImage back8 = ReadSemImage(dir / "a8.tif");
  EXPECT_EQ(back8.bit_depth, 8);
  EXPECT_TRUE(std::equal(image8.data(), image8.data() + image8.size(), back8.pixels.data()));
  EXPECT_THROW(WriteSemTiff(dir / "bad.tif", image16, m, 8), InvalidArgument);
  EXPECT_THROW(WriteSemTiff(dir / "bad.tif", image16, m, 12), InvalidArgument);
  EXPECT_THROW(WriteSemTiff(dir / "bad.tif", ImageU16(), m), InvalidArgument);
  // Atomic writes leave only the finished files.
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"a16.tif", "a8.tif"}));
  EXPECT_THROW(WriteSemTiff(dir / "no_such_folder" / "x.tif", image16, m), IoError);
}

TEST(ReadSemImage, SyntheticFeiTiff) {
  const fs::path dir = TestDir("fei");
  const std::string ini =
      "[System]\r\nSystemType=Helios G4\r\n[Beam]\r\nHV=5000\r\n[EBeam]\r\nHFW=1.28e-05\r\n"
      "WD=0.004\r\n[Scan]\r\nPixelWidth=1e-08\r\nDwelltime=1e-07\r\n[Stage]\r\n"
      "StageT=0.6981317008\r\n[Detectors]\r\nName=TLD\r\n";
  std::vector<std::uint8_t> pixels(8 * 4);
  for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<std::uint8_t>(7 * i);
  WriteForeignTiff(dir / "fei.tif", 8, 4, 1, PHOTOMETRIC_MINISBLACK, pixels, 34682, ini);
  const SemImage image = ReadSemImage(dir / "fei.tif");
  EXPECT_EQ(image.bit_depth, 8);
  EXPECT_EQ(image.pixels(3, 2), 7 * 19);
  const SemMetadata& m = image.metadata;
  EXPECT_EQ(m.vendor, "fei");
  EXPECT_NEAR(m.pixel_size_m, 1e-8, 1e-20);
  EXPECT_NEAR(m.hfw_m, 1.28e-5, 1e-18);
  EXPECT_NEAR(m.working_distance_m, 4e-3, 1e-15);
  EXPECT_NEAR(m.stage_tilt_rad, 40 * std::numbers::pi / 180, 1e-9);
  EXPECT_NEAR(m.dwell_s, 1e-7, 1e-18);
  EXPECT_NEAR(m.beam_energy_ev, 5000, 1e-9);
  EXPECT_EQ(m.detector, "TLD");
  EXPECT_EQ(m.instrument, "Helios G4");
}

TEST(ReadSemImage, PaletteAndRgbBecomeGrey) {
  const fs::path dir = TestDir("colour");
  std::vector<std::uint8_t> index = {0, 10, 200, 255};
  WriteForeignTiff(dir / "palette.tif", 2, 2, 1, PHOTOMETRIC_PALETTE, index);
  const SemImage palette = ReadSemImage(dir / "palette.tif");
  EXPECT_EQ(palette.bit_depth, 8);
  EXPECT_EQ(palette.pixels(0, 0), 255);
  EXPECT_EQ(palette.pixels(1, 0), 245);
  EXPECT_EQ(palette.pixels(0, 1), 55);
  EXPECT_EQ(palette.pixels(1, 1), 0);

  // Grey stored as RGB copies exactly; real colour goes through Rec. 601 luma.
  std::vector<std::uint8_t> rgb = {90, 90, 90, 200, 0, 0};
  WriteForeignTiff(dir / "rgb.tif", 2, 1, 3, PHOTOMETRIC_RGB, rgb);
  const SemImage colour = ReadSemImage(dir / "rgb.tif");
  EXPECT_EQ(colour.pixels(0, 0), 90);
  EXPECT_EQ(colour.pixels(1, 0), 60);  // round(0.299 * 200)
}

TEST(ReadSemImage, NonTiffFilesHaveEmptyMetadata) {
  const fs::path dir = TestDir("png");
  ImageU8 image(5, 3, 17);
  image(4, 2) = 99;
  WriteImage(dir / "a.png", image);
  const SemImage back = ReadSemImage(dir / "a.png");
  EXPECT_EQ(back.pixels(4, 2), 99);
  EXPECT_EQ(back.pixels(0, 0), 17);
  EXPECT_EQ(back.metadata.width, 5);
  EXPECT_TRUE(back.metadata.vendor.empty());
  EXPECT_TRUE(std::isnan(back.metadata.pixel_size_m));
  EXPECT_TRUE(back.metadata.raw.empty());
}

TEST(ReadSemImage, MalformedOwnMetadataKeepsTheRawText) {
  const fs::path dir = TestDir("malformed");
  WriteSemTiff(dir / "a.tif", Ramp(4, 4, 1), SemMetadata{});
  // Rewrite with a broken description through libtiff directly.
  std::vector<std::uint8_t> pixels(16, 3);
  WriteForeignTiff(dir / "b.tif", 4, 4, 1, PHOTOMETRIC_MINISBLACK, pixels);
  TIFF* tif = TIFFOpen((dir / "b.tif").string().c_str(), "r+");
  ASSERT_NE(tif, nullptr);
  TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, "{\"semvis\": {\"magnification\": ");
  TIFFRewriteDirectory(tif);
  TIFFClose(tif);
  const SemImage image = ReadSemImage(dir / "b.tif");
  EXPECT_TRUE(std::isnan(image.metadata.magnification));
  EXPECT_EQ(image.metadata.raw.at("TIFF.ImageDescription"), "{\"semvis\": {\"magnification\": ");
  EXPECT_EQ(image.pixels(1, 1), 3);
}

// A minimal uncompressed little-endian TIFF with the directory BEFORE the pixel data, cut
// after `kept_bytes` bytes of pixel data: the header is fine, the strip is short.
void WriteTruncatedTiff(const fs::path& path, int width, int height, int kept_bytes) {
  std::string bytes = std::string("II*\0", 4);
  const auto u16 = [&](uint16_t x) { bytes += static_cast<char>(x & 0xff), bytes += static_cast<char>(x >> 8); };
  const auto u32 = [&](uint32_t x) { u16(x & 0xffff), u16(x >> 16); };
  u32(8);
  const uint16_t entries = 9;
  const uint32_t data_offset = 8 + 2 + 12 * entries + 4;
  u16(entries);
  const auto entry = [&](uint16_t tag, uint32_t value) { u16(tag), u16(4), u32(1), u32(value); };
  entry(256, width);
  entry(257, height);
  entry(258, 8);
  entry(259, 1);
  entry(262, 1);
  entry(273, data_offset);
  entry(277, 1);
  entry(278, height);
  entry(279, static_cast<uint32_t>(width * height));
  u32(0);
  bytes += std::string(kept_bytes, '\x40');
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<long>(bytes.size()));
}

TEST(ReadSemImage, HandMadeTiffReadsWhenComplete) {
  const fs::path dir = TestDir("handmade");
  WriteTruncatedTiff(dir / "complete.tif", 20, 10, 200);
  const SemImage image = ReadSemImage(dir / "complete.tif");
  EXPECT_EQ(image.pixels.width(), 20);
  EXPECT_EQ(image.pixels(19, 9), 0x40);
}

void ExpectIoErrorNaming(const fs::path& path) {
  try {
    ReadSemImage(path);
    FAIL() << "no error for " << path;
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find(path.filename().string()), std::string::npos) << e.what();
  }
}

TEST(ReadSemImage, BadFilesThrowIoErrorNamingTheFile) {
  const fs::path dir = TestDir("bad");
  ExpectIoErrorNaming(dir / "missing.tif");
  std::ofstream(dir / "text.tif") << "this is not an image at all";
  ExpectIoErrorNaming(dir / "text.tif");
  std::ofstream(dir / "header_only.tif", std::ios::binary).write("II*\0\x08\0\0\0", 8);
  ExpectIoErrorNaming(dir / "header_only.tif");
  // Truncated: the strips of an uncompressed image cut in half.
  std::vector<std::uint8_t> pixels(200 * 100, 42);
  WriteForeignTiff(dir / "full.tif", 200, 100, 1, PHOTOMETRIC_MINISBLACK, pixels);
  std::ifstream in(dir / "full.tif", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // libtiff writes the directory after the strips: keep the header, the first half of the
  // strip data and nothing else, so that the directory is gone as well.
  std::ofstream(dir / "truncated.tif", std::ios::binary).write(bytes.data(), 10000);
  ExpectIoErrorNaming(dir / "truncated.tif");
  WriteTruncatedTiff(dir / "short_strip.tif", 200, 100, 7000);
  ExpectIoErrorNaming(dir / "short_strip.tif");
}

std::string FileBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST(ParseSemTiff, ReadsFromMemoryAsFromTheFile) {
  const fs::path dir = TestDir("memory");
  SemMetadata metadata;
  metadata.pixel_size_m = 40e-9;
  WriteSemTiff(dir / "a.tif", Ramp(9, 5, 1000), metadata, 16);
  const SemImage file = ReadSemImage(dir / "a.tif");
  const SemImage memory = ParseSemTiff(FileBytes(dir / "a.tif"), "a.tif");
  EXPECT_EQ(memory.bit_depth, 16);
  ASSERT_EQ(memory.pixels.width(), 9);
  EXPECT_EQ(memory.pixels(8, 4), file.pixels(8, 4));
  EXPECT_EQ(memory.pixels(8, 4), (8 + 12) * 1000);
  EXPECT_DOUBLE_EQ(memory.metadata.pixel_size_m, 40e-9);
  EXPECT_THROW(ParseSemTiff("II*\0", "cut.tif"), IoError);
}

// A 240-byte file claiming 40000 x 40000 px: rejected on its header, before 3.2 GB are allocated.
TEST(ParseSemTiff, SizeOverTheLimitIsRejectedBeforeDecoding) {
  const fs::path dir = TestDir("bomb");
  WriteTruncatedTiff(dir / "bomb.tif", 40000, 40000, 100);
  try {
    ReadSemImage(dir / "bomb.tif");
    FAIL() << "no error";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("bomb.tif: image of 40000x40000 px is over the limit of 268435456 px"),
              std::string::npos) << e.what();
  }
  WriteTruncatedTiff(dir / "small.tif", 20, 10, 200);
  EXPECT_EQ(ParseSemTiff(FileBytes(dir / "small.tif"), "small.tif", 200).pixels.width(), 20);
  EXPECT_THROW(ParseSemTiff(FileBytes(dir / "small.tif"), "small.tif", 199), IoError);
}

}  // namespace
}  // namespace semvis
