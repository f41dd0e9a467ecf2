// Planar models traced from a segmented image and extruded (thesis app. B, fig. B.1):
// binary mask (nonzero = object) -> largest outer contour (OpenCV findContours, holes
// ignored) -> its outline along pixel edges -> Douglas-Peucker simplification to
// tolerance_px (approxPolyDP) -> MakePrism.
//
// findContours runs through the centres of the boundary pixels, half a pixel inside the
// object and cutting concave corners; the outline is therefore traced along the pixel
// edges of that component, so a 40 px wide object gives a 40 px wide model and a
// rectilinear mask gives its exact corners. Pixel (u, v) maps to model (x, y) = pixel_size * (u - u0, v - v0):
// x right, y down as in the image, z = the extrusion, z in +-thickness/2, so the camera
// looking along +z sees the model as the mask shows it. (u0, v0) is the pixel origin
// (0, 0) unless centre_on_centroid, then the polygon's area centroid.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/mesh/mesh.h"

namespace semvis {

struct ModelFromMaskOptions {
  double pixel_size_m = 0;  // required, > 0
  double thickness_m = 0;   // required, > 0
  double tolerance_px = 1.0;  // Douglas-Peucker tolerance; 0 keeps every contour corner
  bool centre_on_centroid = false;
  bool Check() const;
};

struct ModelFromMaskResult {
  TriangleMesh mesh;
  std::vector<Eigen::Vector2d> polygon_px;  // (u, v) pixel coordinates, counter-clockwise in (x, y)
  std::vector<Eigen::Vector2d> polygon_m;   // model (x, y)
  Eigen::Vector2d origin_px = Eigen::Vector2d::Zero();  // (u0, v0)
  int contour_points = 0;  // of the findContours (pixel-centre) contour
  int components = 0;      // outer contours found; the largest by area is used
  double area_px = 0;      // of polygon_px
};

// Throws InvalidArgument for bad options or a mask without any object pixel.
ModelFromMaskResult ModelFromMask(const ImageU8& mask, const ModelFromMaskOptions& options);
// Reads any image core/image_io.h can read; nonzero = object.
ModelFromMaskResult ModelFromMaskFile(const std::filesystem::path& path,
                                      const ModelFromMaskOptions& options);

}  // namespace semvis
