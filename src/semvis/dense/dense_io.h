// Reading a `semvis reconstruct` output folder for dense matching, and writing dense.ply.
//
// DIR/cameras.json (sfm/export.h): units, world_unit_m, camera_model (absent: scaled
// orthographic), focal_length_px, and per frame image, file, rotation, translation_px, scale,
// translation (perspective); unknown keys are ignored (the file also holds statistics).
// DIR/points.ply: the sparse points' x y z (any PLY that sfm/export.h's ParseMeshPly reads).
//
// dense.ply: binary little-endian PLY, one vertex per point: x y z (double, world units, see
// the comment line "units"), nx ny nz (float, unit normal towards the cameras, 0 0 0 unknown),
// red green blue (uchar, the grey value), sigma (float, world units), views (uchar, frames),
// pairs (uchar, agreeing pairs). ParseMeshPly reads its x y z.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "semvis/dense/dense.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct SparseInput {
  Reconstruction reconstruction;      // frames, points (positions only), units, camera model
  std::vector<std::string> image_files;  // by image index, as cameras.json gives them ("" absent)
};

// Throws IoError when a file is missing or unreadable, InvalidArgument (naming the file and the
// field) when its content is malformed.
SparseInput ReadSparseResult(const std::filesystem::path& dir);

// An image path from cameras.json: as given when it exists (absolute, or relative to the
// working directory), else relative to `dir`; empty when neither exists.
std::filesystem::path ResolveImagePath(const std::filesystem::path& dir, const std::string& file);

std::string DensePlyBytes(const DenseResult& result, const std::string& units);
// Atomic (core/file.h): an interrupted write leaves no dense.ply.
void WriteDensePly(const std::filesystem::path& path, const DenseResult& result,
                   const std::string& units);

}  // namespace semvis
