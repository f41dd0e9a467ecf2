// A thin wrapper around ViSP's vpMbGenericTracker with edge features only, so that ViSP's
// headers (which do not compile as C++20 in ViSP 3.5) stay in one C++17 translation unit.
// Poses are camera_from_model 4x4 matrices in ViSP's units (here metres); frames and pixel
// conventions are ViSP's and ours alike (z forward, u right, v down, pixel centres at integers).
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

namespace semvis::visp_bench {

struct VispSettings {
  double px = 0, py = 0, u0 = 0, v0 = 0;  // pinhole intrinsics, pixels
  int range_px = 12;                      // vpMe range (search half length)
  double sample_step_px = 6;              // vpMe sample step along the projected edges
  double threshold = 10000;               // vpMe likelihood threshold (8-bit images, 5x5 masks)
  double mu = 0.5;                        // vpMe mu1 = mu2 (contrast change)
  double angle_deg = 89;                  // face appear / disappear angle
  bool scanline = false;                  // ViSP's scan-line visibility test
  // Leave ViSP at its library defaults (vpMe range 4, sample step 10, threshold 1500, face
  // angles 89 deg in ViSP 3.5): only the camera and the model are set; the fields above are
  // then ignored.
  bool library_defaults = false;
  std::string cao_path;                   // model
};

class VispEdgeTracker {
 public:
  VispEdgeTracker(const VispSettings& settings, int width, int height);
  ~VispEdgeTracker();
  // The image that Init and Track read, row-major width x height.
  unsigned char* image();
  void Init(const Eigen::Matrix4d& camera_from_model);
  // false (with ViSP's message) when ViSP throws; the pose then stays the last one.
  bool Track(std::string* reason);
  Eigen::Matrix4d Pose() const;
  int NumFeatures() const;  // moving-edge sites used in the last Track

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace semvis::visp_bench
