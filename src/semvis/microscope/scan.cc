#include "semvis/microscope/scan.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <thread>

#include "semvis/core/check.h"
#include "semvis/core/log.h"
#include "semvis/microscope/timing.h"

namespace semvis {

ScanRequest ScanRequest::FullFrame(int width, int height, double dwell_s, int step) {
  ScanRequest request;
  request.image_width = width;
  request.image_height = height;
  request.step = step;
  request.regions.push_back(ScanRegion{0, 0, width, height, dwell_s});
  return request;
}

long ScanRequest::PixelCount() const {
  long pixels = 0;
  for (const ScanRegion& region : regions) pixels += static_cast<long>(region.width) * region.height;
  return pixels;
}

long ScanRequest::LineCount() const {
  long lines = 0;
  for (const ScanRegion& region : regions) lines += region.height;
  return lines;
}

double ScanResult::PixelTime(int u, int v) const {
  // Reverse order: the last scan of a pixel scanned twice wins.
  for (auto it = lines.rbegin(); it != lines.rend(); ++it) {
    if (it->v == v && u >= it->u_begin && u < it->u_end) return it->PixelTime(u);
  }
  return std::numeric_limits<double>::quiet_NaN();
}

void ScanResult::RowTimes(std::vector<double>* row_times) const {
  row_times->assign(image.height(), std::numeric_limits<double>::quiet_NaN());
  for (const ScanLine& line : lines) {
    if (line.v < 0 || line.v >= image.height()) continue;
    (*row_times)[line.v] = line.PixelTime((line.u_begin + line.u_end - 1) / 2);
  }
}

double ScanController::now_s() const {
  using Clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}

void ScanController::WaitUntil(double t_s) {
  const double wait_s = t_s - now_s();
  if (wait_s > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait_s));
}

bool ScanCapabilities::Check() const {
  if (field_size < 1 || max_regions < 1) return false;
  if (!(line_flyback_s >= 0) || !(region_settle_s >= 0) || !(request_overhead_s >= 0)) {
    return false;
  }
  if (!std::isfinite(line_flyback_s) || !std::isfinite(region_settle_s) ||
      !std::isfinite(request_overhead_s)) {
    return false;
  }
  if (!dwell_set_s.empty()) {
    for (double d : dwell_set_s) {
      if (!(d > 0) || !std::isfinite(d)) return false;
    }
    return true;
  }
  return min_dwell_s > 0 && std::isfinite(max_dwell_s) && max_dwell_s >= min_dwell_s &&
         dwell_quantum_s >= 0 && std::isfinite(dwell_quantum_s);
}

double ScanController::QuantizeDwell(double dwell_s) const {
  return semvis::QuantizeDwell(dwell_s, capabilities());
}

double ScanController::EstimateDuration(const ScanRequest& request) const {
  return ScanDuration(request, capabilities());
}

void ScanController::CheckRequest(const ScanRequest& request) const {
  const ScanCapabilities& caps = capabilities();
  SEMVIS_CHECK(caps.Check(), "scan controller capabilities are invalid");
  SEMVIS_CHECK(request.image_width > 0 && request.image_height > 0,
               "scan request: image grid must be non-empty, got " << request.image_width << "x"
                                                                  << request.image_height);
  SEMVIS_CHECK(request.step >= 1, "scan request: step must be >= 1, got " << request.step);
  SEMVIS_CHECK(request.field_origin_x >= 0 && request.field_origin_y >= 0,
               "scan request: field origin must be non-negative, got ("
                   << request.field_origin_x << ", " << request.field_origin_y << ")");
  const long last_x = request.field_origin_x + static_cast<long>(request.step) * (request.image_width - 1);
  const long last_y = request.field_origin_y + static_cast<long>(request.step) * (request.image_height - 1);
  SEMVIS_CHECK(last_x < caps.field_size && last_y < caps.field_size,
               "scan request: image grid reaches field address (" << last_x << ", " << last_y
                   << ") outside the " << caps.field_size << "x" << caps.field_size << " field");
  SEMVIS_CHECK(!request.regions.empty(), "scan request: no regions");
  SEMVIS_CHECK(static_cast<int>(request.regions.size()) <= caps.max_regions,
               "scan request: " << request.regions.size() << " regions, the controller allows "
                                << caps.max_regions);
  bool warned = false;
  for (std::size_t r = 0; r < request.regions.size(); ++r) {
    const ScanRegion& region = request.regions[r];
    SEMVIS_CHECK(region.width > 0 && region.height > 0,
                 "scan request: regions[" << r << "] is empty (" << region.width << "x"
                                          << region.height << ")");
    SEMVIS_CHECK(region.u0 >= 0 && region.v0 >= 0 &&
                     region.u0 + static_cast<long>(region.width) <= request.image_width &&
                     region.v0 + static_cast<long>(region.height) <= request.image_height,
                 "scan request: regions[" << r << "] (" << region.u0 << ", " << region.v0 << ", "
                     << region.width << "x" << region.height << ") lies outside the "
                     << request.image_width << "x" << request.image_height << " image grid");
    SEMVIS_CHECK(std::isfinite(region.dwell_s) && region.dwell_s > 0,
                 "scan request: regions[" << r << "].dwell_s must be positive, got "
                                          << region.dwell_s);
    if (!caps.dwell_set_s.empty()) {
      double lo = caps.dwell_set_s.front(), hi = lo;
      for (double d : caps.dwell_set_s) lo = std::min(lo, d), hi = std::max(hi, d);
      SEMVIS_CHECK(region.dwell_s >= lo * (1 - 1e-9) && region.dwell_s <= hi * (1 + 1e-9),
                   "scan request: regions[" << r << "].dwell_s " << region.dwell_s
                       << " s is outside the allowed dwells " << lo << " .. " << hi << " s");
    } else {
      SEMVIS_CHECK(region.dwell_s >= caps.min_dwell_s * (1 - 1e-9) &&
                       region.dwell_s <= caps.max_dwell_s * (1 + 1e-9),
                   "scan request: regions[" << r << "].dwell_s " << region.dwell_s
                       << " s is outside the controller's range " << caps.min_dwell_s << " .. "
                       << caps.max_dwell_s << " s");
    }
    const double quantized = QuantizeDwell(region.dwell_s);
    if (quantized != region.dwell_s && !warned) {
      std::ostringstream message;
      message << "scan request: regions[" << r << "].dwell_s " << region.dwell_s
              << " s is not an allowed dwell, using " << quantized << " s";
      LogWarning(message.str());
      warned = true;
    }
  }
}

}  // namespace semvis
