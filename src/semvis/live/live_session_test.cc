#include "semvis/live/live_session.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>

#include "semvis/core/check.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

const std::filesystem::path kScenarios = std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios";

// The simulated SEM and a session on it, started from the true poses (as `semvis live`).
struct Rig {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  std::unique_ptr<FaultInjectingController> faults;  // between the session and the SEM
  ScanController* controller = nullptr;
  std::unique_ptr<LiveSession> session;
  LiveSummary Run(const std::function<void(const LiveStep&)>& on_step = {}) {
    return RunLiveSession(*session, *controller, on_step);
  }
};

Rig StartRig(Scenario scenario, LiveOptions options, const ScanFaultOptions& faults = {}) {
  Rig rig;
  rig.scenario = std::move(scenario);
  rig.sem = std::make_unique<SimulatedSem>(rig.scenario.scene, rig.scenario.sem);
  SimulatedSem& sem = *rig.sem;
  rig.controller = &sem;
  if (faults.Enabled()) {
    rig.faults = std::make_unique<FaultInjectingController>(sem, faults);
    rig.controller = rig.faults.get();
  }
  const ScanRequest full = ScanRequest::FullFrame(Width(rig.scenario.scene.camera), Height(rig.scenario.scene.camera),
                                                  rig.scenario.dwell_s);
  const ScanRequest coarse = LiveSession::CoarseRequest(full, options.coarse_step, options.coarse_dwell_s);
  std::vector<EdgeModel> models;
  for (const SceneBody& b : rig.scenario.scene.bodies) models.push_back(BuildEdgeModel(*b.mesh));
  std::vector<SE3> initial;
  for (const BodyPose& p : sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(full))) {
    initial.push_back(p.camera_from_model);
  }
  auto truth = [&sem](double t) {
    std::vector<SE3> poses;
    for (const BodyPose& p : sem.GroundTruth(t)) poses.push_back(p.camera_from_model);
    return poses;
  };
  rig.session = std::make_unique<LiveSession>(*rig.controller, full, sem.RequestCamera(full), sem.RequestCamera(coarse),
                                              std::move(models), std::move(initial), options, ConstraintSet{}, truth);
  return rig;
}

// The gripper at rest for the first `start_s` (tracking starts at rest), then on the rectangle.
Scenario Rectangle(double speed_um_s, std::uint64_t seed, double start_s = 0.0) {
  ScenarioOverrides overrides;
  overrides.speed_m_per_s = speed_um_s * 1e-6;
  overrides.path_start_s = start_s;
  overrides.seed = seed;
  return ReadScenario(kScenarios / "gripper_rectangle.json", overrides);
}

LiveOptions Options(bool roi, double target_hz, double duration_s) {
  LiveOptions options = LiveOptions::Default();
  options.roi = roi;
  options.target_hz = target_hz;
  options.duration_s = duration_s;
  return options;  // charge_compute off: deterministic
}

TEST(LiveSession, FullFrameTracksTheSlowRectangle) {
  Rig rig = StartRig(Rectangle(28, 1), Options(false, 0, 0.8));
  int full = 0;
  const LiveSummary s = rig.Run([&](const LiveStep& step) {
    full += step.frame.kind == LiveScanKind::kFull;
    // Without compute time the cycle is the scan, and the scan what the timing model says.
    EXPECT_NEAR(step.frame.measured_hz, step.frame.estimated_hz, 1e-9 * step.frame.estimated_hz);
  });
  EXPECT_EQ(full, s.frames);
  EXPECT_GE(s.frames, 5);
  EXPECT_TRUE(s.tracked_to_end);
  EXPECT_LT(s.max_error_px, 1.5);
  EXPECT_EQ(s.ok_poses, 2 * s.frames);
}

TEST(LiveSession, RoiMeetsItsTargetRateAndTracksWhereFullFramesFail) {
  const double speed = 200;  // um/s: full frames (6.6 Hz at 200x) move ~30 px per frame
  Rig full = StartRig(Rectangle(speed, 2, 0.3), Options(false, 0, 0.9));
  double full_hz = 0;
  const LiveSummary f = full.Run([&](const LiveStep& step) {
    if (step.frame.kind == LiveScanKind::kFull) full_hz = step.frame.measured_hz;
  });
  EXPECT_FALSE(f.tracked_to_end);

  const double target = 5 * 6.618;  // 5x the full frame's rate
  Rig roi = StartRig(Rectangle(speed, 2, 0.3), Options(true, target, 0.9));
  int roi_frames = 0, unreachable = 0;
  double roi_hz = 0, error_sum = 0;
  int poses = 0;
  std::string plan_status;  // of the plan this scan came from
  const LiveSummary r = roi.Run([&](const LiveStep& step) {
    const std::string planned = plan_status;
    plan_status = step.frame.plan_status;
    if (step.frame.kind != LiveScanKind::kRoi) return;
    ++roi_frames;
    roi_hz += step.frame.measured_hz;
    // The plan meets the rate, unless the planner said that even its smallest observable plan
    // (moving bodies need longer regions) is slower; then it is within 5%.
    if (planned == "target_unreachable") {
      ++unreachable;
      EXPECT_GE(step.frame.measured_hz, target * 0.95) << "frame " << step.frame.index;
    } else {
      EXPECT_GE(step.frame.measured_hz, target * 0.999) << "frame " << step.frame.index;
    }
    for (const LivePose& p : step.poses) error_sum += p.error_px, ++poses;
  });
  ASSERT_GE(roi_frames, 20);
  EXPECT_LE(unreachable, roi_frames / 10);
  EXPECT_LT(roi_hz / roi_frames, target * 1.10);  // ... within 10% of it
  EXPECT_TRUE(r.tracked_to_end);
  EXPECT_GE(roi_hz / roi_frames, 5 * full_hz);
  EXPECT_LT(error_sum / poses, 1.5);
  // The worst poses are at the velocity steps (the start, the rectangle's corners), where the
  // constant-velocity prediction is one frame late: 6 um of motion at 200 um/s and 33 Hz.
  EXPECT_LT(r.max_error_px, 8.0);
}

// A 50 um jump of the gripper: lost, one full-frame retry, coarse scans until re-acquired,
// then a refined ok pose within 0.5 px of the truth.
TEST(LiveSession, ReacquiresAfterAJump) {
  const std::string text = R"({
    "microscope": {"magnification": 200, "working_distance_mm": 10, "width": 500, "height": 500,
                   "projection": "perspective", "dwell_ns": 500},
    "substrate": {"enabled": true, "offset_um": 200, "yield": 0.25, "texture": 0.15, "grain_um": 2},
    "bodies": [{"name": "gripper", "generator": "gripper", "yield": 0.5,
                "pose": {"translation_um": [0, -200, -25], "rotation_deg": [0, 0, 0]},
                "trajectory": [{"type": "waypoints", "waypoints": [
                   {"time_s": 0.4, "pose": {"translation_um": [0, 0, 0], "rotation_deg": [0, 0, 0]}},
                   {"time_s": 0.401, "pose": {"translation_um": [40, 30, 0], "rotation_deg": [0, 0, 3]}}]}]}]})";
  Rig rig = StartRig(ParseScenario(text, "jump", kScenarios), Options(true, 0, 1.6));
  bool lost = false, searched = false, reacquired = false;
  int ok_after = 0;
  double first_error = NAN, worst_ok = 0;
  const LiveSummary s = rig.Run([&](const LiveStep& step) {
    // A scan during the jump shows the gripper before it in some regions and after it in
    // others; the truth at its mid time says little about it.
    const bool straddles = step.frame.start_s < 0.401 && step.frame.start_s + step.frame.scan_s > 0.4;
    for (const LivePose& p : step.poses) {
      if (!straddles && p.result.status == TrackStatus::kOk) worst_ok = std::max(worst_ok, p.error_px);
    }
    lost |= step.frame.event == "lost";
    searched |= step.frame.kind == LiveScanKind::kCoarse;
    reacquired |= step.frame.event == "reacquired";
    if (!reacquired || step.poses.empty()) return;
    bool all_ok = true;
    double worst = 0;
    for (const LivePose& p : step.poses) {
      all_ok &= p.result.status == TrackStatus::kOk;
      worst = std::max(worst, p.error_px);
    }
    if (all_ok && ok_after++ == 0) first_error = worst;
  });
  EXPECT_TRUE(lost);
  EXPECT_TRUE(searched);
  EXPECT_TRUE(reacquired);
  EXPECT_GT(ok_after, 5);
  EXPECT_LT(first_error, 0.5);  // issue 13: the first ok pose after re-acquisition
  EXPECT_EQ(s.reacquisitions, 1);
  ASSERT_EQ(s.reacquire_times_s.size(), 1u);
  EXPECT_LT(worst_ok, 2.0);  // no ok pose far off, before or after
}

// Every fault kind, 5 seeds, ROI at a slow speed: the loop never reports an ok pose more than
// 2 px off (issue 13), it rescans or re-acquires, and it ends normally.
class LiveFaults : public ::testing::TestWithParam<ScanFaultKind> {};

TEST_P(LiveFaults, NoWrongOkPose) {
  int injected = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    ScanFaultOptions faults;
    faults.seed = seed;
    faults.SetProbability(GetParam(), 0.2);
    faults.black_level_counts = 4000;
    Rig rig = StartRig(Rectangle(28, seed), Options(true, 0, 0.8), faults);
    double worst = 0;
    const LiveSummary s = rig.Run([&](const LiveStep& step) {
      injected += !rig.faults->last_injected().empty();

      for (const LivePose& p : step.poses) {
        if (p.result.status == TrackStatus::kOk) worst = std::max(worst, p.error_px);
      }
    });
    EXPECT_LT(worst, 2.0) << ScanFaultKindName(GetParam()) << " seed " << seed;
    EXPECT_GT(s.ok_poses, 0);
  }
  EXPECT_GT(injected, 5) << ScanFaultKindName(GetParam());

}

INSTANTIATE_TEST_SUITE_P(Kinds, LiveFaults,
                         ::testing::Values(ScanFaultKind::kDroppedLines, ScanFaultKind::kRegionTimeout,
                                           ScanFaultKind::kPartialScan, ScanFaultKind::kChargingBurst,
                                           ScanFaultKind::kBeamBlanked),
                         [](const auto& info) { return std::string(ScanFaultKindName(info.param)); });

// The operator's view: in ROI mode a full frame at least every full_frame_period_s.
TEST(LiveSession, FullFrameEveryPeriodInRoiMode) {
  LiveOptions options = Options(true, 0, 1.2);
  options.full_frame_period_s = 0.4;
  Rig rig = StartRig(Rectangle(28, 3), options);
  std::vector<double> full_starts;
  int roi = 0;
  const LiveSummary s = rig.Run([&](const LiveStep& step) {
    if (step.frame.kind == LiveScanKind::kFull) full_starts.push_back(step.frame.start_s);
    roi += step.frame.kind == LiveScanKind::kRoi;
  });
  ASSERT_GE(full_starts.size(), 3u);
  for (std::size_t k = 1; k < full_starts.size(); ++k) {
    EXPECT_LE(full_starts[k] - full_starts[k - 1], 0.4 + 0.1) << k;  // + one ROI cycle
    EXPECT_GE(full_starts[k] - full_starts[k - 1], 0.4) << k;
  }
  EXPECT_GT(roi, 10);
  EXPECT_TRUE(s.tracked_to_end);
}

TEST(LiveSession, OptionsNameTheBadField) {
  LiveOptions o = LiveOptions::Default();
  o.duration_s = -1;
  EXPECT_NE(o.Problem().find("duration_s"), std::string::npos);
  o = LiveOptions::Default();
  o.target_hz = NAN;
  EXPECT_NE(o.Problem().find("target_hz"), std::string::npos);
  o = LiveOptions::Default();
  o.coarse_step = 0;
  EXPECT_NE(o.Problem().find("coarse_step"), std::string::npos);
  EXPECT_TRUE(LiveOptions::Default().Check());
}

TEST(LiveSession, CoarseRequestCoversTheSameField) {
  ScanRequest full = ScanRequest::FullFrame(500, 500, 500e-9);
  const ScanRequest coarse = LiveSession::CoarseRequest(full, 4, 100e-9);
  EXPECT_EQ(coarse.image_width, 125);
  EXPECT_EQ(coarse.step, 4);
  EXPECT_EQ(coarse.regions.size(), 1u);
}

}  // namespace
}  // namespace semvis
