// Instrument metadata of one SEM image, as read from a vendor file or set by a back-end.
//
// All quantities in SI units (metres, seconds, radians, electron-volts for the beam energy,
// amperes); NaN or an empty string means "unknown". `raw` keeps every vendor key/value exactly
// as read (for Zeiss: "AP_MAG" -> "Mag = 1.00 K X"), so nothing is lost when a value cannot be
// parsed.
#pragma once

#include <limits>
#include <map>
#include <string>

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
  std::map<std::string, std::string> raw;  // every vendor key/value as read
};

}  // namespace semvis
