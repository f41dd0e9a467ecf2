#include "semvis/microscope/sem_metadata.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>

namespace semvis {
namespace {

using internal::ParseQuantity;
using internal::Quantity;

TEST(ParseQuantity, UnitsToSi) {
  EXPECT_NEAR(*ParseQuantity("WD =  6.2 mm", Quantity::kLength), 6.2e-3, 1e-15);
  EXPECT_NEAR(*ParseQuantity("Width = 114.3 \xb5m", Quantity::kLength), 114.3e-6, 1e-15);  // Latin-1
  EXPECT_NEAR(*ParseQuantity("114.3 \xc2\xb5m", Quantity::kLength), 114.3e-6, 1e-15);     // UTF-8
  EXPECT_NEAR(*ParseQuantity("55.82 nm", Quantity::kLength), 55.82e-9, 1e-20);
  EXPECT_NEAR(*ParseQuantity("Mag =    1.00 K X", Quantity::kMagnification), 1000, 1e-12);
  EXPECT_NEAR(*ParseQuantity("Mag = 250 X", Quantity::kMagnification), 250, 1e-12);
  EXPECT_NEAR(*ParseQuantity("Tilt Angle =  30.0 \xb0", Quantity::kAngle), std::numbers::pi / 6,
              1e-12);
  EXPECT_NEAR(*ParseQuantity("Dwell Time = 100 ns", Quantity::kTime), 1e-7, 1e-20);
  EXPECT_NEAR(*ParseQuantity("Cycle Time = 40.4 Secs", Quantity::kTime), 40.4, 1e-12);
  EXPECT_NEAR(*ParseQuantity("EHT Target =  1.00 kV", Quantity::kEnergy), 1000, 1e-9);
  EXPECT_NEAR(*ParseQuantity("I Probe =    216 pA", Quantity::kCurrent), 216e-12, 1e-22);
  EXPECT_NEAR(*ParseQuantity("5.0e-09", Quantity::kLength), 5e-9, 1e-22);  // FEI: bare SI
  EXPECT_FALSE(ParseQuantity("Mag = abc K X", Quantity::kMagnification));
  EXPECT_FALSE(ParseQuantity("WD = 6.2 furlongs", Quantity::kLength));
  EXPECT_FALSE(ParseQuantity("", Quantity::kLength));
}

TEST(ToUtf8, Latin1IsConvertedAndUtf8Kept) {
  EXPECT_EQ(internal::ToUtf8("5 \xb0"), "5 \xc2\xb0");
  // Above U+10FFFF, a surrogate, an overlong form: not UTF-8, so read as Latin-1 (kept in
  // fuzz/regressions/sem_metadata: the JSON dump of the metadata threw).
  EXPECT_EQ(internal::ToUtf8("\xf4\xac\x86\x8c"), "\xc3\xb4\xc2\xac\xc2\x86\xc2\x8c");
  EXPECT_EQ(internal::ToUtf8("\xed\xa0\x80"), "\xc3\xad\xc2\xa0\xc2\x80");
  EXPECT_EQ(internal::ToUtf8("\xe0\x80\xaf"), "\xc3\xa0\xc2\x80\xc2\xaf");
  EXPECT_EQ(internal::ToUtf8("\xf4\x8f\xbf\xbf \xe2\x82\xac"), "\xf4\x8f\xbf\xbf \xe2\x82\xac");
  EXPECT_EQ(internal::ToUtf8("5 \xc2\xb0"), "5 \xc2\xb0");
  EXPECT_EQ(internal::ToUtf8("plain"), "plain");
}

// A Zeiss block in the file's layout: numeric preamble, key / "Label = value" pairs, CR LF.
std::string ZeissBlock(bool with_image_pixel_size, bool with_store) {
  std::string text = "0\r\n0\r\n1.116500e-007\r\n2\r\n";
  const auto add = [&](const char* key, const char* value) {
    text += std::string(key) + "\r\n" + value + "\r\n";
  };
  add("DP_DETECTOR_CHANNEL", "Signal A = InLens");
  if (with_store) add("DP_IMAGE_STORE", "Store resolution = 1024 * 768");
  add("DP_DWELL_TIME", "Dwell Time = 3.2 \xb5s");
  add("AP_MAG", "Mag =  25.00 K X");
  add("AP_WD", "WD =  4.1 mm");
  add("AP_WIDTH", "Width = 4.572 \xb5m");
  add("AP_PIXEL_SIZE", "Pixel Size = 8.9 nm");
  if (with_image_pixel_size) add("AP_IMAGE_PIXEL_SIZE", "Image Pixel Size = 4.465 nm");
  add("AP_STAGE_AT_T", "Stage at T =  12.5 \xb0");
  add("AP_ACTUALKV", "EHT =  5.00 kV");
  add("AP_IPROBE", "I Probe = 1.2 nA");
  add("AP_BRIGHTNESS", "Brightness = 4x9.1 %");
  add("DP_SEM", "Sem = Supra 55");
  text += std::string(64, '\0');
  return text;
}

TEST(ParseZeissMetadata, FieldsAndPixelSizeRule) {
  const SemMetadata m = ParseZeissMetadata(ZeissBlock(true, true));
  EXPECT_EQ(m.vendor, "zeiss");
  EXPECT_NEAR(m.magnification, 25000, 1e-9);
  EXPECT_NEAR(m.working_distance_m, 4.1e-3, 1e-15);
  EXPECT_NEAR(m.hfw_m, 4.572e-6, 1e-18);
  EXPECT_NEAR(m.pixel_size_m, 4.465e-9, 1e-20);  // rule 1: Image Pixel Size
  EXPECT_NEAR(m.stage_tilt_rad, 12.5 * std::numbers::pi / 180, 1e-12);
  EXPECT_NEAR(m.dwell_s, 3.2e-6, 1e-18);
  EXPECT_NEAR(m.beam_energy_ev, 5000, 1e-9);
  EXPECT_NEAR(m.beam_current_a, 1.2e-9, 1e-20);
  EXPECT_EQ(m.detector, "InLens");
  EXPECT_EQ(m.instrument, "Supra 55");
  EXPECT_EQ(m.raw.at("AP_MAG"), "Mag =  25.00 K X");
  EXPECT_EQ(m.raw.at("AP_STAGE_AT_T"), "Stage at T =  12.5 \xc2\xb0");  // now UTF-8
  EXPECT_EQ(m.raw.at("AP_BRIGHTNESS"), "Brightness = 4x9.1 %");       // kept though malformed

  // Rule 2: Width / store resolution width; rule 3: the scan's Pixel Size.
  EXPECT_NEAR(ParseZeissMetadata(ZeissBlock(false, true)).pixel_size_m, 4.572e-6 / 1024, 1e-20);
  EXPECT_NEAR(ParseZeissMetadata(ZeissBlock(false, false)).pixel_size_m, 8.9e-9, 1e-20);
}

TEST(ParseZeissMetadata, MalformedValuesAreSkippedWithRawKept) {
  const SemMetadata m = ParseZeissMetadata("AP_MAG\r\nMag = lots K X\r\nAP_WD\r\nWD = 6.2 mm\r\n");
  EXPECT_TRUE(std::isnan(m.magnification));
  EXPECT_EQ(m.raw.at("AP_MAG"), "Mag = lots K X");
  EXPECT_NEAR(m.working_distance_m, 6.2e-3, 1e-15);
  const SemMetadata empty = ParseZeissMetadata("");
  EXPECT_TRUE(empty.raw.empty());
  EXPECT_TRUE(std::isnan(empty.pixel_size_m));
}

// "1e308 MV" overflowed to inf, and 0 or negative sizes were kept (issue 16: a pixel size of
// -5 nm mirrors a reconstruction); fuzz/sem_metadata_fuzzer checks every known value.
TEST(ParseZeissMetadata, NonPositiveAndOverflowingValuesStayUnknown) {
  const SemMetadata m = ParseZeissMetadata(
      "AP_IMAGE_PIXEL_SIZE\r\nImage Pixel Size = -5 nm\r\nAP_WD\r\nWD = 0 mm\r\n"
      "AP_ACTUALKV\r\nEHT = 1e308 MV\r\nAP_STAGE_AT_T\r\nStage at T = -12.5 deg\r\n");
  EXPECT_TRUE(std::isnan(m.pixel_size_m));
  EXPECT_TRUE(std::isnan(m.working_distance_m));
  EXPECT_TRUE(std::isnan(m.beam_energy_ev));
  EXPECT_NEAR(m.stage_tilt_rad, -12.5 * std::numbers::pi / 180, 1e-12);  // a tilt may be negative
  EXPECT_EQ(m.raw.at("AP_IMAGE_PIXEL_SIZE"), "Image Pixel Size = -5 nm");
  EXPECT_FALSE(ParseQuantity("1e308 MV", Quantity::kEnergy));
  nlohmann::json json = {{"pixel_size_m", -1e-9}, {"hfw_m", 0}, {"dwell_s", 1e-6}, {"width", 1e12}};
  const SemMetadata j = json.get<SemMetadata>();
  EXPECT_TRUE(std::isnan(j.pixel_size_m));
  EXPECT_TRUE(std::isnan(j.hfw_m));
  EXPECT_DOUBLE_EQ(j.dwell_s, 1e-6);
  EXPECT_EQ(j.width, 0);
}

TEST(ParseFeiMetadata, IniFields) {
  const std::string ini =
      "[User]\r\nDate=03/14/2019\r\n[System]\r\nSystemType=Quanta FEG 250\r\n"
      "[Beam]\r\nHV=10000\r\n[EBeam]\r\nHFW=2.56e-05\r\nWD=0.0101\r\nBeamCurrent=3.4e-11\r\n"
      "[Scan]\r\nPixelWidth=2.5e-08\r\nDwelltime=3e-06\r\nHorFieldsize=2.5e-05\r\n"
      "[Stage]\r\nStageT=0.2617993878\r\nWorkingDistance=0.0102\r\n"
      "[Detectors]\r\nName=ETD\r\nNumber=1\r\n[Image]\r\nMagCanvasRealWidth=0.128\r\n";
  const SemMetadata m = ParseFeiMetadata(ini);
  EXPECT_EQ(m.vendor, "fei");
  EXPECT_NEAR(m.pixel_size_m, 2.5e-8, 1e-20);
  EXPECT_NEAR(m.hfw_m, 2.56e-5, 1e-18);  // EBeam HFW over Scan HorFieldsize
  EXPECT_NEAR(m.working_distance_m, 0.0101, 1e-15);
  EXPECT_NEAR(m.stage_tilt_rad, 0.2617993878, 1e-12);
  EXPECT_NEAR(m.dwell_s, 3e-6, 1e-18);
  EXPECT_NEAR(m.beam_energy_ev, 10000, 1e-9);
  EXPECT_NEAR(m.beam_current_a, 3.4e-11, 1e-22);
  EXPECT_NEAR(m.magnification, 0.128 / 2.56e-5, 1e-6);
  EXPECT_EQ(m.detector, "ETD");
  EXPECT_EQ(m.instrument, "Quanta FEG 250");
  EXPECT_EQ(m.raw.at("Scan.PixelWidth"), "2.5e-08");

  const SemMetadata bad = ParseFeiMetadata("[Scan]\nPixelWidth=n/a\nDwelltime=1e-6\n");
  EXPECT_TRUE(std::isnan(bad.pixel_size_m));
  EXPECT_EQ(bad.raw.at("Scan.PixelWidth"), "n/a");
  EXPECT_NEAR(bad.dwell_s, 1e-6, 1e-18);
  EXPECT_TRUE(std::isnan(bad.magnification));
}

TEST(SemMetadataJson, RoundTripWithUnknownsAsNull) {
  SemMetadata m;
  m.magnification = 1000;
  m.pixel_size_m = 5.582e-8;
  m.detector = "SE2";
  m.width = 12;
  m.raw["AP_WD"] = "WD = 6.2 mm";
  const nlohmann::json json = m;
  EXPECT_TRUE(json.at("working_distance_m").is_null());
  EXPECT_EQ(json.at("magnification").get<double>(), 1000);
  const SemMetadata back = json.get<SemMetadata>();
  EXPECT_EQ(back.magnification, 1000);
  EXPECT_EQ(back.pixel_size_m, 5.582e-8);
  EXPECT_TRUE(std::isnan(back.working_distance_m));
  EXPECT_EQ(back.detector, "SE2");
  EXPECT_EQ(back.width, 12);
  EXPECT_EQ(back.raw.at("AP_WD"), "WD = 6.2 mm");
  // A value of the wrong type is skipped, the rest is kept.
  nlohmann::json damaged = json;
  damaged["dwell_s"] = "fast";
  const SemMetadata partial = damaged.get<SemMetadata>();
  EXPECT_TRUE(std::isnan(partial.dwell_s));
  EXPECT_EQ(partial.magnification, 1000);
}

}  // namespace
}  // namespace semvis
