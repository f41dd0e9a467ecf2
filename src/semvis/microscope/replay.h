// Replay back-end: a ScanController over recorded image files (sec. 4.8 experiments can be
// re-run offline). The field is the stored frame: field address (x, y) is frame pixel (x, y),
// so a request's virtual pixel (u, v) is frame pixel (field_origin + step * (u, v)).
//
// Each Scan consumes the next file. Pixels of the requested regions are copied (a region
// request crops), the rest of the virtual image is 0 and the mask says which were scanned.
// Line times come from the timing model (timing.h) with the controller's capabilities, on a
// clock that starts at Options::start_s and advances by each request's duration. Metadata is
// the file's, except: width/height are the virtual image's, pixel_size_m is multiplied by
// `step`, dwell_s is the request's first region's (quantized) dwell, as used for the times.
// After the last file: with Options::loop the sequence starts again, otherwise Scan throws
// RuntimeError ("replay: all N frames used"); check AtEnd() to stop cleanly.
#pragma once

#include <filesystem>
#include <optional>
#include <vector>

#include "semvis/microscope/scan.h"

namespace semvis {

// The image files of a folder (.tif .tiff .png .jpg .jpeg .pgm .bmp, any case), sorted by
// name. Throws IoError when the folder is missing or holds none.
std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& folder);

// Scan times of a recorded frame, from its sidecar `FRAME_lines.json` (FRAME the image file's
// name without extension; written by `semvis simulate`): the frame's middle time and each
// row's dwell-centre time, NaN for rows no line scanned (the middle of a row's first line when
// regions scan it twice). std::nullopt when there is no sidecar; throws IoError naming the file
// for one that is unreadable, malformed, not finite, or of another height.
struct FrameTimes {
  double mid_s = 0.0;
  std::vector<double> row_times_s;
};
std::optional<FrameTimes> ReadFrameTimes(const std::filesystem::path& image_file, int height);

class ReplayController : public ScanController {
 public:
  struct Options {
    // DefaultCapabilities() timing; field_size <= 0 (the default): the first frame's larger side.
    ScanCapabilities capabilities = [] {
      ScanCapabilities c;
      c.field_size = 0;
      return c;
    }();
    bool loop = false;
    double start_s = 0;
    bool Check() const;
  };

  // Reads the first file (to size the field); throws IoError if it cannot be read and
  // InvalidArgument for an empty list or bad options.
  ReplayController(std::vector<std::filesystem::path> files, Options options);
  // All image files of a folder (ListImageFiles).
  static ReplayController FromFolder(const std::filesystem::path& folder, Options options);

  const ScanCapabilities& capabilities() const override { return capabilities_; }
  // Throws InvalidArgument for a bad request or one reaching outside the frame, IoError when
  // a file cannot be read, RuntimeError past the end without loop.
  ScanResult Scan(const ScanRequest& request) override;

  bool AtEnd() const { return !options_.loop && next_ >= files_.size(); }
  std::size_t frame_count() const { return files_.size(); }
  std::size_t next_frame() const { return next_; }  // index of the file the next Scan reads
  double clock_s() const { return clock_s_; }

 private:
  std::vector<std::filesystem::path> files_;
  Options options_;
  ScanCapabilities capabilities_;
  std::size_t next_ = 0;
  double clock_s_ = 0;
};

}  // namespace semvis
