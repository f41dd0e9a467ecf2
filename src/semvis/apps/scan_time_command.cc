// `semvis scan-time`: the scan timing model (thesis sec. 4.6, Table 4.1) for N regions of
// W x H pixels. Defaults are the documented instrument overheads (microscope/timing.h);
// `--flyback-us 0 --settle-us 0 --overhead-us 0` reproduces Table 4.1.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/microscope/timing.h"

namespace semvis::apps {
namespace {

// 12 significant digits: 1 / 0.0025 prints as 400, not 399.99999999999994.
double Printable(double x) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.12g", x);
  return std::stod(buffer);
}

}  // namespace

int RunScanTime(int argc, char** argv) {
  CLI::App app("Scan duration and frame rate of N regions of W x H pixels (thesis Table 4.1)",
               "semvis scan-time");
  ScanCapabilities caps = DefaultCapabilities();
  int width = 0, height = 0, regions = 1;
  double dwell_ns = 0;
  double flyback_us = caps.line_flyback_s * 1e6, settle_us = caps.region_settle_s * 1e6,
         overhead_us = caps.request_overhead_s * 1e6;
  app.add_option("--width", width, "region width (px)")->required();
  app.add_option("--height", height, "region height (px)")->required();
  app.add_option("--dwell-ns", dwell_ns, "pixel dwell time (ns)")->required();
  app.add_option("--regions", regions, "number of W x H regions")->capture_default_str();
  app.add_option("--flyback-us", flyback_us, "line flyback (us)")->capture_default_str();
  app.add_option("--settle-us", settle_us, "settle time per region (us)")->capture_default_str();
  app.add_option("--overhead-us", overhead_us, "overhead per request (us)")->capture_default_str();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  SEMVIS_CHECK(width > 0 && height > 0, "--width and --height must be positive, got "
                                            << width << " and " << height);
  SEMVIS_CHECK(regions >= 1 && regions <= caps.max_regions,
               "--regions must be 1 .. " << caps.max_regions
                                         << " (the scan controller's regions per request), got "
                                         << regions);
  SEMVIS_CHECK(std::isfinite(flyback_us) && flyback_us >= 0 && std::isfinite(settle_us) &&
                   settle_us >= 0 && std::isfinite(overhead_us) && overhead_us >= 0,
               "--flyback-us, --settle-us and --overhead-us must be non-negative");
  const double dwell_s = dwell_ns / 1e9;
  SEMVIS_CHECK(std::isfinite(dwell_s) && dwell_s >= caps.min_dwell_s * (1 - 1e-9) &&
                   dwell_s <= caps.max_dwell_s * (1 + 1e-9),
               "--dwell-ns " << dwell_ns << " is outside the scan controller's range "
                             << caps.min_dwell_s * 1e9 << " .. " << caps.max_dwell_s * 1e9
                             << " ns");
  caps.line_flyback_s = flyback_us / 1e6;
  caps.region_settle_s = settle_us / 1e6;
  caps.request_overhead_s = overhead_us / 1e6;

  ScanRequest request;
  request.image_width = width;
  request.image_height = height;
  request.regions.assign(static_cast<std::size_t>(regions), ScanRegion{0, 0, width, height, dwell_s});
  const double duration_s = ScanDuration(request, caps);

  nlohmann::json out;
  out["duration_s"] = Printable(duration_s);
  out["rate_hz"] = Printable(1.0 / duration_s);
  out["pixels"] = request.PixelCount();
  out["dwell_s"] = Printable(QuantizeDwell(dwell_s, caps));
  out["regions"] = regions;
  out["line_flyback_s"] = caps.line_flyback_s;
  out["region_settle_s"] = caps.region_settle_s;
  out["request_overhead_s"] = caps.request_overhead_s;
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
