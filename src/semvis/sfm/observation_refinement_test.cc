#include "semvis/sfm/observation_refinement.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// A textured plane (z = 0.3 x - 0.2 y in the world frame) seen by five scaled-orthographic
// cameras turning about y in 8 degree steps, rendered exactly: every pixel is cast onto the
// plane and takes the texture there, a sum of 14 sinusoids of wavelengths 5-14 px with random
// directions (quasi-random, no period within a patch). Points: a grid on the plane; their
// observations are the exact projections. An ideal case for least-squares matching, so the
// test can ask for hundredths of a pixel.
struct PlaneScene {
  Reconstruction rec;
  std::vector<ImageU8> images;
  Eigen::MatrixXd truth;  // exact projections, 2F x P
};

double Texture(const Eigen::Vector2d& q, const std::vector<Eigen::Vector3d>& waves) {
  double value = 128;
  for (const Eigen::Vector3d& w : waves) value += 9 * std::sin(w.x() * q.x() + w.y() * q.y() + w.z());
  return value;
}

PlaneScene MakePlaneScene() {
  constexpr int kFrames = 5, kSize = 160;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uniform(0, 1);
  std::vector<Eigen::Vector3d> waves;
  for (int i = 0; i < 14; ++i) {
    const double wavelength = 5 + 9 * uniform(rng), angle = 2 * 3.14159265 * uniform(rng);
    waves.emplace_back(2 * 3.14159265 / wavelength * std::cos(angle),
                       2 * 3.14159265 / wavelength * std::sin(angle), 6.28 * uniform(rng));
  }
  // Plane: X = a e1 + b e2, with (a, b) the texture coordinates.
  const Eigen::Vector3d e1 = Eigen::Vector3d(1, 0, 0.3).normalized();
  const Eigen::Vector3d e2 = (Eigen::Vector3d(0, 1, -0.2) - e1 * e1.dot(Eigen::Vector3d(0, 1, -0.2))).normalized();
  PlaneScene s;
  s.rec.frames.resize(kFrames);
  for (int f = 0; f < kFrames; ++f) {
    ReconstructedFrame& frame = s.rec.frames[f];
    frame.camera_from_world = Eigen::AngleAxisd((f - 2) * 8 * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix();
    frame.scale = 1.0 + 0.01 * (f - 2);
    frame.translation_px = Eigen::Vector2d(kSize / 2.0, kSize / 2.0);
    Eigen::Matrix2d to_image;
    to_image << frame.scale * frame.camera_from_world.topRows<2>() * e1,
        frame.scale * frame.camera_from_world.topRows<2>() * e2;
    const Eigen::Matrix2d to_plane = to_image.inverse();
    ImageU8 image(kSize, kSize);
    for (int v = 0; v < kSize; ++v) {
      for (int u = 0; u < kSize; ++u) {
        const Eigen::Vector2d q = to_plane * (Eigen::Vector2d(u, v) - frame.translation_px);
        image(u, v) = static_cast<std::uint8_t>(std::lround(std::clamp(Texture(q, waves), 0.0, 255.0)));
      }
    }
    s.images.push_back(std::move(image));
  }
  std::vector<Eigen::Vector3d> points;
  for (int i = -5; i <= 5; ++i) {
    for (int j = -5; j <= 5; ++j) points.push_back(5.0 * i * e1 + 5.0 * j * e2);
  }
  const int n = static_cast<int>(points.size());
  s.rec.points.resize(n);
  s.rec.observations.m = Eigen::MatrixXd::Zero(2 * kFrames, n);
  s.rec.observations.w = Eigen::MatrixXd::Ones(2 * kFrames, n);
  for (int k = 0; k < n; ++k) {
    s.rec.points[k].position = points[k];
    for (int f = 0; f < kFrames; ++f) {
      const ReconstructedFrame& frame = s.rec.frames[f];
      s.rec.observations.m.block<2, 1>(2 * f, k) =
          frame.scale * frame.camera_from_world.topRows<2>() * points[k] + frame.translation_px;
    }
  }
  s.truth = s.rec.observations.m;
  return s;
}

std::vector<const ImageU8*> Pointers(const std::vector<ImageU8>& images) {
  std::vector<const ImageU8*> out;
  for (const ImageU8& image : images) out.push_back(&image);
  return out;
}

// The tests below take the middle frame (2) as every track's reference: the view closest to
// all the others (margin 0). ReferenceFrame's own test covers the margin.
ObservationRefinementOptions RefineOnly() {
  ObservationRefinementOptions options;
  options.extend_max_angle_deg = 0;
  options.normal_neighbours = 12;
  options.reference_margin_deg = 0;
  return options;
}

TEST(ReferenceFrame, MostFrontalViewWithinTheMargin) {
  const PlaneScene s = MakePlaneScene();
  // Views at -16, -8, 0, 8, 16 degrees about y; the plane z = 0.3 x - 0.2 y faces the view
  // at about +16.7 degrees. Largest angle to the others: 32, 24, 16, 24, 32 degrees.
  const Eigen::Vector3d normal = Eigen::Vector3d(-0.3, 0.2, 1).normalized();
  const std::vector<int> all = {0, 1, 2, 3, 4};
  EXPECT_EQ(ReferenceFrame(s.rec, all, normal, 0), 2);
  EXPECT_EQ(ReferenceFrame(s.rec, all, normal, 10), 3);
  EXPECT_EQ(ReferenceFrame(s.rec, all, normal, 20), 4);
  EXPECT_EQ(ReferenceFrame(s.rec, all, -normal, 20), 4);  // the normal's sign does not matter
  EXPECT_EQ(ReferenceFrame(s.rec, {0, 1}, normal, 0), 1);  // equal spread: the more frontal
  EXPECT_EQ(ReferenceFrame(s.rec, {0, 1, 2}, normal, 0), 1);
  EXPECT_THROW(ReferenceFrame(s.rec, {}, normal, 10), InvalidArgument);
  EXPECT_THROW(ReferenceFrame(s.rec, {0, 5}, normal, 10), InvalidArgument);
}

TEST(RefineObservations, MovesDisplacedObservationsBackOntoTheTexture) {
  PlaneScene s = MakePlaneScene();
  // The middle frame (2) is every track's reference (closest to all the others); displace the
  // other frames' observations by up to 0.7 px per axis (within max_shift_px = 1), as a
  // sliding blob would.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> offset(-0.7, 0.7);
  const int n = s.rec.observations.Cols();
  for (int k = 0; k < n; ++k) {
    for (int f = 0; f < 5; ++f) {
      if (f == 2) continue;
      s.rec.observations.m(2 * f, k) += offset(rng);
      s.rec.observations.m(2 * f + 1, k) += offset(rng);
    }
  }
  const ObservationRefinementResult result =
      RefineObservations(s.rec, Pointers(s.images), RefineOnly());
  EXPECT_EQ(result.added, 0);
  EXPECT_GE(result.refined, static_cast<int>(0.95 * 4 * n));
  double worst = 0, sum = 0;
  int count = 0;
  for (int k = 0; k < n; ++k) {
    for (int f = 0; f < 5; ++f) {
      const Eigen::Vector2d error = result.observations.m.block<2, 1>(2 * f, k) - s.truth.block<2, 1>(2 * f, k);
      if (f == 2) {
        EXPECT_EQ(error.norm(), 0.0) << "the reference observation moved";
        continue;
      }
      // Observations left alone (rejected) keep their displacement; count the moved ones.
      if (result.observations.m(2 * f, k) == s.rec.observations.m(2 * f, k)) continue;
      worst = std::max(worst, error.norm());
      sum += error.norm();
      ++count;
    }
  }
  ASSERT_GT(count, 0);
  EXPECT_LT(sum / count, 0.03);
  EXPECT_LT(worst, 0.1);
}

TEST(RefineObservations, ExtendsTracksIntoFramesThatMissedThem) {
  PlaneScene s = MakePlaneScene();
  const int n = s.rec.observations.Cols();
  // Every point seen in frames 1-3 only; frames 0 and 4 (8 degrees beyond) are searched.
  for (int k = 0; k < n; ++k) {
    for (int f : {0, 4}) s.rec.observations.w.block<2, 1>(2 * f, k).setZero();
  }
  ObservationRefinementOptions options = RefineOnly();
  options.extend_max_angle_deg = 20;
  const ObservationRefinementResult result = RefineObservations(s.rec, Pointers(s.images), options);
  EXPECT_GE(result.added, static_cast<int>(0.9 * 2 * n));
  double worst = 0;
  for (int k = 0; k < n; ++k) {
    for (int f : {0, 4}) {
      if (result.observations.w(2 * f, k) == 0) continue;
      worst = std::max(worst, (result.observations.m.block<2, 1>(2 * f, k) -
                               s.truth.block<2, 1>(2 * f, k)).norm());
    }
  }
  EXPECT_LT(worst, 0.1);
  // Within 5 degrees only frames 1-3 qualify: nothing to add.
  options.extend_max_angle_deg = 5;
  EXPECT_EQ(RefineObservations(s.rec, Pointers(s.images), options).added, 0);
}

TEST(RefineObservations, DropsOrKeepsObservationsThatDoNotMatch) {
  PlaneScene s = MakePlaneScene();
  // Frame 4's image replaced by an unrelated texture: no correlation, nothing moves there.
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<int> grey(0, 255);
  for (int v = 0; v < s.images[4].height(); ++v) {
    for (int u = 0; u < s.images[4].width(); ++u) s.images[4](u, v) = static_cast<std::uint8_t>(grey(rng));
  }
  const int n = s.rec.observations.Cols();
  for (const bool drop : {true, false}) {
    ObservationRefinementOptions options = RefineOnly();
    options.drop_unmatched = drop;
    const ObservationRefinementResult result =
        RefineObservations(s.rec, Pointers(s.images), options);
    int moved = 0, dropped = 0;
    for (int k = 0; k < n; ++k) {
      if (result.observations.m(8, k) != s.rec.observations.m(8, k)) ++moved;
      if (result.observations.w(8, k) == 0) {
        ++dropped;
        EXPECT_EQ(result.observations.w(9, k), 0) << "point " << k;
      }
    }
    const int rejected = result.rejected_ncc + result.rejected_shift + result.rejected_geometry;
    EXPECT_LE(moved, n / 20) << "drop " << drop;
    EXPECT_GE(rejected, n - n / 20) << "drop " << drop;
    EXPECT_EQ(dropped, drop ? rejected : 0);
    // The matching frames 0-3 are refined either way.
    EXPECT_GE(result.refined, static_cast<int>(0.95 * 3 * n)) << "drop " << drop;
  }
}

// When the matching fails for most tracks of a series (here every frame but the reference is
// unrelated noise), the planes or the texture are at fault, not the tracks: those tracks are
// kept as measured.
TEST(RefineObservations, KeepsTheTracksWhenTheMatchingFailsAcrossTheSeries) {
  PlaneScene s = MakePlaneScene();
  std::mt19937_64 rng(13);
  std::uniform_int_distribution<int> grey(0, 255);
  for (int f : {0, 1, 3, 4}) {
    for (int v = 0; v < s.images[f].height(); ++v) {
      for (int u = 0; u < s.images[f].width(); ++u) {
        s.images[f](u, v) = static_cast<std::uint8_t>(grey(rng));
      }
    }
  }
  const ObservationRefinementResult result =
      RefineObservations(s.rec, Pointers(s.images), RefineOnly());
  const int n = s.rec.observations.Cols();
  EXPECT_GE(result.unconfirmed_tracks, n - n / 20);
  EXPECT_FALSE(result.unconfirmed_dropped);
  // The few tracks that a chance match confirmed lose their other observations; the rest are
  // untouched.
  int untouched = 0;
  for (int k = 0; k < n; ++k) {
    if (result.observations.w.col(k) == s.rec.observations.w.col(k)) ++untouched;
  }
  EXPECT_GE(untouched, result.unconfirmed_tracks);
}

// Where the matching confirms most tracks, a track that no view confirms is dropped whole.
TEST(RefineObservations, DropsTracksThatNoViewConfirms) {
  PlaneScene s = MakePlaneScene();
  // Points 0-9 get wrong observations (3 px off) in every frame but the reference (2): no
  // match within max_shift_px confirms them, while the other 111 tracks match.
  const int n = s.rec.observations.Cols();
  for (int k = 0; k < 10; ++k) {
    for (int f : {0, 1, 3, 4}) s.rec.observations.m(2 * f + 1, k) += 3.0;
  }
  const ObservationRefinementResult result =
      RefineObservations(s.rec, Pointers(s.images), RefineOnly());
  EXPECT_TRUE(result.unconfirmed_dropped);
  EXPECT_GE(result.unconfirmed_tracks, 10);
  EXPECT_LE(result.unconfirmed_tracks, 10 + n / 20);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(result.observations.w.col(k).sum(), 0) << "point " << k;
  int kept = 0;
  for (int k = 10; k < n; ++k) kept += result.observations.w.col(k).sum() == 10;
  EXPECT_GE(kept, (n - 10) * 9 / 10);
}

// A shading field that changes the brightness across a patch, as the tilt yield
// delta0 / cos(theta) does between two views of a curved surface: every frame but the
// reference is multiplied by 1 + 0.2 sin(2 pi u / 80 + f) (a slope of up to 1.6% per pixel,
// +-6% across the 9 x 9 patch). The observations start exact; a uniform gain lets the ramp
// pull them off, the gain ramp keeps them (measured 0.031 px against 0.134 px mean error; the
// rest is the field's curvature, which a linear ramp does not model).
TEST(RefineObservations, GainRampFollowsTheTextureUnderAShadingGradient) {
  PlaneScene s = MakePlaneScene();
  for (int f : {0, 1, 3, 4}) {
    ImageU8& image = s.images[f];
    for (int v = 0; v < image.height(); ++v) {
      for (int u = 0; u < image.width(); ++u) {
        const double gain = 1 + 0.2 * std::sin(2 * 3.14159265358979 * u / 80.0 + f);
        const double value = std::clamp(gain * image(u, v), 0.0, 255.0);
        image(u, v) = static_cast<std::uint8_t>(std::lround(value));
      }
    }
  }
  const int n = s.rec.observations.Cols();
  double mean_error[2] = {0, 0};
  for (const bool ramp : {true, false}) {
    ObservationRefinementOptions options = RefineOnly();
    options.gain_ramp = ramp;
    const ObservationRefinementResult result =
        RefineObservations(s.rec, Pointers(s.images), options);
    EXPECT_GE(result.refined, static_cast<int>(0.9 * 4 * n)) << "ramp " << ramp;
    double sum = 0;
    int count = 0;
    for (int k = 0; k < n; ++k) {
      for (int f : {0, 1, 3, 4}) {
        if (result.observations.w(2 * f, k) == 0) continue;
        sum += (result.observations.m.block<2, 1>(2 * f, k) - s.truth.block<2, 1>(2 * f, k)).norm();
        ++count;
      }
    }
    ASSERT_GT(count, 0);
    mean_error[ramp ? 0 : 1] = sum / count;
  }
  std::printf("mean error with the gain ramp %.4f px, with a uniform gain %.4f px\n",
              mean_error[0], mean_error[1]);
  EXPECT_LT(mean_error[0], 0.05);
  EXPECT_GT(mean_error[1], 3 * mean_error[0]);
}

TEST(RefineObservations, RejectsMismatchedInput) {
  PlaneScene s = MakePlaneScene();
  std::vector<const ImageU8*> images = Pointers(s.images);
  images.pop_back();
  EXPECT_THROW(RefineObservations(s.rec, images, RefineOnly()), InvalidArgument);
  ObservationRefinementOptions bad = RefineOnly();
  bad.half_width_px = 0;
  EXPECT_THROW(RefineObservations(s.rec, Pointers(s.images), bad), InvalidArgument);
  images = Pointers(s.images);
  images[1] = nullptr;
  EXPECT_THROW(RefineObservations(s.rec, images, RefineOnly()), InvalidArgument);
}

}  // namespace
}  // namespace semvis
