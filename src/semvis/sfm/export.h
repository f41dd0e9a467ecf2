// Reconstruction outputs, written atomically (core/file.h).
//
// points.ply: ASCII PLY, one vertex per point: x y z (double, world units: metres or pixels,
// see cameras.json "units"), red green blue (uchar, the grey value of the images),
// reprojection_error (float, RMS over the point's observations, pixels), track_length (int,
// frames).
// cameras.json: {"units", "world_unit_m", "camera_model" ("scaled orthographic" or
// "perspective"; older files lack it: scaled orthographic), "focal_length_px" (perspective),
// "rms_px", "axis", "axis_rms_deg", "frames": [{"image", "file" (the image path as given),
// "rotation" (camera_from_world, row-major 3x3), "translation_px" [u, v], "translation" [x, y, z]
// (perspective: p = R X + T, world units), "scale" (pixels per world unit), "angle_deg" (about the
// fitted axis, from the first frame), "observations", "rms_px"}], plus the outlier rounds and
// stage statistics}.
// mesh.ply: PLY (binary little-endian or ASCII), vertex x y z (double, world units), face
// vertex_indices (uchar count, int indices), counter-clockwise seen from outside.
//
// COLMAP text model (colmap/cameras.txt, images.txt, points3D.txt, in the format of COLMAP's
// documentation "Output Format"), so the result opens in COLMAP's GUI and tools. COLMAP has no
// parallel camera, so every frame gets its own PINHOLE camera that reproduces our
// scaled-orthographic projection u = s R_f.topRows<2>() X + t_f to within a stated error:
//   camera_from_world rotation R_f (as QW QX QY QZ), translation T_f = -R_f c + D_f e_z
//   (c: the centroid of the points, so the camera sits D_f in front of it on its optical axis),
//   fx = fy = s_f D_f, (cx, cy) = s_f R_f.topRows<2>() c + t_f + (0.5, 0.5).
// The + 0.5 is COLMAP's pixel convention (the top-left pixel's centre is (0.5, 0.5); ours is
// (0, 0)). With r = max |X - c|, COLMAP's pixel differs from ours by at most
// s_f r^2 / (2 (D_f - r)); D_f = r + s_f r^2 / (2 max_perspective_error_px) keeps that below
// the chosen bound for every point. Units are the reconstruction's (metres or pixels).
// Perspective reconstructions (camera_model "perspective": p = R X + T, u = f p_x / p_z + c with
// c the image centre, ((W - 1) / 2, (H - 1) / 2) in our pixels) are written as they are:
// PINHOLE f f W/2 H/2, T_f = frame.translation; the error bound is then 0.
// images.txt lists each frame's observations (POINTS2D, COLMAP pixels) when they are given,
// and points3D.txt the matching tracks; without observations both lists are empty.
#pragma once

#include <bit>
#include <cstddef>
#include <cstring>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/mesh/mesh.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

std::string PointsPlyText(const Reconstruction& reconstruction);
void WritePointsPly(const std::filesystem::path& path, const Reconstruction& reconstruction);

// image_names[i] names input image i in cameras.json (may be empty: indices only).
std::string CamerasJsonText(const Reconstruction& reconstruction,
                            const std::vector<std::string>& image_names = {});
void WriteCamerasJson(const std::filesystem::path& path, const Reconstruction& reconstruction,
                      const std::vector<std::string>& image_names = {});

// Appends the bytes of an arithmetic value in little-endian order (binary PLY bodies).
template <typename T>
void AppendLittleEndian(std::string& out, T value) {
  static_assert(std::endian::native == std::endian::little, "PLY writer assumes little endian");
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out.append(bytes, sizeof(T));
}

enum class PlyFormat { kBinary, kAscii };
std::string MeshPlyBytes(const TriangleMesh& mesh, PlyFormat format);
void WriteMeshPly(const std::filesystem::path& path, const TriangleMesh& mesh, PlyFormat format);

// Bounds for ParseMeshPly, checked against the header's counts before anything is allocated.
struct PlyReadOptions {
  std::size_t max_vertices = std::size_t{1} << 24;
  std::size_t max_faces = std::size_t{1} << 25;
  std::string Problem() const;  // empty when valid, else the field and its value
  void Check() const;           // throws InvalidArgument with Problem()
};

// Reads a mesh.ply as MeshPlyBytes writes it, and PLY files of other tools in this subset:
// format ascii or binary_little_endian 1.0; element vertex with scalar x, y, z (any PLY type;
// other properties, such as points.ply's colours, are skipped); element face with a list
// vertex_indices (or vertex_index) of 3 indices (other face properties skipped); other
// elements skipped. Throws InvalidArgument naming `source` for a bad header, counts over the
// limits or over what the remaining bytes can hold, truncated data, a non-finite coordinate,
// a face that is not a triangle or an index out of range.
TriangleMesh ParseMeshPly(std::string_view bytes, std::string_view source,
                          const PlyReadOptions& options = {});

struct ColmapExportOptions {
  int image_width = 0;   // pixels, > 0
  int image_height = 0;  // pixels, > 0
  double max_perspective_error_px = 0.001;  // bound on |COLMAP pixel - our pixel|
  bool Check() const;
};

struct ColmapModel {
  std::string cameras_txt, images_txt, points3d_txt;
  std::vector<double> camera_distance;  // D_f per frame, world units (parallel frames only)
  double max_error_bound_px = 0.0;      // the largest s_f r^2 / (2 (D_f - r))
};

// observations: nullptr, or the kept observations (rows 2f, 2f + 1: reconstruction.frames[f];
// column k: reconstruction.points[k]; our pixels). image_names[i] names input image i (file
// name only is written); otherwise "frame_<i>". Throws InvalidArgument for invalid options,
// an empty reconstruction, a frame whose rotation is not proper, or mismatched observations.
ColmapModel MakeColmapModel(const Reconstruction& reconstruction,
                            const MeasurementMatrix* observations,
                            const std::vector<std::string>& image_names,
                            const ColmapExportOptions& options);
// Writes dir/cameras.txt, dir/images.txt and dir/points3D.txt (dir is created).
void WriteColmapModel(const std::filesystem::path& dir, const ColmapModel& model);

}  // namespace semvis
