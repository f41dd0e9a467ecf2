#include "semvis/sfm/bundle_adjustment.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/sfm/pipeline.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

struct Scene {
  std::vector<BaObservation> observations;
  std::vector<BaCamera> cameras;  // truth
  std::vector<Eigen::Vector3d> points;
  double noise_px = 0;
};

// 36 frames over 360 degrees about an axis tilted 0.3 rad, points on a 100 px sphere, 80%
// missing in the band pattern.
SyntheticSeriesOptions SeriesOptions(int points, double noise_px, std::uint64_t seed) {
  SyntheticSeriesOptions o;
  o.frames = 36;
  o.points = points;
  o.total_angle_rad = 2 * kPi * 35.0 / 36.0;
  o.axis_tilt_rad = 0.3;
  o.missing_fraction = 0.8;
  o.noise_px = noise_px;
  o.seed = seed;
  return o;
}

Scene OrthographicScene(const SyntheticSeriesOptions& o) {
  const SyntheticSeries series = MakeSyntheticRotationSeries(o);
  Scene scene;
  scene.noise_px = o.noise_px;
  for (int f = 0; f < o.frames; ++f) {
    BaCamera cam;
    cam.camera_from_world = series.camera_from_world[f];
    cam.translation.head<2>() = series.a_true.block<2, 1>(2 * f, 3);
    cam.scale = series.scales[f];
    scene.cameras.push_back(cam);
  }
  for (int p = 0; p < o.points; ++p) {
    scene.points.push_back(series.b_true.row(p).head<3>().transpose());
    for (int f = 0; f < o.frames; ++f) {
      if (series.data.w(2 * f, p) == 0) continue;
      scene.observations.push_back(
          {f, p, Eigen::Vector2d(series.data.m(2 * f, p), series.data.m(2 * f + 1, p))});
    }
  }
  return scene;
}

Eigen::Vector3d RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  return Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
}

// Every camera but the first (the gauge) turned by angle_rad about a random axis and shifted by
// shift (pixels for the parallel model, world units for perspective) in a random direction;
// parallel scales by 1% (std), points by point_shift in a random direction.
void Perturb(double angle_rad, double shift, double point_shift, std::uint64_t seed,
             std::vector<BaCamera>& cameras, std::vector<Eigen::Vector3d>& points) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  for (std::size_t c = 1; c < cameras.size(); ++c) {
    cameras[c].camera_from_world =
        Eigen::AngleAxisd(angle_rad, RandomUnit(rng)).toRotationMatrix() *
        cameras[c].camera_from_world;
    Eigen::Vector3d d = RandomUnit(rng);
    if (cameras[c].fu == 0) d = Eigen::Vector3d(d.x(), d.y(), 0).normalized();
    cameras[c].translation += shift * d;
    cameras[c].scale *= 1.0 + 0.01 * normal(rng);
  }
  for (Eigen::Vector3d& x : points) x += point_shift * RandomUnit(rng);
}

double RotationErrorRad(const Eigen::Matrix3d& estimate, const Eigen::Matrix3d& truth) {
  return Eigen::AngleAxisd(estimate * truth.transpose()).angle();
}

// Absolute errors (against the truth, gauge frame = camera 0) accumulate along the series like
// a random walk; the errors of consecutive relative rotations R_c R_{c-1}^T do not.
struct RotationErrors {
  double rms_deg = 0, max_deg = 0;            // absolute
  double step_rms_deg = 0, step_max_deg = 0;  // consecutive relative rotations
};

RotationErrors CompareRotations(const std::vector<BaCamera>& estimate,
                                const std::vector<BaCamera>& truth) {
  RotationErrors e;
  for (std::size_t c = 0; c < truth.size(); ++c) {
    const double a =
        RotationErrorRad(estimate[c].camera_from_world, truth[c].camera_from_world) / kDeg;
    e.rms_deg += a * a;
    e.max_deg = std::max(e.max_deg, a);
    if (c == 0) continue;
    const double b =
        RotationErrorRad(
            estimate[c].camera_from_world * estimate[c - 1].camera_from_world.transpose(),
            truth[c].camera_from_world * truth[c - 1].camera_from_world.transpose()) /
        kDeg;
    e.step_rms_deg += b * b;
    e.step_max_deg = std::max(e.step_max_deg, b);
  }
  e.rms_deg = std::sqrt(e.rms_deg / truth.size());
  e.step_rms_deg = std::sqrt(e.step_rms_deg / (truth.size() - 1));
  return e;
}

// E|e|^2 per observation at the least-squares optimum: 2 sigma^2 (1 - n / N), N = 2 * number
// of observations, n = free parameters.
double ExpectedRmsPx(const Scene& scene, int params_per_camera, int shared_params = 0) {
  const double big_n = 2.0 * scene.observations.size();
  const double n = 3.0 * scene.points.size() - 1 +
                   params_per_camera * (scene.cameras.size() - 1.0) + shared_params;
  return scene.noise_px * std::sqrt(2.0 * (1.0 - n / big_n));
}

// Tolerances on the rotation errors at 0.3 px noise, from the Cramer-Rao bound of this series
// (compute_covariance; checked in the first test): RMS of the absolute angle errors 0.097
// degree. They add up from the gauge frame like a random walk over 35 frames; per frame, an
// in-plane angle alone would be sigma / (r sqrt(n)) = 0.0105 degree (n = 400 points at RMS
// image radius r = 82 px), the out-of-plane ones rest on the depths from the same 70-degree
// tracks and are 2-3x worse. Tolerances: absolute RMS 1.5x the bound, max 3x; consecutive
// relative rotations (measured RMS 0.036-0.043, max 0.10 degree) 1.5x. A 1-degree start and a
// solution pulled by the outliers are 10x and more above them.
constexpr double kStepRmsTolDeg = 0.06;
constexpr double kStepMaxTolDeg = 0.15;
constexpr double kRotationRmsTolDeg = 0.15;
constexpr double kRotationMaxTolDeg = 0.3;

void ExpectWithinTolerance(const RotationErrors& e, double factor = 1.0) {
  EXPECT_LT(e.step_rms_deg, factor * kStepRmsTolDeg);
  EXPECT_LT(e.step_max_deg, factor * kStepMaxTolDeg);
  EXPECT_LT(e.rms_deg, factor * kRotationRmsTolDeg);
  EXPECT_LT(e.max_deg, factor * kRotationMaxTolDeg);
}

TEST(BundleAdjustment, OrthographicRecoversRotationsAtTheNoiseLevel) {
  const Scene scene = OrthographicScene(SeriesOptions(2000, 0.3, 11));
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  Perturb(1.0 * kDeg, 2.0, 2.0, 5, cameras, points);
  const RotationErrors before = CompareRotations(cameras, scene.cameras);
  EXPECT_GT(before.rms_deg, 0.9);

  BundleAdjustmentOptions options;
  options.compute_covariance = true;
  const BundleAdjustmentResult result = BundleAdjust(scene.observations, options, cameras, points);
  const RotationErrors after = CompareRotations(cameras, scene.cameras);
  EXPECT_TRUE(result.converged) << result.message;
  ExpectWithinTolerance(after);
  // The same minimum as from the true cameras and points (the maximum-likelihood estimate):
  // the error left is the noise's, not the start's.
  std::vector<BaCamera> from_truth = scene.cameras;
  std::vector<Eigen::Vector3d> points_from_truth = scene.points;
  BundleAdjust(scene.observations, options, from_truth, points_from_truth);
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    EXPECT_LT(RotationErrorRad(cameras[c].camera_from_world, from_truth[c].camera_from_world),
              1e-3 * kDeg)
        << "camera " << c;
  }
  EXPECT_GT(result.initial_rms_px, 5 * result.final_rms_px);
  // The errors are those the Cramer-Rao bound predicts (compute_covariance): the RMS angle
  // error is about sqrt(mean trace Sigma) and e^T Sigma^-1 e / 3 averages to about 1. The frames'
  // errors are strongly correlated (a random walk from the gauge frame), so one seed gives a
  // loose check: over seeds 11-15, chi2 0.45-1.6 (mean 0.87), measured / predicted 0.64-1.1.
  ASSERT_EQ(result.rotation_covariance.size(), cameras.size());
  EXPECT_NEAR(result.sigma_px, scene.noise_px, 0.05 * scene.noise_px);
  double chi2 = 0, trace = 0;
  for (std::size_t c = 1; c < cameras.size(); ++c) {
    const Eigen::AngleAxisd aa(cameras[c].camera_from_world *
                               scene.cameras[c].camera_from_world.transpose());
    const Eigen::Vector3d d = aa.angle() * aa.axis();
    chi2 += d.dot(result.rotation_covariance[c].ldlt().solve(d)) / 3;
    trace += result.rotation_covariance[c].trace();
  }
  chi2 /= cameras.size() - 1.0;
  const double predicted_rms_deg = std::sqrt(trace / (cameras.size() - 1.0)) / kDeg;
  EXPECT_NEAR(predicted_rms_deg, 0.1, 0.01);  // what kRotationRmsTolDeg rests on
  EXPECT_GT(chi2, 0.2);
  EXPECT_LT(chi2, 3.0);
  EXPECT_GT(after.rms_deg / predicted_rms_deg, 0.4);
  EXPECT_LT(after.rms_deg / predicted_rms_deg, 1.5);
  EXPECT_NEAR(result.final_rms_px / ExpectedRmsPx(scene, 6), 1.0, 0.05);
  EXPECT_EQ(result.observations_used, static_cast<int>(scene.observations.size()));
  // Gauge: the first camera is untouched, scales relative to it are recovered.
  EXPECT_TRUE(cameras[0].camera_from_world.isApprox(scene.cameras[0].camera_from_world, 1e-12));
  EXPECT_EQ(cameras[0].scale, scene.cameras[0].scale);
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    EXPECT_NEAR(cameras[c].scale / scene.cameras[c].scale, 1.0, 2.5e-3) << "camera " << c;
  }
}

TEST(BundleAdjustment, OrthographicStatisticsMatchObservations) {
  const Scene scene = OrthographicScene(SeriesOptions(300, 0.3, 12));
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  points.push_back(Eigen::Vector3d(1, 2, 3));  // unobserved: left as it is
  const BundleAdjustmentResult result =
      BundleAdjust(scene.observations, BundleAdjustmentOptions(), cameras, points);
  EXPECT_EQ(points.back(), Eigen::Vector3d(1, 2, 3));
  ASSERT_EQ(result.point_observations.size(), points.size());
  EXPECT_EQ(result.point_observations.back(), 0);
  long total = 0;
  double sq = 0;
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    total += result.camera_observations[c];
    sq += result.camera_observations[c] * result.camera_rms_px[c] * result.camera_rms_px[c];
  }
  EXPECT_EQ(total, static_cast<long>(scene.observations.size()));
  EXPECT_NEAR(std::sqrt(sq / total), result.final_rms_px, 1e-9);
}

// Without the gauge held, the Levenberg-Marquardt damping alone keeps the steps finite: the
// same residuals, the same relative rotations (300 points: 2.6x the tolerances of 2000).
TEST(BundleAdjustment, FreeGaugeReachesTheSameFit) {
  const Scene scene = OrthographicScene(SeriesOptions(300, 0.3, 17));
  std::vector<BaCamera> fixed = scene.cameras, free = scene.cameras;
  std::vector<Eigen::Vector3d> fixed_points = scene.points, free_points = scene.points;
  Perturb(1.0 * kDeg, 2.0, 2.0, 10, fixed, fixed_points);
  free = fixed;
  free_points = fixed_points;
  BundleAdjustmentOptions options;
  const BundleAdjustmentResult a = BundleAdjust(scene.observations, options, fixed, fixed_points);
  options.fix_first_camera = false;
  const BundleAdjustmentResult b = BundleAdjust(scene.observations, options, free, free_points);
  EXPECT_NEAR(b.final_rms_px, a.final_rms_px, 1e-4 * a.final_rms_px) << b.message;
  const RotationErrors e = CompareRotations(free, scene.cameras);
  EXPECT_LT(e.step_rms_deg, 2.6 * kStepRmsTolDeg);
  EXPECT_LT(e.step_max_deg, 2.6 * kStepMaxTolDeg);
}

// 5% of the observations moved by 20 px in a random direction.
std::vector<BaObservation> PlantOutliers(std::vector<BaObservation> observations,
                                         std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (BaObservation& o : observations) {
    if (uniform(rng) >= 0.05) continue;
    const double phi = 2 * kPi * uniform(rng);
    o.pixel += 20.0 * Eigen::Vector2d(std::cos(phi), std::sin(phi));
  }
  return observations;
}

RotationErrors SolveWithLoss(const Scene& scene, const std::vector<BaObservation>& observations,
                             BundleAdjustmentOptions::Loss loss) {
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  Perturb(1.0 * kDeg, 2.0, 2.0, 6, cameras, points);
  BundleAdjustmentOptions options;
  options.loss = loss;
  options.loss_scale_px = 1.0;
  const BundleAdjustmentResult result = BundleAdjust(observations, options, cameras, points);
  EXPECT_TRUE(result.converged) << result.message;
  return CompareRotations(cameras, scene.cameras);
}

TEST(BundleAdjustment, RobustLossIgnoresGrossOutliers) {
  const Scene scene = OrthographicScene(SeriesOptions(2000, 0.3, 13));
  const std::vector<BaObservation> observations = PlantOutliers(scene.observations, 21);
  using Loss = BundleAdjustmentOptions::Loss;
  const RotationErrors cauchy = SolveWithLoss(scene, observations, Loss::kCauchy);
  const RotationErrors huber = SolveWithLoss(scene, observations, Loss::kHuber);
  const RotationErrors trivial = SolveWithLoss(scene, observations, Loss::kTrivial);
  ExpectWithinTolerance(cauchy);
  ExpectWithinTolerance(huber);
  EXPECT_GT(trivial.step_rms_deg, 5 * kStepRmsTolDeg);
  EXPECT_GT(trivial.rms_deg, 5 * kRotationRmsTolDeg);
}

TEST(BundleAdjustment, MaxInitialErrorLeavesOutliersOut) {
  const Scene scene = OrthographicScene(SeriesOptions(500, 0.3, 14));
  const std::vector<BaObservation> observations = PlantOutliers(scene.observations, 22);
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  BundleAdjustmentOptions options;
  options.loss = BundleAdjustmentOptions::Loss::kTrivial;
  options.max_initial_error_px = 5.0;
  const BundleAdjustmentResult result = BundleAdjust(observations, options, cameras, points);
  int planted = 0;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const bool moved = (observations[i].pixel - scene.observations[i].pixel).norm() > 1;
    planted += moved;
    EXPECT_EQ(result.observation_used[i] != 0, !moved) << "observation " << i;
  }
  EXPECT_EQ(result.observations_left_out, planted);
  EXPECT_GT(planted, 0);
  // 500 points: n = 100 per frame, errors 2x those of 2000 points.
  ExpectWithinTolerance(CompareRotations(cameras, scene.cameras), 2.0);
}

std::string InvalidArgumentMessage(const std::vector<BaObservation>& observations,
                                   std::vector<BaCamera> cameras,
                                   std::vector<Eigen::Vector3d> points,
                                   const BundleAdjustmentOptions& options = {}) {
  try {
    BundleAdjust(observations, options, cameras, points);
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "no InvalidArgument";
}

TEST(BundleAdjustment, BadInputThrowsNamingIt) {
  using testing::HasSubstr;
  const Scene scene = OrthographicScene(SeriesOptions(50, 0.0, 15));
  std::vector<BaObservation> obs = scene.observations;
  EXPECT_THAT(InvalidArgumentMessage({}, scene.cameras, scene.points),
              HasSubstr("no observations"));
  obs[3].camera = 36;
  EXPECT_THAT(InvalidArgumentMessage(obs, scene.cameras, scene.points),
              HasSubstr("observation 3: camera index 36 out of range [0, 36)"));
  obs = scene.observations;
  obs[4].point = -1;
  EXPECT_THAT(InvalidArgumentMessage(obs, scene.cameras, scene.points),
              HasSubstr("observation 4: point index -1 out of range"));
  obs = scene.observations;
  obs[5].pixel.y() = std::nan("");
  EXPECT_THAT(InvalidArgumentMessage(obs, scene.cameras, scene.points),
              HasSubstr("observation 5: pixel"));
  std::vector<BaCamera> cameras = scene.cameras;
  cameras[2].scale = 0;
  EXPECT_THAT(InvalidArgumentMessage(scene.observations, cameras, scene.points),
              HasSubstr("camera 2: scale 0 must be > 0"));
  cameras = scene.cameras;
  cameras[1].camera_from_world(0, 0) = 2;
  EXPECT_THAT(InvalidArgumentMessage(scene.observations, cameras, scene.points),
              HasSubstr("camera 1: camera_from_world is not a rotation"));
  std::vector<Eigen::Vector3d> points = scene.points;
  points[7].x() = std::numeric_limits<double>::infinity();
  EXPECT_THAT(InvalidArgumentMessage(scene.observations, scene.cameras, points),
              HasSubstr("point 7 is not finite"));
  BundleAdjustmentOptions options;
  options.loss_scale_px = -1;
  EXPECT_FALSE(options.Check());
  EXPECT_THAT(InvalidArgumentMessage(scene.observations, scene.cameras, scene.points, options),
              HasSubstr("invalid BundleAdjustmentOptions"));
  options = {};
  options.compute_covariance = true;
  options.fix_first_camera = false;
  EXPECT_FALSE(options.Check());
  options = {};
  options.model = BundleAdjustmentOptions::Model::kPerspective;
  EXPECT_THAT(InvalidArgumentMessage(scene.observations, scene.cameras, scene.points, options),
              HasSubstr("camera 0: intrinsics"));
}

// Reconstruction as the pipeline leaves it, here in metres (1 um per world unit at scale 1):
// exercises the internal normalisation and the adapter's bookkeeping.
TEST(BundleAdjustment, ReconstructionAdapterRefinesInPlace) {
  const SyntheticSeriesOptions series_options = SeriesOptions(600, 0.3, 16);
  const SyntheticSeries series = MakeSyntheticRotationSeries(series_options);
  const Scene scene = OrthographicScene(series_options);
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  Perturb(1.0 * kDeg, 2.0, 2.0, 7, cameras, points);
  constexpr double kUnitM = 1e-6;
  Reconstruction rec;
  for (std::size_t f = 0; f < cameras.size(); ++f) {
    ReconstructedFrame frame;
    frame.camera_from_world = cameras[f].camera_from_world;
    frame.translation_px = cameras[f].translation.head<2>();
    frame.scale = cameras[f].scale / kUnitM;
    rec.frames.push_back(frame);
  }
  // Points in reverse column order, every other column dropped.
  for (int p = series_options.points - 1; p >= 0; p -= 2) {
    ReconstructedPoint point;
    point.position = points[p] * kUnitM;
    rec.points.push_back(point);
    rec.point_columns.push_back(p);
  }
  double mean_scale = 0;
  for (const ReconstructedFrame& f : rec.frames) mean_scale += f.scale / rec.frames.size();

  const BundleAdjustmentResult result =
      BundleAdjustReconstruction(series.data, BundleAdjustmentOptions(), rec);
  EXPECT_TRUE(result.converged) << result.message;
  double mean_after = 0;
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    mean_after += rec.frames[f].scale / rec.frames.size();
    cameras[f].camera_from_world = rec.frames[f].camera_from_world;
    EXPECT_GT(rec.frames[f].observations, 0);
  }
  EXPECT_NEAR(mean_after / mean_scale, 1.0, 1e-12);
  // 300 points: n = 60 per frame, errors ~2.6x those of 2000 points.
  ExpectWithinTolerance(CompareRotations(cameras, scene.cameras), 2.6);
  EXPECT_NEAR(rec.rms_px, result.final_rms_px, 0.0);
  EXPECT_LT(rec.rms_px, 0.45);
  for (std::size_t k = 0; k < rec.points.size(); ++k) {
    const int column = rec.point_columns[k];
    EXPECT_EQ(rec.points[k].track_length, static_cast<int>(series.data.w.col(column).sum() / 2));
  }
  // The axis fit is redone on the refined rotations: the true axis, tilted 0.3 rad about u.
  const Eigen::Vector3d axis =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) * Eigen::Vector3d::UnitY();
  EXPECT_GT(std::abs(rec.axis.dot(axis)), std::cos(0.1 * kDeg));

  rec.point_columns.pop_back();
  EXPECT_THROW(BundleAdjustReconstruction(series.data, BundleAdjustmentOptions(), rec),
               InvalidArgument);
}

// Perspective series with SemOptics (eq. 3.7) at working distance 10 mm, 1024 x 768 (50x:
// f = 22,398 px, z0 = d_w + d_o = 50 mm, 2.23 um per pixel at the working plane); cameras look
// at the world origin from z0 and drift by 2 um (std) sideways; noisy projections.
struct PerspectiveSeries {
  Scene scene;
  double pixel_m = 0;
  double z0_m = 0;
};

class PerspectiveSeriesBuilder {
 public:
  PerspectiveSeriesBuilder(double magnification, double noise_px, std::uint64_t seed) : rng_(seed) {
    const SemOptics optics;
    constexpr double kWd = 0.010;
    k_ = optics.Perspective(magnification, kWd, 1024, 768);
    series_.pixel_m = optics.PixelSizeM(magnification, 1024);
    series_.z0_m = kWd + optics.offset_m;
    series_.scene.noise_px = noise_px;
  }

  std::mt19937_64& rng() { return rng_; }

  void AddCamera(const Eigen::Matrix3d& camera_from_world) {
    BaCamera cam;
    cam.camera_from_world = camera_from_world;
    cam.translation = Eigen::Vector3d(2e-6 * normal_(rng_), 2e-6 * normal_(rng_), series_.z0_m);
    cam.fu = k_.fu;
    cam.fv = k_.fv;
    cam.s = k_.s;
    cam.u0 = k_.u0;
    cam.v0 = k_.v0;
    series_.scene.cameras.push_back(cam);
  }

  // A point seen by the cameras c with visible(c).
  template <typename Visible>
  void AddPoint(const Eigen::Vector3d& x, Visible visible) {
    Scene& scene = series_.scene;
    const int p = static_cast<int>(scene.points.size());
    scene.points.push_back(x);
    for (int c = 0; c < static_cast<int>(scene.cameras.size()); ++c) {
      if (!visible(c)) continue;
      const BaCamera& cam = scene.cameras[c];
      const Eigen::Vector3d q = cam.camera_from_world * x + cam.translation;
      const Eigen::Vector2d pixel(cam.fu * q.x() / q.z() + cam.s * q.y() / q.z() + cam.u0,
                                  cam.fv * q.y() / q.z() + cam.v0);
      const Eigen::Vector2d noise(normal_(rng_), normal_(rng_));
      scene.observations.push_back({c, p, pixel + scene.noise_px * noise});
    }
  }

  const PerspectiveSeries& series() const { return series_; }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_;
  PerspectiveCamera k_;
  PerspectiveSeries series_;
};

// Points on a sphere of radius_m about the rotation centre, the band pattern and rotations of
// the parallel series (36 frames over 360 degrees).
PerspectiveSeries MakePerspectiveSeries(int points, double radius_m, double magnification,
                                        double noise_px, std::uint64_t seed) {
  SyntheticSeriesOptions o = SeriesOptions(points, 0.0, seed);
  o.extent_px = 1.0;
  const SyntheticSeries synthetic = MakeSyntheticRotationSeries(o);
  PerspectiveSeriesBuilder builder(magnification, noise_px, seed + 100);
  for (const Eigen::Matrix3d& r : synthetic.camera_from_world) builder.AddCamera(r);
  for (int p = 0; p < points; ++p) {
    builder.AddPoint(radius_m * synthetic.b_true.row(p).head<3>().transpose(),
                     [&](int f) { return synthetic.data.w(2 * f, p) != 0; });
  }
  return builder.series();
}

TEST(BundleAdjustment, PerspectiveRecoversRotationsAtTheNoiseLevel) {
  const PerspectiveSeries series = MakePerspectiveSeries(2000, 0.8e-3, 50, 0.3, 31);
  const Scene& scene = series.scene;
  std::vector<BaCamera> cameras = scene.cameras;
  std::vector<Eigen::Vector3d> points = scene.points;
  Perturb(1.0 * kDeg, 2 * series.pixel_m, 2 * series.pixel_m, 8, cameras, points);
  BundleAdjustmentOptions options;
  options.model = BundleAdjustmentOptions::Model::kPerspective;
  const BundleAdjustmentResult result = BundleAdjust(scene.observations, options, cameras, points);
  EXPECT_TRUE(result.converged) << result.message;
  const RotationErrors e = CompareRotations(cameras, scene.cameras);
  ExpectWithinTolerance(e);
  EXPECT_NEAR(result.final_rms_px / ExpectedRmsPx(scene, 6), 1.0, 0.05);

  // Perspective matters here (sec. 3.3): SemOptics says the parallel model is off by more than
  // a pixel over the sphere's depth, and the best parallel fit (k = f / z0 at the start) leaves
  // twice the noise (measured 0.76 px against 0.38).
  const SemOptics optics;
  EXPECT_FALSE(optics.Regime(50, 0.010, 1024, 768, 1.6e-3, 1.0).parallel_ok);
  std::vector<BaCamera> parallel = scene.cameras;
  for (BaCamera& cam : parallel) {
    cam.scale = cam.fu / cam.translation.z();
    cam.translation.head<2>() =
        cam.scale * cam.translation.head<2>() + Eigen::Vector2d(cam.u0, cam.v0);
  }
  std::vector<Eigen::Vector3d> parallel_points = scene.points;
  const BundleAdjustmentResult affine =
      BundleAdjust(scene.observations, BundleAdjustmentOptions(), parallel, parallel_points);
  EXPECT_GT(affine.final_rms_px, 1.6 * result.final_rms_px);
}

// Calibration series (thesis sec. 3.4.1, Fig. 3.8): a nearly planar specimen (points in a box
// half_width x half_width x depth_half_m about the eucentric point) tilted eucentrically from
// -30 to +30 degrees in 5-degree steps about the image u axis, then, after a 90-degree stage
// rotation, about the v axis; every point seen in every frame. Tilts about two axes are needed:
// about one axis only, a stretch of the world along it trades against the focal length of the
// image direction along it (a critical motion, Sturm 2002).
PerspectiveSeries MakeCalibrationSeries(int points, double half_width_m, double depth_half_m,
                                        double magnification, double noise_px, std::uint64_t seed) {
  PerspectiveSeriesBuilder builder(magnification, noise_px, seed);
  const Eigen::Matrix3d stage_turn =
      Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (int step = -6; step <= 6; ++step) {
    builder.AddCamera(
        Eigen::AngleAxisd(5.0 * kDeg * step, Eigen::Vector3d::UnitX()).toRotationMatrix());
  }
  for (int step = -6; step <= 6; ++step) {
    builder.AddCamera(
        Eigen::AngleAxisd(5.0 * kDeg * step, Eigen::Vector3d::UnitY()).toRotationMatrix() *
        stage_turn);
  }
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int p = 0; p < points; ++p) {
    const Eigen::Vector3d x(half_width_m * uniform(builder.rng()),
                            half_width_m * uniform(builder.rng()),
                            depth_half_m * uniform(builder.rng()));
    builder.AddPoint(x, [](int) { return true; });
  }
  return builder.series();
}

struct IntrinsicsRun {
  BundleAdjustmentResult result;
  std::vector<BaCamera> cameras;
};

// From a 1-degree / 2 px start with fu, fv 3% too long and (with the principal point refined)
// the principal point 5 px off in u and v.
IntrinsicsRun RefineIntrinsics(const PerspectiveSeries& series, bool principal_point) {
  IntrinsicsRun run;
  run.cameras = series.scene.cameras;
  std::vector<Eigen::Vector3d> points = series.scene.points;
  Perturb(1.0 * kDeg, 2 * series.pixel_m, 2 * series.pixel_m, 9, run.cameras, points);
  for (BaCamera& cam : run.cameras) {
    cam.fu *= 1.03;
    cam.fv *= 1.03;
    if (principal_point) {
      cam.u0 += 5;
      cam.v0 -= 5;
    }
  }
  BundleAdjustmentOptions options;
  options.model = BundleAdjustmentOptions::Model::kPerspective;
  options.refine_intrinsics = true;
  options.refine_principal_point = principal_point;
  run.result = BundleAdjust(series.scene.observations, options, run.cameras, points);
  return run;
}

// Tolerance on the focal length: the focal length rests on the perspective foreshortening, a
// relative change of image size of depth / z0 (0.4 mm / 50 mm here) over the image; measured
// error 0.10% at 0.3 px noise for this specimen, the tolerance 0.5%. The aspect fv / fu is fixed
// by the two tilt axes much better (measured 1e-5, tolerance 5e-4).
TEST(BundleAdjustment, PerspectiveRefinesIntrinsics) {
  // 50x: f = 22,398 px; a 1.2 x 1.2 x 0.4 mm specimen, 500 points, 26 views.
  const PerspectiveSeries series = MakeCalibrationSeries(500, 0.6e-3, 0.2e-3, 50, 0.3, 32);
  const Scene& scene = series.scene;
  const BaCamera& truth = scene.cameras[0];
  for (bool principal_point : {true, false}) {
    SCOPED_TRACE(principal_point ? "fu, fv, u0, v0" : "fu, fv");
    const IntrinsicsRun run = RefineIntrinsics(series, principal_point);
    EXPECT_TRUE(run.result.converged) << run.result.message;
    EXPECT_NEAR(run.result.final_rms_px / ExpectedRmsPx(scene, 6, principal_point ? 4 : 2), 1.0,
                0.05);
    for (const BaCamera& cam : run.cameras) {  // one shared block
      EXPECT_EQ(cam.fu, run.cameras[0].fu);
      EXPECT_EQ(cam.v0, run.cameras[0].v0);
    }
    const BaCamera& cam = run.cameras[0];
    EXPECT_NEAR(cam.fu / truth.fu, 1.0, 0.005);
    EXPECT_NEAR(cam.fv / cam.fu, truth.fv / truth.fu, 5e-4);
    if (principal_point) {
      // A principal point shift du is nearly a rotation by du / f: the principal point is off
      // by tens of pixels (measured 27, 57 px) and the rotations by up to ~(57 / f) rad.
      EXPECT_LT(
          CompareRotations(run.cameras, scene.cameras).max_deg,
          kRotationMaxTolDeg + std::hypot(cam.u0 - truth.u0, cam.v0 - truth.v0) / cam.fu / kDeg);
    } else {
      EXPECT_EQ(cam.u0, truth.u0);
      ExpectWithinTolerance(CompareRotations(run.cameras, scene.cameras));
    }
  }
  // Without noise the intrinsics come back exactly: no bias in the model.
  const PerspectiveSeries exact = MakeCalibrationSeries(500, 0.6e-3, 0.2e-3, 50, 0.0, 32);
  const IntrinsicsRun run = RefineIntrinsics(exact, true);
  EXPECT_NEAR(run.cameras[0].fu / truth.fu, 1.0, 1e-6) << run.result.message;
  EXPECT_NEAR(run.cameras[0].fv / truth.fv, 1.0, 1e-6);
  EXPECT_NEAR(run.cameras[0].u0, truth.u0, 1e-2);
  EXPECT_NEAR(run.cameras[0].v0, truth.v0, 1e-2);
}

TEST(BundleAdjustment, PerspectiveBadInput) {
  const PerspectiveSeries series = MakeCalibrationSeries(20, 0.6e-3, 0.2e-3, 50, 0.0, 33);
  BundleAdjustmentOptions options;
  options.model = BundleAdjustmentOptions::Model::kPerspective;
  std::vector<BaCamera> cameras = series.scene.cameras;
  cameras[3].translation.z() = -0.05;
  EXPECT_THAT(
      InvalidArgumentMessage(series.scene.observations, cameras, series.scene.points, options),
      testing::HasSubstr("is behind camera 3"));
  cameras = series.scene.cameras;
  cameras[4].fu *= 1.01;
  options.refine_intrinsics = true;
  EXPECT_THAT(
      InvalidArgumentMessage(series.scene.observations, cameras, series.scene.points, options),
      testing::HasSubstr("shared_intrinsics: camera 4"));
  options.shared_intrinsics = false;  // one block per camera: allowed
  EXPECT_EQ(
      InvalidArgumentMessage(series.scene.observations, cameras, series.scene.points, options),
      "no InvalidArgument");
}

// On the pipeline's own output (factorization, outlier loop, metric upgrade, alternation):
// BA keeps the depth reversal the metric upgrade chose (here the mirrored one, which turns the
// other way: consecutive rotations 2 x 10 degrees off the unmirrored truth) and refines within
// it. The pipeline's alternation is already close to the joint optimum (measured rotation RMS
// 0.19 degree before and after, 600 points).
TEST(BundleAdjustment, PipelineOutputStaysInItsDepthReversal) {
  const SyntheticSeriesOptions o = SeriesOptions(600, 0.3, 18);
  const SyntheticSeries series = MakeSyntheticRotationSeries(o);
  const Scene scene = OrthographicScene(o);
  Reconstruction rec = ReconstructFromMeasurements(series.data, ReconstructionOptions());
  ASSERT_TRUE(rec.ok) << rec.message;
  std::vector<BaCamera> mirrored = scene.cameras;
  const Eigen::Matrix3d flip = Eigen::Vector3d(1, 1, -1).asDiagonal();
  for (BaCamera& c : mirrored) c.camera_from_world = flip * c.camera_from_world * flip;
  auto errors = [&](const std::vector<BaCamera>& truth) {
    std::vector<BaCamera> cameras = truth;
    for (std::size_t f = 0; f < cameras.size(); ++f) {
      cameras[f].camera_from_world = rec.frames[f].camera_from_world;
    }
    return CompareRotations(cameras, truth);
  };
  const bool reversed = errors(mirrored).step_rms_deg < errors(scene.cameras).step_rms_deg;
  const std::vector<BaCamera>& basin = reversed ? mirrored : scene.cameras;
  const std::vector<BaCamera>& other = reversed ? scene.cameras : mirrored;
  BundleAdjustmentOptions options;
  options.max_initial_error_px = 1.0;  // the pipeline's last outlier threshold
  const BundleAdjustmentResult result = BundleAdjustReconstruction(series.data, options, rec);
  EXPECT_TRUE(result.converged) << result.message;
  EXPECT_LE(result.final_rms_px, result.initial_rms_px);
  EXPECT_NEAR(rec.rms_px, ExpectedRmsPx(scene, 6), 0.05 * ExpectedRmsPx(scene, 6));
  // 600 points: n = 120 per frame, about 1.8x the errors of 2000 points.
  ExpectWithinTolerance(errors(basin), 1.8);
  EXPECT_GT(errors(other).step_rms_deg, 15.0);
}

}  // namespace
}  // namespace semvis
