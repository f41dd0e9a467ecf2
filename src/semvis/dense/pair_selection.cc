#include "semvis/dense/pair_selection.h"

#include <numbers>

#include "semvis/core/check.h"

namespace semvis {

std::vector<StereoPair> SelectPairs(const std::vector<ViewCamera>& cameras,
                                    const DenseOptions& options) {
  SEMVIS_CHECK(options.Check(), options.Problem());
  constexpr double kRadPerDeg = std::numbers::pi / 180.0;
  const int n = static_cast<int>(cameras.size());
  std::vector<StereoPair> pairs;
  for (int i = 0; i < n; ++i) {
    int taken = 0;
    for (int j = i + 1; j < n && j - i <= options.max_frame_gap; ++j) {
      if (taken == options.max_pairs_per_frame) break;
      const double angle = BaselineAngle(cameras[i], cameras[j]);
      if (angle < options.min_baseline_deg * kRadPerDeg ||
          angle > options.max_baseline_deg * kRadPerDeg)
        continue;
      pairs.push_back({i, j, angle});
      ++taken;
    }
  }
  return pairs;
}

}  // namespace semvis
