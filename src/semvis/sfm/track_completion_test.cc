#include "semvis/sfm/track_completion.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <random>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;

// A turning sphere of 300 points seen by scaled-orthographic cameras (10 degree steps about
// y); every visible point is a SIFT keypoint at its projection (+0.1 px noise) whose
// descriptor is the point's own vector plus small noise; 300 random distractor keypoints per
// frame. label[f][i]: the point keypoint i of frame f shows, -1 for a distractor.
struct Scene {
  Reconstruction rec;
  std::vector<FrameFeatures> features;
  std::vector<std::vector<int>> label;
  std::vector<std::vector<Observation>> truth;  // per point, sorted by frame
};

Scene MakeScene(std::uint64_t seed) {
  constexpr int kFrames = 8, kPoints = 300, kDims = FrameFeatures::kSiftDims;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0, 1);
  Scene s;
  std::vector<Eigen::Vector3d> points(kPoints);
  std::vector<std::vector<float>> descriptor(kPoints, std::vector<float>(kDims));
  for (int k = 0; k < kPoints; ++k) {
    points[k] = 100 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    for (float& d : descriptor[k]) d = static_cast<float>(60 * uniform(rng));
  }
  s.rec.frames.resize(kFrames);
  s.features.resize(kFrames);
  s.label.resize(kFrames);
  s.truth.resize(kPoints);
  for (int f = 0; f < kFrames; ++f) {
    ReconstructedFrame& frame = s.rec.frames[f];
    frame.camera_from_world = Eigen::AngleAxisd(10.0 * f * kDeg, Eigen::Vector3d::UnitY()).toRotationMatrix();
    frame.translation_px = Eigen::Vector2d(256, 256);
    FrameFeatures& ff = s.features[f];
    ff.width = ff.height = 512;
    const auto add = [&](const Eigen::Vector2d& xy, const std::vector<float>& d, int label) {
      ff.keypoints.push_back({xy, 3.0f, 1.0f, FeatureType::kSift});
      for (float v : d) ff.sift_descriptors.push_back(v + static_cast<float>(2 * normal(rng)));
      s.label[f].push_back(label);
    };
    for (int k = 0; k < kPoints; ++k) {
      // Visible when the outward normal faces the camera (camera z looks along +z).
      const Eigen::Vector3d n = frame.camera_from_world * points[k].normalized();
      if (n.z() > -0.2) continue;
      const Eigen::Vector2d xy = (frame.camera_from_world * points[k]).head<2>() +
                                 frame.translation_px + 0.1 * Eigen::Vector2d(normal(rng), normal(rng));
      s.truth[k].push_back({f, ff.size()});
      add(xy, descriptor[k], k);
    }
    for (int d = 0; d < 300; ++d) {
      std::vector<float> random(kDims);
      for (float& v : random) v = static_cast<float>(60 * uniform(rng));
      add(Eigen::Vector2d(512 * uniform(rng), 512 * uniform(rng)), random, -1);
    }
    ff.num_sift = ff.size();
  }
  return s;
}

// Tracks of the first pass: points 0-99 split into two halves (two points), points 100-199
// miss an interior frame, the rest complete; positions 0.3 px off the truth.
TEST(CompleteTracks, MergesSplitTracksAndAddsMissedKeypoints) {
  const Scene s = MakeScene(7);
  Reconstruction rec = s.rec;
  std::vector<Track> tracks;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> normal;
  int split = 0, dropped = 0;
  std::map<int, int> point_of_track;
  for (int k = 0; k < static_cast<int>(s.truth.size()); ++k) {
    const std::vector<Observation>& t = s.truth[k];
    if (t.size() < 4) continue;
    ReconstructedPoint p;
    std::vector<Track> parts;
    if (k < 100) {
      const std::size_t half = t.size() / 2;
      parts.push_back({{t.begin(), t.begin() + half}});
      parts.push_back({{t.begin() + half, t.end()}});
      ++split;
    } else if (k < 200) {
      Track one{t};
      one.observations.erase(one.observations.begin() + 1);
      parts.push_back(one);
      ++dropped;
    } else {
      parts.push_back({t});
    }
    for (const Track& part : parts) {
      point_of_track[static_cast<int>(tracks.size())] = k;
      tracks.push_back(part);
      // Triangulate from the keypoint positions of the part (orthographic, unit scale).
      Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
      Eigen::Vector3d atb = Eigen::Vector3d::Zero();
      for (const Observation& o : part.observations) {
        const Eigen::Matrix<double, 2, 3> a = rec.frames[o.frame].camera_from_world.topRows<2>();
        const Eigen::Vector2d b =
            s.features[o.frame].keypoints[o.keypoint].xy - rec.frames[o.frame].translation_px;
        ata += a.transpose() * a;
        atb += a.transpose() * b;
      }
      p.position = ata.ldlt().solve(atb) + 0.3 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
      rec.points.push_back(p);
    }
  }
  ASSERT_GT(split, 25);
  ASSERT_GT(dropped, 25);
  TrackCompletionOptions options;
  options.max_view_angle_deg = 25;
  const TrackCompletionResult result = CompleteTracks(rec, tracks, s.features, options);
  EXPECT_EQ(result.points_merged, split);
  EXPECT_EQ(result.observations_added, dropped);
  // Every output track is one true point, complete, and nothing joined a distractor.
  int complete = 0, wrong = 0;
  for (const Track& t : result.tracks) {
    const int point = s.label[t.observations[0].frame][t.observations[0].keypoint];
    for (const Observation& o : t.observations) wrong += s.label[o.frame][o.keypoint] != point;
    complete += point >= 0 && t.observations.size() == s.truth[point].size();
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(complete, static_cast<int>(result.tracks.size()));
  EXPECT_EQ(result.tracks.size(), tracks.size() - split);
}

TEST(CompleteTracks, RejectsMismatchedInput) {
  const Scene s = MakeScene(1);
  Reconstruction rec = s.rec;
  rec.points.resize(2);
  EXPECT_THROW(CompleteTracks(rec, std::vector<Track>(3), s.features, {}), InvalidArgument);
  std::vector<Track> bad(2);
  bad[0].observations.push_back({0, 100000});
  EXPECT_THROW(CompleteTracks(rec, bad, s.features, {}), InvalidArgument);
  TrackCompletionOptions options;
  options.ratio = 1.5;
  EXPECT_THROW(CompleteTracks(rec, std::vector<Track>(2), s.features, options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
