// libFuzzer entry: the SEM metadata parsers on arbitrary text. The first byte picks Zeiss
// (tag 34118), FEI (tag 34682), our JSON (ImageDescription) or ParseQuantity. Every known
// value must be finite, and positive but for the stage tilt (sem_metadata.h); to_json ->
// dump -> parse -> from_json must give the metadata back. No exception is accepted.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string_view>

#include "semvis/microscope/sem_metadata.h"

namespace {

using semvis::SemMetadata;

void CheckValue(double value, bool positive) {
  if (std::isnan(value)) return;
  if (!std::isfinite(value) || (positive && !(value > 0))) __builtin_trap();
}

void CheckMetadata(const SemMetadata& m) {
  for (double v : {m.magnification, m.working_distance_m, m.pixel_size_m, m.hfw_m, m.dwell_s,
                   m.beam_energy_ev, m.beam_current_a}) {
    CheckValue(v, true);
  }
  CheckValue(m.stage_tilt_rad, false);
}

bool SameNumber(double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); }

void CheckRoundTrip(const SemMetadata& m) {
  const nlohmann::json json = m;
  const std::string text = json.dump(-1, ' ', /*ensure_ascii=*/true);
  const SemMetadata back = nlohmann::json::parse(text).get<SemMetadata>();
  const bool same =
      SameNumber(m.magnification, back.magnification) &&
      SameNumber(m.working_distance_m, back.working_distance_m) &&
      SameNumber(m.pixel_size_m, back.pixel_size_m) && SameNumber(m.hfw_m, back.hfw_m) &&
      SameNumber(m.stage_tilt_rad, back.stage_tilt_rad) && SameNumber(m.dwell_s, back.dwell_s) &&
      SameNumber(m.beam_energy_ev, back.beam_energy_ev) &&
      SameNumber(m.beam_current_a, back.beam_current_a) && m.detector == back.detector &&
      m.vendor == back.vendor && m.instrument == back.instrument && m.raw == back.raw;
  if (!same) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  SemMetadata metadata;
  switch (data[0] % 4) {
    case 0: metadata = semvis::ParseZeissMetadata(text); break;
    case 1: metadata = semvis::ParseFeiMetadata(text); break;
    case 2: {
      const nlohmann::json json = nlohmann::json::parse(text, nullptr, false);
      if (json.is_discarded()) return 0;
      metadata = json.get<SemMetadata>();
      break;
    }
    default: {
      const auto quantity = static_cast<semvis::internal::Quantity>((data[0] / 4) % 6);
      if (const auto value = semvis::internal::ParseQuantity(text, quantity)) {
        if (!std::isfinite(*value)) __builtin_trap();
      }
      return 0;
    }
  }
  CheckMetadata(metadata);
  CheckRoundTrip(metadata);
  return 0;
}
