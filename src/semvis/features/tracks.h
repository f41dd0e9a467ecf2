// Feature tracks across a series (thesis Fig. 5.1; sfm/measurement_matrix.h fills M and W from them).
//
// Nodes are (frame, keypoint); every filtered pairwise match joins two nodes (union-find with
// path halving and union by size). A connected set is a track. A track with two keypoints in
// one frame is inconsistent (a wrong match somewhere along it) and rejected whole; a track
// seen in fewer than min_length frames carries no structure and is dropped.
#pragma once

#include <vector>

#include "semvis/features/features.h"
#include "semvis/features/matching.h"

namespace semvis {

class UnionFind {
 public:
  explicit UnionFind(int size);
  int Find(int x);
  // Joins the sets of a and b; returns false when they were already one.
  bool Union(int a, int b);
  int SetSize(int x) { return size_[Find(x)]; }
  int size() const { return static_cast<int>(parent_.size()); }

 private:
  std::vector<int> parent_;
  std::vector<int> size_;
};

struct TrackOptions {
  int min_length = 2;  // frames
  bool Check() const;
};

struct Observation {
  int frame = 0;
  int keypoint = 0;
};

struct Track {
  std::vector<Observation> observations;  // sorted by frame, one per frame
};

struct TrackSet {
  std::vector<Track> tracks;     // ordered by first frame, then first keypoint
  int rejected_conflicting = 0;  // tracks with two keypoints in one frame
  int rejected_short = 0;
};

// keypoints_per_frame[f]: number of keypoints of frame f. Throws InvalidArgument for a match
// naming a frame or keypoint out of range.
TrackSet BuildTracks(const std::vector<int>& keypoints_per_frame,
                     const std::vector<PairMatches>& pairs, const TrackOptions& options);

}  // namespace semvis
