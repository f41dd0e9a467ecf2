#include "semvis/features/tracks.h"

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

TEST(Tracks, RejectsOutOfRangeMatches) {
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(0, 1, {{0, 2}})}, {}), InvalidArgument);
  EXPECT_THROW(BuildTracks({2, 2}, {Pair(0, 2, {{0, 0}})}, {}), InvalidArgument);
}

}  // namespace
}  // namespace semvis
