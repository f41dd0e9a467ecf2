// What Tracker::Track takes from a scan besides the image. Row times: a body moving during a
// 0.15 s frame is sheared in the image; searching each sample where the body was when its row
// was scanned removes that shear from the pose at the frame's middle time. The scan mask: on a
// partial scan (regions of interest) samples whose search line leaves the scanned pixels are
// skipped, so region borders are not taken for edges and unscanned parts do not count as lost.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/sim_test_util.h"
#include "semvis/track/tracker.h"

namespace semvis {
namespace {

// Row times of a full frame: each line's dwell centre.
std::vector<double> RowTimes(const ScanResult& scan, int height) {
  std::vector<double> t(height, std::numeric_limits<double>::quiet_NaN());
  for (const ScanLine& l : scan.lines) {
    if (!std::isfinite(t[l.v])) t[l.v] = l.start_s + 0.5 * (l.u_end - l.u_begin) * l.dwell_s;
  }
  return t;
}

// Mean image distance of the tracked edge points between estimate and truth.
double ImageError(const Camera& camera, const Tracker& tracker, int body, const SE3& estimate, const SE3& truth) {
  return MeanSampleDisplacementPx(camera, tracker.last_samples(), body, estimate, truth);
}

// The demo's gripper on the rectangle path at 200x (28 um/s, 3.7 px per frame), first 12 frames.
double MeanErrorPx(bool compensate) {
  const Scenario scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_rectangle.json");
  SimulatedSem sem(scenario.scene, scenario.sem);
  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  const ScanRequest& request = start.request;
  const Camera& camera = start.camera;
  TrackerOptions options;
  options.scan_compensation = compensate;
  Tracker tracker(camera, start.models, start.initial, options);
  double sum = 0.0;
  int count = 0;
  for (int f = 0; f < 12; ++f) {
    const ScanResult scan = sem.Scan(request);
    const std::vector<double> rows = RowTimes(scan, Height(camera));
    const TrackResult r = tracker.Track(scan.image.view(), scan.MidTime(), rows);
    const std::vector<BodyPose> truth = sem.GroundTruth(scan.MidTime());
    for (std::size_t b = 0; b < r.bodies.size(); ++b) {
      EXPECT_EQ(r.bodies[b].status, TrackStatus::kOk) << f << ": " << r.bodies[b].reason;
      if (f < 3) continue;  // the velocity needs two good frames
      sum += ImageError(camera, tracker, static_cast<int>(b), r.bodies[b].camera_from_model, truth[b].camera_from_model);
      ++count;
    }
  }
  return sum / count;
}

TEST(ScanCompensation, RemovesMostOfTheShearOfAMovingGripper) {
  const double without = MeanErrorPx(false);
  const double with = MeanErrorPx(true);
  std::printf("mean image error: %.3f px without, %.3f px with the compensation\n", without, with);
  // Measured 0.90 and 0.25 px with the SEM edge-profile offsets (edge_search.h; without them
  // 1.20 and 0.82 px, the static 200x gripper's edge bias making up most of the rest).
  EXPECT_GT(without, 0.8);
  EXPECT_LT(with, 0.35);
  EXPECT_LT(with, without - 0.3);
}

TEST(ScanCompensation, RowTimesMustMatchTheImage) {
  const Scenario scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json");
  SimulatedSem sem(scenario.scene, scenario.sem);
  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  const Camera& camera = start.camera;
  Tracker tracker(camera, start.models, start.initial, TrackerOptions{});
  const ScanResult scan = sem.Scan(start.request);
  const std::vector<double> short_rows(10, 0.0);
  EXPECT_THROW(tracker.Track(scan.image.view(), scan.MidTime(), short_rows), InvalidArgument);
  const std::vector<double> rows = RowTimes(scan, Height(camera));
  EXPECT_THROW(tracker.Track(scan.image.view(), Tracker::kNoTime, rows), InvalidArgument);
}

// The static 500x gripper scanned as one region over the top 60% of the field: the samples
// there give a pose as close to the truth as the full frame's (within 0.1 px), the rest are skipped rather than lost; a region
// that misses an arm altogether leaves it `unscanned`, not `lost`.
TEST(PartialScan, RegionsGiveTheFullFramePoseAndSkipTheRest) {
  const Scenario scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json");
  SimulatedSem sem(scenario.scene, scenario.sem);
  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  const Camera& camera = start.camera;
  ScanRequest partial = start.request;
  ASSERT_EQ(partial.regions.size(), 1u);
  partial.regions[0].height = partial.image_height * 3 / 5;
  Tracker full(camera, start.models, start.initial, TrackerOptions{});
  Tracker roi(camera, start.models, start.initial, TrackerOptions{});
  // Error against the truth of the samples the full frame sees, over frames 2-7.
  double full_error = 0.0, roi_error = 0.0;
  int compared = 0;
  for (int f = 0; f < 8; ++f) {
    const ScanResult whole = sem.Scan(start.request);
    const ScanResult part = sem.Scan(partial);
    const TrackResult a = full.Track(whole.image.view());
    const TrackResult b = roi.Track(part.image.view(), Tracker::kNoTime, {}, part.mask.view());
    const std::vector<BodyPose> truth = sem.GroundTruth(part.MidTime());
    for (std::size_t k = 0; k < a.bodies.size(); ++k) {
      ASSERT_EQ(b.bodies[k].status, TrackStatus::kOk) << f << " " << k << ": " << b.bodies[k].reason;
      EXPECT_GT(b.bodies[k].unscanned, 0);
      EXPECT_EQ(a.bodies[k].unscanned, 0);
      EXPECT_LT(b.bodies[k].samples, a.bodies[k].samples);
      if (f < 2) continue;
      full_error += ImageError(camera, full, static_cast<int>(k), a.bodies[k].camera_from_model, truth[k].camera_from_model);
      roi_error += ImageError(camera, full, static_cast<int>(k), b.bodies[k].camera_from_model, truth[k].camera_from_model);
      ++compared;
    }
  }
  full_error /= compared;
  roi_error /= compared;
  std::printf("image error against the truth: full frame %.3f px, top 60%% scanned %.3f px\n", full_error, roi_error);
  EXPECT_LT(roi_error, full_error + 0.1);

  ScanRequest left = start.request;
  left.regions[0].width = left.image_width * 2 / 5;  // the left arm only
  const ScanResult scan = sem.Scan(left);
  const TrackResult r = roi.Track(scan.image.view(), Tracker::kNoTime, {}, scan.mask.view());
  EXPECT_EQ(r.bodies[0].status, TrackStatus::kOk) << r.bodies[0].reason;
  EXPECT_EQ(r.bodies[1].status, TrackStatus::kUnscanned) << r.bodies[1].reason;
  EXPECT_STREQ(TrackStatusName(r.bodies[1].status), "unscanned");
}

}  // namespace
}  // namespace semvis
