#include "semvis/microscope/scan.h"

#include <gtest/gtest.h>

#include <cmath>

#include "semvis/core/check.h"
#include "semvis/microscope/timing.h"

namespace semvis {
namespace {

// A minimal back-end: every scanned pixel reads its own column index.
class FakeController : public ScanController {
 public:
  explicit FakeController(ScanCapabilities caps) : caps_(std::move(caps)) {}
  const ScanCapabilities& capabilities() const override { return caps_; }
  ScanResult Scan(const ScanRequest& request) override {
    CheckRequest(request);
    ScanResult result;
    result.image.Resize(request.image_width, request.image_height);
    result.mask.Resize(request.image_width, request.image_height);
    result.lines = ScheduleLines(request, caps_, 0.0);
    result.duration_s = EstimateDuration(request);
    for (const ScanLine& line : result.lines) {
      for (int u = line.u_begin; u < line.u_end; ++u) {
        result.image(u, line.v) = static_cast<std::uint16_t>(u);
        result.mask(u, line.v) = 1;
      }
    }
    return result;
  }

 private:
  ScanCapabilities caps_;
};

TEST(ScanRequest, FullFrameAndCounts) {
  const ScanRequest request = ScanRequest::FullFrame(500, 400, 500e-9, 4);
  EXPECT_EQ(request.image_width, 500);
  EXPECT_EQ(request.step, 4);
  ASSERT_EQ(request.regions.size(), 1u);
  EXPECT_EQ(request.regions[0].width, 500);
  EXPECT_EQ(request.regions[0].height, 400);
  EXPECT_EQ(request.PixelCount(), 200000);
  EXPECT_EQ(request.LineCount(), 400);
}

TEST(ScanCapabilities, Check) {
  EXPECT_TRUE(ScanCapabilities{}.Check());
  EXPECT_TRUE(DefaultCapabilities().Check());
  ScanCapabilities bad;
  bad.min_dwell_s = 2e-6;
  bad.max_dwell_s = 1e-6;
  EXPECT_FALSE(bad.Check());
  bad = ScanCapabilities{};
  bad.line_flyback_s = -1;
  EXPECT_FALSE(bad.Check());
  bad = ScanCapabilities{};
  bad.dwell_set_s = {1e-7, 0};
  EXPECT_FALSE(bad.Check());
}

TEST(ScanController, CheckRequestRejectsBadRequests) {
  FakeController controller(DefaultCapabilities());
  EXPECT_NO_THROW(controller.CheckRequest(ScanRequest::FullFrame(512, 512, 500e-9, 32)));
  // 512 * 33 > 2^14: the grid leaves the field.
  EXPECT_THROW(controller.CheckRequest(ScanRequest::FullFrame(512, 512, 500e-9, 33)),
               InvalidArgument);
  EXPECT_THROW(controller.CheckRequest(ScanRequest::FullFrame(0, 10, 500e-9)), InvalidArgument);
  EXPECT_THROW(controller.CheckRequest(ScanRequest::FullFrame(10, 10, 500e-9, 0)),
               InvalidArgument);
  EXPECT_THROW(controller.CheckRequest(ScanRequest::FullFrame(10, 10, 10e-9)), InvalidArgument);
  EXPECT_THROW(controller.CheckRequest(ScanRequest::FullFrame(10, 10, 1e-3)), InvalidArgument);
  // Inside the range but off the 50 ns grid: accepted (quantized with a warning).
  EXPECT_NO_THROW(controller.CheckRequest(ScanRequest::FullFrame(10, 10, 260e-9)));

  ScanRequest request = ScanRequest::FullFrame(100, 100, 500e-9);
  request.regions = {{90, 0, 11, 5, 500e-9}};
  try {
    controller.CheckRequest(request);
    FAIL() << "region outside the grid accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("regions[0]"), std::string::npos) << e.what();
  }
  request.regions = {{0, 0, 0, 5, 500e-9}};
  EXPECT_THROW(controller.CheckRequest(request), InvalidArgument);
  request.regions.clear();
  EXPECT_THROW(controller.CheckRequest(request), InvalidArgument);
  request.regions.assign(65, ScanRegion{0, 0, 4, 4, 500e-9});
  EXPECT_THROW(controller.CheckRequest(request), InvalidArgument);
  request.regions.resize(64);
  EXPECT_NO_THROW(controller.CheckRequest(request));
}

TEST(ScanController, DefaultQuantizeAndEstimate) {
  FakeController controller(ZeroOverheadCapabilities());
  EXPECT_NEAR(controller.QuantizeDwell(530e-9), 550e-9, 1e-18);
  EXPECT_NEAR(controller.EstimateDuration(ScanRequest::FullFrame(500, 500, 500e-9)), 0.125, 1e-15);
}

TEST(ScanResult, PixelTimeUsesTheLastScanAndNaNElsewhere) {
  FakeController controller(DefaultCapabilities());
  ScanRequest request = ScanRequest::FullFrame(50, 50, 1e-6);
  request.regions = {{0, 10, 20, 2, 1e-6}, {5, 10, 10, 1, 1e-6}};
  const ScanResult result = controller.Scan(request);
  ASSERT_EQ(result.lines.size(), 3u);
  EXPECT_NEAR(result.PixelTime(0, 10), result.lines[0].start_s + 0.5e-6, 1e-12);
  // (7, 10) was scanned by both regions: the second scan's time.
  EXPECT_NEAR(result.PixelTime(7, 10), result.lines[2].start_s + 2.5e-6, 1e-12);
  EXPECT_GT(result.PixelTime(7, 10), result.PixelTime(7, 11));
  EXPECT_TRUE(std::isnan(result.PixelTime(30, 10)));
  EXPECT_TRUE(std::isnan(result.PixelTime(0, 9)));
  EXPECT_TRUE(std::isnan(result.PixelTime(-1, 10)));
  EXPECT_EQ(result.mask(19, 11), 1);
  EXPECT_EQ(result.mask(20, 11), 0);
}

}  // namespace
}  // namespace semvis
