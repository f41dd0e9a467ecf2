// The simulated SEM: a ScanController that renders a Scene with SEM contrast and noise
// (contrast.h), each pixel at its own scan time (thesis Fig. 4.14: motion during a frame
// shears the image), behind the same interface as a real instrument (scan.h).
//
// Grid. The scene camera images the nominal grid: request pixel (u, v) at field address
// a = field_origin + step (u, v) is the camera pixel (a - nominal_origin) / nominal_step, so
// ScanRequest::FullFrame(width, height, dwell) with the defaults is the camera image, a
// larger step zooms out, an offset pans. Magnification and pixel size in the metadata follow.
//
// Time. A clock now_s() starts at options.start_s; Scan(request) starts at now_s(), lines are
// timed by ScheduleLines (timing.h), and the clock advances by EstimateDuration(request).
//
// Scan-time sampling. Consecutive lines of a region are grouped into bands within which every
// body (and the drift) moves less than band_motion_px in the image (the 8 corners of each
// body's bounding box are projected at the lines' start and end times); each band is
// rasterized once at its middle time, over its rows and columns plus a margin for the edge
// distance and the blur, so a static scene costs one rasterization per region and the cost
// is proportional to the scanned pixels. Noise is drawn per pixel from (seed, scan index,
// u, v) (contrast.h). Ground truth (GroundTruth) is the drifted camera_from_model of each
// body, so it is the pose that the image shows.
//
// Area sampling (issue 12 item 6). A pixel whose footprint may hold more than one surface (a
// 4-neighbour's centre sees another body, the substrate, a depth jump or, on flat-shaded
// bodies, a face turned by more than 0.5 deg; or a triangle narrower than a pixel may overlap
// it) gets kSubsamplesPerPixel samples (raster.h), and its yield is their mean; the edge
// brightening uses sub-pixel edge points (contrast.h). So a static scene that drifts by a
// fraction of a pixel moves its edges by the drift, and a face narrower than a pixel adds in
// proportion to its projected area, not all or nothing. Every other pixel is its centre
// sample.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "semvis/microscope/contrast.h"
#include "semvis/microscope/scan.h"
#include "semvis/microscope/scene.h"
#include "semvis/microscope/timing.h"

namespace semvis {

struct SimulatedSemOptions {
  ScanCapabilities capabilities = DefaultCapabilities();
  ContrastOptions contrast;
  NoiseOptions noise;
  double beam_energy_ev = 20e3;
  std::uint64_t seed = 1;
  double start_s = 0;
  double band_motion_px = 0.1;
  int nominal_step = 1;         // field addresses per camera pixel
  int nominal_origin_x = 0;     // field address of camera pixel (0, 0)
  int nominal_origin_y = 0;
  bool Check() const;
};

struct BodyPose {
  std::string name;
  SE3 camera_from_model;
};

// What the last Scan did (for tests and benchmarks).
struct SimulatedScanStats {
  int bands = 0;
  long rasterized_pixels = 0;  // band rectangles including margins
  long scanned_pixels = 0;
  long subsampled_pixels = 0;  // anti-aliased with kSubsamplesPerPixel samples (raster.h)
};

class SimulatedSem : public ScanController {
 public:
  // Throws InvalidArgument when the scene or the options are invalid.
  SimulatedSem(Scene scene, SimulatedSemOptions options = {});
  ~SimulatedSem() override;
  SimulatedSem(const SimulatedSem&) = delete;
  SimulatedSem& operator=(const SimulatedSem&) = delete;

  const ScanCapabilities& capabilities() const override { return options_.capabilities; }
  ScanResult Scan(const ScanRequest& request) override;

  double now_s() const override { return now_s_; }
  void WaitUntil(double t_s) override { AdvanceTo(t_s); }
  void Wait(double seconds);
  void AdvanceTo(double t_s);  // no-op when t_s <= now_s()
  std::uint64_t scan_index() const { return scan_index_; }  // scans done so far

  // The full camera image at the given dwell (quantized).
  ScanRequest FullFrameRequest(double dwell_s) const;
  // The camera that images a request's grid.
  Camera RequestCamera(const ScanRequest& request) const;
  // camera_from_model of every body at time t (drift included).
  std::vector<BodyPose> GroundTruth(double t_s) const;
  // Camera-frame drift offset at time t (metres, x and y).
  Eigen::Vector2d DriftM(double t_s) const { return scene_.drift.OffsetM(t_s); }

  const Scene& scene() const { return scene_; }
  const SimulatedSemOptions& options() const { return options_; }
  const SimulatedScanStats& last_stats() const { return stats_; }

 private:
  struct Workspace;

  Scene scene_;
  SimulatedSemOptions options_;
  double now_s_ = 0;
  std::uint64_t scan_index_ = 0;
  SimulatedScanStats stats_;
  std::vector<std::vector<Eigen::Vector3f>> model_normals_;     // per body, per triangle
  // Per body with smooth_shading, per vertex (area-weighted, unit); empty otherwise.
  std::vector<std::vector<Eigen::Vector3f>> vertex_normals_;
  std::vector<std::vector<Eigen::Vector3d>> model_corners_;     // bounding-box corners
  std::unique_ptr<Workspace> workspace_;  // render buffers reused between scans
};

// Tiles 16-bit frames (scaled to 8 bits by the joint 0.5 / 99.5 percentiles) into a grey RGB
// contact sheet with `columns` columns and a 4-pixel dark gutter. Frames may differ in size.
ImageRgb8 ContactSheet(const std::vector<ImageU16>& frames, int columns);

}  // namespace semvis
