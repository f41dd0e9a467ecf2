// The SEM edge-profile offsets (edge_search.h) in the tracker, on the simulated static gripper
// at 500x: the edge brightening moves every max-gradient edge outward, and the calibrated offsets
// take most of that error out of the pose. Measured over frames 1-3 after one to converge
// (12-frame CLI runs, docs/tracker_defaults.md: 0.76 / 0.76 px off, 0.29 / 0.31 px on).
#include <gtest/gtest.h>

#include <filesystem>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/sim_test_util.h"
#include "semvis/track/tracker.h"

namespace semvis {
namespace {

// Mean image error of the tracked edge points against the truth, per body, frames 1..3.
std::vector<double> StaticGripperErrorPx(bool edge_profile) {
  const Scenario scenario =
      ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json");
  SimulatedSem sem(scenario.scene, scenario.sem);
  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  TrackerOptions options;
  options.edge_profile.enabled = edge_profile;
  Tracker tracker(start.camera, start.models, start.initial, options);
  std::vector<double> error(start.models.size(), 0.0);
  constexpr int kFrames = 4;
  for (int f = 0; f < kFrames; ++f) {
    const ScanResult scan = sem.Scan(start.request);
    const TrackResult r = tracker.Track(scan.image.view(), scan.MidTime());
    const std::vector<BodyPose> truth = sem.GroundTruth(scan.MidTime());
    for (std::size_t b = 0; b < r.bodies.size(); ++b) {
      EXPECT_EQ(r.bodies[b].status, TrackStatus::kOk) << f << ": " << r.bodies[b].reason;
      if (f == 0) continue;
      error[b] += MeanSampleDisplacementPx(start.camera, tracker.last_samples(), static_cast<int>(b),
                                           r.bodies[b].camera_from_model, truth[b].camera_from_model) /
                  (kFrames - 1);
    }
  }
  return error;
}

TEST(EdgeProfileTracking, OffsetsRemoveMostOfTheSemEdgeBiasAt500x) {
  const std::vector<double> off = StaticGripperErrorPx(false);
  const std::vector<double> on = StaticGripperErrorPx(true);
  for (std::size_t b = 0; b < on.size(); ++b) {
    std::printf("body %zu: image error %.3f px without, %.3f px with the profile offsets\n", b, off[b], on[b]);
    EXPECT_GT(off[b], 0.6) << b;
    EXPECT_LT(on[b], 0.4) << b;
  }
}

}  // namespace
}  // namespace semvis
