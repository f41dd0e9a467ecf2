// Overlay of the tracker's state on an image (for `semvis track --overlay DIR`): the visible
// model edges in cyan, and every edge sample of the last iteration coloured by its weight
// (red: rejected or weight 0, through yellow, to green: the largest weight of its body).
#pragma once

#include "semvis/core/image.h"
#include "semvis/track/tracker.h"

namespace semvis {

// `image` is 16-bit counts (contrast-stretched to 8-bit between its 0.5% and 99.5% quantiles).
ImageRgb8 DrawTrackerOverlay(const ImageView<std::uint16_t>& image, const Tracker& tracker);

}  // namespace semvis
