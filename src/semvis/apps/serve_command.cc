// `semvis serve`: the live viewer (issue 18; docs/viewer.md). A session on the simulated SEM
// (--scenario, the library code of `semvis live`) or over image files (--replay, the code path
// of `semvis track`), and/or a reconstruction (--open), behind an HTTP server on loopback; with
// --bind elsewhere a token printed at start guards every request. Runs until SIGINT/SIGTERM.
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <optional>
#include <thread>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/camera/camera_io.h"
#include "semvis/core/check.h"
#include "semvis/microscope/replay.h"
#include "semvis/microscope/scenario.h"
#include "semvis/serve/recon_browser.h"
#include "semvis/serve/serve_session.h"
#include "semvis/serve/server.h"
#include "semvis/serve/token.h"
#include "semvis/track/tracker_io.h"

namespace semvis::apps {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

// --replay takes image files, or one folder of them (ListImageFiles: an error when it has none).
std::vector<std::filesystem::path> ReplayFiles(const std::vector<std::string>& args) {
  if (args.size() == 1 && std::filesystem::is_directory(args[0])) return ListImageFiles(args[0]);
  std::vector<std::filesystem::path> files;
  for (const std::string& a : args) {
    SEMVIS_CHECK_IO(std::filesystem::is_regular_file(a), "--replay " << a << ": no such image file");
    files.emplace_back(a);
  }
  return files;
}

}  // namespace

int RunServe(int argc, char** argv) {
  CLI::App app("The live viewer: a tracking session (simulated or replayed) and a reconstruction in the "
               "browser, with a REST API and a Server-Sent-Events stream (docs/viewer.md)",
               "semvis serve");
  ViewerServerOptions server;
  ServeSessionOptions session_options;
  std::string scenario_path, open_dir, options_path, camera_path, web_root, data_dir = ".";
  std::vector<std::string> replay, models, inits;
  bool roi = false, start = false, no_compute_time = false;
  double target_hz = 0.0, full_frame_period_s = 0.0;
  std::optional<std::uint64_t> seed;
  app.add_option("--port", server.port, "TCP port (0: any free port)")->capture_default_str();
  app.add_option("--bind", server.bind, "address to listen on; other than loopback, a token is required")
      ->capture_default_str();
  app.add_option("--scenario", scenario_path, "scenario JSON: a live session on the simulated SEM (as semvis live)");
  app.add_option("--replay", replay, "image files (or one folder) to track as semvis track does");
  app.add_option("--model", models, "--replay: STL model of a body (repeat)");
  app.add_option("--init", inits, "--replay: pose JSON of each body at the first image");
  app.add_option("--camera", camera_path, "--replay: camera JSON");
  app.add_option("--open", open_dir, "a semvis reconstruct output folder for the 3D browser");
  app.add_flag("--roi", roi, "start in region-of-interest mode (sec. 4.6)");
  app.add_option("--target-hz", target_hz, "ROI: frame rate to plan for (0: fixed lambda)")->capture_default_str();
  app.add_option("--full-frame-period", full_frame_period_s, "ROI: a full frame at least this often (s; 0: never)")
      ->capture_default_str();
  app.add_option("--seed", seed, "noise seed (overrides the scenario)");
  app.add_option("--options", options_path, "tracker options JSON (tracker_io.h)");
  app.add_flag("--no-compute-time", no_compute_time,
               "do not charge the host's compute time to the simulated clock (deterministic, as semvis live's flag)");
  app.add_option("--speed", session_options.speed, "simulated seconds per wall second (0: as fast as possible)")
      ->capture_default_str();
  app.add_flag("--start", start, "start the session at once (default: paused until start or step)");
  app.add_option("--data-dir", data_dir, "folder that save writes into and load_model reads from")->capture_default_str();
  app.add_option("--web-root", web_root, "the page's folder (default: share/semvis/web or the source tree's web/)");
  app.add_flag("--pause-on-disconnect", server.pause_on_disconnect,
               "pause the session when the last page disconnects (default: it continues)");
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  SEMVIS_CHECK(scenario_path.empty() || replay.empty(), "give --scenario or --replay, not both");
  SEMVIS_CHECK(!scenario_path.empty() || !replay.empty() || !open_dir.empty(),
               "nothing to serve: give --scenario, --replay or --open");
  SEMVIS_CHECK(std::isfinite(target_hz) && target_hz >= 0, "--target-hz " << target_hz << ": need >= 0, finite");
  SEMVIS_CHECK(target_hz == 0 || roi, "--target-hz needs --roi");
  SEMVIS_CHECK(std::isfinite(session_options.speed) && session_options.speed >= 0,
               "--speed " << session_options.speed << ": need >= 0, finite");
  SEMVIS_CHECK_IO(std::filesystem::is_directory(data_dir), "--data-dir " << data_dir << ": not a folder");
  server.web_root = web_root.empty() ? DefaultWebRoot("/proc/self/exe") : std::filesystem::path(web_root);
  SEMVIS_CHECK_IO(std::filesystem::is_directory(server.web_root), "--web-root " << server.web_root.string() << ": not a folder");
  if (!IsLoopbackAddress(server.bind)) server.token = RandomToken();

  LiveOptions& live = session_options.live;
  if (!options_path.empty()) live.tracker = ReadTrackerOptions(options_path, live.tracker);
  live.planner = RegionPlannerOptions::FromTracker(live.tracker);
  live.roi = roi;
  live.target_hz = target_hz;
  live.full_frame_period_s = full_frame_period_s;
  live.charge_compute = !no_compute_time;
  session_options.data_dir = data_dir;

  std::unique_ptr<ServeSession> session;
  if (!scenario_path.empty()) {
    ScenarioOverrides overrides;
    overrides.seed = seed;
    Scenario scenario = ReadScenario(scenario_path, overrides);
    if (seed) scenario.faults.seed = *seed;
    SEMVIS_CHECK(!scenario.scene.bodies.empty(), scenario_path << ": no bodies to track");
    session = ServeSession::Simulated(scenario, scenario_path, session_options);
  } else if (!replay.empty()) {
    ReplayInput input;
    input.images = ReplayFiles(replay);  // first: a folder without images is the error to report
    SEMVIS_CHECK(!camera_path.empty(), "--replay needs --camera");
    SEMVIS_CHECK(!models.empty() && models.size() == inits.size(),
                 "--replay needs one --model and one --init per body (" << models.size() << " and " << inits.size() << ")");
    input.camera = ReadCameraFile(camera_path);
    for (const std::string& m : models) input.models.emplace_back(m);
    for (const std::string& i : inits) input.initial_camera_from_model.push_back(ReadPoseFile(i));
    // `semvis track`'s options: its defaults, or the same --options file.
    input.tracker = options_path.empty() ? TrackerOptions{} : ReadTrackerOptions(options_path);
    session = ServeSession::Replay(std::move(input), session_options);
  }
  std::optional<ReconFolder> recon;
  if (!open_dir.empty()) recon.emplace(open_dir);

  ViewerServer viewer(server, session.get(), recon ? &*recon : nullptr);
  const int port = viewer.Start();
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::printf("serving http://%s:%d/%s\n", server.bind.c_str(), port,
              server.token.empty() ? "" : ("?token=" + server.token).c_str());
  if (!server.token.empty()) std::printf("token: %s (required on every request)\n", server.token.c_str());
  std::fflush(stdout);
  if (session && start) session->Start();
  while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  viewer.Stop();
  if (session) session->Close();
  return kExitOk;
}

}  // namespace semvis::apps
