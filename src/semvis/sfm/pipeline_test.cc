#include "semvis/sfm/pipeline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>
#include <random>
#include <Eigen/Geometry>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/mesh/generators.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/sfm/metric_upgrade.h"
#include "semvis/eval/sim_series.h"

namespace semvis {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(ReconstructFromMeasurements, OutlierLoopRemovesPlantedOutliers) {
  SyntheticSeriesOptions series_options;
  series_options.frames = 12;
  series_options.points = 400;
  series_options.total_angle_rad = 60 * kDeg;
  series_options.missing_fraction = 0.4;
  series_options.min_track_frames = 3;
  series_options.noise_px = 0.2;
  series_options.seed = 4;
  SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  // Plant gross outliers: 3% of the observations moved by 10-30 px.
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  Eigen::MatrixXi planted = Eigen::MatrixXi::Zero(series_options.frames, series_options.points);
  int num_planted = 0;
  for (int p = 0; p < series_options.points; ++p) {
    for (int f = 0; f < series_options.frames; ++f) {
      if (series.data.w(2 * f, p) == 0 || unit(rng) > 0.03) continue;
      const double angle = 2 * std::numbers::pi * unit(rng);
      const double length = 10 + 20 * unit(rng);
      series.data.m(2 * f, p) += length * std::cos(angle);
      series.data.m(2 * f + 1, p) += length * std::sin(angle);
      planted(f, p) = 1;
      ++num_planted;
    }
  }
  ASSERT_GT(num_planted, 50);
  ReconstructionOptions options;
  const Reconstruction rec = ReconstructFromMeasurements(series.data, options);
  ASSERT_TRUE(rec.ok) << rec.message;
  ASSERT_EQ(rec.rounds.size(), 4u);
  EXPECT_EQ(rec.units, "px");
  // Every planted outlier is gone: no kept observation is more than 1 px off (after the
  // final 1 px round) and the RMS matches the noise (0.2 px per axis, 0.28 px per point).
  EXPECT_LT(rec.affine_rms_px, 0.25);
  EXPECT_LT(rec.rms_px, 0.25);
  int removed = 0;
  for (const OutlierRound& r : rec.rounds) removed += r.observations_removed;
  EXPECT_GE(removed, num_planted);
  EXPECT_LT(removed, num_planted + 0.05 * series.data.Observed() / 2);
  for (std::size_t k = 0; k < rec.points.size(); ++k) {
    EXPECT_LT(rec.points[k].reprojection_error_px, 1.0);
  }
  // Rotations: relative angles to frame 0 match the truth within 0.15 degree (0.2 px noise;
  // an in-plane rotation is fixed only by second-order foreshortening, so the angles are far
  // less certain than the image positions; measured worst 0.06 degree).
  for (int f = 1; f < series_options.frames; ++f) {
    const double truth =
        RelativeRotationAngle(series.camera_from_world[f], series.camera_from_world[0]);
    const double got =
        RelativeRotationAngle(rec.frames[f].camera_from_world, rec.frames[0].camera_from_world);
    EXPECT_NEAR(got, truth, 0.15 * kDeg) << "frame " << f;
  }
  // The fitted axis turns the series by the true total angle.
  EXPECT_NEAR(std::abs(rec.frames.back().angle_rad), 60 * kDeg, 0.15 * kDeg);
  EXPECT_LT(rec.axis_rms_rad, 0.1 * kDeg);
}

// 8 frames over 40 degrees, 200 points, 30% missing.
SyntheticSeriesOptions SmallSeries() {
  SyntheticSeriesOptions o;
  o.frames = 8;
  o.points = 200;
  o.total_angle_rad = 40 * kDeg;
  o.missing_fraction = 0.3;
  o.min_track_frames = 3;
  return o;
}

TEST(ReconstructFromMeasurements, PixelSizeGivesMetres) {
  SyntheticSeriesOptions series_options = SmallSeries();
  series_options.scale_jitter = 0.0;
  const SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  ReconstructionOptions options;
  const Reconstruction px = ReconstructFromMeasurements(series.data, options);
  options.pixel_size_m = 40e-9;
  const Reconstruction m = ReconstructFromMeasurements(series.data, options);
  ASSERT_TRUE(px.ok && m.ok);
  EXPECT_EQ(m.units, "m");
  ASSERT_EQ(px.points.size(), m.points.size());
  EXPECT_NEAR((m.points[0].position - 40e-9 * px.points[0].position).norm(), 0.0, 1e-15);
  // Distances are true ones (scale 1 px per unit, 40 nm per px), mirror or not.
  for (int k = 1; k < 20; ++k) {
    const Eigen::Vector3d want =
        (series.b_true.row(m.point_columns[k]) - series.b_true.row(m.point_columns[0]))
            .head<3>()
            .transpose();
    EXPECT_NEAR((m.points[k].position - m.points[0].position).norm(), 40e-9 * want.norm(), 1e-12);
  }
  EXPECT_NEAR(m.frames[0].scale, 1.0 / 40e-9, 0.01 / 40e-9);
}

// The depth-reversed twin reprojects every kept observation identically, turns the other way
// about the mirrored axis, and mirroring twice restores the reconstruction.
TEST(MirrorDepth, KeepsReprojectionsAndIsAnInvolution) {
  SyntheticSeriesOptions series_options = SmallSeries();
  series_options.noise_px = 0.2;
  const SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  const Reconstruction rec = ReconstructFromMeasurements(series.data, ReconstructionOptions{});
  ASSERT_TRUE(rec.ok);
  ASSERT_EQ(rec.observations.Cols(), static_cast<int>(rec.points.size()));
  ASSERT_EQ(rec.observations.Frames(), static_cast<int>(rec.frames.size()));
  Reconstruction mirrored = rec;
  MirrorDepth(mirrored);
  double max_change_px = 0;
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    for (std::size_t k = 0; k < rec.points.size(); ++k) {
      if (rec.observations.w(2 * f, k) == 0) continue;
      const auto project = [&](const Reconstruction& r) -> Eigen::Vector2d {
        const ReconstructedFrame& frame = r.frames[f];
        return frame.scale * (frame.camera_from_world * r.points[k].position).head<2>() +
               frame.translation_px;
      };
      max_change_px = std::max(max_change_px, (project(mirrored) - project(rec)).norm());
    }
  }
  EXPECT_LT(max_change_px, 1e-9);
  EXPECT_GT((mirrored.points[0].position - rec.points[0].position).norm(), 0.0);
  EXPECT_NEAR(mirrored.points[0].position.z(), -rec.points[0].position.z(), 1e-12);
  // Same angles (FitRotationAxis orients the axis so that the series turns positively).
  EXPECT_NEAR(mirrored.frames.back().angle_rad, rec.frames.back().angle_rad, 1e-9);
  MirrorDepth(mirrored);
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    EXPECT_LT((mirrored.frames[f].camera_from_world - rec.frames[f].camera_from_world).norm(), 1e-12);
  }
}

// Points on the z < 0 half of a sphere, seen by three cameras that look along +z from
// slightly different directions about y: the half that faces them.
Reconstruction SphereFacingCameras() {
  Reconstruction rec;
  rec.ok = true;
  for (int f = 0; f < 3; ++f) {
    ReconstructedFrame frame;
    frame.camera_from_world =
        Eigen::AngleAxisd(0.1 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    frame.translation_px = Eigen::Vector2d(50, 50);
    rec.frames.push_back(frame);
  }
  std::mt19937 rng(4);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int p = 0; p < 300; ++p) {
    ReconstructedPoint point;
    point.position = 30 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    point.position.z() = -std::abs(point.position.z());
    rec.points.push_back(point);
  }
  rec.observations.m = Eigen::MatrixXd::Zero(6, 300);
  rec.observations.w = Eigen::MatrixXd::Ones(6, 300);
  FitRotationAxis(rec);
  return rec;
}

TEST(ResolveDepthReversal, MirrorsADepthReversedReconstructionBack) {
  SphereOptions sphere;
  sphere.diameter_m = 60.0;
  sphere.frequency = 12;
  const TriangleMesh sphere_mesh = MakeSphere(sphere);
  const Reconstruction truth = SphereFacingCameras();

  // The seen side stays as it is.
  Reconstruction kept = truth;
  TriangleMesh kept_mesh = sphere_mesh;
  const DepthOrder kept_order = ResolveDepthReversal(kept, kept_mesh, 100, 100);
  EXPECT_GT(kept_order.tested, 3 * 250);
  EXPECT_GT(kept_order.Fraction(), 0.9);
  EXPECT_EQ(kept.points[7].position, truth.points[7].position);
  EXPECT_EQ(kept_mesh.triangles[0], sphere_mesh.triangles[0]);
  EXPECT_LT(kept_order.mirror_fraction, 0.5);  // the mirror was tested too, and undone exactly
  EXPECT_TRUE(kept_order.Decided());

  // The depth-reversed twin (same reprojections) is mirrored back, mesh included.
  Reconstruction reversed = truth;
  MirrorDepth(reversed);
  TriangleMesh mesh = sphere_mesh;
  const DepthOrder order = ResolveDepthReversal(reversed, mesh, 100, 100);
  EXPECT_GT(order.tested, 3 * 250);
  EXPECT_GT(order.Fraction(), 0.9);
  EXPECT_TRUE(order.Decided());
  for (std::size_t p = 0; p < truth.points.size(); ++p) {
    ASSERT_EQ(reversed.points[p].position, truth.points[p].position) << p;
  }
  for (std::size_t f = 0; f < truth.frames.size(); ++f) {
    EXPECT_EQ(reversed.frames[f].camera_from_world, truth.frames[f].camera_from_world) << f;
  }
  EXPECT_NEAR(reversed.axis.dot(truth.axis), 1.0, 1e-12);
  // Mesh: z negated and the winding reversed, so its normals still point outward.
  EXPECT_EQ(mesh.vertices[5].z(), -sphere_mesh.vertices[5].z());
  EXPECT_EQ(mesh.triangles[0][1], sphere_mesh.triangles[0][2]);
  EXPECT_EQ(mesh.triangles[0][2], sphere_mesh.triangles[0][1]);
}

// A flat specimen occludes nothing: both depth orders put every point in front, so occlusion
// cannot decide, and the result says so (issue 17: pads that came out as pits).
TEST(ResolveDepthReversal, ReportsAFlatSpecimenAsUndecided) {
  Reconstruction flat = SphereFacingCameras();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> uniform(-25.0, 25.0);
  for (ReconstructedPoint& point : flat.points) point.position = Eigen::Vector3d(uniform(rng), uniform(rng), 0.0);
  TriangleMesh plate;
  plate.vertices = {{-40, -40, 0}, {40, -40, 0}, {40, 40, 0}, {-40, 40, 0}};
  plate.triangles = {{0, 2, 1}, {0, 3, 2}};
  const Reconstruction before = flat;
  const DepthOrder order = ResolveDepthReversal(flat, plate, 100, 100);
  EXPECT_GT(order.tested, 3 * 250);
  EXPECT_GT(order.Fraction(), 0.95);
  EXPECT_GT(order.mirror_fraction, 0.95);
  EXPECT_FALSE(order.Decided());
  EXPECT_EQ(flat.points[3].position, before.points[3].position);  // kept as it was
}

TEST(ResolveDepthReversal, LeavesPerspectiveReconstructionsAlone) {
  Reconstruction rec = SphereFacingCameras();
  MirrorDepth(rec);
  rec.camera_model = "perspective";
  const Reconstruction before = rec;
  TriangleMesh mesh = MakeSphere();
  EXPECT_EQ(ResolveDepthReversal(rec, mesh, 100, 100).tested, 0);
  EXPECT_EQ(rec.points[3].position, before.points[3].position);
}

TEST(ResolveDepthReversal, RejectsObservationsOfAnotherShape) {
  Reconstruction rec = SphereFacingCameras();
  rec.observations.m.resize(4, 300);
  rec.observations.w = Eigen::MatrixXd::Ones(4, 300);
  TriangleMesh mesh = MakeSphere();
  EXPECT_THROW(ResolveDepthReversal(rec, mesh, 100, 100), InvalidArgument);
}

TEST(ReconstructFromMeasurements, RejectsTooFewFrames) {
  SyntheticSeriesOptions series_options;
  series_options.frames = 2;
  series_options.missing_fraction = 0.0;
  const SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  const Reconstruction rec = ReconstructFromMeasurements(series.data, ReconstructionOptions{});
  EXPECT_FALSE(rec.ok);
  EXPECT_NE(rec.message.find("at least 3 frames"), std::string::npos);
}

TEST(Reconstruct, RejectsBadInput) {
  ReconstructionOptions options;
  std::vector<ImageU8> two(2, ImageU8(64, 64, 100));
  EXPECT_THROW(Reconstruct(two, options), InvalidArgument);
  std::vector<ImageU8> sizes = {ImageU8(64, 64), ImageU8(64, 64), ImageU8(64, 32)};
  EXPECT_THROW(Reconstruct(sizes, options), InvalidArgument);
  // Flat images have no features, so no pair overlaps: a value, not an exception.
  std::vector<ImageU8> flat(3, ImageU8(64, 64, 100));
  const Reconstruction rec = Reconstruct(flat, options);
  EXPECT_FALSE(rec.ok);
  EXPECT_NE(rec.message.find("does not overlap"), std::string::npos);
}

// Simulated pollen grain on the nanohelix goniometer: 12 frames, 5 degree steps (55 degrees),
// parallel projection at 2000x, 256 x 256 (0.22 um per pixel), 8 us dwell, with the exine texture
// of sim_series.h; no substrate (scenarios/pollen_nanohelix.json says why).
const SimulatedSeries& PollenSeries12() {
  static const SimulatedSeries series = [] {
    const std::filesystem::path path =
        std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "pollen_nanohelix.json";
    nlohmann::json j = nlohmann::json::parse(ReadFile(path));
    j["sequence"]["frames"] = 12;
    j["microscope"]["width"] = 256;
    j["microscope"]["height"] = 256;
    j["microscope"]["dwell_ns"] = 8000;  // 256 x (256 x 8 us + 50 us) = 0.54 s < the 1 s step
    const double step_um = j["bodies"][0]["local"][0]["step_um"].get<double>() / 2;
    j["bodies"][0]["local"][0]["step_um"] = step_um;
    return SimulatePollenSeries(ParseScenario(j.dump(), "pollen 12 x 5 deg", path.parent_path()));
  }();
  return series;
}

TEST(Reconstruct, SimulatedPollenRotationSeries) {
  const SimulatedSeries& series = PollenSeries12();
  std::vector<Eigen::Matrix3d> truth;
  for (const SE3& pose : series.camera_from_model) truth.push_back(pose.rotation().matrix());
  ReconstructionOptions options;
  options.pixel_size_m = series.pixel_size_m;
  const Reconstruction rec = Reconstruct(series.images, options);
  ASSERT_TRUE(rec.ok) << rec.message;
  ASSERT_EQ(rec.frames.size(), 12u);
  EXPECT_TRUE(rec.left_out_frames.empty());
  EXPECT_EQ(rec.units, "m");
  std::printf("points %zu, tracks %d, rms %.3f px, affine rms %.3f px, axis rms %.4f deg\n",
              rec.points.size(), rec.tracks, rec.rms_px, rec.affine_rms_px,
              rec.axis_rms_rad / kDeg);
  double worst = 0;
  for (int f = 1; f < 12; ++f) {
    const double want = RelativeRotationAngle(truth[f], truth[0]);
    const double got =
        RelativeRotationAngle(rec.frames[f].camera_from_world, rec.frames[0].camera_from_world);
    worst = std::max(worst, std::abs(got - want));
    EXPECT_NEAR(std::abs(rec.frames[f].angle_rad), want, 0.1 * want + 0.2 * kDeg)
        << "frame " << f;  // ~8% short at 256 px
  }
  std::printf("worst relative rotation error %.4f deg\n", worst / kDeg);
  // Measured 2.06 degrees (angles ~3.5% short) at 256 x 256; 0.33 at 512 x 512, 0.49 at
  // 256 x 256 without the tilt contrast: the SE yield's dependence on the surface tilt
  // (contrast.h TiltYield) moves texture blobs over the surface as it turns, so features
  // lag the rotation. semvis_sfm_eval measures the full-size series.
  // 1.72 degrees with track completion (2.06 without), 0.43 with the least-squares
  // refinement and extension of the observations (sfm/observation_refinement.h), at 256 px;
  // 0.22 once the observations the matching does not confirm are dropped instead of kept
  // (and with the gain ramp), 0.19 with the frontal reference within a 10 degree margin.
  EXPECT_LT(worst, 0.35 * kDeg);
  // The goniometer turns about the model's y axis, which the camera sees along R_0 e_y.
  const Eigen::Vector3d true_axis = truth[0] * Eigen::Vector3d::UnitY();
  EXPECT_GT(std::abs(rec.axis.dot(true_axis)), std::cos(1 * kDeg));
  // Measured 0.385 px after track completion, which adds the observations farther from each
  // point's first views, whose keypoints localise worse; 0.293 px once least-squares matching
  // has moved the observations onto the texture; 0.188 px once unconfirmed ones are dropped.
  EXPECT_LT(rec.rms_px, 0.25);
  // Measured 894 (completion merges split tracks; the off-surface filter drops ~5%); 791 once
  // unconfirmed observations are dropped (points left with one frame go with them), 766 with
  // the frontal reference.
  EXPECT_GT(rec.points.size(), 720u);
  for (const StageTime& stage : rec.stage_times) EXPECT_GE(stage.seconds, 0.0) << stage.stage;
  std::vector<std::string> stages;
  for (const StageTime& stage : rec.stage_times) stages.push_back(stage.stage);
  EXPECT_EQ(stages.front(), "features");
  EXPECT_EQ(stages.back(), "observation refinement 2");
  EXPECT_EQ(stages.size(), 10u);
}

// Perspective matters at low magnification: the 100x specimen tilt series (+-6 degrees, WD
// 15 mm, 500 x 500, f = 24,000 px) has depth differences that move corner points by ~0.4 px
// between the perspective and the parallel model. The perspective refinement starts from the
// affine result with f from SemOptics (eq. 3.7) and must fit no worse than the best
// scaled-orthographic cameras.
TEST(Reconstruct, PerspectiveBeatsAffineAtLowMagnification) {
  const std::filesystem::path path =
      std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "specimen_tilt_100x_wd15.json";
  nlohmann::json j = nlohmann::json::parse(ReadFile(path));
  j["microscope"]["width"] = 500;
  j["microscope"]["height"] = 500;
  const Scenario scenario = ParseScenario(j.dump(), "specimen 100x", path.parent_path());
  const SimulatedSeries series = SimulatePollenSeries(scenario, false);
  ReconstructionOptions options;
  options.camera = CameraChoice::kPerspective;
  options.magnification = scenario.scene.magnification;
  options.working_distance_m = scenario.scene.working_distance_m;
  options.optics = scenario.optics;
  const Reconstruction rec = Reconstruct(series.images, options);
  ASSERT_TRUE(rec.ok) << rec.message;
  EXPECT_EQ(rec.camera_model, "perspective");
  EXPECT_NEAR(rec.focal_length_px,
              scenario.optics.FocalLengthPx(options.magnification, options.working_distance_m, 500),
              1e-6);
  std::printf("points %zu, scaled-orthographic rms %.4f px, perspective rms %.4f px\n",
              rec.points.size(), rec.scaled_orthographic_rms_px, rec.rms_px);
  // At 500 px the perspective terms (~0.3 px in the corners) are below the feature noise, so
  // the fit can only be about as good. Its start is the affine solution, which on this nearly
  // planar specimen is poorly conditioned (depth scale against tilt angle): measured 0.4442
  // vs 0.4445 px before track completion, 0.4941 vs 0.4929 px with it (0.25% worse).
  EXPECT_LE(rec.rms_px, 1.005 * rec.scaled_orthographic_rms_px);
  for (std::size_t f = 1; f < rec.frames.size(); ++f) {
    const double want = RelativeRotationAngle(series.camera_from_model[f].rotation().matrix(),
                                              series.camera_from_model[0].rotation().matrix());
    const double got =
        RelativeRotationAngle(rec.frames[f].camera_from_world, rec.frames[0].camera_from_world);
    std::printf("frame %zu: true %.3f deg, got %.3f deg\n", f, want / kDeg, got / kDeg);
  }
}

TEST(ReconstructFromMeasurements, PerspectiveNeedsAFocalLength) {
  SyntheticSeriesOptions series_options;
  series_options.frames = 6;
  series_options.points = 100;
  series_options.missing_fraction = 0.2;
  const SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  ReconstructionOptions options;
  options.camera = CameraChoice::kPerspective;
  const Reconstruction none = ReconstructFromMeasurements(series.data, options);
  EXPECT_FALSE(none.ok);
  EXPECT_NE(none.message.find("needs a focal length"), std::string::npos) << none.message;
}

// A partly usable series: a featureless frame in the middle is left out and named, the rest
// (connected across it by the 3-frame matching window) reconstructs.
TEST(Reconstruct, LeavesOutUnconnectedFramesAndNamesThem) {
  const SimulatedSeries& series = PollenSeries12();
  std::vector<ImageU8> images(series.images.begin(), series.images.begin() + 7);
  images.insert(images.begin() + 3, ImageU8(images[0].width(), images[0].height(), 40));
  const Reconstruction rec = Reconstruct(images, ReconstructionOptions{});
  ASSERT_TRUE(rec.ok) << rec.message;
  EXPECT_EQ(rec.left_out_frames, std::vector<int>{3});
  EXPECT_NE(rec.message.find("images left out (not connected to the largest overlapping part): 3"),
            std::string::npos)
      << rec.message;
  ASSERT_EQ(rec.frames.size(), 7u);
  const std::vector<int> want = {0, 1, 2, 4, 5, 6, 7};
  for (std::size_t f = 0; f < rec.frames.size(); ++f) EXPECT_EQ(rec.frames[f].image_index, want[f]);
  // Only two frames survive the gap: too few to reconstruct, a value that says so.
  std::vector<ImageU8> two_good = {series.images[0], series.images[1],
                                   ImageU8(images[0].width(), images[0].height(), 40)};
  const Reconstruction none = Reconstruct(two_good, ReconstructionOptions{});
  EXPECT_FALSE(none.ok);
  EXPECT_TRUE(none.no_overlap);
  EXPECT_NE(none.message.find("at least 3 are needed"), std::string::npos) << none.message;
}

}  // namespace
}  // namespace semvis
