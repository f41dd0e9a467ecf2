// Reconstruction outputs, written atomically (core/file.h).
//
// points.ply: ASCII PLY, one vertex per point: x y z (double, world units: metres or pixels,
// see cameras.json "units"), red green blue (uchar, the grey value of the images),
// reprojection_error (float, RMS over the point's observations, pixels), track_length (int,
// frames).
// cameras.json: {"units", "world_unit_m", "rms_px", "axis", "axis_rms_deg", "frames": [{"image",
// "rotation" (camera_from_world, row-major 3x3), "translation_px" [u, v], "scale" (pixels per
// world unit), "angle_deg" (about the fitted axis, from the first frame), "observations",
// "rms_px"}], plus the outlier rounds and stage statistics}.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "semvis/sfm/reconstruction.h"

namespace semvis {

std::string PointsPlyText(const Reconstruction& reconstruction);
void WritePointsPly(const std::filesystem::path& path, const Reconstruction& reconstruction);

// image_names[i] names input image i in cameras.json (may be empty: indices only).
std::string CamerasJsonText(const Reconstruction& reconstruction,
                            const std::vector<std::string>& image_names = {});
void WriteCamerasJson(const std::filesystem::path& path, const Reconstruction& reconstruction,
                      const std::vector<std::string>& image_names = {});

}  // namespace semvis
