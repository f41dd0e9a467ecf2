#include "semvis/microscope/timing.h"

#include <algorithm>
#include <cmath>

namespace semvis {
namespace {

constexpr double kDwellTolerance = 1e-9;  // relative

bool Near(double a, double b) { return std::abs(a - b) <= kDwellTolerance * std::abs(b); }

}  // namespace

ScanCapabilities DefaultCapabilities() {
  ScanCapabilities capabilities;
  capabilities.min_dwell_s = 100e-9;
  capabilities.max_dwell_s = 100e-6;
  capabilities.dwell_quantum_s = 50e-9;
  capabilities.dwell_set_s.clear();
  capabilities.field_size = 1 << 14;
  capabilities.max_regions = 64;
  capabilities.line_flyback_s = 50e-6;
  capabilities.region_settle_s = 100e-6;
  capabilities.request_overhead_s = 1e-3;
  return capabilities;
}

ScanCapabilities ZeroOverheadCapabilities() {
  ScanCapabilities capabilities = DefaultCapabilities();
  capabilities.line_flyback_s = 0;
  capabilities.region_settle_s = 0;
  capabilities.request_overhead_s = 0;
  return capabilities;
}

double QuantizeDwell(double dwell_s, const ScanCapabilities& capabilities) {
  if (!capabilities.dwell_set_s.empty()) {
    double best = capabilities.dwell_set_s.front();
    for (double allowed : capabilities.dwell_set_s) {
      const double d = std::abs(allowed - dwell_s), d_best = std::abs(best - dwell_s);
      if (d < d_best || (d == d_best && allowed > best)) best = allowed;
    }
    return Near(dwell_s, best) ? dwell_s : best;
  }
  const double lo = capabilities.min_dwell_s, hi = capabilities.max_dwell_s;
  if (!(dwell_s > lo)) return Near(dwell_s, lo) ? dwell_s : lo;
  if (dwell_s >= hi) return Near(dwell_s, hi) ? dwell_s : hi;
  const double q = capabilities.dwell_quantum_s;
  if (q <= 0) return dwell_s;
  const double k = std::round((dwell_s - lo) / q);
  double quantized = lo + k * q;
  if (quantized > hi) quantized = lo + std::floor((hi - lo) / q) * q;
  return Near(dwell_s, quantized) ? dwell_s : quantized;
}

bool IsAllowedDwell(double dwell_s, const ScanCapabilities& capabilities) {
  if (!std::isfinite(dwell_s) || dwell_s <= 0) return false;
  return QuantizeDwell(dwell_s, capabilities) == dwell_s;
}

double ScanDuration(const ScanRequest& request, const ScanCapabilities& capabilities) {
  double duration_s = request.regions.empty() ? 0.0 : capabilities.request_overhead_s;
  for (const ScanRegion& region : request.regions) {
    const double dwell_s = QuantizeDwell(region.dwell_s, capabilities);
    // Pixels first, so that zero overheads give exactly pixels * dwell (Table 4.1).
    duration_s += static_cast<double>(region.width) * region.height * dwell_s +
                  region.height * capabilities.line_flyback_s + capabilities.region_settle_s;
  }
  return duration_s;
}

std::vector<ScanLine> ScheduleLines(const ScanRequest& request,
                                    const ScanCapabilities& capabilities, double start_s) {
  std::vector<ScanLine> lines;
  lines.reserve(static_cast<std::size_t>(std::max<long>(0, request.LineCount())));
  double region_start_s = start_s + capabilities.request_overhead_s;
  for (int r = 0; r < static_cast<int>(request.regions.size()); ++r) {
    const ScanRegion& region = request.regions[r];
    const double dwell_s = QuantizeDwell(region.dwell_s, capabilities);
    const double line_period_s = region.width * dwell_s + capabilities.line_flyback_s;
    const double first_line_s = region_start_s + capabilities.region_settle_s;
    for (int k = 0; k < region.height; ++k) {
      lines.push_back(ScanLine{r, region.v0 + k, region.u0, region.u0 + region.width,
                               first_line_s + k * line_period_s, dwell_s});
    }
    region_start_s = first_line_s + region.height * line_period_s;
  }
  return lines;
}

}  // namespace semvis
