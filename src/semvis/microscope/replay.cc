#include "semvis/microscope/replay.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <system_error>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/microscope/timing.h"

namespace semvis {

std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& folder) {
  std::error_code ec;
  SEMVIS_CHECK_IO(std::filesystem::is_directory(folder, ec),
                  folder.string() << ": no such folder");
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
    if (!entry.is_regular_file()) continue;
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (ext == ".tif" || ext == ".tiff" || ext == ".png" || ext == ".jpg" || ext == ".jpeg" ||
        ext == ".pgm" || ext == ".bmp") {
      files.push_back(entry.path());
    }
  }
  SEMVIS_CHECK_IO(!ec, folder.string() << ": cannot list (" << ec.message() << ")");
  SEMVIS_CHECK_IO(!files.empty(), folder.string() << ": no image files");
  std::sort(files.begin(), files.end(),
            [](const auto& a, const auto& b) { return a.filename() < b.filename(); });
  return files;
}

bool ReplayController::Options::Check() const {
  ScanCapabilities c = capabilities;
  if (c.field_size <= 0) c.field_size = 1;
  return c.Check() && std::isfinite(start_s);
}

ReplayController::ReplayController(std::vector<std::filesystem::path> files, Options options)
    : files_(std::move(files)), options_(std::move(options)) {
  SEMVIS_CHECK(!files_.empty(), "replay: no image files given");
  SEMVIS_CHECK(options_.Check(), "replay: invalid options (capabilities or start_s)");
  capabilities_ = options_.capabilities;
  if (capabilities_.field_size <= 0) {
    const SemImage first = ReadSemImage(files_.front());
    capabilities_.field_size = std::max(first.pixels.width(), first.pixels.height());
  }
  clock_s_ = options_.start_s;
}

ReplayController ReplayController::FromFolder(const std::filesystem::path& folder,
                                              Options options) {
  return ReplayController(ListImageFiles(folder), std::move(options));
}

ScanResult ReplayController::Scan(const ScanRequest& request) {
  CheckRequest(request);
  if (options_.loop && next_ >= files_.size()) next_ = 0;
  SEMVIS_CHECK_RUNTIME(next_ < files_.size(),
                       "replay: all " << files_.size() << " frames used");
  const std::filesystem::path& path = files_[next_];
  SemImage frame = ReadSemImage(path);
  const long last_x = request.field_origin_x + static_cast<long>(request.step) * (request.image_width - 1);
  const long last_y = request.field_origin_y + static_cast<long>(request.step) * (request.image_height - 1);
  SEMVIS_CHECK(last_x < frame.pixels.width() && last_y < frame.pixels.height(),
               "replay: the request's image grid reaches frame pixel (" << last_x << ", " << last_y
                   << ") outside " << path.string() << " (" << frame.pixels.width() << "x"
                   << frame.pixels.height() << ")");
  ++next_;

  ScanResult result;
  result.image.Resize(request.image_width, request.image_height, 0);
  result.mask.Resize(request.image_width, request.image_height, 0);
  result.bit_depth = frame.bit_depth;
  result.start_s = clock_s_;
  result.duration_s = EstimateDuration(request);
  result.lines = ScheduleLines(request, capabilities_, clock_s_);
  for (const ScanLine& line : result.lines) {
    const int y = request.field_origin_y + request.step * line.v;
    const std::uint16_t* src = frame.pixels.row(y);
    std::uint16_t* dst = result.image.row(line.v);
    std::uint8_t* mask = result.mask.row(line.v);
    for (int u = line.u_begin; u < line.u_end; ++u) {
      dst[u] = src[request.field_origin_x + request.step * u];
      mask[u] = 1;
    }
  }
  clock_s_ += result.duration_s;

  result.metadata = std::move(frame.metadata);
  result.metadata.width = request.image_width;
  result.metadata.height = request.image_height;
  result.metadata.pixel_size_m *= request.step;
  result.metadata.dwell_s = QuantizeDwell(request.regions.front().dwell_s);
  return result;
}

std::optional<FrameTimes> ReadFrameTimes(const std::filesystem::path& image_file, int height) {
  std::filesystem::path sidecar = image_file;
  sidecar.replace_filename(image_file.stem().string() + "_lines.json");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(sidecar, ec)) return std::nullopt;
  const std::string name = sidecar.string();
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(ReadFile(sidecar, 64u << 20));
  } catch (const nlohmann::json::exception& e) {
    SEMVIS_CHECK_IO(false, name << ": not valid JSON: " << e.what());
  }
  auto number = [&](const nlohmann::json& v, const char* what) {
    SEMVIS_CHECK_IO(v.is_number() && std::isfinite(v.get<double>()), name << ": " << what << ": expected a finite number");
    return v.get<double>();
  };
  SEMVIS_CHECK_IO(doc.is_object() && doc.contains("start_s") && doc.contains("duration_s") &&
                      doc.contains("lines") && doc["lines"].is_array(),
                  name << ": expected \"start_s\", \"duration_s\" and \"lines\"");
  FrameTimes times;
  times.mid_s = number(doc["start_s"], "start_s") + 0.5 * number(doc["duration_s"], "duration_s");
  times.row_times_s.assign(height, std::numeric_limits<double>::quiet_NaN());
  for (const nlohmann::json& line : doc["lines"]) {
    // [region, v, u_begin, u_end, start_s, dwell_s]
    SEMVIS_CHECK_IO(line.is_array() && line.size() == 6, name << ": a line must be [region, v, u_begin, u_end, start_s, dwell_s]");
    const double v = number(line[1], "lines[].v");
    SEMVIS_CHECK_IO(v >= 0 && v < height && v == std::floor(v), name << ": line row " << v << " outside the image's " << height << " rows");
    double& t = times.row_times_s[static_cast<int>(v)];
    if (std::isfinite(t)) continue;
    const double width = number(line[3], "lines[].u_end") - number(line[2], "lines[].u_begin");
    t = number(line[4], "lines[].start_s") + 0.5 * width * number(line[5], "lines[].dwell_s");
  }
  return times;
}

}  // namespace semvis
