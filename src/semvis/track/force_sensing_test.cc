#include "semvis/track/force_sensing.h"
#include "semvis/track/sim_test_util.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <regex>
#include <string>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/lie/so3.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/tracker_io.h"
#include "semvis/track/visible_edges.h"

namespace semvis {
namespace {

constexpr double kUm = 1e-6;

TEST(StudentTQuantile, MatchesTables) {
  // Two-sided 90% and 95% points of Student's t (standard tables).
  EXPECT_NEAR(StudentTQuantile(0.90, 1), 6.3138, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.90, 2), 2.9200, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.90, 5), 2.0150, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.90, 10), 1.8125, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.90, 30), 1.6973, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.95, 10), 2.2281, 1e-4);
  EXPECT_NEAR(StudentTQuantile(0.95, 1001), 1.9623, 1e-3);  // tends to the normal's 1.9600
  EXPECT_THROW(StudentTQuantile(1.0, 3), InvalidArgument);
  EXPECT_THROW(StudentTQuantile(0.9, 0), InvalidArgument);
}

TEST(FitLineWithErrors, ExactLineAndErrorsInYOnlyGiveWeightedLeastSquares) {
  std::vector<ErrorPoint> points;
  for (int i = 0; i < 6; ++i) points.push_back({1.0 * i, 2.5 * i - 1.0, 0.01, 0.04 * (1 + i), 0.0});
  const LineFit exact = FitLineWithErrors(points);
  EXPECT_EQ(exact.status, FitStatus::kOk);
  EXPECT_NEAR(exact.slope, 2.5, 1e-12);
  EXPECT_NEAR(exact.intercept, -1.0, 1e-12);
  EXPECT_NEAR(exact.reduced_chi2, 0.0, 1e-20);

  // With var_x = 0 York's fit is weighted least squares: compare with its closed form.
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 1.0);
  double sw = 0, swx = 0, swy = 0, swxx = 0, swxy = 0;
  for (ErrorPoint& p : points) {
    p.var_x = 0;
    p.y += std::sqrt(p.var_y) * noise(rng);
    const double w = 1.0 / p.var_y;
    sw += w, swx += w * p.x, swy += w * p.y, swxx += w * p.x * p.x, swxy += w * p.x * p.y;
  }
  const double delta = sw * swxx - swx * swx;
  const LineFit fit = FitLineWithErrors(points);
  EXPECT_NEAR(fit.slope, (sw * swxy - swx * swy) / delta, 1e-10);
  EXPECT_NEAR(fit.intercept, (swxx * swy - swx * swxy) / delta, 1e-10);
  EXPECT_NEAR(fit.slope_sigma, std::sqrt(sw / delta), 1e-10);
  EXPECT_NEAR(fit.intercept_sigma, std::sqrt(swxx / delta), 1e-10);
  EXPECT_NEAR(fit.slope_intercept_covariance, -swx / delta, 1e-10);
  EXPECT_NEAR(fit.BandHalfWidth(0.0), fit.t_quantile * fit.intercept_sigma * std::sqrt(fit.ErrorScale()), 1e-10);
  EXPECT_NEAR(fit.slope_ci_hi - fit.slope, fit.t_quantile * fit.slope_sigma * std::sqrt(fit.ErrorScale()), 1e-12);
  EXPECT_NEAR(fit.t_quantile, StudentTQuantile(0.90, 4), 1e-12);
}

TEST(FitLineWithErrors, IsSymmetricInXAndY) {
  // York's line does not depend on which variable is called x: swapping x and y (with their
  // variances) gives the reciprocal slope.
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::vector<ErrorPoint> points, swapped;
  for (int i = 0; i < 12; ++i) {
    const double vx = 0.02 * (1 + i % 3), vy = 0.05 * (1 + i % 4), c = -0.3 * std::sqrt(vx * vy);
    ErrorPoint p{0.5 * i + std::sqrt(vx) * noise(rng), 3.0 + 0.8 * 0.5 * i + std::sqrt(vy) * noise(rng), vx, vy, c};
    points.push_back(p);
    swapped.push_back({p.y, p.x, p.var_y, p.var_x, p.cov_xy});
  }
  const LineFit a = FitLineWithErrors(points), b = FitLineWithErrors(swapped);
  EXPECT_NEAR(a.slope * b.slope, 1.0, 1e-9);
  EXPECT_NEAR(a.intercept, -b.intercept / b.slope, 1e-9);
  EXPECT_NEAR(a.reduced_chi2, b.reduced_chi2, 1e-9);
}

TEST(FitLineWithErrors, BadInputThrows) {
  std::vector<ErrorPoint> two = {{0, 0, 1, 1, 0}, {1, 1, 1, 1, 0}};
  EXPECT_THROW(FitLineWithErrors(two), InvalidArgument);
  std::vector<ErrorPoint> flat = {{1, 0, 1, 1, 0}, {1, 1, 1, 1, 0}, {1, 2, 1, 1, 0}};
  EXPECT_THROW(FitLineWithErrors(flat), InvalidArgument);
  std::vector<ErrorPoint> no_errors = {{0, 0, 0, 0, 0}, {1, 1, 0, 0, 0}, {2, 2, 0, 0, 0}};
  EXPECT_THROW(FitLineWithErrors(no_errors), InvalidArgument);
  std::vector<ErrorPoint> nan = {{0, 0, 1, 1, 0}, {1, NAN, 1, 1, 0}, {2, 2, 1, 1, 0}};
  EXPECT_THROW(FitLineWithErrors(nan), InvalidArgument);
  LineFitOptions options;
  options.confidence = 1.0;
  EXPECT_FALSE(options.Check());
  EXPECT_NE(options.Problem().find("confidence"), std::string::npos);
}

// Load curves as force sensing makes them: probe displacement d_i, cantilever deflection
// r d_i, measured with independent errors (sigma_p, sigma_c varying from frame to frame);
// e = d_p - delta and F = k_c delta share the cantilever's error.
std::vector<ErrorPoint> SyntheticLoadCurve(std::mt19937& rng, int n, double k_c, double k_s,
                                           double sigma_scale) {
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.5, 2.0);
  const double r = k_s / (k_s + k_c);
  std::vector<ErrorPoint> points;
  for (int i = 0; i < n; ++i) {
    const double d = 10 * kUm * std::abs(std::sin(0.4 * i));
    const double sp = sigma_scale * uniform(rng), sc = sigma_scale * uniform(rng);
    const double dp = d + sp * noise(rng), delta = r * d + sc * noise(rng);
    points.push_back({dp - delta, k_c * delta, sp * sp + sc * sc, k_c * k_c * sc * sc, -k_c * sc * sc});
  }
  return points;
}

// The median, not the mean: a ratio of noisy sums, the slope has a long upper tail.
double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

TEST(FitLineWithErrors, NinetyPercentIntervalCoversTheTruthAbout90PercentOfTheTime) {
  const double k_c = 0.03, k_s = 0.02;
  int covered = 0;
  std::vector<double> slopes;
  const int seeds = 200;
  for (int seed = 0; seed < seeds; ++seed) {
    std::mt19937 rng(1000 + seed);
    // 0.3 um errors on 6 um of elongation: x errors large enough to matter.
    const LineFit fit = FitLineWithErrors(SyntheticLoadCurve(rng, 20, k_c, k_s, 0.3 * kUm));
    ASSERT_EQ(fit.status, FitStatus::kOk);
    covered += fit.slope_ci_lo <= k_s && k_s <= fit.slope_ci_hi;
    slopes.push_back(fit.slope);
  }
  const double coverage = static_cast<double>(covered) / seeds;
  EXPECT_GE(coverage, 0.84);
  EXPECT_LE(coverage, 0.96);
  EXPECT_NEAR(Median(slopes), k_s, 0.01 * k_s);  // no attenuation bias
}

TEST(FitLineWithErrors, OrdinaryLeastSquaresWouldBeBiasedWhereYorkIsNot) {
  // Large elongation errors attenuate the ordinary least-squares slope (regression dilution);
  // York's fit uses them.
  const double k_c = 0.03, k_s = 0.02;
  std::vector<double> york, ols;
  for (int seed = 0; seed < 200; ++seed) {
    std::mt19937 rng(5000 + seed);
    const std::vector<ErrorPoint> points = SyntheticLoadCurve(rng, 40, k_c, k_s, 0.8 * kUm);
    york.push_back(FitLineWithErrors(points).slope);
    double mx = 0, my = 0, sxx = 0, sxy = 0;
    for (const ErrorPoint& p : points) mx += p.x / points.size(), my += p.y / points.size();
    for (const ErrorPoint& p : points) sxx += (p.x - mx) * (p.x - mx), sxy += (p.x - mx) * (p.y - my);
    ols.push_back(sxy / sxx);
  }
  // Each York slope scatters by about 25% here; the median of 200 within a few percent.
  EXPECT_NEAR(Median(york), k_s, 0.05 * k_s);
  EXPECT_LT(Median(ols), 0.88 * k_s);
}

TEST(PointInCamera, Se3CovarianceMatchesFiniteDifferences) {
  TrackedPose pose;
  pose.camera_from_model = SE3(SO3::Exp(Eigen::Vector3d(0.3, -1.2, 0.4)), Eigen::Vector3d(1e-5, -2e-5, 0.01));
  Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Random();
  pose.covariance = a * a.transpose() * 1e-12;
  const Eigen::Vector3d q(200e-6, 10e-6, -15e-6);
  Eigen::Matrix<double, 2, 6> j;
  const double eps = 1e-7;
  for (int k = 0; k < 6; ++k) {
    SE3::Tangent xi = SE3::Tangent::Zero();
    xi(k) = eps;
    j.col(k) = ((pose.camera_from_model * SE3::Exp(xi)) * q - pose.camera_from_model * q).head<2>() / eps;
  }
  const PlanarPosition p = PointInCamera(pose, q);
  EXPECT_TRUE(p.mean.isApprox((pose.camera_from_model * q).head<2>(), 1e-14));
  const Eigen::Matrix2d expected = j * pose.covariance * j.transpose();
  EXPECT_LT((p.covariance - expected).norm(), 1e-6 * expected.norm());
}

TEST(PointInCamera, Se2CovarianceMatchesFiniteDifferences) {
  // camera_from_model = Embed(planar, z) * tilt (tracker.h), tilt without translation.
  auto embed = [](const SE2& q, double z) {
    Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
    r.topLeftCorner<2, 2>() = q.rotation();
    return SE3(SO3::FromMatrix(r), Eigen::Vector3d(q.translation().x(), q.translation().y(), z));
  };
  const SE3 tilt(SO3::Exp(Eigen::Vector3d(1.5707963, 0, 0)), Eigen::Vector3d::Zero());
  const SE2 planar(0.7, Eigen::Vector2d(-3e-5, 2e-5));
  TrackedPose pose;
  pose.camera_from_model = embed(planar, 0.05) * tilt;
  Eigen::Matrix3d a = Eigen::Matrix3d::Random();
  pose.covariance = a * a.transpose() * 1e-12;
  const Eigen::Vector3d q(215e-6, 0, -15e-6);
  Eigen::Matrix<double, 2, 3> j;
  const double eps = 1e-7;
  for (int k = 0; k < 3; ++k) {
    SE2::Tangent xi = SE2::Tangent::Zero();
    xi(k) = eps;
    const SE3 moved = embed(planar * SE2::Exp(xi), 0.05) * tilt;
    j.col(k) = (moved * q - pose.camera_from_model * q).head<2>() / eps;
  }
  const PlanarPosition p = PointInCamera(pose, q);
  const Eigen::Matrix2d expected = j * pose.covariance * j.transpose();
  EXPECT_LT((p.covariance - expected).norm(), 1e-6 * expected.norm());
}

// Poses of a probe (body 0) pulled along +y and a cantilever (body 1) deflected by r times the
// probe's displacement, with independent position noise (SE(3) covariances, translation only).
std::vector<TrackedPose> SyntheticPoses(double k_c, double k_s, double sigma, int frames,
                                        std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double r = k_s / (k_s + k_c);
  std::vector<TrackedPose> poses;
  for (int f = 0; f < frames; ++f) {
    const double d = f < 3 ? 0.0 : 8 * kUm * std::abs(std::sin(0.3 * (f - 3)));
    Eigen::MatrixXd cov = Eigen::MatrixXd::Identity(6, 6) * 1e-10;
    cov.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * sigma * sigma;
    const SO3 probe_rotation = SO3::Exp(Eigen::Vector3d(0, 0, 0.785));
    TrackedPose probe{f, 0,
                      SE3(probe_rotation, Eigen::Vector3d(20 * kUm + sigma * noise(rng),
                                                          10 * kUm + d + sigma * noise(rng), 0.05)),
                      cov, TrackStatus::kOk};
    TrackedPose cantilever{f, 1,
                           SE3(SO3(), Eigen::Vector3d(-195 * kUm + sigma * noise(rng),
                                                      -25 * kUm + r * d + sigma * noise(rng), 0.05)),
                           cov, TrackStatus::kOk};
    poses.push_back(probe);
    poses.push_back(cantilever);
  }
  return poses;
}

TEST(RunForceSensing, RecoversTheStiffnessFromSyntheticPoses) {
  std::vector<TrackedPose> poses = SyntheticPoses(0.03, 0.02, 20e-9, 40, 7);
  poses[2 * 20].status = TrackStatus::kLost;  // frame 20: probe lost
  poses.erase(poses.begin() + 2 * 25 + 1);    // frame 25: no cantilever line
  ForceSensingOptions options;
  options.cantilever_stiffness_n_per_m = 0.03;
  const ForceSensingResult r = RunForceSensing(poses, options);
  EXPECT_EQ(r.frames_used, 38);
  EXPECT_EQ(r.frames_skipped, 2);
  EXPECT_NEAR(std::abs(r.axis.y()), 1.0, 1e-3);  // auto: the probe moves along y
  EXPECT_GT(r.axis.y(), 0);                       // oriented so that pulling is positive
  EXPECT_NEAR(r.stiffness_n_per_m(), 0.02, 0.02 * 0.03);
  EXPECT_LT(r.fit.slope_ci_lo, 0.02);
  EXPECT_GT(r.fit.slope_ci_hi, 0.02);
  EXPECT_NEAR(r.fit.intercept, 0.0, 5 * r.fit.intercept_sigma * std::sqrt(r.fit.ErrorScale()));
  ASSERT_EQ(r.samples.size(), 38u);
  // Per-frame sigmas: the deflection is one position (20 nm), the elongation two.
  EXPECT_NEAR(r.samples[5].deflection_sigma_m, 20e-9, 1e-12);
  EXPECT_NEAR(r.samples[5].elongation_sigma_m, 20e-9 * std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(r.samples[5].force_sigma_n, 0.03 * 20e-9, 1e-15);
  // Rest state: the first three frames are at zero load.
  EXPECT_NEAR(r.samples[0].force_n + r.samples[1].force_n + r.samples[2].force_n, 0.0, 1e-18);

  // A fixed axis gives the same slope here; the opposite sign convention is undone.
  options.axis = PullAxis::kY;
  EXPECT_NEAR(RunForceSensing(poses, options).stiffness_n_per_m(), r.stiffness_n_per_m(), 1e-3 * 0.02);
  // Along x only noise moves: the slope has no meaning, and its interval says so.
  options.axis = PullAxis::kX;
  const LineFit across = RunForceSensing(poses, options).fit;
  EXPECT_GT(across.slope_ci_hi - across.slope_ci_lo, 20 * (r.fit.slope_ci_hi - r.fit.slope_ci_lo));

  std::vector<TrackedPose> lost = poses;
  for (TrackedPose& p : lost) p.status = TrackStatus::kLost;
  EXPECT_THROW(RunForceSensing(lost, options), InvalidArgument);
}

TEST(RunForceSensing, BadInputThrows) {
  const std::vector<TrackedPose> poses = SyntheticPoses(0.03, 0.02, 20e-9, 10, 1);
  ForceSensingOptions options;
  options.cantilever_stiffness_n_per_m = 0.03;
  options.cantilever_body = 2;
  EXPECT_THROW(RunForceSensing(poses, options), InvalidArgument);
  options.cantilever_body = 1;
  options.cantilever_stiffness_n_per_m = -1;
  EXPECT_NE(options.Problem().find("stiffness"), std::string::npos);
  EXPECT_THROW(RunForceSensing(poses, options), InvalidArgument);
  options.cantilever_stiffness_n_per_m = NAN;
  EXPECT_THROW(RunForceSensing(poses, options), InvalidArgument);
  options.cantilever_stiffness_n_per_m = 0.03;
  const std::vector<TrackedPose> few(poses.begin(), poses.begin() + 4);  // 2 frames
  EXPECT_THROW(RunForceSensing(few, options), InvalidArgument);
  std::vector<TrackedPose> twice = poses;
  twice.push_back(poses[3]);
  EXPECT_THROW(RunForceSensing(twice, options), InvalidArgument);
}

TEST(ParseTrackedPoses, ReadsWhatTheTrackerWrites) {
  BodyTrackResult r;
  r.camera_from_model = SE3(SO3::Exp(Eigen::Vector3d(0.1, 0.2, -0.3)), Eigen::Vector3d(1e-5, 2e-5, 0.05));
  r.covariance = Eigen::MatrixXd::Identity(3, 3) * 4e-16;
  r.covariance(0, 2) = r.covariance(2, 0) = 1e-13;
  r.status = TrackStatus::kLost;
  r.reason = "left the field";
  BodyTrackResult identity;
  identity.covariance = Eigen::MatrixXd::Identity(6, 6);
  const std::vector<TrackedPose> poses =
      ParseTrackedPoses(TrackLineJson(4, 1, r) + "\n\n" + TrackLineJson(5, 0, identity) + "\n", "p.jsonl");
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_EQ(poses[0].frame, 4);
  EXPECT_EQ(poses[0].body, 1);
  EXPECT_EQ(poses[0].status, TrackStatus::kLost);
  EXPECT_TRUE(poses[0].camera_from_model.matrix().isApprox(r.camera_from_model.matrix(), 1e-12));
  EXPECT_TRUE(poses[0].covariance.isApprox(r.covariance, 1e-12));
  EXPECT_EQ(poses[1].covariance.rows(), 6);
  EXPECT_EQ(poses[1].status, TrackStatus::kOk);

  auto message = [](const std::string& bad) {
    try {
      ParseTrackedPoses(bad, "p.jsonl");
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message("{\"frame\": 1}\n").find("p.jsonl:1"), std::string::npos);
  EXPECT_NE(message("\nnot json\n").find("p.jsonl:2"), std::string::npos);
  // A default BodyTrackResult has an empty covariance: not 3x3 or 6x6.
  EXPECT_NE(message(TrackLineJson(5, 0, BodyTrackResult{})).find("p.jsonl:1: covariance"), std::string::npos);
  EXPECT_NE(message(TrackLineJson(5, 0, identity) + "\n" + TrackLineJson(6, 0, r).replace(0, 1, "[")).find("p.jsonl:2"),
            std::string::npos);
}

// Issue 12 acceptance: scenarios/force_nanospring.json simulated and tracked in process, the
// spring stiffness recovered within 5% with the 90% interval around the truth.
TEST(ForceSensingAcceptance, NanospringScenarioRecoversTheSpringStiffness) {
  const std::filesystem::path path =
      std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "force_nanospring.json";
  const Scenario scenario = ReadScenario(path);
  ASSERT_EQ(scenario.scene.bodies.size(), 2u);
  const double k_c = 0.03;
  // The truth as the scenario states it, and as its trajectories make it (at the waypoints).
  std::smatch match;
  ASSERT_TRUE(std::regex_search(scenario.description, match, std::regex("k_s = ([0-9.]+) N/m")));
  const double k_s_stated = std::stod(match[1].str());
  const Eigen::Vector3d apex(215 * kUm, 0, -15 * kUm);  // tip apex of the default cantilever

  SimulatedSem sem(scenario.scene, scenario.sem);
  // Camera-frame x-y positions of the probe's apex (its origin) and the cantilever's apex.
  auto truth_at = [&](double t) {
    const std::vector<BodyPose> poses = sem.GroundTruth(t);
    return std::pair<Eigen::Vector2d, Eigen::Vector2d>(poses[0].camera_from_model.translation().head<2>(),
                                                       (poses[1].camera_from_model * apex).head<2>());
  };
  const auto [probe_rest, apex_rest] = truth_at(0.0);
  for (int frame : {11, 27, 43}) {  // the load peaks
    const auto [probe, apex_now] = truth_at(frame * scenario.frame_interval_s + 0.05);
    const Eigen::Vector2d pull = probe - probe_rest;
    ASSERT_GT(pull.norm(), 8 * kUm);
    const double delta = pull.normalized().dot(apex_now - apex_rest);
    EXPECT_NEAR(k_c * delta / (pull.norm() - delta), k_s_stated, 1e-6 * k_s_stated);
  }

  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  const ScanRequest& request = start.request;
  const Camera& camera = start.camera;
  const std::vector<EdgeModel>& models = start.models;
  const std::vector<SE3>& initial = start.initial;
  // Both bodies move in the image plane: SE(2) (sec. 4.5); the tracker's defaults otherwise.
  TrackerOptions tracker_options;
  tracker_options.se2 = true;
  Tracker tracker(camera, models, initial, tracker_options);
  std::vector<TrackedPose> tracked;
  for (int f = 0; f < scenario.frames; ++f) {
    if (scenario.frame_interval_s > 0) sem.AdvanceTo(scenario.sem.start_s + f * scenario.frame_interval_s);
    const ScanResult scan = sem.Scan(request);
    const TrackResult result = tracker.Track(scan.image.view(), scan.MidTime());
    for (std::size_t b = 0; b < result.bodies.size(); ++b) {
      tracked.push_back(ToTrackedPose(f, static_cast<int>(b), result.bodies[b]));
    }
  }
  ForceSensingOptions options;
  options.cantilever_stiffness_n_per_m = k_c;
  options.cantilever_point_m = apex;
  const ForceSensingResult r = RunForceSensing(tracked, options);
  EXPECT_EQ(r.frames_skipped, 0);
  EXPECT_NEAR(r.stiffness_n_per_m(), k_s_stated, 0.05 * k_s_stated);
  EXPECT_LE(r.fit.slope_ci_lo, k_s_stated);
  EXPECT_GE(r.fit.slope_ci_hi, k_s_stated);
  std::printf("force sensing acceptance: k_s %.5f N/m, 90%% CI [%.5f, %.5f], truth %.5f, %d frames, "
              "reduced chi2 %.2f, residual rms %.3g N\n",
              r.stiffness_n_per_m(), r.fit.slope_ci_lo, r.fit.slope_ci_hi, k_s_stated, r.frames_used,
              r.fit.reduced_chi2, r.fit.residual_rms_y);
}

}  // namespace
}  // namespace semvis
