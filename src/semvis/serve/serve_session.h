// The session behind `semvis serve` (issue 18): a live loop on the simulated SEM through
// live/live_session.h, built exactly as `semvis live` builds it (so the page and the CLI give
// the same poses on the same scenario and seed), or a replay of image files through the code
// path of `semvis track` (microscope/replay.h, Tracker::Track with the frames' line times).
//
// A runner thread steps the loop while the session runs; each step publishes a Snapshot: the
// state JSON of docs/viewer.md, the overlay PNG (encoded at once, so that a client's fetch after
// the push is a copy) and the wall time at which the scan ended. The simulated SEM scans in real
// time by default (`speed` 1: a scan returns when its simulated end is reached on the wall
// clock, as an instrument's would), so frame rates on the page are those of the instrument.
//
// Control (Control, the JSON of POST /api/control) changes the session between steps. ROI on/off
// and load_model restart the loop (a new LiveSession on the same microscope and clock) from
// the current poses; reset_pose sets the body's pose in the running loop (LiveSession::ResetPose:
// a new start for that body, the next scan a full frame). A bad value
// changes nothing and returns the reason.
//
// Memory stays flat over long sessions: the poses and frames lines are spooled to files in a
// private temporary folder (removed by the destructor) and `save` copies them.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/live/live_session.h"
#include "semvis/microscope/scenario.h"
#include "semvis/track/constraints.h"
#include "semvis/track/tracker.h"

namespace semvis {

struct ServeSessionOptions {
  // The loop's options (roi, target_hz, charge_compute, tracker, ...); duration_s is unused:
  // a served session runs until it is paused or the server stops.
  LiveOptions live = LiveOptions::Default();
  double speed = 1.0;            // simulated seconds per wall second; 0: as fast as possible
  std::filesystem::path data_dir = ".";  // `save` folders and `load_model` files are relative to it
  std::string Problem() const;   // empty when valid, else the field and its value
};

// The files of a replay (`semvis serve --replay`), as `semvis track` takes them.
struct ReplayInput {
  std::vector<std::filesystem::path> images;  // in order; each may have a FRAME_lines.json sidecar
  Camera camera;
  std::vector<std::filesystem::path> models;  // STL, one per body
  std::vector<SE3> initial_camera_from_model;
  TrackerOptions tracker;
};

// One published step. Immutable once published; shared with the clients that read it.
struct ServeSnapshot {
  std::uint64_t sequence = 0;    // 0: before the first step
  int frame = -1;
  std::string state_json;        // GET /api/state
  std::string event_json;        // the SSE data: state + "scan_end_ms", "frame_url"
  std::string overlay_png;       // GET /api/frame.png (empty before the first step)
  double scan_end_ms = 0.0;      // system clock, ms since the epoch
};

class ServeSession {
 public:
  // The scenario's simulated SEM (with its fault injector when it asks for faults) and a live
  // loop from the true poses at the first scan's mid time, as `semvis live`. Throws
  // InvalidArgument for bad options, a scenario without bodies or a body outside the field.
  static std::unique_ptr<ServeSession> Simulated(const Scenario& scenario, std::string scenario_path,
                                                 const ServeSessionOptions& options,
                                                 const ConstraintSet& constraints = {});
  // Throws IoError for images or models that cannot be read, InvalidArgument for an image of
  // another size than the camera, a model count different from the pose count, bad options.
  static std::unique_ptr<ServeSession> Replay(ReplayInput input, const ServeSessionOptions& options);
  ~ServeSession();
  ServeSession(const ServeSession&) = delete;
  ServeSession& operator=(const ServeSession&) = delete;

  // POST /api/control: empty on success, else one line naming the field and the problem (the
  // session is unchanged). Thread-safe; waits for a step in progress.
  std::string Control(std::string_view json);
  bool running() const;
  void Start();
  void Pause();

  std::shared_ptr<const ServeSnapshot> Latest() const;
  // Waits until a snapshot with a sequence above `after` is published, the timeout passes, or
  // the session is closed; returns the latest.
  std::shared_ptr<const ServeSnapshot> WaitNewer(std::uint64_t after, std::chrono::milliseconds timeout) const;
  // The latest image as a plain grey PNG (GET /api/frame.png?raw=1); empty before the first step.
  std::string RawPng() const;
  // The current state JSON (GET /api/state: running may have changed since the snapshot).
  std::string StateJson() const;
  // Stops the runner; WaitNewer returns at once afterwards.
  void Close();
  bool closed() const;

  struct Impl;  // serve_session.cc

 private:
  explicit ServeSession(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace semvis
