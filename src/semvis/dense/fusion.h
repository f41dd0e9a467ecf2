// Triangulation of a pair's disparities and multi-view fusion of all pairs into one cloud
// (options in dense/dense.h).
//
// Triangulation: canvas pixel r = (x, y) with disparity d gives u_a = rectified_from_a^-1 r and
// u_b = rectified_from_b^-1 (x - d, y), then X by least squares (dense/rectification.h);
// sigma_X = |dX/dd| sigma_d, the position's standard deviation along the ray from the
// disparity's.
// Fusion, pairs in order, pixels in row-major order (deterministic): each measurement not yet
// used seeds a point; every other pair's measurement at the seed's projection (its canvas,
// bilinear in d where the four neighbours are measured) agrees when the two positions are
// within max(k sqrt(sigma_1^2 + sigma_2^2), consistency_min_px * world_per_px). Seeds with at
// least min_agreeing_pairs agreeing pairs (their own included) become the inverse-variance mean,
// and the agreeing measurements are used up; seeds confirmed only by used-up measurements are
// redundant (their point exists); the others are dropped as inconsistent.
// Normal: the smallest principal direction of the fused points within normal_radius_px of the
// seed on its canvas (at least 5), towards the seed's camera. Grey: the mean of the images at the
// point's projections into the frames of its pairs (bilinear).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/dense/dense.h"
#include "semvis/dense/rectification.h"

namespace semvis {

struct PairMeasurements {
  int frame_a = 0, frame_b = 0;  // indices into the caller's frames (and frame_images)
  ViewCamera camera_a, camera_b;
  Rectification rectification;
  ImageF32 disparity, disparity_sigma;  // canvas; NaN: none (dense/disparity.h)
  // Filled by TriangulatePair: world positions minus `origin` and sigma_X per canvas pixel.
  PairTriangulator triangulate;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3f> position;
  ImageF32 position_sigma;
};

// Throws InvalidArgument when the disparity and sigma images differ in size from the canvas.
void TriangulatePair(PairMeasurements& pair, const Eigen::Vector3d& origin);

struct FusionResult {
  std::vector<DensePoint> points;
  std::vector<long> fused;              // per pair: measurements that entered a kept point
  std::vector<double> consistency_px;   // per pair: mean reprojection distance of those
  long measurements = 0;
  long inconsistent = 0;  // seeds no other pair confirmed
  long redundant = 0;     // seeds confirmed only by measurements already in a point
};

// frame_images[f]: the image of frame f (every frame_a / frame_b must have one); world_per_px:
// world units per image pixel (the mean 1 / scale). Pairs must have been triangulated.
FusionResult FuseMeasurements(const std::vector<PairMeasurements>& pairs,
                              const std::vector<const ImageU8*>& frame_images,
                              double world_per_px, const DenseOptions& options);

}  // namespace semvis
