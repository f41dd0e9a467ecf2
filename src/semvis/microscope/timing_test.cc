#include "semvis/microscope/timing.h"

#include <gtest/gtest.h>

#include <cmath>

namespace semvis {
namespace {

// Thesis Table 4.1: frame rate (Hz) versus image size and pixel time, DISS 5.
struct TableCell {
  int size;
  double dwell_ns;
  double rate_hz;
};

constexpr TableCell kTable41[] = {
    {100, 250, 400}, {200, 250, 100},   {500, 250, 16},  {1000, 250, 4},
    {100, 500, 200}, {200, 500, 50},    {500, 500, 8},   {1000, 500, 2},
    {100, 1000, 100}, {200, 1000, 25},  {500, 1000, 4},  {1000, 1000, 1},
    {100, 2000, 50}, {200, 2000, 12.5}, {500, 2000, 2},  {1000, 2000, 0.5},
    {100, 4000, 25}, {200, 4000, 6.25}, {500, 4000, 1},  {1000, 4000, 0.25},
};

TEST(Timing, ReproducesTable41WithZeroOverheads) {
  const ScanCapabilities caps = ZeroOverheadCapabilities();
  for (const TableCell& cell : kTable41) {
    const ScanRequest request = ScanRequest::FullFrame(cell.size, cell.size, cell.dwell_ns * 1e-9);
    const double duration_s = ScanDuration(request, caps);
    EXPECT_NEAR(1.0 / duration_s, cell.rate_hz, 1e-12 * cell.rate_hz)
        << cell.size << " px at " << cell.dwell_ns << " ns";
  }
}

TEST(Timing, DefaultOverheadsFollowTheFormula) {
  const ScanCapabilities caps = DefaultCapabilities();
  ASSERT_TRUE(caps.Check());
  EXPECT_EQ(caps.field_size, 16384);
  ScanRequest request;
  request.image_width = 500;
  request.image_height = 500;
  request.regions = {{0, 0, 40, 30, 500e-9}, {100, 200, 20, 10, 1000e-9}};
  // 1 ms + (100 us + 30 * (40 * 500 ns + 50 us)) + (100 us + 10 * (20 * 1 us + 50 us))
  const double expected = 1e-3 + (100e-6 + 30 * (20e-6 + 50e-6)) + (100e-6 + 10 * (20e-6 + 50e-6));
  EXPECT_NEAR(ScanDuration(request, caps), expected, 1e-15);
  EXPECT_NEAR(expected, 4.0e-3, 1e-15);
  // A full 500 x 500 frame at 500 ns: 0.125 s of pixels + 25 ms flyback + 1.1 ms.
  EXPECT_NEAR(ScanDuration(ScanRequest::FullFrame(500, 500, 500e-9), caps), 0.1511, 1e-12);
}

TEST(Timing, QuantizeDwell) {
  const ScanCapabilities caps = DefaultCapabilities();
  EXPECT_EQ(QuantizeDwell(250e-9, caps), 250e-9);  // exact values come back unchanged
  EXPECT_NEAR(QuantizeDwell(260e-9, caps), 250e-9, 1e-18);
  EXPECT_NEAR(QuantizeDwell(280e-9, caps), 300e-9, 1e-18);
  EXPECT_NEAR(QuantizeDwell(275e-9, caps), 300e-9, 1e-18);  // ties go to the longer dwell
  EXPECT_EQ(QuantizeDwell(10e-9, caps), 100e-9);
  EXPECT_EQ(QuantizeDwell(1.0, caps), 100e-6);
  EXPECT_TRUE(IsAllowedDwell(4000e-9, caps));
  EXPECT_FALSE(IsAllowedDwell(260e-9, caps));
  EXPECT_FALSE(IsAllowedDwell(0, caps));

  ScanCapabilities discrete = caps;
  discrete.dwell_set_s = {100e-9, 400e-9, 3.2e-6};
  EXPECT_EQ(QuantizeDwell(240e-9, discrete), 100e-9);
  EXPECT_EQ(QuantizeDwell(260e-9, discrete), 400e-9);
  EXPECT_EQ(QuantizeDwell(1e-3, discrete), 3.2e-6);
  EXPECT_TRUE(IsAllowedDwell(400e-9, discrete));
  EXPECT_FALSE(IsAllowedDwell(500e-9, discrete));
}

TEST(Timing, QuantizedDwellIsUsedInTheDuration) {
  const ScanCapabilities caps = ZeroOverheadCapabilities();
  EXPECT_NEAR(ScanDuration(ScanRequest::FullFrame(100, 100, 260e-9), caps), 1e4 * 250e-9, 1e-15);
}

TEST(Timing, ScheduleLinesGivesEveryLineInOrder) {
  ScanCapabilities caps = DefaultCapabilities();
  ScanRequest request;
  request.image_width = 64;
  request.image_height = 64;
  request.regions = {{10, 20, 8, 3, 1e-6}, {0, 0, 4, 2, 2e-6}};
  const double start_s = 5.0;
  const std::vector<ScanLine> lines = ScheduleLines(request, caps, start_s);
  ASSERT_EQ(lines.size(), 5u);
  const double line0 = start_s + 1e-3 + 100e-6;
  EXPECT_EQ(lines[0].region, 0);
  EXPECT_EQ(lines[0].v, 20);
  EXPECT_EQ(lines[0].u_begin, 10);
  EXPECT_EQ(lines[0].u_end, 18);
  EXPECT_NEAR(lines[0].start_s, line0, 1e-12);
  EXPECT_NEAR(lines[2].start_s, line0 + 2 * (8e-6 + 50e-6), 1e-12);
  EXPECT_EQ(lines[2].v, 22);
  const double region1 = line0 + 3 * (8e-6 + 50e-6) + 100e-6;
  EXPECT_EQ(lines[3].region, 1);
  EXPECT_EQ(lines[3].v, 0);
  EXPECT_NEAR(lines[3].start_s, region1, 1e-12);
  EXPECT_NEAR(lines[4].start_s, region1 + 4 * 2e-6 + 50e-6, 1e-12);
  EXPECT_EQ(lines[4].dwell_s, 2e-6);
  // Pixel times sit at the dwell centre; the last line ends exactly at the request's end.
  EXPECT_NEAR(lines[0].PixelTime(10), line0 + 0.5e-6, 1e-12);
  EXPECT_NEAR(lines[0].PixelTime(17), line0 + 7.5e-6, 1e-12);
  EXPECT_NEAR(lines[4].start_s + 4 * 2e-6 + 50e-6, start_s + ScanDuration(request, caps), 1e-12);
}

}  // namespace
}  // namespace semvis
