#include "semvis/features/tracks.h"

#include <algorithm>
#include <numeric>

#include "semvis/core/check.h"

namespace semvis {

UnionFind::UnionFind(int size) : parent_(size), size_(size, 1) {
  SEMVIS_CHECK(size >= 0, "UnionFind: negative size " << size);
  std::iota(parent_.begin(), parent_.end(), 0);
}

int UnionFind::Find(int x) {
  while (parent_[x] != x) {
    parent_[x] = parent_[parent_[x]];
    x = parent_[x];
  }
  return x;
}

bool UnionFind::Union(int a, int b) {
  a = Find(a);
  b = Find(b);
  if (a == b) return false;
  if (size_[a] < size_[b]) std::swap(a, b);
  parent_[b] = a;
  size_[a] += size_[b];
  return true;
}

bool TrackOptions::Check() const { return min_length >= 2; }

TrackSet BuildTracks(const std::vector<int>& keypoints_per_frame,
                     const std::vector<PairMatches>& pairs, const TrackOptions& options) {
  SEMVIS_CHECK(options.Check(), "BuildTracks: min_length must be >= 2, got " << options.min_length);
  const int frames = static_cast<int>(keypoints_per_frame.size());
  std::vector<int> offset(frames + 1, 0);
  for (int f = 0; f < frames; ++f) {
    SEMVIS_CHECK(keypoints_per_frame[f] >= 0,
                 "BuildTracks: frame " << f << " has a negative count");
    offset[f + 1] = offset[f] + keypoints_per_frame[f];
  }
  UnionFind sets(offset[frames]);
  std::vector<char> matched(offset[frames], 0);
  for (const PairMatches& pair : pairs) {
    SEMVIS_CHECK(pair.frame_a >= 0 && pair.frame_a < frames && pair.frame_b >= 0 &&
                     pair.frame_b < frames && pair.frame_a != pair.frame_b,
                 "BuildTracks: pair (" << pair.frame_a << ", " << pair.frame_b
                                       << ") names a frame outside [0, " << frames << ")");
    for (const auto& [ka, kb] : pair.matches) {
      SEMVIS_CHECK(ka >= 0 && ka < keypoints_per_frame[pair.frame_a] && kb >= 0 &&
                       kb < keypoints_per_frame[pair.frame_b],
                   "BuildTracks: match (" << ka << ", " << kb << ") of pair (" << pair.frame_a
                                          << ", " << pair.frame_b << ") is out of range");
      const int na = offset[pair.frame_a] + ka;
      const int nb = offset[pair.frame_b] + kb;
      sets.Union(na, nb);
      matched[na] = matched[nb] = 1;
    }
  }
  // Nodes in increasing order are in increasing frame order, so each group comes out sorted.
  std::vector<int> group_of_root(offset[frames], -1);
  std::vector<Track> groups;
  int frame = 0;
  for (int node = 0; node < offset[frames]; ++node) {
    while (node >= offset[frame + 1]) ++frame;
    if (!matched[node]) continue;
    const int root = sets.Find(node);
    if (group_of_root[root] < 0) {
      group_of_root[root] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[group_of_root[root]].observations.push_back({frame, node - offset[frame]});
  }
  TrackSet result;
  for (Track& track : groups) {
    bool conflict = false;
    for (std::size_t k = 1; k < track.observations.size(); ++k) {
      conflict = conflict || track.observations[k].frame == track.observations[k - 1].frame;
    }
    if (conflict) {
      ++result.rejected_conflicting;
    } else if (static_cast<int>(track.observations.size()) < options.min_length) {
      ++result.rejected_short;
    } else {
      result.tracks.push_back(std::move(track));
    }
  }
  std::stable_sort(result.tracks.begin(), result.tracks.end(), [](const Track& a, const Track& b) {
    const Observation& oa = a.observations.front();
    const Observation& ob = b.observations.front();
    return oa.frame != ob.frame ? oa.frame < ob.frame : oa.keypoint < ob.keypoint;
  });
  return result;
}

}  // namespace semvis
