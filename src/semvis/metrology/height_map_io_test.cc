#include "semvis/metrology/height_map_io.h"

#include <gtest/gtest.h>
#include <tiffio.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

std::filesystem::path TempDir() {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_metrology_io_test";
  std::filesystem::create_directories(dir);
  return dir;
}

HeightMap RandomMap(int w, int h, double pixel_m) {
  std::mt19937_64 rng(11);
  std::normal_distribution<float> z(0, 1e-6f);
  HeightMap map;
  map.pixel_size_m = pixel_m;
  map.x_min_m = -12.5e-6;
  map.y_max_m = 7.25e-6;
  map.plane_from_world.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  map.plane_from_world.translation() = Eigen::Vector3d(1e-6, 2e-6, -3e-6);
  map.height_m.Resize(w, h);
  for (std::size_t k = 0; k < map.height_m.size(); ++k) map.height_m.data()[k] = z(rng);
  map.height_m(3, 2) = NAN;
  return map;
}

// A one-sample TIFF of another writer (libtiff), open for its rows.
TIFF* OpenForeignTiff(const std::filesystem::path& path, std::uint32_t w, std::uint32_t h, int bits, int format) {
  TIFF* t = TIFFOpen(path.string().c_str(), "w");
  if (!t) return t;
  TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
  TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
  TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, bits);
  TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, 1);
  TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, format);
  TIFFSetField(t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
  return t;
}

TEST(HeightTiff, RoundTripKeepsHeightsPixelSizeAndFrame) {
  const HeightMap map = RandomMap(37, 23, 56.7e-9);
  const std::filesystem::path path = TempDir() / "height.tif";
  WriteHeightTiff(path, map);
  const HeightMap back = ReadHeightTiff(path);
  ASSERT_EQ(back.height_m.width(), 37);
  ASSERT_EQ(back.height_m.height(), 23);
  for (std::size_t k = 0; k < map.height_m.size(); ++k) {
    const float a = map.height_m.data()[k], b = back.height_m.data()[k];
    if (std::isnan(a)) {
      EXPECT_TRUE(std::isnan(b));
    } else {
      EXPECT_EQ(a, b);  // bit-exact floats
    }
  }
  EXPECT_DOUBLE_EQ(back.pixel_size_m, 56.7e-9);
  EXPECT_DOUBLE_EQ(back.x_min_m, -12.5e-6);
  EXPECT_DOUBLE_EQ(back.y_max_m, 7.25e-6);
  EXPECT_TRUE(back.plane_from_world.matrix().isApprox(map.plane_from_world.matrix(), 1e-15));
  EXPECT_EQ(back.ValidCount(), 37 * 23 - 1);
  // Other readers see a float TIFF and the resolution in pixels per centimetre.
  TIFF* t = TIFFOpen(path.string().c_str(), "r");
  ASSERT_NE(t, nullptr);
  std::uint16_t format = 0, unit = 0;
  float xres = 0;
  TIFFGetField(t, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetField(t, TIFFTAG_RESOLUTIONUNIT, &unit);
  TIFFGetField(t, TIFFTAG_XRESOLUTION, &xres);
  TIFFClose(t);
  EXPECT_EQ(format, SAMPLEFORMAT_IEEEFP);
  EXPECT_EQ(unit, RESUNIT_CENTIMETER);
  EXPECT_NEAR(0.01 / xres, 56.7e-9, 56.7e-9 * 1e-6);
}

TEST(HeightTiff, PixelSizeFromResolutionAlone) {
  // A float TIFF from another program: no semvis description, 4000 pixels per cm (2.5 um).
  const std::filesystem::path path = TempDir() / "foreign.tif";
  TIFF* t = OpenForeignTiff(path, 4, 2, 32, SAMPLEFORMAT_IEEEFP);
  ASSERT_NE(t, nullptr);
  TIFFSetField(t, TIFFTAG_COMPRESSION, COMPRESSION_ADOBE_DEFLATE);
  TIFFSetField(t, TIFFTAG_RESOLUTIONUNIT, RESUNIT_CENTIMETER);
  TIFFSetField(t, TIFFTAG_XRESOLUTION, 4000.0f);
  TIFFSetField(t, TIFFTAG_YRESOLUTION, 4000.0f);
  float row[4] = {1, 2, 3, 4};
  for (std::uint32_t v = 0; v < 2; ++v) ASSERT_EQ(TIFFWriteScanline(t, row, v, 0), 1);
  TIFFClose(t);
  const HeightMap map = ReadHeightTiff(path);
  EXPECT_NEAR(map.pixel_size_m, 2.5e-6, 1e-15);
  EXPECT_EQ(map.height_m(3, 1), 4.0f);
}

TEST(HeightTiff, BadInput) {
  const std::filesystem::path dir = TempDir();
  EXPECT_THROW(ReadHeightTiff(dir / "missing.tif"), IoError);
  {
    std::ofstream(dir / "text.tif") << "not a tiff";
  }
  EXPECT_THROW(ReadHeightTiff(dir / "text.tif"), IoError);
  // An integer TIFF is an image, not a height map.
  TIFF* t = OpenForeignTiff(dir / "u16.tif", 2, 1, 16, SAMPLEFORMAT_UINT);
  ASSERT_NE(t, nullptr);
  std::uint16_t row[2] = {1, 2};
  TIFFWriteScanline(t, row, 0, 0);
  TIFFClose(t);
  try {
    ReadHeightTiff(dir / "u16.tif");
    ADD_FAILURE() << "no throw";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("not a height map"), std::string::npos) << e.what();
  }
  HeightMap no_size = RandomMap(4, 4, 0);
  EXPECT_THROW(WriteHeightTiff(dir / "bad.tif", no_size), InvalidArgument);
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.tif"));
}

TEST(HeightPng, WritesAColourImageWithBars) {
  const HeightMap map = RandomMap(64, 32, 100e-9);
  const std::filesystem::path path = TempDir() / "height.png";
  WriteHeightPng(path, map);
  ASSERT_TRUE(std::filesystem::exists(path));
  // 64 px wide maps are enlarged 8x (512 px) plus the bars: a few kB at least.
  EXPECT_GT(std::filesystem::file_size(path), 5000u);
}

TEST(ProfileCsv, Rows) {
  const std::filesystem::path path = TempDir() / "profile.csv";
  WriteProfileCsv(path, {{0, 1, 2, 3e-7}, {1e-7, 2, 2, NAN}});
  std::ifstream in(path);
  std::string header, a, b;
  std::getline(in, header);
  std::getline(in, a);
  std::getline(in, b);
  EXPECT_EQ(header, "distance_m,u_px,v_px,height_m");
  EXPECT_EQ(a, "0,1,2,3e-07");
  EXPECT_EQ(b, "1e-07,2,2,nan");
}

}  // namespace
}  // namespace semvis
