// Camera models: analytic Jacobians against central differences at SEM scales (points
// ~1e-4 m around z0 ~ 0.05 m, f ~ 1e6 px, k ~ 2e7 px/m), pixel rays, the focal model and the
// projection-regime rule of sec. 3.3, and the JSON formats.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "semvis/camera/camera.h"
#include "semvis/camera/camera_io.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/lie/lie_test_util.h"

namespace semvis {
namespace {

using ::testing::HasSubstr;
using test::MatrixNear;

constexpr double kMagnification = 1000;
constexpr double kWorkingDistanceM = 0.0062;
constexpr int kWidth = 2048, kHeight = 1536;

// Column-wise relative comparison: every column within rel_tol of its own norm, so a small
// column (du/dz of a perspective camera) is held to the same relative standard as a big one.
template <int kRows, int kCols>
::testing::AssertionResult JacobianNear(const Eigen::Matrix<double, kRows, kCols>& analytic,
                                        const Eigen::Matrix<double, kRows, kCols>& numerical,
                                        double rel_tol) {
  for (int c = 0; c < kCols; ++c) {
    const double scale = std::max(numerical.col(c).norm(), 1e-12 * numerical.norm());
    const double error = (analytic.col(c) - numerical.col(c)).norm();
    if (error > rel_tol * scale) {
      return ::testing::AssertionFailure()
             << "column " << c << ": relative error " << error / scale << "\nanalytic\n"
             << analytic << "\nnumerical\n" << numerical;
    }
  }
  return ::testing::AssertionSuccess();
}

// Both models with skew and unequal focal lengths so every term of the Jacobian shows.
template <typename C>
C MakeCamera();
template <>
PerspectiveCamera MakeCamera<PerspectiveCamera>() {
  PerspectiveCamera cam = SemOptics().Perspective(kMagnification, kWorkingDistanceM, kWidth, kHeight);
  cam.fv *= 1.02;
  cam.s = 0.01 * cam.fu;
  cam.u0 += 3.5;
  return cam;
}
template <>
ParallelCamera MakeCamera<ParallelCamera>() {
  ParallelCamera cam = SemOptics().Parallel(kMagnification, kWorkingDistanceM, kWidth, kHeight);
  cam.s = 0.01 * cam.k;
  cam.v0 -= 2.0;
  return cam;
}

double PivotDistance() { return kWorkingDistanceM + SemOptics().offset_m; }

template <typename C>
class CameraModelTest : public ::testing::Test {
 protected:
  // A point in the camera frame within the field of view (HFW ~1.1e-4 m) and +-50 um of z0.
  Eigen::Vector3d RandomPointInCamera() {
    std::uniform_real_distribution<double> lateral(-5e-5, 5e-5), depth(-5e-5, 5e-5);
    return {lateral(rng_), lateral(rng_), PivotDistance() + depth(rng_)};
  }
  SE3 RandomCameraFromModel() {
    std::uniform_real_distribution<double> lateral(-2e-5, 2e-5);
    const SO3 r = SO3::Exp(test::RandomUnitVector(rng_) *
                           std::uniform_real_distribution<double>(0, 3.0)(rng_));
    return SE3(r, Eigen::Vector3d(lateral(rng_), lateral(rng_), PivotDistance()));
  }
  Eigen::Vector3d RandomModelPoint() { return 5e-5 * test::RandomUnitVector(rng_); }

  const C camera_ = MakeCamera<C>();
  std::mt19937_64 rng_{99};
};

class ModelNames {
 public:
  template <typename C>
  static std::string GetName(int) {
    return std::is_same_v<C, PerspectiveCamera> ? "Perspective" : "Parallel";
  }
};
using Models = ::testing::Types<PerspectiveCamera, ParallelCamera>;
TYPED_TEST_SUITE(CameraModelTest, Models, ModelNames);

TYPED_TEST(CameraModelTest, PointJacobianMatchesFiniteDifferences) {
  for (int n = 0; n < 500; ++n) {
    const Eigen::Vector3d p = this->RandomPointInCamera();
    Eigen::Matrix<double, 2, 3> J;
    const Eigen::Vector2d pixel = Project(this->camera_, p, &J);
    ASSERT_TRUE(MatrixNear(pixel, Project(this->camera_, p), 0.0));
    const auto f = [&](const Eigen::Vector3d& q) { return Project(this->camera_, q); };
    const Eigen::Matrix<double, 2, 3> numerical = test::NumericalJacobian<2, 3>(f, p, 1e-7);
    ASSERT_TRUE(JacobianNear(J, numerical, 1e-6)) << "p = " << p.transpose();
  }
}

TYPED_TEST(CameraModelTest, TwistJacobianMatchesFiniteDifferences) {
  const Camera cam = this->camera_;
  for (int n = 0; n < 500; ++n) {
    const SE3 camera_from_model = this->RandomCameraFromModel();
    const Eigen::Vector3d x = this->RandomModelPoint();
    Eigen::Matrix<double, 2, 6> J;
    const Eigen::Vector2d pixel = ProjectModelPoint(cam, camera_from_model, x, &J);
    ASSERT_TRUE(MatrixNear(pixel, Project(cam, camera_from_model * x), 1e-9));
    // Body-frame perturbation H * Exp(alpha) (eq. 4.12); translations and rotations get steps
    // that move the point by ~1e-7 m and ~5e-11 m respectively, both far above rounding.
    Eigen::Matrix<double, 2, 6> numerical;
    for (int i = 0; i < 6; ++i) {
      const double h = i < 3 ? 1e-7 : 1e-6;
      const SE3::Tangent e = h * SE3::Tangent::Unit(i);
      const Eigen::Vector2d plus = Project(cam, (camera_from_model * SE3::Exp(e)) * x);
      const Eigen::Vector2d minus = Project(cam, (camera_from_model * SE3::Exp(-e)) * x);
      numerical.col(i) = (plus - minus) / (2 * h);
    }
    ASSERT_TRUE(JacobianNear(J, numerical, 1e-6)) << "x = " << x.transpose();
  }
}

TYPED_TEST(CameraModelTest, PixelRayPassesThroughTheProjectedPoint) {
  const Camera cam = this->camera_;
  for (int n = 0; n < 500; ++n) {
    const Eigen::Vector3d p = this->RandomPointInCamera();
    const Eigen::Vector2d pixel = Project(cam, p);
    const Ray ray = PixelRay(cam, pixel);
    ASSERT_NEAR(ray.direction.norm(), 1.0, 1e-15);
    const Eigen::Vector3d from_origin = p - ray.origin;
    const double off_ray = (from_origin - from_origin.dot(ray.direction) * ray.direction).norm();
    ASSERT_LE(off_ray, 1e-15) << "p = " << p.transpose();  // metres; pixels are ~5e-8 m
    for (const double t : {0.01, 0.05, 0.2}) {
      ASSERT_TRUE(MatrixNear(Project(cam, ray.origin + t * ray.direction), pixel, 1e-9));
    }
  }
}

TYPED_TEST(CameraModelTest, VariantDispatchAndChecks) {
  const Camera cam = this->camera_;
  EXPECT_TRUE(CheckCamera(cam));
  EXPECT_EQ(Width(cam), kWidth);
  EXPECT_EQ(Height(cam), kHeight);
  EXPECT_EQ(IsParallel(cam), (std::is_same_v<TypeParam, ParallelCamera>));
  TypeParam bad = this->camera_;
  bad.width = 0;
  EXPECT_FALSE(CheckCamera(bad));
  bad = this->camera_;
  bad.u0 = std::nan("");
  EXPECT_FALSE(CheckCamera(bad));
}

TEST(PerspectiveCamera, BehindTheCameraGivesNaN) {
  const PerspectiveCamera cam = MakeCamera<PerspectiveCamera>();
  EXPECT_FALSE(std::isfinite(Project(cam, Eigen::Vector3d(0, 0, 0)).x()));
  EXPECT_FALSE(std::isfinite(Project(cam, Eigen::Vector3d(1e-5, 0, -0.01)).y()));
  PerspectiveCamera bad = cam;
  bad.fv = -1;
  EXPECT_FALSE(bad.Check());
}

TEST(ProjectPlanar, JacobianMatchesFiniteDifferencesAndSE3) {
  const ParallelCamera cam = MakeCamera<ParallelCamera>();
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> lateral(-5e-5, 5e-5), angle(-3.0, 3.0);
  for (int n = 0; n < 500; ++n) {
    const SE2 camera_from_model(angle(rng), Eigen::Vector2d(lateral(rng), lateral(rng)));
    const Eigen::Vector2d x(lateral(rng), lateral(rng));
    Eigen::Matrix<double, 2, 3> J;
    const Eigen::Vector2d pixel = ProjectPlanar(cam, camera_from_model, x, &J);
    Eigen::Matrix<double, 2, 3> numerical;
    for (int i = 0; i < 3; ++i) {
      const double h = i < 2 ? 1e-7 : 1e-6;
      const SE2::Tangent e = h * SE2::Tangent::Unit(i);
      numerical.col(i) = (ProjectPlanar(cam, camera_from_model * SE2::Exp(e), x) -
                          ProjectPlanar(cam, camera_from_model * SE2::Exp(-e), x)) /
                         (2 * h);
    }
    ASSERT_TRUE(JacobianNear(J, numerical, 1e-6));
    // The planar model is the SE(3) parallel model restricted to rotations about z (eq. 4.36).
    const SE3 as_se3(SO3::Exp(Eigen::Vector3d(0, 0, camera_from_model.angle())),
                     Eigen::Vector3d(camera_from_model.translation().x(),
                                     camera_from_model.translation().y(), PivotDistance()));
    Eigen::Matrix<double, 2, 6> J3;
    const Eigen::Vector2d pixel3 = ProjectModelPoint(cam, as_se3, Eigen::Vector3d(x.x(), x.y(), 0), &J3);
    ASSERT_TRUE(MatrixNear(pixel, pixel3, 1e-9));
    ASSERT_TRUE(MatrixNear(J.leftCols<2>(), J3.leftCols<2>(), 1e-6));
    ASSERT_TRUE(MatrixNear(J.col(2), J3.col(5), 1e-9));
  }
}

TEST(SemOptics, FocalLengthAndPixelSize) {
  const SemOptics optics;
  ASSERT_TRUE(optics.Check());
  // Eq. 3.7: (1 / 0.1143 m) * 1000 * (6.2 mm + 40 mm) * 2048 px.
  EXPECT_NEAR(optics.FocalLengthPx(1000, 0.0062, 2048), 827800.5249, 1e-3);
  // Zeiss sample: HFW 114.3 um over 2048 px at 1000x -> 55.81 nm per pixel.
  EXPECT_NEAR(optics.PixelSizeM(1000, 2048), 5.5810546875e-8, 1e-16);
  EXPECT_NEAR(optics.PixelSizeM(1000, 2048) * 2048, 114.3e-6, 1e-12);
  EXPECT_NEAR(optics.DepthOfFieldM(1000, 2048), 5.5810546875e-5, 1e-13);

  const PerspectiveCamera p = optics.Perspective(1000, 0.0062, 2048, 1536);
  EXPECT_EQ(p.fu, p.fv);
  EXPECT_EQ(p.s, 0.0);
  EXPECT_EQ(p.u0, 1023.5);
  EXPECT_EQ(p.v0, 767.5);
  const ParallelCamera q = optics.Parallel(1000, 0.0062, 2048, 1536);
  EXPECT_NEAR(q.k, p.fu / 0.0462, 1e-6);
  // At the working plane the two models agree exactly.
  const Eigen::Vector3d at_plane(3e-5, -2e-5, 0.0462);
  EXPECT_TRUE(MatrixNear(Project(p, at_plane), Project(q, at_plane), 1e-9));

  EXPECT_THROW(optics.FocalLengthPx(-5, 0.0062, 2048), InvalidArgument);
  EXPECT_THROW(optics.FocalLengthPx(1000, 0.0, 2048), InvalidArgument);
  EXPECT_THROW(optics.PixelSizeM(1000, 0), InvalidArgument);
  SemOptics bad;
  bad.aperture_half_angle_rad = 0;
  EXPECT_FALSE(bad.Check());
  EXPECT_THROW(bad.DepthOfFieldM(1000, 2048), InvalidArgument);
}

// The largest perspective-vs-parallel difference by brute force: image corners and edge
// midpoints, back-projected at z0 and moved to z0 +- R/2 along the lateral offset.
double BruteForceRegimeError(const SemOptics& optics, double m, double wd, int w, int h,
                             double range) {
  const PerspectiveCamera p = optics.Perspective(m, wd, w, h);
  const ParallelCamera q = optics.Parallel(m, wd, w, h);
  const double z0 = wd + optics.offset_m;
  double worst = 0;
  for (const double u : {0.0, 0.5 * (w - 1), w - 1.0}) {
    for (const double v : {0.0, 0.5 * (h - 1), h - 1.0}) {
      const Ray ray = PixelRay(Camera(p), Eigen::Vector2d(u, v));
      const Eigen::Vector3d at_z0 = ray.direction * (z0 / ray.direction.z());
      for (const double dz : {-0.5 * range, 0.5 * range}) {
        const Eigen::Vector3d moved(at_z0.x(), at_z0.y(), z0 + dz);
        worst = std::max(worst, (Project(p, moved) - Project(q, moved)).norm());
      }
    }
  }
  return worst;
}

TEST(SemOptics, RegimeErrorMatchesBruteForce) {
  const SemOptics optics;
  for (const double m : {50.0, 300.0, 1000.0, 5000.0}) {
    for (const double range : {0.0, 1e-4, 2e-3}) {
      const auto answer = optics.Regime(m, 0.0062, 2048, 1536, range);
      const double used = range > 0 ? range : optics.DepthOfFieldM(m, 2048);
      EXPECT_DOUBLE_EQ(answer.depth_range_m, used);
      EXPECT_NEAR(answer.max_error_px, BruteForceRegimeError(optics, m, 0.0062, 2048, 1536, used),
                  1e-9 * answer.max_error_px)
          << "M " << m << " range " << range;
      EXPECT_EQ(answer.parallel_ok, answer.max_error_px <= 1.0);
    }
  }
}

TEST(SemOptics, RegimeErrorShrinksAsOneOverMagnificationWithinTheDepthOfField) {
  const SemOptics optics;
  const double e100 = optics.Regime(100, 0.0062, 2048, 1536, 0).max_error_px;
  const double e1000 = optics.Regime(1000, 0.0062, 2048, 1536, 0).max_error_px;
  const double e10000 = optics.Regime(10000, 0.0062, 2048, 1536, 0).max_error_px;
  // r_max (R/2) / (z0 - R/2) with R ~ 1/M: exactly 1/M up to the R/2 in the denominator.
  EXPECT_NEAR(e100 / e1000, 10.0, 0.1);
  EXPECT_NEAR(e1000 / e10000, 10.0, 0.01);
  EXPECT_NEAR(e1000, 0.7732, 1e-4);  // 1279.5 px * 27.9 um / 46.17 mm
  EXPECT_FALSE(optics.Regime(100, 0.0062, 2048, 1536, 0).parallel_ok);
  EXPECT_TRUE(optics.Regime(10000, 0.0062, 2048, 1536, 0).parallel_ok);
}

TEST(SemOptics, SwitchMagnificationIsWhereTheErrorReachesTheTolerance) {
  const SemOptics optics;
  for (const double wd : {0.0062, 0.015}) {
    for (const double tol : {0.5, 1.0, 2.0}) {
      const double m = optics.Regime(1000, wd, 2048, 1536, 0, tol).switch_magnification;
      // The closed form does not depend on the magnification it was asked at.
      EXPECT_DOUBLE_EQ(m, optics.Regime(77, wd, 2048, 1536, 0, tol).switch_magnification);
      EXPECT_NEAR(optics.Regime(m, wd, 2048, 1536, 0, tol).max_error_px, tol, 1e-9 * tol);
      EXPECT_TRUE(optics.Regime(1.001 * m, wd, 2048, 1536, 0, tol).parallel_ok);
      EXPECT_FALSE(optics.Regime(0.999 * m, wd, 2048, 1536, 0, tol).parallel_ok);
    }
  }
  // Thesis fig. 3.4 puts the switch near 1000x-4000x; our defaults give ~773x at 6.2 mm.
  EXPECT_NEAR(optics.Regime(1000, 0.0062, 2048, 1536, 0).switch_magnification, 773.31, 0.01);
  EXPECT_THROW(optics.Regime(1000, 0.0062, 2048, 1536, 0, 0.0), InvalidArgument);
  // A depth range beyond the pivot: no parallel approximation.
  const auto huge = optics.Regime(1000, 0.0062, 2048, 1536, 1.0);
  EXPECT_TRUE(std::isinf(huge.max_error_px));
  EXPECT_FALSE(huge.parallel_ok);
}

TEST(CameraIo, CameraRoundTrips) {
  const Camera cameras[] = {MakeCamera<PerspectiveCamera>(), MakeCamera<ParallelCamera>()};
  for (const Camera& cam : cameras) {
    const Camera back = CameraFromJson(CameraToJson(cam), "mem");
    ASSERT_EQ(back.index(), cam.index());
    if (const auto* p = std::get_if<PerspectiveCamera>(&cam)) {
      const auto& b = std::get<PerspectiveCamera>(back);
      EXPECT_EQ(b.fu, p->fu);
      EXPECT_EQ(b.fv, p->fv);
      EXPECT_EQ(b.s, p->s);
      EXPECT_EQ(b.u0, p->u0);
      EXPECT_EQ(b.v0, p->v0);
      EXPECT_EQ(b.width, p->width);
      EXPECT_EQ(b.height, p->height);
    } else {
      const auto& a = std::get<ParallelCamera>(cam);
      const auto& b = std::get<ParallelCamera>(back);
      EXPECT_EQ(b.k, a.k);
      EXPECT_EQ(b.s, a.s);
      EXPECT_EQ(b.u0, a.u0);
      EXPECT_EQ(b.v0, a.v0);
      EXPECT_EQ(b.width, a.width);
      EXPECT_EQ(b.height, a.height);
    }
  }
  const auto dir = std::filesystem::temp_directory_path() / "semvis_camera_test";
  std::filesystem::create_directories(dir);
  WriteCameraFile(dir / "cam.json", cameras[1]);
  EXPECT_EQ(std::get<ParallelCamera>(ReadCameraFile(dir / "cam.json")).k,
            std::get<ParallelCamera>(cameras[1]).k);
  EXPECT_THROW(ReadCameraFile(dir / "missing.json"), IoError);
  std::filesystem::remove_all(dir);
}

TEST(CameraIo, PoseRoundTripsAndRotationVectorForm) {
  std::mt19937_64 rng(1);
  for (int n = 0; n < 50; ++n) {
    const SE3 pose = test::RandomElement<SE3>(rng, 1e-3);
    const SE3 back = PoseFromJson(PoseToJson(pose), "mem");
    EXPECT_TRUE(MatrixNear(back.matrix(), pose.matrix(), 1e-15));
  }
  const SE3 pose = PoseFromJson(
      R"({"rotation_vector": [0, 0, 1.5707963267948966], "translation": [1e-5, 0, 0.046]})", "p.json");
  EXPECT_TRUE(MatrixNear(pose * Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(1e-5, 1, 0.046), 1e-15));
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(CameraIo, BadJsonMessagesNameSourceAndPath) {
  const auto camera = [](const char* text) {
    return ErrorOf([&] { CameraFromJson(text, "cam.json"); });
  };
  EXPECT_THAT(camera(R"({"model":"perspective","fu":-1,"fv":1,"s":0,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: fu: expected a positive number"));
  EXPECT_THAT(camera(R"({"model":"perspective","fu":1,"s":0,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: fv: missing"));
  EXPECT_THAT(camera(R"({"model":"parallel","k":"big","s":0,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: k: expected a positive number"));
  EXPECT_THAT(camera(R"({"model":"parallel","k":1,"s":0,"u0":0,"v0":0,"width":2.5,"height":2})"),
              HasSubstr("cam.json: width: expected a positive integer"));
  EXPECT_THAT(camera(R"({"model":"fisheye"})"), HasSubstr("cam.json: model: expected \"perspective\""));
  EXPECT_THAT(camera(R"({"model":)"), HasSubstr("cam.json: not valid JSON: parse error at line 1"));
  EXPECT_THAT(camera(R"([1, 2])"), HasSubstr("cam.json: expected a JSON object"));
  // Out-of-range numbers are a parse error in nlohmann, so inf never reaches the fields.
  EXPECT_THAT(camera(R"({"model":"parallel","k":1e999,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: not valid JSON: number overflow"));
  EXPECT_THAT(camera(R"({"model":"parallel","k":0,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: k: expected a positive number"));
  EXPECT_THAT(camera(R"({"model":"parallel","k":1,"u_0":0,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: u_0: unknown key"));
  EXPECT_THAT(camera(R"({"model":"perspective","k":1,"fu":1,"fv":1,"u0":0,"v0":0,"width":2,"height":2})"),
              HasSubstr("cam.json: k: unknown key"));

  const auto pose = [](const char* text) { return ErrorOf([&] { PoseFromJson(text, "pose.json"); }); };
  EXPECT_THAT(pose(R"({"rotation": [[1,0,0],[0,1,0],[0,0,1.01]], "translation": [0,0,0]})"),
              HasSubstr("pose.json: rotation: matrix is not a rotation"));
  EXPECT_THAT(pose(R"({"rotation": [[1,0,0],[0,1,0],[0,0,-1]], "translation": [0,0,0]})"),
              HasSubstr("pose.json: rotation: matrix is a reflection"));
  EXPECT_THAT(pose(R"({"rotation": [[1,0,0],[0,1,0],[0,"x",1]], "translation": [0,0,0]})"),
              HasSubstr("pose.json: rotation[2][1]: expected a number"));
  EXPECT_THAT(pose(R"({"rotation_vector": [0,0], "translation": [0,0,0]})"),
              HasSubstr("pose.json: rotation_vector: expected an array of 3 numbers"));
  EXPECT_THAT(pose(R"({"rotation_vector": [0,0,0]})"), HasSubstr("pose.json: translation: missing"));
  // Kept in fuzz/regressions/pose_json: the angle squared overflowed and the rotation was NaN.
  EXPECT_THAT(pose(R"({"rotation_vector": [1e200,1e200,0], "translation": [0,0,1]})"),
              HasSubstr("pose.json: rotation_vector: angle 1.41421e+200 rad is too large"));
  EXPECT_THAT(pose(R"({"translation": [0,0,0]})"),
              HasSubstr("pose.json: expected exactly one of \"rotation\" and \"rotation_vector\""));
}

}  // namespace
}  // namespace semvis
