// `semvis info FILE`: the image size and the instrument metadata of an SEM image file
// (Zeiss, FEI/Thermo or our own TIFF metadata; see microscope/sem_tiff.h) as one JSON object,
// SI units, unknown values null.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/microscope/sem_tiff.h"

namespace semvis::apps {
namespace {

nlohmann::json NumberOrNull(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

nlohmann::json TextOrNull(const std::string& s) {
  return s.empty() ? nlohmann::json(nullptr) : nlohmann::json(s);
}

}  // namespace

int RunInfo(int argc, char** argv) {
  CLI::App app("Image size and instrument metadata of an SEM image file, as JSON", "semvis info");
  std::string file;
  bool raw = false;
  app.add_option("FILE", file, "image file (TIFF with SEM metadata, PNG, JPEG, ...)")->required();
  app.add_flag("--raw", raw, "also print every vendor key/value as read");
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  const SemImage image = ReadSemImage(file);
  const SemMetadata& m = image.metadata;
  nlohmann::json out;
  out["file"] = file;
  out["width"] = image.pixels.width();
  out["height"] = image.pixels.height();
  out["bit_depth"] = image.bit_depth;
  out["vendor"] = TextOrNull(m.vendor);
  out["instrument"] = TextOrNull(m.instrument);
  out["magnification"] = NumberOrNull(m.magnification);
  out["working_distance_m"] = NumberOrNull(m.working_distance_m);
  out["pixel_size_m"] = NumberOrNull(m.pixel_size_m);
  out["hfw_m"] = NumberOrNull(m.hfw_m);
  out["stage_tilt_rad"] = NumberOrNull(m.stage_tilt_rad);
  out["dwell_s"] = NumberOrNull(m.dwell_s);
  out["beam_energy_ev"] = NumberOrNull(m.beam_energy_ev);
  out["beam_current_a"] = NumberOrNull(m.beam_current_a);
  out["detector"] = TextOrNull(m.detector);
  if (raw) out["raw"] = m.raw;
  std::printf("%s\n", out.dump(2).c_str());
  return kExitOk;
}

}  // namespace semvis::apps
