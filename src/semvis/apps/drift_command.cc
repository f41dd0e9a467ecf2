// `semvis drift IMAGES... -o drift.json`: the drift of one field over a time series (thesis
// sec. 3.5, Fig. 3.13; calib/drift.h): rate in px/min (and nm/min with the metadata's pixel
// size), linear or not, uniform over a tile grid or not, per-frame shifts; optionally the
// corrected frames. Frame times, first found: --times, --interval-s, per frame the line-time file
// that `semvis simulate` writes beside it (frame_NNNN_lines.json: start + duration / 2) or the
// acquisition time in its metadata (Zeiss date and time, to the second).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/drift.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/microscope/sem_tiff.h"

namespace semvis::apps {
namespace {

// The mid time of a frame from the line-time file `semvis simulate` writes beside it.
std::optional<double> SimulatorFrameTime(const std::filesystem::path& image) {
  std::filesystem::path lines = image;
  lines.replace_filename(image.stem().string() + "_lines.json");
  if (!std::filesystem::exists(lines)) return std::nullopt;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(lines, 1u << 28), nullptr, false);
  SEMVIS_CHECK(!j.is_discarded() && j.contains("start_s") && j["start_s"].is_number() &&
                   j.contains("duration_s") && j["duration_s"].is_number(),
               lines.string() << ": expected a JSON object with numbers start_s and duration_s");
  return j["start_s"].get<double>() + 0.5 * j["duration_s"].get<double>();
}

// Times of the frames and where they came from.
std::vector<double> FrameTimes(const std::vector<std::string>& files, const std::vector<SemMetadata>& metadata,
                               const std::vector<double>& given, std::optional<double> interval_s,
                               std::string* source) {
  const int n = static_cast<int>(files.size());
  if (!given.empty()) {
    SEMVIS_CHECK(static_cast<int>(given.size()) == n,
                 "--times: " << given.size() << " times for " << n << " images");
    *source = "given";
    return given;
  }
  std::vector<double> times;
  if (interval_s) {
    for (int k = 0; k < n; ++k) times.push_back(k * *interval_s);
    *source = "interval";
    return times;
  }
  bool all_line_files = true;
  for (std::size_t k = 0; k < files.size(); ++k) {
    std::optional<double> t = SimulatorFrameTime(files[k]);
    if (!t) {
      all_line_files = false;
      t = AcquisitionTimeS(metadata[k]);
    }
    SEMVIS_CHECK(t, files[k] << ": no frame time: give --interval-s or --times (no acquisition time in the "
                             << "metadata, no " << std::filesystem::path(files[k]).stem().string()
                             << "_lines.json beside it)");
    times.push_back(*t);
  }
  *source = all_line_files ? "line files" : "metadata";
  return times;
}

}  // namespace

int RunDrift(int argc, char** argv) {
  CLI::App app("Drift of one field over a time series by phase correlation: rate, linearity, "
               "uniformity over a tile grid, correction (thesis sec. 3.5)",
               "semvis drift");
  std::vector<std::string> files;
  std::vector<double> times;
  std::optional<double> interval_s, pixel_size_nm;
  std::string output, corrected_dir;
  DriftOptions options;
  int tiles = 4;
  app.add_option("IMAGES", files, "the frames, in time order (TIFF with SEM metadata, PNG, ...)")->required();
  app.add_option("-o,--output", output, "drift.json (written atomically)")->required();
  app.add_option("--interval-s", interval_s, "seconds between frames")->check(CLI::PositiveNumber);
  app.add_option("--times", times, "the frame times in seconds, one per image")->delimiter(',');
  app.add_option("--pixel-size-nm", pixel_size_nm, "pixel size at the specimen (default: the first image's metadata)")
      ->check(CLI::PositiveNumber);
  app.add_option("--tiles", tiles, "uniformity grid: N x N tiles")->check(CLI::Range(2, 64))->capture_default_str();
  app.add_option("--corrected", corrected_dir, "also write the corrected frames (TIFF) to this folder");
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  CheckOutputFile(output);
  if (!corrected_dir.empty()) CheckOutputFolder(corrected_dir);
  SEMVIS_CHECK(files.size() >= 3, "drift needs at least 3 images of one field, got " << files.size());

  std::vector<SemImage> images;
  std::vector<ImageU16> pixels;
  for (const std::string& f : files) {
    images.push_back(ReadSemImage(f));
    pixels.push_back(images.back().pixels);
  }
  std::vector<SemMetadata> metadata;
  for (const SemImage& image : images) metadata.push_back(image.metadata);
  std::string time_source;
  const std::vector<double> frame_times = FrameTimes(files, metadata, times, interval_s, &time_source);
  options.tiles_x = options.tiles_y = tiles;
  if (pixel_size_nm) {
    options.pixel_size_m = *pixel_size_nm * 1e-9;
  } else if (std::isfinite(images[0].metadata.pixel_size_m)) {
    options.pixel_size_m = images[0].metadata.pixel_size_m;
  }
  const DriftResult result = MeasureDrift(pixels, frame_times, options);

  nlohmann::json out = nlohmann::json::parse(DriftResultToJson(result));
  out["files"] = files;
  out["time_source"] = time_source;
  out["correction"] = result.uniform ? "translation" : "affine";
  WriteFileAtomic(output, out.dump(1) + "\n");
  if (!corrected_dir.empty()) {
    CreateDirectories(corrected_dir);
    for (std::size_t k = 0; k < files.size(); ++k) {
      const std::filesystem::path name = std::filesystem::path(files[k]).stem().string() + ".tif";
      WriteSemTiff(std::filesystem::path(corrected_dir) / name, CorrectDrift(pixels[k], result, static_cast<int>(k)),
                   images[k].metadata, images[k].bit_depth);
    }
  }
  auto or_null = [](const std::optional<double>& x) { return x ? nlohmann::json(*x) : nlohmann::json(nullptr); };
  const nlohmann::json summary = {{"output", output},
                                  {"frames", files.size()},
                                  {"time_source", time_source},
                                  {"rate_px_per_min", out["rate_px_per_min"]},
                                  {"speed_px_per_min", result.speed_px_per_min},
                                  {"speed_nm_per_min", or_null(result.speed_nm_per_min)},
                                  {"linear", result.linear},
                                  {"uniform", result.uniform},
                                  {"rotation_rad_per_min", result.rotation_rad_per_min},
                                  {"corrected", corrected_dir.empty() ? nlohmann::json(nullptr) : nlohmann::json(corrected_dir)}};
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
