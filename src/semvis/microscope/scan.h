// Scan-controller interface (thesis app. A.1): a full frame or a queue of rectangular regions
// scanned one after another in a large addressable field; the regions together form one
// "virtual image" that is interchangeable with a full frame.
//
// Geometry. The controller addresses `field_size` x `field_size` beam positions (DISS 5: 2^14).
// A request defines a virtual image grid of image_width x image_height pixels; image pixel
// (u, v) sits at field address (field_origin_x + step * u, field_origin_y + step * v), so a
// smaller step is a digital zoom. Regions are rectangles of that grid, in image pixels.
//
// Time. All times are seconds on the back-end's clock. A request is scanned as: request
// overhead, then for each region in order: settle, then each of its lines top to bottom: the
// line's pixels left to right, one dwell each, then one line flyback (timing.h). Pixel u of a
// ScanLine is sampled at the CENTRE of its dwell:
//     t(u) = line.start_s + (u - line.u_begin + 0.5) * line.dwell_s.
//
// Dwell. CheckRequest rejects a dwell outside [min_dwell_s, max_dwell_s]; a dwell inside the
// range that is not exactly allowed (off the quantum grid / not in dwell_set_s) is accepted with
// one LogWarning per request and replaced by QuantizeDwell(dwell); the dwell actually used is
// the one in ScanLine::dwell_s. Callers that plan scans (ROI planner) should quantize first.
//
// Real instruments map onto this interface as follows. TESCAN SharkSEM: each region becomes one
// ScScanXY call over the sub-window [left, top, right, bottom] of the instrument's frame
// (field addresses map linearly onto its scan frame), with the region's dwell time (ScSetSpeed /
// dwell in ns); the regions of a request are issued back to back and the line times come from
// the instrument's reported scan speed. Thermo Fisher AutoScript: one reduced area per grab
// (ReducedArea(left, top, width, height) in fractions of the full frame, dwell via
// GrabFrameSettings), so max_regions is effectively 1 per grab and request_overhead_s carries
// the per-grab latency; a multi-region request is a sequence of grabs. Vector-scan generators
// (DISS 5, custom DAQ boards driving the scan coils) take the raster points directly: each
// region is a list of (x, y, dwell) points, which is exactly the field-address mapping above.
#pragma once

#include <string>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/microscope/sem_metadata.h"

namespace semvis {

// A rectangle of the virtual image grid, in image pixels, scanned with one dwell time.
struct ScanRegion {
  int u0 = 0;
  int v0 = 0;
  int width = 0;
  int height = 0;
  double dwell_s = 0;  // > 0
};

struct ScanRequest {
  int image_width = 0;
  int image_height = 0;
  int field_origin_x = 0;  // field address of image pixel (0, 0)
  int field_origin_y = 0;
  int step = 1;            // field addresses per image pixel, >= 1
  std::vector<ScanRegion> regions;  // scanned one after another, in this order (app. A.1)

  // One region covering the whole width x height grid, at field origin (0, 0).
  static ScanRequest FullFrame(int width, int height, double dwell_s, int step = 1);
  long PixelCount() const;  // sum of region areas (pixels scanned twice count twice)
  long LineCount() const;   // sum of region heights
};

// One scanned line of one region: pixels u_begin .. u_end-1 of row v.
struct ScanLine {
  int region = 0;      // index into ScanRequest::regions
  int v = 0;
  int u_begin = 0;
  int u_end = 0;
  double start_s = 0;  // beam arrives at the start of pixel u_begin
  double dwell_s = 0;  // dwell actually used (quantized)
  double PixelTime(int u) const { return start_s + (u - u_begin + 0.5) * dwell_s; }
};

struct ScanResult {
  ImageU16 image;               // whole virtual image; unscanned pixels 0
  int bit_depth = 16;           // significant bits of `image` (8-bit replayed files: 8)
  ImageU8 mask;                 // 1 where scanned, else 0
  std::vector<ScanLine> lines;  // every line, in scan order
  double start_s = 0;           // request start (before the request overhead)
  double duration_s = 0;        // EstimateDuration of the request
  SemMetadata metadata;
  // Faults the controller itself knows of: a real scan controller reports lost lines (FIFO
  // overrun), a region that timed out and an aborted scan, and their pixels have mask 0 and
  // no ScanLine. It cannot know of charging or a blanked beam: such an image says complete,
  // with mask 1, and only the image itself shows it (scan_faults.h injects both kinds).
  bool complete = true;  // false: some requested lines did not arrive
  std::string fault;     // what was reported, for logs; empty when nothing was
  // Scan time (dwell centre) of a scanned pixel, the last scan if it was scanned twice; NaN if
  // (u, v) was not scanned or is outside the image.
  double PixelTime(int u, int v) const;
  double MidTime() const { return start_s + 0.5 * duration_s; }
  // Per image row, the dwell centre of the row's last scanned line (regions side by side on a
  // row are scanned one after another; the last wins, as in PixelTime): the row times
  // Tracker::Track takes for scan-time compensation. NaN for rows not scanned. Reuses
  // `row_times`' storage.
  void RowTimes(std::vector<double>* row_times) const;
};

// What a back-end can do. Defaults model the thesis's Zeiss DSM 962 + DISS 5 (timing.h,
// DefaultCapabilities()), where the sources of the numbers are given.
struct ScanCapabilities {
  double min_dwell_s = 100e-9;
  double max_dwell_s = 100e-6;
  double dwell_quantum_s = 50e-9;  // allowed dwells: min + k * quantum; 0 = continuous
  std::vector<double> dwell_set_s; // non-empty: only these dwells (overrides min/max/quantum)
  int field_size = 16384;          // addressable positions per axis (DISS 5: 2^14)
  int max_regions = 64;            // per request
  double line_flyback_s = 50e-6;   // after every line
  double region_settle_s = 100e-6; // before every region (beam jump + settle)
  double request_overhead_s = 1e-3;  // per request (command round trip)
  bool Check() const;
};

class ScanController {
 public:
  virtual ~ScanController() = default;

  virtual const ScanCapabilities& capabilities() const = 0;
  // Nearest allowed dwell (ties go to the longer dwell), clamped into the allowed range.
  virtual double QuantizeDwell(double dwell_s) const;
  // The timing model of timing.h with capabilities(); dwells are quantized first.
  virtual double EstimateDuration(const ScanRequest& request) const;
  // Scans the request; implementations call CheckRequest first.
  virtual ScanResult Scan(const ScanRequest& request) = 0;

  // The back-end's own clock, seconds: simulated time for the simulated SEM, wall time
  // (std::chrono::steady_clock) for an instrument, which is the default. A live session
  // (live/live_session.h) times its poses and rates by it, so the same loop runs on both.
  virtual double now_s() const;
  // Returns once now_s() >= t_s (the simulator jumps its clock; the default sleeps).
  virtual void WaitUntil(double t_s);

  // Throws InvalidArgument naming the region and the problem: empty grid, step < 1, no regions,
  // more than max_regions, a region empty or outside the grid, the grid outside the field, a
  // dwell outside the allowed range. Off-grid dwells: warning (see the file comment).
  void CheckRequest(const ScanRequest& request) const;
};

}  // namespace semvis
