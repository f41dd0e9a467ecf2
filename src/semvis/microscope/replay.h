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
#include <vector>

#include "semvis/microscope/scan.h"

namespace semvis {

// The image files of a folder (.tif .tiff .png .jpg .jpeg .pgm .bmp, any case), sorted by
// name. Throws IoError when the folder is missing or holds none.
std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& folder);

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
