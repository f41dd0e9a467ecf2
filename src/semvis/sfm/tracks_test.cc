#include "semvis/sfm/tracks.h"

#include <gtest/gtest.h>

#include "semvis/core/check.h"

namespace semvis {
namespace {

PairMatches Pair(int a, int b, std::vector<std::pair<int, int>> matches) {
  PairMatches p;
  p.frame_a = a;
  p.frame_b = b;
  p.matches = std::move(matches);
  p.ok = true;
  return p;
}

TEST(UnionFind, JoinsAndCountsSets) {
  UnionFind sets(6);
  EXPECT_TRUE(sets.Union(0, 1));
  EXPECT_TRUE(sets.Union(2, 3));
  EXPECT_TRUE(sets.Union(1, 3));
  EXPECT_FALSE(sets.Union(0, 2));
  EXPECT_EQ(sets.Find(0), sets.Find(3));
  EXPECT_NE(sets.Find(0), sets.Find(4));
  EXPECT_EQ(sets.SetSize(2), 4);
  EXPECT_EQ(sets.SetSize(5), 1);
}

TEST(Tracks, ChainsMatchesAcrossFramesAndWindows) {
  // Frames 0..3 with 3 keypoints each. Track A: 0:0 - 1:1 - 2:2 and window match 0:0 - 2:2,
  // then 2:2 - 3:0. Track B: 1:0 - 3:2 (gap). Track C is inconsistent: 0:1 - 1:2 - 2:0 and
  // 0:1 - 2:1 (two keypoints in frame 2).
  const std::vector<PairMatches> pairs = {
      Pair(0, 1, {{0, 1}, {1, 2}}), Pair(0, 2, {{0, 2}, {1, 1}}), Pair(1, 2, {{1, 2}, {2, 0}}),
      Pair(2, 3, {{2, 0}}), Pair(1, 3, {{0, 2}})};
  const TrackSet set = BuildTracks({3, 3, 3, 3}, pairs, TrackOptions{});
  ASSERT_EQ(set.tracks.size(), 2u);
  EXPECT_EQ(set.rejected_conflicting, 1);
  const Track& a = set.tracks[0];
  ASSERT_EQ(a.observations.size(), 4u);
  EXPECT_EQ(a.observations[0].frame, 0);
  EXPECT_EQ(a.observations[0].keypoint, 0);
  EXPECT_EQ(a.observations[1].keypoint, 1);
  EXPECT_EQ(a.observations[2].keypoint, 2);
  EXPECT_EQ(a.observations[3].frame, 3);
  EXPECT_EQ(a.observations[3].keypoint, 0);
  const Track& b = set.tracks[1];
  ASSERT_EQ(b.observations.size(), 2u);
  EXPECT_EQ(b.observations[0].frame, 1);
  EXPECT_EQ(b.observations[1].frame, 3);
  EXPECT_EQ(b.observations[1].keypoint, 2);

  TrackOptions longer;
  longer.min_length = 3;
  const TrackSet long_only = BuildTracks({3, 3, 3, 3}, pairs, longer);
  EXPECT_EQ(long_only.tracks.size(), 1u);
  EXPECT_EQ(long_only.rejected_short, 1);
}

TEST(Tracks, MeasurementMatrixHoldsPositionsAndMask) {
  std::vector<FrameFeatures> frames(3);
  for (int f = 0; f < 3; ++f) {
    for (int k = 0; k < 2; ++k) {
      Keypoint p;
      p.xy = Eigen::Vector2d(10 * f + k, 100 + 10 * f + k);
      frames[f].keypoints.push_back(p);
    }
  }
  const TrackSet set = BuildTracks(
      {2, 2, 2}, {Pair(0, 1, {{0, 1}}), Pair(1, 2, {{1, 0}}), Pair(0, 2, {{1, 1}})}, {});
  ASSERT_EQ(set.tracks.size(), 2u);
  const MeasurementMatrix m = BuildMeasurementMatrix(set.tracks, frames);
  ASSERT_EQ(m.Rows(), 6);
  ASSERT_EQ(m.Cols(), 2);
  EXPECT_EQ(m.m(0, 0), 0.0);  // frame 0 keypoint 0
  EXPECT_EQ(m.m(1, 0), 100.0);
  EXPECT_EQ(m.m(2, 0), 11.0);   // frame 1 keypoint 1
  EXPECT_EQ(m.m(5, 0), 120.0);  // frame 2 keypoint 0, v
  EXPECT_EQ(m.w.col(0).sum(), 6.0);
  EXPECT_EQ(m.w(2, 1), 0.0);  // second track: frames 0 and 2 only
  EXPECT_EQ(m.m(4, 1), 21.0);
  EXPECT_EQ(m.Observed(), 10);
  EXPECT_NO_THROW(CheckMeasurementMatrix(m));
}

TEST(Tracks, RejectsOutOfRangeMatches) {
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(0, 1, {{0, 2}})}, {}), InvalidArgument);
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(0, 2, {{0, 0}})}, {}), InvalidArgument);
}

}  // namespace
}  // namespace semvis
