#include "semvis/microscope/scan_faults.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/mesh/generators.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

constexpr int kSize = 96;
constexpr double kBlack = 4000;  // NoiseOptions::offset_counts, the simulator's black level

// 500x, parallel projection, a textured substrate 50 um below a square plate of kSize / 3
// pixels at the centre of a kSize x kSize field: an image with a strong step edge.
Scene PlateScene() {
  Scene scene = MakeEmptyScene(SemOptics{}, 500, 10e-3, kSize, kSize, Projection::kParallel);
  scene.drift.velocity_m_per_s.setZero();
  scene.substrate.offset_m = 50e-6;
  const double half = kSize / 6.0 * scene.pixel_size_m;
  SceneBody body;
  body.name = "plate";
  body.mesh = std::make_shared<const TriangleMesh>(
      MakePrism({{-half, -half}, {half, -half}, {half, half}, {-half, half}}, 10e-6));
  scene.bodies.push_back(body);
  return scene;
}

// Two simulators with the same scene and seed: `reference` shows what the faulty one would
// have scanned.
struct Rig {
  explicit Rig(const ScanFaultOptions& options)
      : sem(PlateScene()), reference(PlateScene()), faulty(sem, options) {}
  ScanRequest Frame() const { return sem.FullFrameRequest(500e-9); }
  SimulatedSem sem;
  SimulatedSem reference;
  FaultInjectingController faulty;
};

// Duration of one full frame of the rig (scans run back to back).
double FrameSeconds() { return SimulatedSem(PlateScene()).EstimateDuration(Rig(ScanFaultOptions{}).Frame()); }

ScanFaultOptions Scheduled(ScanFaultKind kind, std::uint64_t scan = 0) {
  ScanFaultOptions options;
  options.schedule.push_back({scan, kind});
  return options;
}

// A charging burst from scan 0.
ScanFaultOptions Burst(double gain, double offset_counts, double blob_counts, double duration_s, double ramp_s) {
  ScanFaultOptions options = Scheduled(ScanFaultKind::kChargingBurst);
  options.charging_burst.gain = gain;
  options.charging_burst.offset_counts = offset_counts;
  options.charging_burst.blob_counts = blob_counts;
  options.charging_burst.duration_s = duration_s;
  options.charging_burst.ramp_s = ramp_s;
  return options;
}

bool SameImage(const ImageU16& a, const ImageU16& b) {
  if (a.width() != b.width() || a.height() != b.height()) return false;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (a.data()[k] != b.data()[k]) return false;
  }
  return true;
}

struct Moments {
  double mean = 0, sd = 0;
  long n = 0;
};
Moments RectMoments(const ImageU16& image, int u0, int v0, int u1, int v1) {
  double s = 0, s2 = 0;
  long n = 0;
  for (int v = v0; v < v1; ++v) {
    for (int u = u0; u < u1; ++u) s += image(u, v), s2 += static_cast<double>(image(u, v)) * image(u, v), ++n;
  }
  const double mean = s / n;
  return {mean, std::sqrt(std::max(0.0, s2 / n - mean * mean)), n};
}

// Every pixel of row v is cleared (or kept identical to the reference).
bool RowCleared(const ScanResult& r, int v) {
  for (int u = 0; u < r.image.width(); ++u) {
    if (r.mask(u, v) != 0 || r.image(u, v) != 0) return false;
  }
  return true;
}
bool RowSame(const ScanResult& r, const ScanResult& ref, int v) {
  for (int u = 0; u < r.image.width(); ++u) {
    if (r.mask(u, v) != 1 || r.image(u, v) != ref.image(u, v)) return false;
  }
  return true;
}

TEST(ScanFaultKind, NamesRoundTripAndUnknownNamesAreRejected) {
  for (ScanFaultKind kind : kAllScanFaultKinds) {
    EXPECT_EQ(ParseScanFaultKind(ScanFaultKindName(kind)), kind);
  }
  EXPECT_TRUE(IsReportedScanFault(ScanFaultKind::kPartialScan));
  EXPECT_FALSE(IsReportedScanFault(ScanFaultKind::kBeamBlanked));
  try {
    ParseScanFaultKind("blanked");
    FAIL() << "no exception";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("\"blanked\""), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("beam_blanked"), std::string::npos) << e.what();
  }
}

TEST(ScanFaultOptions, BadValuesAreRejectedWithTheField) {
  EXPECT_EQ(ScanFaultOptions{}.Problem(), "");
  EXPECT_FALSE(ScanFaultOptions{}.Enabled());
  auto problem = [](auto edit) {
    ScanFaultOptions o;
    edit(o);
    return o.Problem();
  };
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.SetProbability(ScanFaultKind::kBeamBlanked, 1.5); })
                .find("beam_blanked.probability"), std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.dropped_lines.fraction = 0; }).find("dropped_lines.fraction"),
            std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.dropped_lines.burst_lines = 0; }).find("burst_lines"),
            std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.partial_scan.max_kept = 1; }).find("partial_scan"),
            std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.charging_burst.ramp_s = 0.6; }).find("ramp_s"),
            std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.charging_burst.gain = -1; }).find("charging_burst.gain"),
            std::string::npos);
  EXPECT_NE(problem([](ScanFaultOptions& o) { o.region_timeout.timeout_s = NAN; }).find("timeout_s"),
            std::string::npos);
  SimulatedSem sem(PlateScene());
  ScanFaultOptions bad;
  bad.beam_blanked.noise_counts = -1;
  EXPECT_THROW(FaultInjectingController(sem, bad), InvalidArgument);
}

TEST(FaultInjectingController, ForwardsTheInnerController) {
  Rig rig(ScanFaultOptions{});
  EXPECT_EQ(&rig.faulty.capabilities(), &rig.sem.capabilities());
  EXPECT_DOUBLE_EQ(rig.faulty.QuantizeDwell(523e-9), rig.sem.QuantizeDwell(523e-9));
  EXPECT_DOUBLE_EQ(rig.faulty.EstimateDuration(rig.Frame()), rig.sem.EstimateDuration(rig.Frame()));
  rig.faulty.WaitUntil(0.25);
  EXPECT_DOUBLE_EQ(rig.sem.now_s(), 0.25);
  EXPECT_DOUBLE_EQ(rig.faulty.now_s(), 0.25);
}

// Probability 0 (and a schedule for a later scan) changes nothing, byte for byte.
TEST(FaultInjectingController, NoFaultDrawnLeavesScansUnchanged) {
  Rig rig(Scheduled(ScanFaultKind::kBeamBlanked, 3));
  for (int k = 0; k < 3; ++k) {
    const ScanResult r = rig.faulty.Scan(rig.Frame());
    const ScanResult ref = rig.reference.Scan(rig.Frame());
    EXPECT_TRUE(SameImage(r.image, ref.image)) << "scan " << k;
    EXPECT_EQ(r.lines.size(), ref.lines.size());
    EXPECT_TRUE(r.complete);
    EXPECT_EQ(r.fault, "");
    EXPECT_TRUE(rig.faulty.last_injected().empty());
  }
  rig.faulty.Scan(rig.Frame());
  ASSERT_EQ(rig.faulty.last_injected().size(), 1u);
  EXPECT_EQ(rig.faulty.last_injected()[0], ScanFaultKind::kBeamBlanked);
  EXPECT_EQ(rig.faulty.scan_index(), 4u);
}

TEST(FaultInjectingController, DroppedLinesAreLostInBurstsAndReported) {
  ScanFaultOptions options = Scheduled(ScanFaultKind::kDroppedLines);
  options.dropped_lines.fraction = 0.1;
  options.dropped_lines.burst_lines = 4;
  Rig rig(options);
  const ScanResult r = rig.faulty.Scan(rig.Frame());
  const ScanResult ref = rig.reference.Scan(rig.Frame());
  EXPECT_FALSE(r.complete);
  EXPECT_EQ(r.fault.rfind("dropped_lines: ", 0), 0u) << r.fault;
  std::vector<bool> arrived(kSize, false);
  for (const ScanLine& line : r.lines) arrived[line.v] = true;
  int lost = 0, run = 0;
  for (int v = 0; v < kSize; ++v) {
    if (arrived[v]) {
      EXPECT_TRUE(RowSame(r, ref, v)) << "row " << v;
      // A burst is burst_lines long unless bursts overlap (longer) or the frame ends.
      if (run > 0) {
        EXPECT_GE(run, 4) << "run ending at row " << v;
      }
      run = 0;
    } else {
      EXPECT_TRUE(RowCleared(r, v)) << "row " << v;
      ++lost, ++run;
    }
  }
  EXPECT_EQ(static_cast<int>(r.lines.size()), kSize - lost);
  // round(0.1 * 96 / 4) = 2 bursts of 4 (fewer lines where they overlap or reach the end).
  EXPECT_GE(lost, 4);
  EXPECT_LE(lost, 8);
  EXPECT_NE(r.fault.find(std::to_string(lost) + " of 96 lines"), std::string::npos) << r.fault;
}

TEST(FaultInjectingController, RegionTimeoutClearsOneRegionAndChargesTheClock) {
  ScanFaultOptions options = Scheduled(ScanFaultKind::kRegionTimeout);
  options.region_timeout.timeout_s = 0.02;
  Rig rig(options);
  ScanRequest request = rig.Frame();
  request.regions = {{0, 0, 30, 20, 500e-9}, {40, 30, 30, 20, 500e-9}, {10, 60, 50, 30, 500e-9}};
  const ScanResult r = rig.faulty.Scan(request);
  const ScanResult ref = rig.reference.Scan(request);
  EXPECT_NEAR(rig.faulty.now_s(), rig.reference.now_s() + 0.02, 1e-12);
  EXPECT_DOUBLE_EQ(r.duration_s, ref.duration_s);
  EXPECT_FALSE(r.complete);
  EXPECT_EQ(r.fault.rfind("region_timeout: regions[", 0), 0u) << r.fault;
  int lost_region = -1;
  for (int i = 0; i < 3; ++i) {
    const ScanRegion& g = request.regions[i];
    long scanned = 0;
    for (int v = g.v0; v < g.v0 + g.height; ++v) {
      for (int u = g.u0; u < g.u0 + g.width; ++u) {
        scanned += r.mask(u, v);
        EXPECT_EQ(r.image(u, v), r.mask(u, v) ? ref.image(u, v) : 0);
      }
    }
    if (scanned == 0) {
      EXPECT_EQ(lost_region, -1) << "two regions lost";
      lost_region = i;
    } else {
      EXPECT_EQ(scanned, static_cast<long>(g.width) * g.height) << "region " << i;
    }
  }
  ASSERT_GE(lost_region, 0);
  EXPECT_NE(r.fault.find("regions[" + std::to_string(lost_region) + "] of 3"), std::string::npos);
  EXPECT_EQ(static_cast<long>(r.lines.size()), ref.lines.size() - request.regions[lost_region].height);
  for (const ScanLine& line : r.lines) EXPECT_NE(line.region, lost_region);
}

TEST(FaultInjectingController, PartialScanKeepsAPrefixOfTheLines) {
  Rig rig(Scheduled(ScanFaultKind::kPartialScan));
  const ScanResult r = rig.faulty.Scan(rig.Frame());
  const ScanResult ref = rig.reference.Scan(rig.Frame());
  EXPECT_FALSE(r.complete);
  const int arrived = static_cast<int>(r.lines.size());
  EXPECT_GE(arrived, static_cast<int>(0.1 * kSize));
  EXPECT_LT(arrived, static_cast<int>(0.9 * kSize) + 1);
  EXPECT_NE(r.fault.find("aborted after " + std::to_string(arrived) + " of 96 lines"), std::string::npos)
      << r.fault;
  for (int v = 0; v < kSize; ++v) {
    if (v < arrived) {
      EXPECT_EQ(r.lines[v].v, v);
      EXPECT_DOUBLE_EQ(r.lines[v].start_s, ref.lines[v].start_s);
      EXPECT_TRUE(RowSame(r, ref, v)) << "row " << v;
    } else {
      EXPECT_TRUE(RowCleared(r, v)) << "row " << v;
    }
  }
}

TEST(FaultInjectingController, BlankedBeamIsNoiseAroundTheBlackLevelUnreported) {
  Rig rig(Scheduled(ScanFaultKind::kBeamBlanked));
  const ScanResult r = rig.faulty.Scan(rig.Frame());
  const ScanResult ref = rig.reference.Scan(rig.Frame());
  EXPECT_TRUE(r.complete);
  EXPECT_EQ(r.fault, "");
  EXPECT_EQ(r.lines.size(), ref.lines.size());
  for (std::size_t k = 0; k < r.mask.size(); ++k) ASSERT_EQ(r.mask.data()[k], 1);
  const Moments all = RectMoments(r.image, 0, 0, kSize, kSize);
  EXPECT_NEAR(all.mean, kBlack, 4 * 200 / std::sqrt(all.n));
  EXPECT_NEAR(all.sd, 200, 0.05 * 200);
  // No signal: plate (centre) and substrate (corner) read the same, where the reference
  // shows the plate about 0.25 yield = 10000 counts brighter.
  const int c0 = kSize / 2 - 10, c1 = kSize / 2 + 10;
  const Moments plate = RectMoments(r.image, c0, c0, c1, c1), ground = RectMoments(r.image, 0, 0, 20, 20);
  EXPECT_LT(std::abs(plate.mean - ground.mean), 5 * 200 * std::sqrt(2.0 / plate.n));
  EXPECT_GT(RectMoments(ref.image, c0, c0, c1, c1).mean - RectMoments(ref.image, 0, 0, 20, 20).mean, 5000);
}

TEST(FaultInjectingController, ChargingBurstScalesTheSignalUnreportedThenEnds) {
  // The burst lasts through every scan that starts within duration_s of its first.
  const ScanFaultOptions options = Burst(0.5, 1000, 0, 2.5 * FrameSeconds(), 0);
  const ChargingBurstFault& c = options.charging_burst;
  Rig rig(options);
  for (int k = 0; k < 4; ++k) {
    const ScanResult r = rig.faulty.Scan(rig.Frame());
    const ScanResult ref = rig.reference.Scan(rig.Frame());
    EXPECT_TRUE(r.complete);
    EXPECT_EQ(r.fault, "");
    if (k == 3) {
      EXPECT_TRUE(rig.faulty.last_injected().empty());
      EXPECT_TRUE(SameImage(r.image, ref.image));
      continue;
    }
    ASSERT_EQ(rig.faulty.last_injected().size(), 1u) << "scan " << k;
    // Lines whose mid time is past the burst (the middle of scan 2 on) are clean.
    long changed = 0, checked = 0;
    for (const ScanLine& line : r.lines) {
      const bool inside = line.start_s + 0.5 * (line.u_end - line.u_begin) * line.dwell_s <= c.duration_s;
      for (int u = line.u_begin; u < line.u_end; ++u) {
        const double g = ref.image(u, line.v);
        const double expected = inside ? kBlack + (g - kBlack) * 1.5 + 1000 : g;
        EXPECT_NEAR(r.image(u, line.v), std::min(65535.0, expected), 0.51);
        changed += inside, ++checked;
      }
    }
    if (k < 2) {
      EXPECT_EQ(changed, checked);
    } else {
      EXPECT_GT(changed, 0);
      EXPECT_LT(changed, checked);
    }
  }
}

TEST(FaultInjectingController, ChargingBurstRampsSmoothlyAndAddsABlob) {
  ScanFaultOptions options = Burst(0, 0, 20000, 10 * FrameSeconds(), 4 * FrameSeconds());
  options.charging_burst.blob_radius_px = 8;
  const ChargingBurstFault& c = options.charging_burst;
  Rig rig(options);
  double previous_peak = 0;
  for (int k = 0; k < 5; ++k) {
    const ScanResult r = rig.faulty.Scan(rig.Frame());
    const ScanResult ref = rig.reference.Scan(rig.Frame());
    double peak = 0;
    int peak_u = 0, peak_v = 0;
    for (int v = 0; v < kSize; ++v) {
      for (int u = 0; u < kSize; ++u) {
        const double d = static_cast<double>(r.image(u, v)) - ref.image(u, v);
        EXPECT_GE(d, -0.51);
        if (d > peak) peak = d, peak_u = u, peak_v = v;
      }
    }
    // Within the ramp the blob grows every scan, as the smoothstep of its row's time (the
    // peak pixel lies within half a pixel of the centre: exp(-0.5 / 64) > 0.99).
    EXPECT_GT(peak, previous_peak) << "scan " << k;
    const ScanLine& row = r.lines[peak_v];
    const double x = std::min(1.0, (row.start_s + 0.5 * kSize * row.dwell_s) / c.ramp_s);
    EXPECT_NEAR(peak, 20000 * x * x * (3 - 2 * x), 0.01 * 20000) << "scan " << k;
    previous_peak = peak;
    // Far from the blob's peak (6 sigma) nothing changes.
    for (int v = 0; v < kSize; ++v) {
      for (int u = 0; u < kSize; ++u) {
        if (std::hypot(u - peak_u, v - peak_v) > 48 + 2) {
          EXPECT_NEAR(r.image(u, v), ref.image(u, v), 0.51) << u << ", " << v;
        }
      }
    }
  }
  EXPECT_GT(previous_peak, 20000 * 0.5);
}

// Same seed and requests: the same faults and images; another seed: other faults.
TEST(FaultInjectingController, DeterministicFromTheSeed) {
  ScanFaultOptions options;
  for (ScanFaultKind kind : kAllScanFaultKinds) options.SetProbability(kind, 0.3);
  options.charging_burst.duration_s = 0.02;
  options.charging_burst.ramp_s = 0.005;
  options.seed = 5;
  auto run = [&](const ScanFaultOptions& o, std::vector<ImageU16>* images) {
    SimulatedSem sem(PlateScene());
    FaultInjectingController faulty(sem, o);
    std::vector<std::vector<ScanFaultKind>> kinds;
    for (int k = 0; k < 12; ++k) {
      const ScanResult r = faulty.Scan(sem.FullFrameRequest(500e-9));
      kinds.push_back(faulty.last_injected());
      if (images) images->push_back(r.image);
    }
    return kinds;
  };
  std::vector<ImageU16> a, b;
  const auto kinds_a = run(options, &a);
  const auto kinds_b = run(options, &b);
  EXPECT_EQ(kinds_a, kinds_b);
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_TRUE(SameImage(a[k], b[k])) << "scan " << k;
  int injected = 0;
  for (const auto& k : kinds_a) injected += static_cast<int>(k.size());
  EXPECT_GT(injected, 3);
  options.seed = 6;
  EXPECT_NE(run(options, nullptr), kinds_a);
}

// Each kind fires at its probability, independently of the inner controller's draws.
TEST(FaultInjectingController, FiresAtTheConfiguredRate) {
  Scene empty = MakeEmptyScene(SemOptics{}, 500, 10e-3, 8, 8, Projection::kParallel);
  SimulatedSem sem(empty);
  ScanFaultOptions options;
  options.SetProbability(ScanFaultKind::kPartialScan, 0.25);
  options.SetProbability(ScanFaultKind::kDroppedLines, 0.1);
  FaultInjectingController faulty(sem, options);
  int partial = 0, dropped = 0, incomplete = 0;
  const int scans = 800;
  for (int k = 0; k < scans; ++k) {
    const ScanResult r = faulty.Scan(sem.FullFrameRequest(500e-9));
    for (ScanFaultKind kind : faulty.last_injected()) {
      partial += kind == ScanFaultKind::kPartialScan;
      dropped += kind == ScanFaultKind::kDroppedLines;
    }
    incomplete += !r.complete;
  }
  // Binomial sd: sqrt(800 * 0.25 * 0.75) = 12.2, sqrt(800 * 0.1 * 0.9) = 8.5; 4 sd bounds.
  EXPECT_NEAR(partial, 200, 49);
  EXPECT_NEAR(dropped, 80, 34);
  // Independent: P(either) = 1 - 0.75 * 0.9 = 0.325 (sd 13.2).
  EXPECT_NEAR(incomplete, 260, 53);
}

}  // namespace
}  // namespace semvis
