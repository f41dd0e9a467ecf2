// Height map files: a 32-bit float TIFF with the pixel size in its metadata, a false-colour
// PNG with a scale bar and a colour bar, and profile CSV.
//
// TIFF layout (baseline, uncompressed, one strip, little-endian, written by our own encoder):
// SampleFormat IEEE float, 32 bits, one sample; heights in metres, NaN for empty cells.
// ImageDescription holds {"semvis": {"height_map": {"unit": "m", "pixel_size_m", "x_min_m",
// "y_max_m", "plane_from_world": 4x4 row-major}}}; XResolution / YResolution hold 1/pixel size
// in pixels per centimetre (ResolutionUnit 3) for other readers. Written atomically.
#pragma once

#include <filesystem>
#include <limits>
#include <vector>

#include "semvis/metrology/height_map.h"
#include "semvis/metrology/surface_metrics.h"

namespace semvis {

// Throws InvalidArgument for an empty map or a pixel size <= 0, IoError when writing fails.
void WriteHeightTiff(const std::filesystem::path& path, const HeightMap& map);

// Reads a single-channel 32-bit float TIFF stored in strips (any compression libtiff has). The pixel
// size comes from our description, else from XResolution with ResolutionUnit cm or inch.
// Throws IoError naming the file when it is missing, not such a TIFF, or has no pixel size.
HeightMap ReadHeightTiff(const std::filesystem::path& path);

struct HeightPngOptions {
  // Colour range; both NaN: the 1st and 99th percentiles of the valid heights.
  double min_m = std::numeric_limits<double>::quiet_NaN();
  double max_m = std::numeric_limits<double>::quiet_NaN();
  int min_side_px = 512;  // small maps are enlarged by an integer factor to at least this
};

// Viridis-like false colour (empty cells grey), a scale bar of 1, 2 or 5 x 10^k metres under
// the map and a colour bar with its heights beside it. Throws IoError when writing fails.
void WriteHeightPng(const std::filesystem::path& path, const HeightMap& map,
                    const HeightPngOptions& options = {});

// CSV: "distance_m,u_px,v_px,height_m", one row a sample, NaN heights written as "nan".
void WriteProfileCsv(const std::filesystem::path& path, const std::vector<ProfileSample>& profile);

}  // namespace semvis
