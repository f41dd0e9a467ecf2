// Scan-fault injection (issue 13 item 5): a ScanController decorator that damages the scans of
// another controller the way a real SEM session does, so that a live loop can be tested on
// every fault it must survive without reporting a wrong pose as ok.
//
// Kinds, and whether the controller reports them (ScanResult::complete / fault; scan.h):
//   dropped_lines   reported. Short bursts of consecutive lines are lost, as a frame grabber's
//                   FIFO overrun loses them: about `fraction` of the request's lines.
//   region_timeout  reported. One region of the request (the frame, for a full frame) never
//                   completes, and the clock is charged `timeout_s` (WaitUntil) for the wait,
//                   after the request: the later regions' line times are not delayed.
//   partial_scan    reported. The request aborts after a uniform random fraction in
//                   [min_kept, max_kept] of its lines, in scan order; the rest is lost.
//   charging_burst  NOT reported (mask 1). For duration_s of the controller's clock from the
//                   scan that starts it, the grey values above the black level are scaled by
//                   1 + gain e(t) and raised by offset_counts e(t), plus an optional bright
//                   Gaussian blob around a random point of the field: blob_counts e(t)
//                   exp(-r^2 / 2 blob_radius^2); e(t) rises and falls over ramp_s with a
//                   smoothstep and is 1 between, t the line's mid time. A charged specimen
//                   changes the SE yield slowly and strongly (thesis Fig. 4.13, much larger).
//   beam_blanked    NOT reported (mask 1). The beam is off for one scan: every scanned pixel
//                   is the black level plus Gaussian noise of noise_counts, no signal.
// Lost lines: their pixels become 0 with mask 0 and their ScanLine is removed from
// ScanResult::lines. A pixel scanned by several lines keeps its value when its last scan
// arrived, else it is cleared (an earlier scan of it is not restored: the image held only the
// last). ScanResult::duration_s stays the request's EstimateDuration (line times do not move).
//
// Grey values are in 16-bit counts (black_level_counts, offset_counts, blob_counts,
// noise_counts; the simulated SEM's black level is NoiseOptions::offset_counts, "brightness"
// in a scenario); an 8-bit result (bit_depth 8) gets them divided by 257, as SampleGrey
// scales. Results clamp to the result's range.
//
// Draws. Each kind fires on a scan with its probability, independently of the others, or
// when the schedule names that scan (scan index: the injector's own count of Scan calls from
// 0). A charging burst does not start while one is active. Every draw comes from a
// counter-based stream keyed by (seed, scan index, kind) (contrast.h PixelRng), so a run is
// deterministic from the seed and the sequence of requests, whatever the inner controller
// draws. Faults apply in the order beam_blanked, charging_burst, then the lost lines.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/microscope/scan.h"

namespace semvis {

enum class ScanFaultKind { kDroppedLines, kRegionTimeout, kPartialScan, kChargingBurst, kBeamBlanked };
inline constexpr int kScanFaultKindCount = 5;
inline constexpr std::array<ScanFaultKind, kScanFaultKindCount> kAllScanFaultKinds = {
    ScanFaultKind::kDroppedLines, ScanFaultKind::kRegionTimeout, ScanFaultKind::kPartialScan,
    ScanFaultKind::kChargingBurst, ScanFaultKind::kBeamBlanked};

// "dropped_lines", "region_timeout", "partial_scan", "charging_burst", "beam_blanked".
const char* ScanFaultKindName(ScanFaultKind kind);
// The inverse; throws InvalidArgument naming `name` and the valid names.
ScanFaultKind ParseScanFaultKind(std::string_view name);
// Whether a real controller knows of (and reports) this kind: the first three.
bool IsReportedScanFault(ScanFaultKind kind);

struct DroppedLinesFault {
  double probability = 0.0;  // per scan, [0, 1]
  double fraction = 0.05;    // of the request's lines, (0, 1]
  int burst_lines = 8;       // consecutive lines lost together, >= 1
};

struct RegionTimeoutFault {
  double probability = 0.0;
  double timeout_s = 20e-3;  // charged to the clock, >= 0
};

struct PartialScanFault {
  double probability = 0.0;
  double min_kept = 0.1;  // fraction of the lines that arrive, 0 <= min_kept <= max_kept < 1
  double max_kept = 0.9;
};

struct ChargingBurstFault {
  double probability = 0.0;
  double duration_s = 1.0;       // > 0
  double ramp_s = 0.2;           // rise and fall each, 0 <= ramp_s <= duration_s / 2
  double gain = 0.5;             // relative change of the signal above black level, > -1
  double offset_counts = 6000.0; // added at the burst's height
  double blob_counts = 0.0;      // >= 0; 0: no blob
  double blob_radius_px = 40.0;  // sigma, in field addresses (pixels of a step-1 grid), > 0
};

struct BeamBlankedFault {
  double probability = 0.0;
  // Detector-chain noise with no beam: the simulated SEM's 0.5 SE at 500 ns (100 primaries)
  // is 0.005 yield = 200 counts at its default gain of 40000 counts per unit yield.
  double noise_counts = 200.0;  // >= 0
};

struct ScheduledScanFault {
  std::uint64_t scan = 0;  // the injector's scan index
  ScanFaultKind kind = ScanFaultKind::kDroppedLines;
};

struct ScanFaultOptions {
  std::uint64_t seed = 1;
  double black_level_counts = 4000.0;  // grey value without signal (16-bit counts), >= 0
  DroppedLinesFault dropped_lines;
  RegionTimeoutFault region_timeout;
  PartialScanFault partial_scan;
  ChargingBurstFault charging_burst;
  BeamBlankedFault beam_blanked;
  std::vector<ScheduledScanFault> schedule;

  double Probability(ScanFaultKind kind) const;
  void SetProbability(ScanFaultKind kind, double probability);
  // False when no probability is positive and the schedule is empty: the injector passes
  // every scan through unchanged.
  bool Enabled() const;
  std::string Problem() const;  // empty when valid, else the field and its value
  bool Check() const { return Problem().empty(); }
};

class FaultInjectingController : public ScanController {
 public:
  // `inner` is not owned and must outlive this. Throws InvalidArgument for invalid options.
  FaultInjectingController(ScanController& inner, ScanFaultOptions options);

  const ScanCapabilities& capabilities() const override { return inner_.capabilities(); }
  double QuantizeDwell(double dwell_s) const override { return inner_.QuantizeDwell(dwell_s); }
  double EstimateDuration(const ScanRequest& request) const override {
    return inner_.EstimateDuration(request);
  }
  // The inner scan, then the faults drawn for this scan (file comment).
  ScanResult Scan(const ScanRequest& request) override;
  double now_s() const override { return inner_.now_s(); }
  void WaitUntil(double t_s) override { inner_.WaitUntil(t_s); }

  // Kinds injected into the last scan, in the order applied (a burst counts in every scan it
  // touches); empty before the first scan and after a clean one.
  const std::vector<ScanFaultKind>& last_injected() const { return last_injected_; }
  std::uint64_t scan_index() const { return scan_index_; }  // scans done so far
  const ScanFaultOptions& options() const { return options_; }

 private:
  struct Burst {
    double start_s = 0;
    double centre_x = 0, centre_y = 0;  // field addresses
  };
  bool Fires(ScanFaultKind kind) const;
  void ApplyChargingBurst(const ScanRequest& request, ScanResult* result);

  ScanController& inner_;
  ScanFaultOptions options_;
  std::uint64_t scan_index_ = 0;
  bool burst_active_ = false;
  Burst burst_;
  std::vector<ScanFaultKind> last_injected_;
};

}  // namespace semvis
