#include "semvis/microscope/scan_faults.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/microscope/contrast.h"

namespace semvis {
namespace {

// Distinct streams: the fire decision (0) and the parameters (1) of each kind, and the
// per-pixel noise of a blanked beam (own seed salt, keyed by pixel).
constexpr int kFireStream = 0;
constexpr int kParameterStream = 1;
constexpr std::uint64_t kBlankNoiseSalt = 0x5CA7F0017B1A4Bull;

int Index(ScanFaultKind kind) { return static_cast<int>(kind); }

bool InUnit(double p) { return std::isfinite(p) && p >= 0 && p <= 1; }

// Rise and fall of a charging burst: smoothstep over `ramp_s` at both ends, 1 between, 0
// outside [0, duration_s].
double BurstEnvelope(double since_start_s, const ChargingBurstFault& burst) {
  if (since_start_s < 0 || since_start_s > burst.duration_s) return 0.0;
  if (burst.ramp_s <= 0) return 1.0;
  const double x = std::min(1.0, std::min(since_start_s, burst.duration_s - since_start_s) / burst.ramp_s);
  return x * x * (3 - 2 * x);
}

// Index of the last line that scanned each pixel, -1 where none did.
Image<std::int32_t> LastLines(const ScanResult& result) {
  Image<std::int32_t> last(result.image.width(), result.image.height(), -1);
  for (std::size_t i = 0; i < result.lines.size(); ++i) {
    const ScanLine& line = result.lines[i];
    std::fill(last.row(line.v) + line.u_begin, last.row(line.v) + line.u_end, static_cast<std::int32_t>(i));
  }
  return last;
}

// Grey values of the options (16-bit counts) in the result's scale, and its largest value.
struct GreyScale {
  explicit GreyScale(int bit_depth)
      : per_count(bit_depth == 8 ? 1.0 / 257.0 : 1.0), max_value(bit_depth == 8 ? 255.0 : 65535.0) {}
  std::uint16_t Round(double g) const {
    return static_cast<std::uint16_t>(std::clamp(g, 0.0, max_value) + 0.5);
  }
  double per_count;
  double max_value;
};

void BlankBeam(const ScanFaultOptions& options, std::uint64_t scan_index, ScanResult* result) {
  const GreyScale scale(result->bit_depth);
  const double level = options.black_level_counts * scale.per_count;
  const double sigma = options.beam_blanked.noise_counts * scale.per_count;
  for (int v = 0; v < result->image.height(); ++v) {
    for (int u = 0; u < result->image.width(); ++u) {
      if (!result->mask(u, v)) continue;
      PixelRng rng(PixelRng::Key(options.seed ^ kBlankNoiseSalt, scan_index, u, v));
      result->image(u, v) = scale.Round(level + sigma * rng.Normal());
    }
  }
}

// Lines lost in bursts of burst_lines, about fraction of them; at least one burst.
std::vector<bool> DroppedLines(const DroppedLinesFault& fault, std::size_t count, PixelRng* rng) {
  std::vector<bool> lost(count, false);
  if (count == 0) return lost;
  const long bursts = std::max(1L, std::lround(fault.fraction * count / fault.burst_lines));
  for (long b = 0; b < bursts; ++b) {
    const auto start = static_cast<std::size_t>(rng->Uniform() * count);
    const std::size_t end = std::min(count, start + static_cast<std::size_t>(fault.burst_lines));
    std::fill(lost.begin() + start, lost.begin() + end, true);
  }
  return lost;
}

long CountTrue(const std::vector<bool>& flags) { return std::count(flags.begin(), flags.end(), true); }

// Clears the pixels whose last scan was lost (image 0, mask 0) and removes the lost lines.
void RemoveLines(const std::vector<bool>& lost, const Image<std::int32_t>& last_line, ScanResult* result) {
  for (int v = 0; v < result->image.height(); ++v) {
    for (int u = 0; u < result->image.width(); ++u) {
      const std::int32_t line = last_line(u, v);
      if (line >= 0 && lost[line]) result->image(u, v) = 0, result->mask(u, v) = 0;
    }
  }
  std::vector<ScanLine> kept;
  kept.reserve(result->lines.size());
  for (std::size_t i = 0; i < result->lines.size(); ++i) {
    if (!lost[i]) kept.push_back(result->lines[i]);
  }
  result->lines = std::move(kept);
}

void Report(const std::string& what, ScanResult* result) {
  result->complete = false;
  result->fault += (result->fault.empty() ? "" : "; ") + what;
}

}  // namespace

const char* ScanFaultKindName(ScanFaultKind kind) {
  switch (kind) {
    case ScanFaultKind::kDroppedLines: return "dropped_lines";
    case ScanFaultKind::kRegionTimeout: return "region_timeout";
    case ScanFaultKind::kPartialScan: return "partial_scan";
    case ScanFaultKind::kChargingBurst: return "charging_burst";
    case ScanFaultKind::kBeamBlanked: return "beam_blanked";
  }
  return "unknown";
}

ScanFaultKind ParseScanFaultKind(std::string_view name) {
  std::string names;
  for (ScanFaultKind kind : kAllScanFaultKinds) {
    if (name == ScanFaultKindName(kind)) return kind;
    names += (names.empty() ? "" : ", ") + std::string(ScanFaultKindName(kind));
  }
  SEMVIS_CHECK(false, "unknown scan fault \"" << name << "\", expected one of " << names);
  return ScanFaultKind::kDroppedLines;
}

bool IsReportedScanFault(ScanFaultKind kind) {
  return kind == ScanFaultKind::kDroppedLines || kind == ScanFaultKind::kRegionTimeout ||
         kind == ScanFaultKind::kPartialScan;
}

double ScanFaultOptions::Probability(ScanFaultKind kind) const {
  switch (kind) {
    case ScanFaultKind::kDroppedLines: return dropped_lines.probability;
    case ScanFaultKind::kRegionTimeout: return region_timeout.probability;
    case ScanFaultKind::kPartialScan: return partial_scan.probability;
    case ScanFaultKind::kChargingBurst: return charging_burst.probability;
    case ScanFaultKind::kBeamBlanked: return beam_blanked.probability;
  }
  return 0.0;
}

void ScanFaultOptions::SetProbability(ScanFaultKind kind, double probability) {
  switch (kind) {
    case ScanFaultKind::kDroppedLines: dropped_lines.probability = probability; break;
    case ScanFaultKind::kRegionTimeout: region_timeout.probability = probability; break;
    case ScanFaultKind::kPartialScan: partial_scan.probability = probability; break;
    case ScanFaultKind::kChargingBurst: charging_burst.probability = probability; break;
    case ScanFaultKind::kBeamBlanked: beam_blanked.probability = probability; break;
  }
}

bool ScanFaultOptions::Enabled() const {
  if (!schedule.empty()) return true;
  for (ScanFaultKind kind : kAllScanFaultKinds) {
    if (Probability(kind) > 0) return true;
  }
  return false;
}

std::string ScanFaultOptions::Problem() const {
  std::ostringstream p;
  for (ScanFaultKind kind : kAllScanFaultKinds) {
    if (!InUnit(Probability(kind))) {
      p << ScanFaultKindName(kind) << ".probability must be in [0, 1], got " << Probability(kind);
      return p.str();
    }
  }
  const ChargingBurstFault& c = charging_burst;
  if (!(std::isfinite(black_level_counts) && black_level_counts >= 0)) p << "black_level_counts must be >= 0, got " << black_level_counts;
  else if (!(std::isfinite(dropped_lines.fraction) && dropped_lines.fraction > 0 && dropped_lines.fraction <= 1)) p << "dropped_lines.fraction must be in (0, 1], got " << dropped_lines.fraction;
  else if (dropped_lines.burst_lines < 1) p << "dropped_lines.burst_lines must be >= 1, got " << dropped_lines.burst_lines;
  else if (!(std::isfinite(region_timeout.timeout_s) && region_timeout.timeout_s >= 0)) p << "region_timeout.timeout_s must be >= 0, got " << region_timeout.timeout_s;
  else if (!(InUnit(partial_scan.min_kept) && partial_scan.min_kept <= partial_scan.max_kept && partial_scan.max_kept < 1)) p << "partial_scan.min_kept and max_kept must satisfy 0 <= min_kept <= max_kept < 1, got " << partial_scan.min_kept << " and " << partial_scan.max_kept;
  else if (!(std::isfinite(c.duration_s) && c.duration_s > 0)) p << "charging_burst.duration_s must be > 0, got " << c.duration_s;
  else if (!(std::isfinite(c.ramp_s) && c.ramp_s >= 0 && c.ramp_s <= 0.5 * c.duration_s)) p << "charging_burst.ramp_s must be in [0, duration_s / 2], got " << c.ramp_s;
  else if (!(std::isfinite(c.gain) && c.gain > -1)) p << "charging_burst.gain must be > -1, got " << c.gain;
  else if (!std::isfinite(c.offset_counts)) p << "charging_burst.offset_counts must be finite, got " << c.offset_counts;
  else if (!(std::isfinite(c.blob_counts) && c.blob_counts >= 0)) p << "charging_burst.blob_counts must be >= 0, got " << c.blob_counts;
  else if (!(std::isfinite(c.blob_radius_px) && c.blob_radius_px > 0)) p << "charging_burst.blob_radius_px must be > 0, got " << c.blob_radius_px;
  else if (!(std::isfinite(beam_blanked.noise_counts) && beam_blanked.noise_counts >= 0)) p << "beam_blanked.noise_counts must be >= 0, got " << beam_blanked.noise_counts;
  return p.str();
}

FaultInjectingController::FaultInjectingController(ScanController& inner, ScanFaultOptions options)
    : inner_(inner), options_(std::move(options)) {
  const std::string problem = options_.Problem();
  SEMVIS_CHECK(problem.empty(), "scan fault options: " << problem);
}

bool FaultInjectingController::Fires(ScanFaultKind kind) const {
  for (const ScheduledScanFault& s : options_.schedule) {
    if (s.scan == scan_index_ && s.kind == kind) return true;
  }
  const double p = options_.Probability(kind);
  if (p <= 0) return false;
  PixelRng rng(PixelRng::Key(options_.seed, scan_index_, Index(kind), kFireStream));
  return rng.Uniform() < p;
}

void FaultInjectingController::ApplyChargingBurst(const ScanRequest& request, ScanResult* result) {
  const ChargingBurstFault& c = options_.charging_burst;
  if (burst_active_ && result->start_s > burst_.start_s + c.duration_s) burst_active_ = false;
  if (!burst_active_ && Fires(ScanFaultKind::kChargingBurst)) {
    PixelRng rng(PixelRng::Key(options_.seed, scan_index_, Index(ScanFaultKind::kChargingBurst),
                               kParameterStream));
    burst_active_ = true;
    burst_.start_s = result->start_s;
    burst_.centre_x = request.field_origin_x + rng.Uniform() * request.step * request.image_width;
    burst_.centre_y = request.field_origin_y + rng.Uniform() * request.step * request.image_height;
  }
  if (!burst_active_) return;
  std::vector<double> envelope(result->lines.size());
  bool touched = false;
  for (std::size_t i = 0; i < envelope.size(); ++i) {
    const ScanLine& line = result->lines[i];
    const double t = line.start_s + 0.5 * (line.u_end - line.u_begin) * line.dwell_s;
    envelope[i] = BurstEnvelope(t - burst_.start_s, c);
    touched = touched || envelope[i] > 0;
  }
  if (!touched) return;
  last_injected_.push_back(ScanFaultKind::kChargingBurst);
  const GreyScale scale(result->bit_depth);
  const double black = options_.black_level_counts * scale.per_count;
  const double inv_two_sigma2 = 0.5 / (c.blob_radius_px * c.blob_radius_px);
  const Image<std::int32_t> last_line = LastLines(*result);
  for (int v = 0; v < result->image.height(); ++v) {
    const double dy = request.field_origin_y + static_cast<double>(request.step) * v - burst_.centre_y;
    for (int u = 0; u < result->image.width(); ++u) {
      const std::int32_t line = last_line(u, v);
      if (line < 0 || !result->mask(u, v) || envelope[line] == 0) continue;
      const double e = envelope[line];
      const double dx = request.field_origin_x + static_cast<double>(request.step) * u - burst_.centre_x;
      const double blob = c.blob_counts > 0 ? c.blob_counts * std::exp(-(dx * dx + dy * dy) * inv_two_sigma2) : 0.0;
      const double g = result->image(u, v);
      result->image(u, v) =
          scale.Round(black + (g - black) * (1 + c.gain * e) + (c.offset_counts + blob) * scale.per_count * e);
    }
  }
}

ScanResult FaultInjectingController::Scan(const ScanRequest& request) {
  ScanResult result = inner_.Scan(request);
  last_injected_.clear();
  if (!options_.Enabled()) {
    ++scan_index_;
    return result;
  }
  if (Fires(ScanFaultKind::kBeamBlanked)) {
    BlankBeam(options_, scan_index_, &result);
    last_injected_.push_back(ScanFaultKind::kBeamBlanked);
  }
  ApplyChargingBurst(request, &result);

  const std::size_t count = result.lines.size();
  std::vector<bool> lost(count, false);
  auto lose = [&](const std::vector<bool>& these) {
    for (std::size_t i = 0; i < count; ++i) lost[i] = lost[i] || these[i];
  };
  auto parameters = [&](ScanFaultKind kind) {
    return PixelRng(PixelRng::Key(options_.seed, scan_index_, Index(kind), kParameterStream));
  };
  if (Fires(ScanFaultKind::kDroppedLines)) {
    PixelRng rng = parameters(ScanFaultKind::kDroppedLines);
    const std::vector<bool> dropped = DroppedLines(options_.dropped_lines, count, &rng);
    lose(dropped);
    last_injected_.push_back(ScanFaultKind::kDroppedLines);
    Report("dropped_lines: " + std::to_string(CountTrue(dropped)) + " of " + std::to_string(count) +
               " lines lost",
           &result);
  }
  if (Fires(ScanFaultKind::kRegionTimeout)) {
    PixelRng rng = parameters(ScanFaultKind::kRegionTimeout);
    const int regions = static_cast<int>(request.regions.size());
    const int region = std::min(regions - 1, static_cast<int>(rng.Uniform() * regions));
    std::vector<bool> timed_out(count, false);
    for (std::size_t i = 0; i < count; ++i) timed_out[i] = result.lines[i].region == region;
    lose(timed_out);
    if (options_.region_timeout.timeout_s > 0) inner_.WaitUntil(inner_.now_s() + options_.region_timeout.timeout_s);
    last_injected_.push_back(ScanFaultKind::kRegionTimeout);
    std::ostringstream what;
    what << "region_timeout: regions[" << region << "] of " << regions << " timed out after "
         << options_.region_timeout.timeout_s * 1e3 << " ms";
    Report(what.str(), &result);
  }
  if (Fires(ScanFaultKind::kPartialScan)) {
    PixelRng rng = parameters(ScanFaultKind::kPartialScan);
    const PartialScanFault& f = options_.partial_scan;
    const auto arrived = static_cast<std::size_t>((f.min_kept + rng.Uniform() * (f.max_kept - f.min_kept)) * count);
    std::vector<bool> aborted(count, false);
    std::fill(aborted.begin() + std::min(arrived, count), aborted.end(), true);
    lose(aborted);
    last_injected_.push_back(ScanFaultKind::kPartialScan);
    Report("partial_scan: aborted after " + std::to_string(arrived) + " of " + std::to_string(count) + " lines",
           &result);
  }
  if (CountTrue(lost) > 0) RemoveLines(lost, LastLines(result), &result);
  ++scan_index_;
  return result;
}

}  // namespace semvis
