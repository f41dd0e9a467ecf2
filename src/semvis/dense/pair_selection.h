// Stereo pairs for dense matching from the sparse cameras (options in dense/dense.h): frames
// i < j in series order, j - i <= max_frame_gap, whose viewing directions are between
// min_baseline_deg and max_baseline_deg apart; per left frame i the nearest such j first, at
// most max_pairs_per_frame of them.
#pragma once

#include <vector>

#include "semvis/dense/dense.h"
#include "semvis/dense/rectification.h"

namespace semvis {

struct StereoPair {
  int frame_a = 0, frame_b = 0;  // indices into `cameras`
  double baseline_rad = 0.0;
};

std::vector<StereoPair> SelectPairs(const std::vector<ViewCamera>& cameras,
                                    const DenseOptions& options);

}  // namespace semvis
