#include "semvis/microscope/sem_metadata.h"

#include <charconv>
#include <cstdint>
#include <limits>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numbers>
#include <utility>
#include <vector>

namespace semvis {
namespace internal {
namespace {

std::string_view Trim(std::string_view s) {
  const auto is_space = [](char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\0';
  };
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

// RFC 3629, as nlohmann::json checks it when dumping: no overlong forms, no surrogates
// (ED A0..BF), nothing above U+10FFFF (F4 90..). A looser test let "\xF4\xAC\x86\x8C" through,
// and dumping the metadata then threw (found by fuzz/sem_metadata_fuzzer).
bool IsValidUtf8(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    int extra = 0;
    unsigned char low = 0x80, high = 0xBF;  // range of the byte after c
    if (c >= 0xC2 && c <= 0xDF) {
      extra = 1;
    } else if (c >= 0xE0 && c <= 0xEF) {
      extra = 2;
      if (c == 0xE0) low = 0xA0;
      if (c == 0xED) high = 0x9F;
    } else if (c >= 0xF0 && c <= 0xF4) {
      extra = 3;
      if (c == 0xF0) low = 0x90;
      if (c == 0xF4) high = 0x8F;
    } else if (c >= 0x80) {
      return false;
    }
    if (i + extra >= s.size() && extra > 0) return false;
    for (int k = 1; k <= extra; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if (d < (k == 1 ? low : 0x80) || d > (k == 1 ? high : 0xBF)) return false;
    }
    i += extra + 1;
  }
  return true;
}

// Unit spelling normalized: micro signs -> "u", degree sign -> "deg", spaces dropped.
std::string NormalizeUnit(std::string_view unit) {
  std::string out;
  for (std::size_t i = 0; i < unit.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(unit[i]);
    if (c == ' ' || c == '\t') continue;
    if (i + 1 < unit.size()) {
      const unsigned char d = static_cast<unsigned char>(unit[i + 1]);
      if ((c == 0xC2 && d == 0xB5) || (c == 0xCE && d == 0xBC)) {  // micro sign, Greek mu
        out += 'u';
        ++i;
        continue;
      }
      if (c == 0xC2 && d == 0xB0) {  // degree sign
        out += "deg";
        ++i;
        continue;
      }
    }
    out += static_cast<char>(c);
  }
  return out;
}

// value_si = value * multiply / divide; powers of ten below one are divisions, so that
// "6.2 mm" gives the double nearest 0.0062 (6.2 * 1e-3 would not).
struct Scale {
  double multiply = 1;
  double divide = 1;
};

std::optional<Scale> UnitScale(const std::string& unit, Quantity quantity) {
  struct Entry {
    const char* unit;
    Scale scale;
  };
  static const std::vector<Entry> kLength = {
      {"m", {}}, {"mm", {1, 1e3}}, {"um", {1, 1e6}}, {"nm", {1, 1e9}}, {"pm", {1, 1e12}}};
  static const std::vector<Entry> kTime = {
      {"s", {}},           {"sec", {}},         {"secs", {}},     {"Secs", {}},
      {"ms", {1, 1e3}},    {"us", {1, 1e6}},    {"ns", {1, 1e9}}, {"min", {60, 1}},
      {"mins", {60, 1}},   {"Mins", {60, 1}}};
  static const std::vector<Entry> kAngle = {{"rad", {}},
                                            {"mrad", {1, 1e3}},
                                            {"urad", {1, 1e6}},
                                            {"deg", {std::numbers::pi, 180}}};
  static const std::vector<Entry> kEnergy = {{"V", {}},          {"eV", {}},
                                             {"kV", {1e3, 1}},   {"KV", {1e3, 1}},
                                             {"keV", {1e3, 1}},  {"MV", {1e6, 1}}};
  static const std::vector<Entry> kCurrent = {{"A", {}},           {"mA", {1, 1e3}},
                                              {"uA", {1, 1e6}},    {"nA", {1, 1e9}},
                                              {"pA", {1, 1e12}},   {"fA", {1, 1e15}}};
  static const std::vector<Entry> kMagnification = {
      {"X", {}},          {"x", {}},          {"KX", {1e3, 1}}, {"kX", {1e3, 1}},
      {"Kx", {1e3, 1}},   {"kx", {1e3, 1}},   {"MX", {1e6, 1}}};
  const std::vector<Entry>* table = nullptr;
  switch (quantity) {
    case Quantity::kLength: table = &kLength; break;
    case Quantity::kTime: table = &kTime; break;
    case Quantity::kAngle: table = &kAngle; break;
    case Quantity::kEnergy: table = &kEnergy; break;
    case Quantity::kCurrent: table = &kCurrent; break;
    case Quantity::kMagnification: table = &kMagnification; break;
  }
  // A bare number is SI (FEI writes plain SI values); for angles that means radians.
  if (unit.empty()) return Scale{};
  for (const Entry& e : *table) {
    if (unit == e.unit) return e.scale;
  }
  return std::nullopt;
}

}  // namespace

std::string ToUtf8(std::string_view text) {
  if (IsValidUtf8(text)) return std::string(text);
  std::string out;
  out.reserve(text.size() + text.size() / 8);
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c < 0x80) {
      out += ch;
    } else {
      out += static_cast<char>(0xC0 | (c >> 6));
      out += static_cast<char>(0x80 | (c & 0x3F));
    }
  }
  return out;
}

std::optional<double> ParseQuantity(std::string_view text, Quantity quantity) {
  if (const auto eq = text.find('='); eq != std::string_view::npos) text = text.substr(eq + 1);
  text = Trim(text);
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  double value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || !std::isfinite(value)) return std::nullopt;
  const std::string unit =
      NormalizeUnit(ToUtf8(Trim(std::string_view(end, text.data() + text.size() - end))));
  const std::optional<Scale> scale = UnitScale(unit, quantity);
  if (!scale) return std::nullopt;
  const double si = value * scale->multiply / scale->divide;  // "1e308 MV" overflows
  if (!std::isfinite(si)) return std::nullopt;
  return si;
}

}  // namespace internal

namespace {

using internal::Quantity;

std::string_view TrimView(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r' || s.front() == '\0')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\0')) {
    s.remove_suffix(1);
  }
  return s;
}

std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  std::size_t begin = 0;
  while (begin <= text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string_view::npos) end = text.size();
    lines.push_back(TrimView(text.substr(begin, end - begin)));
    begin = end + 1;
  }
  return lines;
}

// Zeiss keys: two or more capitals, '_', then capitals, digits and '_' ("AP_MAG", "DP_SEM").
bool IsZeissKey(std::string_view line) {
  const std::size_t underscore = line.find('_');
  if (underscore == std::string_view::npos || underscore < 2 || underscore + 1 >= line.size()) {
    return false;
  }
  for (char c : line) {
    if (!((c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_')) return false;
  }
  return true;
}

// "Signal A = SE2" -> "SE2"; "Date :8 Mar 2016" -> "8 Mar 2016".
std::string ValueText(std::string_view line) {
  std::size_t sep = line.find('=');
  if (sep == std::string_view::npos) sep = line.find(':');
  if (sep == std::string_view::npos) return std::string(TrimView(line));
  return std::string(TrimView(line.substr(sep + 1)));
}

const std::string* Find(const std::map<std::string, std::string>& raw, const std::string& key) {
  const auto it = raw.find(key);
  return it == raw.end() ? nullptr : &it->second;
}

// Every quantity but the stage tilt is a size, a time, an energy, a current or a
// magnification: positive where it is known. A 0 or negative value is as unusable as a
// malformed one (a pixel size of -5 nm would mirror the reconstruction).
bool Usable(double value, Quantity quantity) {
  return std::isfinite(value) && (quantity == Quantity::kAngle || value > 0);
}

// Sets `field` from the first key that parses to a usable value; others leave it unknown.
void SetFrom(double& field, const std::map<std::string, std::string>& raw,
             std::initializer_list<const char*> keys, Quantity quantity) {
  for (const char* key : keys) {
    if (const std::string* text = Find(raw, key)) {
      const std::optional<double> value = internal::ParseQuantity(*text, quantity);
      if (value && Usable(*value, quantity)) {
        field = *value;
        return;
      }
    }
  }
}

void SetText(std::string& field, const std::map<std::string, std::string>& raw,
             std::initializer_list<const char*> keys, bool zeiss) {
  for (const char* key : keys) {
    if (const std::string* text = Find(raw, key)) {
      std::string value = zeiss ? ValueText(*text) : std::string(TrimView(*text));
      if (!value.empty()) {
        field = std::move(value);
        return;
      }
    }
  }
}

// "Store resolution = 2048 * 1536" -> 2048.
std::optional<int> StoreWidth(const std::map<std::string, std::string>& raw) {
  const std::string* text = Find(raw, "DP_IMAGE_STORE");
  if (!text) return std::nullopt;
  const std::string value = ValueText(*text);
  int width = 0;
  const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), width);
  if (ec != std::errc() || width <= 0) return std::nullopt;
  const std::string_view rest = TrimView(std::string_view(end, value.data() + value.size() - end));
  if (rest.empty() || (rest.front() != '*' && rest.front() != 'x' && rest.front() != 'X')) {
    return std::nullopt;
  }
  return width;
}

}  // namespace

SemMetadata ParseZeissMetadata(std::string_view tag_text) {
  SemMetadata metadata;
  metadata.vendor = "zeiss";
  const std::string text = internal::ToUtf8(tag_text.substr(0, tag_text.find_last_not_of('\0') + 1));
  const std::vector<std::string_view> lines = SplitLines(text);
  for (std::size_t i = 0; i + 1 < lines.size(); ++i) {
    if (!IsZeissKey(lines[i])) continue;
    metadata.raw[std::string(lines[i])] = std::string(lines[i + 1]);
    ++i;
  }
  const auto& raw = metadata.raw;
  SetFrom(metadata.magnification, raw, {"AP_MAG"}, Quantity::kMagnification);
  SetFrom(metadata.working_distance_m, raw, {"AP_WD", "AP_FREE_WD"}, Quantity::kLength);
  SetFrom(metadata.hfw_m, raw, {"AP_WIDTH"}, Quantity::kLength);
  SetFrom(metadata.stage_tilt_rad, raw, {"AP_STAGE_AT_T"}, Quantity::kAngle);
  SetFrom(metadata.dwell_s, raw, {"DP_DWELL_TIME"}, Quantity::kTime);
  SetFrom(metadata.beam_energy_ev, raw, {"AP_ACTUALKV", "AP_MANUALKV"}, Quantity::kEnergy);
  SetFrom(metadata.beam_current_a, raw, {"AP_IPROBE"}, Quantity::kCurrent);
  SetText(metadata.detector, raw, {"DP_DETECTOR_CHANNEL", "DP_DETECTOR_TYPE"}, true);
  SetText(metadata.instrument, raw, {"DP_SEM"}, true);

  SetFrom(metadata.pixel_size_m, raw, {"AP_IMAGE_PIXEL_SIZE"}, Quantity::kLength);
  if (std::isnan(metadata.pixel_size_m)) {
    const std::optional<int> store_width = StoreWidth(raw);
    if (store_width && std::isfinite(metadata.hfw_m)) {
      metadata.pixel_size_m = metadata.hfw_m / *store_width;
    } else {
      SetFrom(metadata.pixel_size_m, raw, {"AP_PIXEL_SIZE"}, Quantity::kLength);
    }
  }
  return metadata;
}

SemMetadata ParseFeiMetadata(std::string_view ini_text) {
  SemMetadata metadata;
  metadata.vendor = "fei";
  const std::string text = internal::ToUtf8(ini_text.substr(0, ini_text.find_last_not_of('\0') + 1));
  std::string section;
  for (std::string_view line : SplitLines(text)) {
    if (line.empty() || line.front() == ';' || line.front() == '#') continue;
    if (line.front() == '[' && line.back() == ']') {
      section = std::string(TrimView(line.substr(1, line.size() - 2)));
      continue;
    }
    const std::size_t eq = line.find('=');
    if (eq == std::string_view::npos) continue;
    const std::string key = section + "." + std::string(TrimView(line.substr(0, eq)));
    metadata.raw[key] = std::string(TrimView(line.substr(eq + 1)));
  }
  const auto& raw = metadata.raw;
  SetFrom(metadata.pixel_size_m, raw, {"Scan.PixelWidth", "EScan.PixelWidth"}, Quantity::kLength);
  SetFrom(metadata.hfw_m, raw, {"EBeam.HFW", "Scan.HorFieldsize", "EScan.HorFieldsize"},
          Quantity::kLength);
  SetFrom(metadata.working_distance_m, raw, {"EBeam.WD", "Stage.WorkingDistance"},
          Quantity::kLength);
  SetFrom(metadata.stage_tilt_rad, raw, {"Stage.StageT"}, Quantity::kAngle);
  SetFrom(metadata.dwell_s, raw, {"Scan.Dwelltime", "EScan.Dwell"}, Quantity::kTime);
  SetFrom(metadata.beam_energy_ev, raw, {"Beam.HV", "EBeam.HV"}, Quantity::kEnergy);
  SetFrom(metadata.beam_current_a, raw, {"EBeam.BeamCurrent"}, Quantity::kCurrent);
  SetText(metadata.detector, raw, {"Detectors.Name"}, false);
  SetText(metadata.instrument, raw, {"System.SystemType"}, false);
  double canvas_width_m = SemMetadata::kUnknown;
  SetFrom(canvas_width_m, raw, {"Image.MagCanvasRealWidth"}, Quantity::kLength);
  if (std::isfinite(canvas_width_m) && metadata.hfw_m > 0 &&
      Usable(canvas_width_m / metadata.hfw_m, Quantity::kMagnification)) {
    metadata.magnification = canvas_width_m / metadata.hfw_m;
  }
  return metadata;
}

namespace {

nlohmann::json NumberOrNull(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr);
}

// Numbers that are not positive (the stage tilt: not finite) are skipped like wrong types.
void ReadNumber(const nlohmann::json& json, const char* key, double& field,
                Quantity quantity = Quantity::kLength) {
  const auto it = json.find(key);
  if (it != json.end() && it->is_number() && Usable(it->get<double>(), quantity)) {
    field = it->get<double>();
  }
}

void ReadString(const nlohmann::json& json, const char* key, std::string& field) {
  const auto it = json.find(key);
  if (it != json.end() && it->is_string()) field = it->get<std::string>();
}

void ReadInt(const nlohmann::json& json, const char* key, int& field) {
  const auto it = json.find(key);
  if (it != json.end() && it->is_number_integer() && it->get<std::int64_t>() >= 0 &&
      it->get<std::int64_t>() <= std::numeric_limits<int>::max()) {
    field = it->get<int>();
  }
}

}  // namespace

void to_json(nlohmann::json& json, const SemMetadata& m) {
  json = nlohmann::json::object();
  json["magnification"] = NumberOrNull(m.magnification);
  json["working_distance_m"] = NumberOrNull(m.working_distance_m);
  json["pixel_size_m"] = NumberOrNull(m.pixel_size_m);
  json["hfw_m"] = NumberOrNull(m.hfw_m);
  json["stage_tilt_rad"] = NumberOrNull(m.stage_tilt_rad);
  json["dwell_s"] = NumberOrNull(m.dwell_s);
  json["beam_energy_ev"] = NumberOrNull(m.beam_energy_ev);
  json["beam_current_a"] = NumberOrNull(m.beam_current_a);
  json["detector"] = m.detector;
  json["vendor"] = m.vendor;
  json["instrument"] = m.instrument;
  json["width"] = m.width;
  json["height"] = m.height;
  nlohmann::json raw = nlohmann::json::object();
  for (const auto& [key, value] : m.raw) raw[internal::ToUtf8(key)] = internal::ToUtf8(value);
  json["raw"] = std::move(raw);
}

void from_json(const nlohmann::json& json, SemMetadata& m) {
  m = SemMetadata{};
  if (!json.is_object()) return;
  ReadNumber(json, "magnification", m.magnification);
  ReadNumber(json, "working_distance_m", m.working_distance_m);
  ReadNumber(json, "pixel_size_m", m.pixel_size_m);
  ReadNumber(json, "hfw_m", m.hfw_m);
  ReadNumber(json, "stage_tilt_rad", m.stage_tilt_rad, Quantity::kAngle);
  ReadNumber(json, "dwell_s", m.dwell_s);
  ReadNumber(json, "beam_energy_ev", m.beam_energy_ev);
  ReadNumber(json, "beam_current_a", m.beam_current_a);
  ReadString(json, "detector", m.detector);
  ReadString(json, "vendor", m.vendor);
  ReadString(json, "instrument", m.instrument);
  ReadInt(json, "width", m.width);
  ReadInt(json, "height", m.height);
  const auto raw = json.find("raw");
  if (raw != json.end() && raw->is_object()) {
    for (const auto& [key, value] : raw->items()) {
      if (value.is_string()) m.raw[key] = value.get<std::string>();
    }
  }
}

}  // namespace semvis
