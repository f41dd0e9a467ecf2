// Global re-acquisition on the simulated SEM (issue 13 item 4): the static 200x gripper
// (scenarios/gripper_static_200x.json, 1.143 um per pixel, two arms) jumps by 50 um in a random
// direction and turns by up to 5 deg; one coarse full field (step 4: 125 x 125 at 200 ns) is
// searched from the poses before the jump, and a tracker reset to the result tracks one full
// frame. Errors are mean image displacements of the visible edge points in pixels of the
// full-resolution camera.
#include "semvis/track/reacquire.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/tracker.h"

namespace semvis {
namespace {

constexpr double kUm = 1e-6;
constexpr double kRadPerDeg = std::numbers::pi / 180.0;
constexpr int kCoarseStep = 4;
constexpr double kCoarseDwell_s = 200e-9;

Scenario StaticGripper(std::uint64_t seed) {
  ScenarioOverrides overrides;
  overrides.seed = seed;
  return ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_200x.json", overrides);
}

std::vector<EdgeModel> Models(const Scene& scene) {
  std::vector<EdgeModel> models;
  for (const SceneBody& b : scene.bodies) models.push_back(BuildEdgeModel(*b.mesh));
  return models;
}

std::vector<SE3> Poses(const std::vector<BodyPose>& truth) {
  std::vector<SE3> poses;
  for (const BodyPose& p : truth) poses.push_back(p.camera_from_model);
  return poses;
}

// A world motion: a turn about the world z axis through the jaw region (0, -150 um), then a
// translation in the world x-y plane.
SE3 WorldMotion(const Eigen::Vector2d& translation_m, double angle_rad) {
  const Eigen::Vector3d pivot(0.0, -150 * kUm, 0.0);
  const SO3 rz = SO3::Exp(Eigen::Vector3d(0.0, 0.0, angle_rad));
  return SE3(rz, pivot - rz.matrix() * pivot + Eigen::Vector3d(translation_m.x(), translation_m.y(), 0.0));
}

void MoveAll(Scene* scene, const SE3& world_motion) {
  for (SceneBody& b : scene->bodies) b.trajectory.After(StaticMotion{world_motion});
}

// Mean image displacement (px of `camera`) of the bodies' visible edge points between poses.
double ImageErrorPx(const Camera& camera, const std::vector<EdgeModel>& models, const std::vector<SE3>& estimate,
                    const std::vector<SE3>& truth) {
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  SampleVisibleEdges(camera, models, truth, SamplingOptions{}, &spacing, &samples);
  double sum = 0.0;
  for (std::size_t b = 0; b < models.size(); ++b) {
    sum += MeanSampleDisplacementPx(camera, samples, static_cast<int>(b), estimate[b], truth[b]);
  }
  return sum / models.size();
}

ScanRequest CoarseRequest(const ScanRequest& full, int step, double dwell_s) {
  return ScanRequest::FullFrame(full.image_width / step, full.image_height / step, dwell_s, step);
}

struct JumpOutcome {
  ReacquireResult reacquired;
  double coarse_error_px = NAN;    // after Reacquire
  double tracked_error_px = NAN;   // one full frame tracked from the reacquired poses
  double baseline_error_px = NAN;  // the same frame tracked from the truth
  bool tracked_ok = false;
};

// The tracker's fine search (+-12 px) holds Reacquire's error (< 1 coarse px = 4 px): no coarse
// first search, which on this gripper picks neighbouring edges and diverges.
void TrackFromReacquired(SimulatedSem* sem, const ScanRequest& full, const std::vector<EdgeModel>& models,
                         const std::vector<SE3>& reference, JumpOutcome* out) {
  const Camera camera = sem->RequestCamera(full);
  Tracker tracker(camera, models, reference, TrackerOptions{});
  for (std::size_t b = 0; b < models.size(); ++b) tracker.ResetPose(static_cast<int>(b), out->reacquired.camera_from_model[b]);
  const ScanResult frame = sem->Scan(full);
  const TrackResult r = tracker.Track(frame.image.view());
  const std::vector<SE3> truth = Poses(sem->GroundTruth(frame.MidTime()));
  out->tracked_ok = r.AllOk();
  std::vector<SE3> tracked, from_truth;
  for (const BodyTrackResult& b : r.bodies) tracked.push_back(b.camera_from_model);
  out->tracked_error_px = ImageErrorPx(camera, models, tracked, truth);
  Tracker baseline(camera, models, truth, TrackerOptions{});
  for (const BodyTrackResult& b : baseline.Track(frame.image.view()).bodies) from_truth.push_back(b.camera_from_model);
  out->baseline_error_px = ImageErrorPx(camera, models, from_truth, truth);
}

JumpOutcome RunJump(std::uint64_t seed, const SE3& world_motion, int step = kCoarseStep, double dwell_s = kCoarseDwell_s,
                    bool track = true, const ReacquireOptions& options = {}) {
  const Scenario scenario = StaticGripper(seed);
  const std::vector<EdgeModel> models = Models(scenario.scene);
  const std::vector<SE3> reference = Poses(SimulatedSem(scenario.scene, scenario.sem).GroundTruth(0.0));
  Scene jumped = scenario.scene;
  MoveAll(&jumped, world_motion);
  SimulatedSem sem(jumped, scenario.sem);
  const ScanRequest full = scenario.FrameRequest();
  const ScanRequest coarse = CoarseRequest(full, step, dwell_s);
  const ScanResult scan = sem.Scan(coarse);
  JumpOutcome out;
  out.reacquired = Reacquire(scan.image.view(), scan.mask.view(), sem.RequestCamera(coarse), models, reference, options);
  if (out.reacquired.camera_from_model.empty()) return out;
  out.coarse_error_px = ImageErrorPx(sem.RequestCamera(full), models, out.reacquired.camera_from_model,
                                     Poses(sem.GroundTruth(scan.MidTime())));
  if (track && out.reacquired.status == ReacquireStatus::kFound) TrackFromReacquired(&sem, full, models, reference, &out);
  return out;
}

void Print(const char* what, const JumpOutcome& o) {
  const ReacquireResult& r = o.reacquired;
  std::printf("%s: %s score %.3f supported %.3f runner-up %.3f, coarse %.2f px, %ld hypotheses %s\n", what,
              ReacquireStatusName(r.status), r.score, r.supported_fraction, r.runner_up_ratio, o.coarse_error_px,
              r.hypotheses, r.reason.c_str());
  if (std::isfinite(o.tracked_error_px)) {
    std::printf("  tracked %.3f px (from the truth %.3f) %s\n", o.tracked_error_px, o.baseline_error_px,
                o.tracked_ok ? "ok" : "lost");
  }
}

// Issue 13's acceptance: over 20 random 50 um jumps (5 seeds), 19 or more re-acquired.
// Measured (step 4, 200 ns): 20 of 20 found, coarse error 0.10-2.20 px (<= 0.55 coarse px), and
// the frame tracked from the reacquired poses lands within 0.10 px (tracker at 46d7e8a) or
// 0.14 px (with the edge-profile offsets in progress) of the same frame tracked from the truth:
// the weak-direction prior and the profile calibration start from the pose they are given. The
// tracked error itself is the tracker's (46d7e8a: 0.72-1.02 px, the static 200x error of
// scan_input_test; with the profile offsets 0.09-0.35 px), so it is not asserted here.
TEST(Reacquire, FindsTheGripperAfterRandomJumps) {
  int reacquired = 0, total = 0;
  double worst_coarse = 0.0, worst_extra = 0.0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    std::mt19937 rng(static_cast<unsigned>(100 + seed));
    std::uniform_real_distribution<double> direction(-std::numbers::pi, std::numbers::pi), turn_deg(-5.0, 5.0);
    for (int j = 0; j < 4; ++j, ++total) {
      const double a = direction(rng);
      const double angle = turn_deg(rng) * kRadPerDeg;
      const JumpOutcome o = RunJump(seed, WorldMotion(50 * kUm * Eigen::Vector2d(std::cos(a), std::sin(a)), angle));
      char what[96];
      std::snprintf(what, sizeof(what), "seed %d jump %d (%.0f deg, turn %.2f deg)", static_cast<int>(seed), j,
                    a / kRadPerDeg, angle / kRadPerDeg);
      Print(what, o);
      if (o.reacquired.status != ReacquireStatus::kFound) continue;
      EXPECT_LT(o.coarse_error_px, 3.0) << what;
      EXPECT_TRUE(o.tracked_ok) << what;
      EXPECT_NEAR(o.tracked_error_px, o.baseline_error_px, 0.2) << what;
      worst_coarse = std::max(worst_coarse, o.coarse_error_px);
      worst_extra = std::max(worst_extra, std::abs(o.tracked_error_px - o.baseline_error_px));
      if (o.coarse_error_px < 3.0 && o.tracked_ok) ++reacquired;
    }
  }
  std::printf("re-acquired %d of %d; worst coarse error %.2f px, worst |tracked - from the truth| %.3f px\n", reacquired,
              total, worst_coarse, worst_extra);
  EXPECT_GE(reacquired, 19);
}

// A step-2 field (250 x 250 at 100 ns): more pixels, more noise per pixel.
TEST(Reacquire, FindsTheGripperOnAStepTwoField) {
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    const double a = 2.0 * seed;
    const JumpOutcome o = RunJump(seed, WorldMotion(50 * kUm * Eigen::Vector2d(std::cos(a), std::sin(a)), -3.0 * kRadPerDeg),
                                  2, 100e-9, false);
    Print("step 2", o);
    EXPECT_EQ(o.reacquired.status, ReacquireStatus::kFound) << o.reacquired.reason;
    EXPECT_LT(o.coarse_error_px, 2.0);
  }
}

// A gripper that left the field leaves substrate texture and noise: never "found". With the
// default thresholds the field mostly has no edges at all; with thresholds near the noise (no
// contrast floor, hysteresis at 1.5 and 2.5 times the median gradient) Canny marks noise and
// texture everywhere, and the best match must still score low.
TEST(Reacquire, ReportsNotFoundWhenTheGripperLeftTheField) {
  ReacquireOptions noisy;
  noisy.edges.min_contrast = 0.0;
  noisy.edges.low_threshold = 1.5;
  noisy.edges.high_threshold = 2.5;
  for (const ReacquireOptions& options : {ReacquireOptions{}, noisy}) {
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      const double a = 1.3 * seed;
      const JumpOutcome o = RunJump(seed, WorldMotion(900 * kUm * Eigen::Vector2d(std::cos(a), std::sin(a)), 0.0),
                                    kCoarseStep, kCoarseDwell_s, false, options);
      Print(options.edges.min_contrast > 0 ? "left the field" : "left the field, noise edges", o);
      EXPECT_EQ(o.reacquired.status, ReacquireStatus::kNotFound);
      EXPECT_FALSE(o.reacquired.reason.empty());
      EXPECT_LT(o.reacquired.score, options.min_score);
    }
  }
}

// Two identical grippers 280 um apart, both 140 um from the reference: the runner-up scores
// like the best, so the search must not pick one.
TEST(Reacquire, ReportsAmbiguityBetweenTwoEqualCandidates) {
  const Scenario scenario = StaticGripper(1);
  const std::vector<EdgeModel> models = Models(scenario.scene);
  const std::vector<SE3> reference = Poses(SimulatedSem(scenario.scene, scenario.sem).GroundTruth(0.0));
  Scene twins = scenario.scene;
  twins.bodies.clear();
  for (double x_um : {-140.0, 140.0}) {
    for (SceneBody b : scenario.scene.bodies) {
      b.trajectory.After(StaticMotion{WorldMotion(Eigen::Vector2d(x_um * kUm, 0.0), 0.0)});
      b.name += x_um < 0 ? "_a" : "_b";
      twins.bodies.push_back(b);
    }
  }
  SimulatedSem sem(twins, scenario.sem);
  const ScanRequest coarse = CoarseRequest(scenario.FrameRequest(), kCoarseStep, kCoarseDwell_s);
  const ScanResult scan = sem.Scan(coarse);
  const ReacquireResult r = Reacquire(scan.image.view(), scan.mask.view(), sem.RequestCamera(coarse), models, reference);
  std::printf("twins: %s score %.3f runner-up %.3f (%s)\n", ReacquireStatusName(r.status), r.score, r.runner_up_ratio,
              r.reason.c_str());
  EXPECT_EQ(r.status, ReacquireStatus::kNotFound);
  EXPECT_GT(r.runner_up_ratio, ReacquireOptions{}.max_runner_up_ratio);
  EXPECT_GT(r.score, ReacquireOptions{}.min_score);  // each twin alone would be found
}

// A partial scan: the top 95 of 125 coarse rows (jaws and the upper arms) are scanned. The scan border is no
// edge, and samples on unscanned pixels are out of view, not misses.
TEST(Reacquire, SearchesOnlyTheScannedPixels) {
  const Scenario scenario = StaticGripper(2);
  const std::vector<EdgeModel> models = Models(scenario.scene);
  const std::vector<SE3> reference = Poses(SimulatedSem(scenario.scene, scenario.sem).GroundTruth(0.0));
  Scene jumped = scenario.scene;
  MoveAll(&jumped, WorldMotion(Eigen::Vector2d(30 * kUm, 40 * kUm), 2.0 * kRadPerDeg));
  SimulatedSem sem(jumped, scenario.sem);
  const ScanRequest full = scenario.FrameRequest();
  ScanRequest coarse = CoarseRequest(full, kCoarseStep, kCoarseDwell_s);
  coarse.regions[0].height = 95;
  const ScanResult scan = sem.Scan(coarse);
  const ReacquireResult r = Reacquire(scan.image.view(), scan.mask.view(), sem.RequestCamera(coarse), models, reference);
  ASSERT_EQ(r.status, ReacquireStatus::kFound) << r.reason;
  const double error = ImageErrorPx(sem.RequestCamera(full), models, r.camera_from_model, Poses(sem.GroundTruth(scan.MidTime())));
  std::printf("partial scan: score %.3f, coarse %.2f px\n", r.score, error);
  EXPECT_LT(error, 3.0);
}

TEST(Reacquire, RejectsBadInput) {
  const Scenario scenario = StaticGripper(1);
  const std::vector<EdgeModel> models = Models(scenario.scene);
  SimulatedSem sem(scenario.scene, scenario.sem);
  const std::vector<SE3> reference = Poses(sem.GroundTruth(0.0));
  const ScanRequest coarse = CoarseRequest(scenario.FrameRequest(), kCoarseStep, kCoarseDwell_s);
  const Camera camera = sem.RequestCamera(coarse);
  const ScanResult scan = sem.Scan(coarse);
  const ImageU16 wrong_size(10, 10);
  const ImageU8 wrong_mask(10, 10);
  EXPECT_THROW(Reacquire(wrong_size.view(), {}, camera, models, reference), InvalidArgument);
  EXPECT_THROW(Reacquire(scan.image.view(), wrong_mask.view(), camera, models, reference), InvalidArgument);
  EXPECT_THROW(Reacquire(scan.image.view(), {}, camera, models, std::span<const SE3>(reference).first(1)), InvalidArgument);
  EXPECT_THROW(Reacquire(scan.image.view(), {}, camera, {}, {}), InvalidArgument);
  ReacquireOptions options;
  options.grid_step_px = 0.0;
  EXPECT_NE(options.Problem().find("grid_step_px"), std::string::npos);
  EXPECT_THROW(Reacquire(scan.image.view(), {}, camera, models, reference, options), InvalidArgument);
  options = {};
  options.edges.orientation_bins = 0;
  EXPECT_NE(options.Problem().find("edges.orientation_bins"), std::string::npos);
  EXPECT_TRUE(ReacquireOptions{}.Check());
}

}  // namespace
}  // namespace semvis
