// Height maps of a specimen from a 3D point cloud: a robust reference plane, then heights
// above it resampled on a regular grid on that plane (issue 17, item 4).
//
// Frames. `plane_from_world` maps a world point (metres) into the plane frame: x, y in the
// reference plane, z the signed height along the plane normal `up` (towards the viewer).
// The plane's x axis is the world x axis projected onto the plane (world y when x is nearly
// normal to it), y = up x x. Pixel (u, v) of the map is the plane point
// (x_min_m + u p, y_max_m - v p): rows run down the plane's -y, so that a map of a cloud in a
// camera frame (x right, y down, z away from the viewer) reads like the image.
// Heights are metres; cells without data are NaN.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "semvis/core/image.h"

namespace semvis {

// Reference plane: n . x = offset, n unit.
struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset_m = 0;
  double SignedDistance(const Eigen::Vector3d& x) const { return normal.dot(x) - offset_m; }
};

// Least median of squares over seeded 3-point samples, then iteratively reweighted least
// squares (Tukey biweight at 4.685 sigma; sigma from the lower quartile of |r| at the start, then
// the RMS of the residuals within 3 sigma, so that relief off the plane never sets the scale).
struct PlaneFitOptions {
  int samples = 400;
  int irls_iterations = 10;
  // A scene is planar when its robust residual sigma is at most this fraction of its lateral
  // extent (the larger side of the points' bounding box in the plane).
  double planarity_tolerance = 0.01;
  std::uint64_t seed = 1;
  bool Check() const;
};

struct PlaneFit {
  Plane plane;
  double sigma_m = 0;            // residual scale of the plane's points (trimmed RMS)
  double inlier_fraction = 0;    // points within 3 sigma
  double extent_m = 0;           // lateral extent used by the planarity test
  bool planar = false;
  std::string warning;           // why the scene is not planar; empty when it is
};

// Throws InvalidArgument for fewer than 3 points, non-finite points, or all points collinear.
PlaneFit FitReferencePlane(const std::vector<Eigen::Vector3d>& points,
                           const PlaneFitOptions& options = {});

struct HeightMapOptions {
  PlaneFitOptions plane;
  // World direction towards the viewer; the plane normal is oriented to it. Default: -z, the
  // viewer's side of a cloud in camera coordinates.
  Eigen::Vector3d toward_viewer = -Eigen::Vector3d::UnitZ();
  // Grid spacing; 0: chosen from the density so that a cell holds about points_per_pixel
  // points on average over the covered area.
  double pixel_size_m = 0;
  double points_per_pixel = 2.0;
  // Empty regions of at most this many cells, enclosed by data, are filled by onion peeling
  // (each pass fills the cells with data next to them by the mean of those neighbours);
  // larger or open ones stay NaN.
  int max_hole_pixels = 64;
  // The reference plane is refitted to the medians of cells of about this many points (0: fitted
  // to the points themselves): a dense cloud's per-point noise (0.2 um at a 3 deg baseline) would
  // otherwise be as large as the relief, which then tilts the plane.
  int plane_cell_points = 64;
  int max_side_pixels = 8192;  // a larger grid is an error (a pixel size far too small)
  bool Check() const;
};

struct HeightMap {
  ImageF32 height_m;  // NaN where empty
  double pixel_size_m = 0;
  double x_min_m = 0;  // plane x of the centre of column 0
  double y_max_m = 0;  // plane y of the centre of row 0
  Eigen::Isometry3d plane_from_world = Eigen::Isometry3d::Identity();

  // Plane coordinates (x, y) of the centre of pixel (u, v), and back.
  Eigen::Vector2d PlaneXy(double u, double v) const {
    return {x_min_m + u * pixel_size_m, y_max_m - v * pixel_size_m};
  }
  Eigen::Vector2d Pixel(const Eigen::Vector2d& xy) const {
    return {(xy.x() - x_min_m) / pixel_size_m, (y_max_m - xy.y()) / pixel_size_m};
  }
  int ValidCount() const;
};

struct HeightMapResult {
  HeightMap map;
  PlaneFit plane;
  int points = 0;          // points binned
  int filled_pixels = 0;   // by hole filling
  int empty_pixels = 0;    // NaN after filling
};

// The cell height is the median of the heights of the points binned into it. Throws
// InvalidArgument for bad options or points (see FitReferencePlane), or a grid larger than
// max_side_pixels a side.
HeightMapResult BuildHeightMap(const std::vector<Eigen::Vector3d>& points,
                               const HeightMapOptions& options = {});

// The rotation and translation into the frame of `plane` (z along its normal), x axis as
// described at the top of this header.
Eigen::Isometry3d PlaneFromWorld(const Plane& plane);

// Fills NaN regions of at most max_pixels cells that do not touch the border (4-connected);
// returns the number of cells filled.
int FillSmallHoles(ImageF32& height, int max_pixels);

}  // namespace semvis
