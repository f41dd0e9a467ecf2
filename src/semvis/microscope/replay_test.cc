#include "semvis/microscope/replay.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "semvis/core/check.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/microscope/timing.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

// Three 40 x 30 frames; pixel value = 1000 * frame + 40 * v + u identifies everything.
fs::path MakeSequence(const std::string& name) {
  const fs::path dir = fs::path(testing::TempDir()) / ("semvis_replay_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (int frame = 0; frame < 3; ++frame) {
    ImageU16 image(40, 30);
    for (int v = 0; v < 30; ++v) {
      for (int u = 0; u < 40; ++u) image(u, v) = static_cast<std::uint16_t>(1000 * frame + 40 * v + u);
    }
    SemMetadata m;
    m.pixel_size_m = 1e-8;
    m.dwell_s = 1e-6;
    m.magnification = 2000 + frame;
    // Written in reverse name order so that sorting matters.
    WriteSemTiff(dir / ("frame_" + std::to_string(frame) + ".tif"), image, m);
  }
  return dir;
}

TEST(Replay, ListImageFilesSortsByName) {
  const fs::path dir = MakeSequence("list");
  std::ofstream(dir / "notes.txt") << "not an image";
  const auto files = ListImageFiles(dir);
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].filename(), "frame_0.tif");
  EXPECT_EQ(files[2].filename(), "frame_2.tif");
  EXPECT_THROW(ListImageFiles(dir / "missing"), IoError);
}

TEST(Replay, FullFramesInOrderThenAClearEnd) {
  ReplayController replay = ReplayController::FromFolder(MakeSequence("full"), {});
  EXPECT_EQ(replay.capabilities().field_size, 40);
  const ScanRequest request = ScanRequest::FullFrame(40, 30, 500e-9);
  for (int frame = 0; frame < 3; ++frame) {
    ASSERT_FALSE(replay.AtEnd());
    const ScanResult result = replay.Scan(request);
    EXPECT_EQ(result.image(7, 5), 1000 * frame + 40 * 5 + 7);
    EXPECT_EQ(result.mask(39, 29), 1);
    EXPECT_EQ(result.metadata.magnification, 2000 + frame);
    EXPECT_EQ(result.metadata.dwell_s, 500e-9);
    EXPECT_EQ(result.bit_depth, 16);
  }
  EXPECT_TRUE(replay.AtEnd());
  EXPECT_THROW(replay.Scan(request), RuntimeError);
}

TEST(Replay, LoopCycles) {
  ReplayController::Options options;
  options.loop = true;
  ReplayController replay = ReplayController::FromFolder(MakeSequence("loop"), options);
  const ScanRequest request = ScanRequest::FullFrame(40, 30, 500e-9);
  for (int i = 0; i < 7; ++i) {
    EXPECT_EQ(replay.Scan(request).image(0, 0), 1000 * (i % 3));
    EXPECT_FALSE(replay.AtEnd());
  }
}

TEST(Replay, RegionsCropMaskAndTimes) {
  ReplayController::Options options;
  options.start_s = 10.0;
  ReplayController replay = ReplayController::FromFolder(MakeSequence("regions"), options);
  ScanRequest request;
  request.image_width = 40;
  request.image_height = 30;
  request.regions = {{5, 4, 6, 3, 1e-6}, {30, 20, 4, 5, 2e-6}};
  const ScanResult result = replay.Scan(request);
  int scanned = 0;
  for (int v = 0; v < 30; ++v) {
    for (int u = 0; u < 40; ++u) {
      const bool inside = (u >= 5 && u < 11 && v >= 4 && v < 7) || (u >= 30 && u < 34 && v >= 20 && v < 25);
      EXPECT_EQ(result.mask(u, v), inside ? 1 : 0) << u << "," << v;
      EXPECT_EQ(result.image(u, v), inside ? 40 * v + u : 0) << u << "," << v;
      scanned += inside;
    }
  }
  EXPECT_EQ(scanned, 6 * 3 + 4 * 5);
  const ScanCapabilities caps = DefaultCapabilities();
  ASSERT_EQ(result.lines.size(), 8u);
  const double first_line_s = 10.0 + caps.request_overhead_s + caps.region_settle_s;
  EXPECT_NEAR(result.lines[0].start_s, first_line_s, 1e-12);
  EXPECT_NEAR(result.PixelTime(5, 4), first_line_s + 0.5e-6, 1e-12);
  EXPECT_NEAR(result.PixelTime(10, 6), first_line_s + 2 * (6e-6 + caps.line_flyback_s) + 5.5e-6, 1e-12);
  const double region1_s = first_line_s + 3 * (6e-6 + caps.line_flyback_s) + caps.region_settle_s;
  EXPECT_NEAR(result.PixelTime(30, 20), region1_s + 1e-6, 1e-12);
  EXPECT_TRUE(std::isnan(result.PixelTime(0, 0)));
  EXPECT_NEAR(result.start_s, 10.0, 1e-12);
  EXPECT_NEAR(result.duration_s, ScanDuration(request, caps), 1e-15);
  // The clock runs on: the next frame starts where this one ended.
  const ScanResult next = replay.Scan(ScanRequest::FullFrame(40, 30, 1e-6));
  EXPECT_NEAR(next.start_s, 10.0 + result.duration_s, 1e-12);
  EXPECT_EQ(next.image(3, 3), 1000 + 40 * 3 + 3);
}

TEST(Replay, OriginAndStepSubsampleTheFrame) {
  ReplayController replay = ReplayController::FromFolder(MakeSequence("step"), {});
  ScanRequest request = ScanRequest::FullFrame(10, 8, 1e-6, 3);
  request.field_origin_x = 4;
  request.field_origin_y = 2;
  const ScanResult result = replay.Scan(request);
  EXPECT_EQ(result.image(0, 0), 40 * 2 + 4);
  EXPECT_EQ(result.image(9, 7), 40 * (2 + 21) + (4 + 27));
  EXPECT_NEAR(result.metadata.pixel_size_m, 3e-8, 1e-20);
  EXPECT_EQ(result.metadata.width, 10);
  // One more step would reach column 4 + 3 * 12 = 40, outside the 40-wide frame.
  request = ScanRequest::FullFrame(13, 8, 1e-6, 3);
  request.field_origin_x = 4;
  EXPECT_THROW(replay.Scan(request), InvalidArgument);
  // Last column 39: inside. The rejected request did not use up frame 1.
  request.field_origin_x = 3;
  EXPECT_EQ(replay.Scan(request).image(12, 0), 1000 + 39);
}

TEST(Replay, BadInput) {
  EXPECT_THROW(ReplayController({}, {}), InvalidArgument);
  EXPECT_THROW(ReplayController({"/no/such/file.tif"}, {}), IoError);
  ReplayController::Options options;
  options.capabilities.min_dwell_s = -1;
  EXPECT_THROW(ReplayController::FromFolder(MakeSequence("bad"), options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
