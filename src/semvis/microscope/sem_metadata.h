// Instrument metadata of one SEM image, as read from a vendor file or set by a back-end.
//
// All quantities in SI units (metres, seconds, radians, electron-volts for the beam energy,
// amperes); NaN or an empty string means "unknown". A known value is finite, and positive for
// every field but stage_tilt_rad: the parsers leave a field unknown for a value that is not
// (a pixel size of 0 or -5 nm, 1e999 nm, "1e308 MV"). `raw` keeps every vendor key/value exactly
// as read (for Zeiss: "AP_MAG" -> "Mag = 1.00 K X"), so nothing is lost when a value cannot be
// parsed.
#pragma once

#include <limits>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <string_view>

namespace semvis {

struct SemMetadata {
  static constexpr double kUnknown = std::numeric_limits<double>::quiet_NaN();

  double magnification = kUnknown;       // the instrument's displayed magnification
  double working_distance_m = kUnknown;  // final lens to focal plane
  double pixel_size_m = kUnknown;        // of the stored image (one stored pixel, on the specimen)
  double hfw_m = kUnknown;               // horizontal field width of the scan, on the specimen
  double stage_tilt_rad = kUnknown;
  double dwell_s = kUnknown;             // per pixel
  double beam_energy_ev = kUnknown;      // accelerating voltage times e (EHT, HV)
  double beam_current_a = kUnknown;      // probe current
  std::string detector;                  // "SE2", "InLens", "ETD", ...
  std::string vendor;                    // "zeiss", "fei", "semvis", "" when unknown
  std::string instrument;                // model name when the file says it
  int width = 0;                         // stored image size in pixels (0 = unknown)
  int height = 0;
  std::map<std::string, std::string> raw;  // every vendor key/value as read (UTF-8)
};

// Zeiss SmartSEM block (TIFF tag 34118): a numeric preamble, then line pairs `AP_NAME` /
// `Label = value unit` (CR LF, Latin-1). raw: "AP_MAG" -> "Mag = 1.00 K X". Fields:
// AP_MAG, AP_WD, AP_WIDTH (hfw), AP_STAGE_AT_T, DP_DWELL_TIME, AP_ACTUALKV (else AP_MANUALKV,
// the EHT target), AP_IPROBE, DP_DETECTOR_CHANNEL, DP_SEM.
// Pixel size of the STORED image, first rule that applies:
//   1. AP_IMAGE_PIXEL_SIZE ("Image Pixel Size"), which Zeiss computes for the stored image;
//   2. AP_WIDTH / the width of DP_IMAGE_STORE ("Store resolution = 2048 * 1536");
//   3. AP_PIXEL_SIZE ("Pixel Size"), which belongs to the scan resolution and is right only
//      when the image was stored at that resolution.
// (The sample file: 55.82 nm by rule 1 = 114.3 um / 2048 by rule 2; "Pixel Size = 111.6 nm"
// is the 1024-wide scan's.) The stored image may be rotated (portrait), so neither rule uses
// the stored width in pixels.
SemMetadata ParseZeissMetadata(std::string_view tag_text);

// FEI / Thermo Fisher INI block (TIFF tag 34682), SI units. raw: "Scan.PixelWidth" -> "5e-09".
// Fields: [Scan] PixelWidth, Dwelltime, HorFieldsize; [EBeam] HFW (preferred over
// HorFieldsize), WD, BeamCurrent; [Stage] StageT (radians), WorkingDistance (when EBeam WD is
// absent); [Beam] HV (else [EBeam] HV), [Detectors] Name, [System] SystemType. FEI files hold
// no magnification; it is derived as [Image] MagCanvasRealWidth / HFW when that entry exists.
SemMetadata ParseFeiMetadata(std::string_view ini_text);

// Our own metadata, the object stored as {"semvis": {...}} in ImageDescription. Keys are the
// field names (magnification, working_distance_m, ...); unknown values are null. from_json
// skips values of the wrong type, so a damaged file loses only those fields.
void to_json(nlohmann::json& json, const SemMetadata& metadata);
void from_json(const nlohmann::json& json, SemMetadata& metadata);

namespace internal {

enum class Quantity { kLength, kTime, kAngle, kEnergy, kCurrent, kMagnification };

// "6.2 mm" -> 6.2e-3, "1.00 K X" -> 1000, "30.0 deg" (or the degree sign) -> 0.5236 rad,
// "1.00 kV" -> 1000 (eV); a bare number is taken as SI (FEI); the text may be a whole
// "Label = value unit" line (the part after the first "=" is parsed);
// nullopt when the number or the unit is not understood.
std::optional<double> ParseQuantity(std::string_view text, Quantity quantity);

// Text that is not valid UTF-8 is read as Latin-1 (the Zeiss block) and converted.
std::string ToUtf8(std::string_view text);

}  // namespace internal

}  // namespace semvis
