#include "semvis/serve/serve_session.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>

#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/core/log.h"
#include "semvis/live/live_io.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/replay.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/serve/path_safety.h"
#include "semvis/serve/token.h"
#include "semvis/track/force_sensing.h"
#include "semvis/track/overlay.h"

namespace semvis {

std::string ServeSessionOptions::Problem() const {
  std::ostringstream s;
  if (!(speed >= 0) || !std::isfinite(speed)) s << "speed " << speed << " (need >= 0, finite)";
  const std::string live_problem = live.Problem();
  if (s.str().empty() && !live_problem.empty()) s << live_problem;
  return s.str();
}

namespace {

using Clock = std::chrono::steady_clock;
constexpr double kRadPerDeg = M_PI / 180.0;

double WallMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Between the loop and the microscope: forwards every call, keeps a copy of the last scan for
// the page, records when it ended on the wall clock, and with speed > 0 returns from Scan only
// when the scan's simulated end has come on the wall clock (an instrument's pace).
class PacedController : public ScanController {
 public:
  PacedController(ScanController& inner, double speed) : inner_(inner), speed_(speed) { Anchor(); }
  const ScanCapabilities& capabilities() const override { return inner_.capabilities(); }
  double QuantizeDwell(double dwell_s) const override { return inner_.QuantizeDwell(dwell_s); }
  double EstimateDuration(const ScanRequest& request) const override { return inner_.EstimateDuration(request); }
  double now_s() const override { return inner_.now_s(); }
  void WaitUntil(double t_s) override { inner_.WaitUntil(t_s); }
  ScanResult Scan(const ScanRequest& request) override {
    ScanResult result = inner_.Scan(request);
    if (speed_ > 0) {
      const auto due = anchor_wall_ + std::chrono::duration_cast<Clock::duration>(
                                          std::chrono::duration<double>((inner_.now_s() - anchor_sim_s_) / speed_));
      const auto now = Clock::now();
      if (due > now) {
        std::this_thread::sleep_for(due - now);
      } else if (now - due > std::chrono::seconds(1)) {
        Anchor();  // the host fell behind (a slow step): pace from here, do not catch up in a burst
      }
    }
    scan_end_ms_ = WallMs();
    last_image_ = result.image;
    last_mask_ = result.mask;
    return result;
  }
  // Restarts the pacing from now (after a pause the wall clock has moved on, the simulation not).
  void Anchor() {
    anchor_wall_ = Clock::now();
    anchor_sim_s_ = inner_.now_s();
  }
  double scan_end_ms() const { return scan_end_ms_; }
  const ImageU16& last_image() const { return last_image_; }
  const ImageU8& last_mask() const { return last_mask_; }

 private:
  ScanController& inner_;
  double speed_;
  Clock::time_point anchor_wall_;
  double anchor_sim_s_ = 0.0;
  double scan_end_ms_ = 0.0;
  ImageU16 last_image_;
  ImageU8 last_mask_;
};

// What produces the frames: the live loop on the simulator, or the tracker over files.
class Engine {
 public:
  virtual ~Engine() = default;
  virtual LiveStep Step() = 0;
  virtual const Tracker& tracker() const = 0;
  virtual const Camera& camera() const = 0;
  // A new loop from these models and poses; throws InvalidArgument (nothing changed) when the
  // loop cannot start (a body outside the field, bad options).
  virtual void Restart(const LiveOptions& options, const std::vector<EdgeModel>& models,
                       const std::vector<SE3>& poses) = 0;
  // A body's pose set from outside (reset_pose); throws InvalidArgument for a bad one.
  virtual void ResetPose(int body, const SE3& camera_from_model) = 0;
  virtual std::vector<SE3> Truth(double t_s) const = 0;
  virtual bool has_truth() const = 0;
  virtual bool supports_roi() const = 0;
  virtual int coarse_step() const = 0;
  PacedController& paced() { return *paced_; }

 protected:
  std::unique_ptr<PacedController> paced_;
};

// `semvis live`'s set-up (apps/live_command.cc), step by step: the same controller chain, full
// and coarse requests, models, initial poses and truth, so that the poses are the same.
class SimulatedEngine : public Engine {
 public:
  SimulatedEngine(const Scenario& scenario, const LiveOptions& options, double speed,
                  const ConstraintSet& constraints, std::vector<EdgeModel>* models)
      : scenario_(scenario), constraints_(constraints) {
    SEMVIS_CHECK(!scenario_.scene.bodies.empty(), "the scenario has no bodies to track");
    sem_ = std::make_unique<SimulatedSem>(scenario_.scene, scenario_.sem);
    if (scenario_.faults.Enabled()) injector_ = std::make_unique<FaultInjectingController>(*sem_, scenario_.faults);
    ScanController& controller = injector_ ? static_cast<ScanController&>(*injector_) : *sem_;
    paced_ = std::make_unique<PacedController>(controller, speed);
    full_ = ScanRequest::FullFrame(Width(scenario_.scene.camera), Height(scenario_.scene.camera), scenario_.dwell_s);
    for (const SceneBody& body : scenario_.scene.bodies) {
      models->push_back(BuildEdgeModel(*body.mesh, options.tracker.edge_classes));
    }
    std::vector<SE3> initial;
    for (const BodyPose& p : sem_->GroundTruth(sem_->now_s() + 0.5 * sem_->EstimateDuration(full_))) {
      initial.push_back(p.camera_from_model);
    }
    Restart(options, *models, initial);
  }
  LiveStep Step() override { return session_->Step(); }
  const Tracker& tracker() const override { return session_->tracker(); }
  const Camera& camera() const override { return camera_; }
  void Restart(const LiveOptions& options, const std::vector<EdgeModel>& models,
               const std::vector<SE3>& poses) override {
    const ScanRequest coarse = LiveSession::CoarseRequest(full_, options.coarse_step, options.coarse_dwell_s);
    camera_ = sem_->RequestCamera(full_);
    SimulatedSem* sem = sem_.get();
    auto truth = [sem](double t_s) {
      std::vector<SE3> out;
      for (const BodyPose& p : sem->GroundTruth(t_s)) out.push_back(p.camera_from_model);
      return out;
    };
    auto session = std::make_unique<LiveSession>(*paced_, full_, camera_, sem_->RequestCamera(coarse), models, poses,
                                                 options, constraints_, truth);
    session_ = std::move(session);
    coarse_step_ = options.coarse_step;
  }
  void ResetPose(int body, const SE3& camera_from_model) override { session_->ResetPose(body, camera_from_model); }
  std::vector<SE3> Truth(double t_s) const override {
    std::vector<SE3> out;
    for (const BodyPose& p : sem_->GroundTruth(t_s)) out.push_back(p.camera_from_model);
    return out;
  }
  bool has_truth() const override { return true; }
  bool supports_roi() const override { return true; }
  int coarse_step() const override { return coarse_step_; }

 private:
  Scenario scenario_;
  ConstraintSet constraints_;
  std::unique_ptr<SimulatedSem> sem_;
  std::unique_ptr<FaultInjectingController> injector_;
  ScanRequest full_;
  Camera camera_;
  std::unique_ptr<LiveSession> session_;
  int coarse_step_ = 4;
};

// `semvis track`'s path over files: each step reads the next file (ReplayController) and tracks
// it with its FRAME_lines.json times when it has them.
class ReplayEngine : public Engine {
 public:
  ReplayEngine(const ReplayInput& input, double speed, std::vector<EdgeModel>* models)
      : files_(input.images), camera_(input.camera), options_(input.tracker) {
    SEMVIS_CHECK(!files_.empty(), "--replay: no image files");
    SEMVIS_CHECK(input.models.size() == input.initial_camera_from_model.size(),
                 input.models.size() << " models but " << input.initial_camera_from_model.size()
                                     << " initial poses: give one pose per body");
    replay_ = std::make_unique<ReplayController>(files_, ReplayController::Options{});
    paced_ = std::make_unique<PacedController>(*replay_, speed);
    const GrayImage first = ReadGrayImage(files_[0]);
    SEMVIS_CHECK(first.pixels.width() == Width(camera_) && first.pixels.height() == Height(camera_),
                 files_[0].string() << ": image is " << first.pixels.width() << "x" << first.pixels.height()
                                    << " but the camera is " << Width(camera_) << "x" << Height(camera_));
    full_ = ScanRequest::FullFrame(Width(camera_), Height(camera_), 500e-9);
    for (const std::filesystem::path& m : input.models) models->push_back(ReadModel(m, options_));
    tracker_ = std::make_unique<Tracker>(camera_, *models, input.initial_camera_from_model, options_);
  }
  static EdgeModel ReadModel(const std::filesystem::path& path, const TrackerOptions& options) {
    StlReadResult stl = ReadStl(path);
    for (const std::string& w : stl.warnings) LogWarning(path.string() + ": " + w);
    try {
      return BuildEdgeModel(std::move(stl.mesh), options.edge_classes);
    } catch (const InvalidArgument& e) {
      SEMVIS_CHECK(false, path.string() << ": " << WithoutLocation(e.what()));
      throw;
    }
  }
  LiveStep Step() override {
    SEMVIS_CHECK_RUNTIME(!replay_->AtEnd(), "replay: all " << files_.size() << " frames tracked");
    const std::filesystem::path& file = files_[replay_->next_frame()];
    const ScanResult scan = paced_->Scan(full_);
    SEMVIS_CHECK(scan.image.width() == Width(camera_) && scan.image.height() == Height(camera_),
                 file.string() << ": image size differs from the camera's");
    const std::optional<FrameTimes> times = ReadFrameTimes(file, scan.image.height());
    const TrackResult result = times ? tracker_->Track(scan.image.view(), times->mid_s, times->row_times_s)
                                     : tracker_->Track(scan.image.view());
    LiveStep step;
    step.frame.index = frames_++;
    step.frame.kind = LiveScanKind::kFull;
    step.frame.t_s = times ? times->mid_s : scan.MidTime();
    step.frame.start_s = scan.start_s;
    step.frame.scan_s = step.frame.cycle_s = scan.duration_s;
    step.frame.estimated_hz = step.frame.measured_hz = scan.duration_s > 0 ? 1.0 / scan.duration_s : 0.0;
    step.frame.regions = full_.regions;
    for (std::size_t b = 0; b < result.bodies.size(); ++b) {
      step.poses.push_back({static_cast<int>(b), result.bodies[b], false, 0.0, 0.0});
    }
    return step;
  }
  const Tracker& tracker() const override { return *tracker_; }
  const Camera& camera() const override { return camera_; }
  void Restart(const LiveOptions&, const std::vector<EdgeModel>& models, const std::vector<SE3>& poses) override {
    tracker_ = std::make_unique<Tracker>(camera_, models, poses, options_);
  }
  void ResetPose(int body, const SE3& camera_from_model) override { tracker_->ResetPose(body, camera_from_model); }
  std::vector<SE3> Truth(double) const override { return {}; }
  bool has_truth() const override { return false; }
  bool supports_roi() const override { return false; }
  int coarse_step() const override { return 1; }

 private:
  std::vector<std::filesystem::path> files_;
  Camera camera_;
  TrackerOptions options_;
  std::unique_ptr<ReplayController> replay_;
  ScanRequest full_;
  std::unique_ptr<Tracker> tracker_;
  int frames_ = 0;
};

nlohmann::json NumberOrNull(double value, bool known) { return known && std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(); }

double Round(double x, double step) { return std::round(x / step) * step; }

// Polylines of the visible parts of a body's trackable edges at its current pose: each edge
// is tested every ~3 px (as the overlay draws it, coarser), runs of visible pieces joined.
nlohmann::json Outline(const Tracker& tracker, int body) {
  const Camera& camera = tracker.camera();
  const auto& models = tracker.models();
  const auto& poses = tracker.poses();
  nlohmann::json lines = nlohmann::json::array();
  for (const MeshEdge& e : models[body].edges) {
    const Eigen::Vector3d a = poses[body] * models[body].mesh.vertices[e.v0];
    const Eigen::Vector3d c = poses[body] * models[body].mesh.vertices[e.v1];
    const Eigen::Vector2d pa = Project(camera, a), pc = Project(camera, c);
    if (!pa.allFinite() || !pc.allFinite()) continue;
    const int steps = std::clamp(static_cast<int>((pc - pa).norm() / 3.0), 1, 1024);
    nlohmann::json line = nlohmann::json::array();
    auto flush = [&] {
      if (line.size() >= 2) lines.push_back(std::move(line));
      line = nlohmann::json::array();
    };
    for (int i = 0; i < steps; ++i) {
      const double s0 = static_cast<double>(i) / steps, s1 = static_cast<double>(i + 1) / steps;
      if (!IsPointVisible(camera, models, poses, a + 0.5 * (s0 + s1) * (c - a))) {
        flush();
        continue;
      }
      const Eigen::Vector2d q0 = pa + s0 * (pc - pa), q1 = pa + s1 * (pc - pa);
      if (line.empty()) line.push_back({Round(q0.x(), 0.01), Round(q0.y(), 0.01)});
      line.push_back({Round(q1.x(), 0.01), Round(q1.y(), 0.01)});
    }
    flush();
  }
  return lines;
}

// The lateral standard deviation of the body's centre from the pose covariance, in pixels.
double CentreSigmaPx(const Tracker& tracker, int body, const BodyTrackResult& result) {
  if (result.covariance.size() == 0 || !result.covariance.allFinite()) return NAN;
  const Eigen::Vector3d centre = tracker.models()[body].centre_in_model;
  const Eigen::Matrix2d lateral = PointInCamera(ToTrackedPose(0, body, result), centre).covariance;
  const double pixel_m = PixelSizeAt(tracker.camera(), result.camera_from_model * centre);
  return std::sqrt(std::max(0.0, 0.5 * lateral.trace())) / pixel_m;
}

void DrawRectangle(ImageRgb8* image, const ScanRegion& r, Rgb8 colour) {
  const int u0 = std::max(0, r.u0), v0 = std::max(0, r.v0);
  const int u1 = std::min(image->width() - 1, r.u0 + r.width - 1), v1 = std::min(image->height() - 1, r.v0 + r.height - 1);
  for (int u = u0; u <= u1; ++u) (*image)(u, v0) = (*image)(u, v1) = colour;
  for (int v = v0; v <= v1; ++v) (*image)(u0, v) = (*image)(u1, v) = colour;
}

std::string EncodePng(const cv::Mat& mat) {
  std::vector<std::uint8_t> bytes;
  // Stored, not deflated: the 500 x 500 overlay took 27-35 ms at level 1 on the loaded 2-core
  // machine and 5-14 ms stored (bench_viewer_latency), against a 50 ms budget from scan end to
  // the page; 750 KB a frame is nothing on loopback.
  SEMVIS_CHECK_RUNTIME(cv::imencode(".png", mat, bytes, {cv::IMWRITE_PNG_COMPRESSION, 0}), "PNG encoding failed");
  return std::string(bytes.begin(), bytes.end());
}

std::string RgbPng(const ImageRgb8& image) {
  cv::Mat mat(image.height(), image.width(), CV_8UC3);
  for (int v = 0; v < image.height(); ++v) {
    auto* dst = mat.ptr<cv::Vec3b>(v);
    for (int u = 0; u < image.width(); ++u) dst[u] = cv::Vec3b(image(u, v).b, image(u, v).g, image(u, v).r);
  }
  return EncodePng(mat);
}

// A JSON-lines spool file, appended and flushed per step.
class Spool {
 public:
  void Open(const std::filesystem::path& path) {
    path_ = path;
    out_.open(path, std::ios::trunc);
    SEMVIS_CHECK_IO(out_.good(), path.string() << ": cannot write");
  }
  void Write(const std::string& line) { out_ << line << '\n'; }
  void Flush() {
    out_.flush();
    SEMVIS_CHECK_IO(out_.good(), path_.string() << ": write failed (disk full?)");
  }
  void CopyTo(const std::filesystem::path& target) {
    Flush();
    WriteFileAtomic(target, [&](std::ostream& out) {
      std::ifstream in(path_, std::ios::binary);
      SEMVIS_CHECK_IO(in.good(), path_.string() << ": cannot read the spool");
      out << in.rdbuf();
    });
  }

 private:
  std::filesystem::path path_;
  std::ofstream out_;
};

}  // namespace

struct ServeSession::Impl {
  ServeSessionOptions options;
  std::string source;  // "scenario" or "replay"
  nlohmann::json settings;
  std::vector<std::string> names;
  std::vector<EdgeModel> models;
  std::unique_ptr<Engine> engine;
  std::filesystem::path data_dir, spool_dir;
  Spool poses_spool, frames_spool;

  // Guarded by engine_mutex: the engine and everything a step writes.
  std::mutex engine_mutex;
  int frames = 0;
  LiveFrame last_frame;
  std::vector<LivePose> last_poses;  // per body, the latest measured result
  ImageU16 canvas;
  std::string error;  // why the runner stopped, when it failed

  // Guarded by snapshot_mutex.
  mutable std::mutex snapshot_mutex;
  mutable std::condition_variable snapshot_cv;
  std::shared_ptr<const ServeSnapshot> snapshot = std::make_shared<ServeSnapshot>();
  bool closed = false;

  std::atomic<bool> running{false};
  std::mutex run_mutex;
  std::condition_variable run_cv;
  std::thread runner;

  void Init(std::unique_ptr<Engine> e) {
    engine = std::move(e);
    data_dir = options.data_dir;
    spool_dir = std::filesystem::temp_directory_path() / ("semvis-serve-" + std::to_string(::getpid()) + "-" + RandomToken().substr(0, 8));
    CreateDirectories(spool_dir);
    poses_spool.Open(spool_dir / "poses.jsonl");
    frames_spool.Open(spool_dir / "frames.jsonl");
    const Camera& camera = engine->camera();
    canvas = ImageU16(Width(camera), Height(camera));
    for (int b = 0; b < static_cast<int>(models.size()); ++b) {
      LivePose p;
      p.body = b;
      p.result.camera_from_model = engine->tracker().poses()[b];
      last_poses.push_back(p);
    }
    Publish(nullptr);
    runner = std::thread([this] { Run(); });
  }

  ~Impl() {
    Close();
    std::error_code ignored;
    std::filesystem::remove_all(spool_dir, ignored);
  }

  void Close() {
    {
      std::lock_guard<std::mutex> lock(run_mutex);
      running = false;
      {
        std::lock_guard<std::mutex> s(snapshot_mutex);
        closed = true;
      }
    }
    run_cv.notify_all();
    snapshot_cv.notify_all();
    if (runner.joinable()) runner.join();
  }

  void Run() {
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(run_mutex);
        run_cv.wait(lock, [&] { return running.load() || IsClosed(); });
        if (IsClosed()) return;
      }
      std::lock_guard<std::mutex> lock(engine_mutex);
      if (running) StepLocked();
    }
  }

  bool IsClosed() const {
    std::lock_guard<std::mutex> lock(snapshot_mutex);
    return closed;
  }

  // One step of the engine and its publication; a failure pauses the session and says why.
  void StepLocked() {
    LiveStep step;

    try {
      step = engine->Step();
    } catch (const std::exception& e) {
      running = false;
      error = WithoutLocation(e.what());
      LogWarning("serve: session paused: " + error);
      Publish(nullptr);
      return;
    }
    step.frame.index = frames++;
    const std::vector<SE3> truth = step.poses.empty() || !engine->has_truth() ? std::vector<SE3>{} : engine->Truth(step.frame.t_s);
    frames_spool.Write(LiveFrameLineJson(step.frame));
    for (const LivePose& p : step.poses) poses_spool.Write(LivePoseLineJson(step, p, truth));
    frames_spool.Flush();
    poses_spool.Flush();
    last_frame = step.frame;
    for (const LivePose& p : step.poses) last_poses[p.body] = p;
    Paint();
    Publish(&step);
  }

  // The scan's pixels into the canvas: the last full frame with newer regions over it; a coarse
  // scan (coarse_step addresses per pixel) enlarged.
  void Paint() {
    const ImageU16& image = engine->paced().last_image();
    const ImageU8& mask = engine->paced().last_mask();
    if (image.width() == 0) return;
    const int step = image.width() == canvas.width() ? 1 : std::max(1, engine->coarse_step());
    for (int v = 0; v < canvas.height(); ++v) {
      const int sv = v / step;
      if (sv >= image.height()) break;
      for (int u = 0; u < canvas.width(); ++u) {
        const int su = u / step;
        if (su >= image.width()) break;
        if (mask.width() == 0 || mask(su, sv)) canvas(u, v) = image(su, sv);
      }
    }
  }

  nlohmann::json StateLocked(bool is_running) const {
    const Tracker& tracker = engine->tracker();
    nlohmann::json bodies = nlohmann::json::array();
    for (std::size_t b = 0; b < last_poses.size(); ++b) {
      const LivePose& p = last_poses[b];
      nlohmann::json body = {{"index", b},
                             {"name", b < names.size() ? names[b] : std::to_string(b)},
                             {"status", TrackStatusName(p.result.status)},
                             {"reason", p.result.reason},
                             {"pose", PoseToJsonValue(tracker.poses()[b])},
                             {"rms_px", p.result.rms_px},
                             {"sigma_px", NumberOrNull(CentreSigmaPx(tracker, static_cast<int>(b), p.result), true)},
                             {"error_px", NumberOrNull(p.error_px, p.has_truth)},
                             {"outline", Outline(tracker, static_cast<int>(b))}};
      bodies.push_back(std::move(body));
    }
    nlohmann::json regions = nlohmann::json::array();
    for (const ScanRegion& r : last_frame.regions) regions.push_back({r.u0, r.v0, r.width, r.height});
    const LiveOptions& live = options.live;
    return {{"frame", frames - 1},
            {"t_s", last_frame.t_s},
            {"running", is_running},
            {"roi", live.roi},
            {"target_hz", NumberOrNull(live.target_hz, live.roi && live.target_hz > 0)},
            {"measured_hz", last_frame.measured_hz},
            {"estimated_hz", last_frame.estimated_hz},
            {"kind", LiveScanKindName(last_frame.kind)},
            {"event", last_frame.event},
            {"detail", last_frame.detail},
            {"regions", regions},
            {"image", {{"width", canvas.width()}, {"height", canvas.height()}}},
            {"truth", engine->has_truth()},
            {"source", source},
            {"error", error},
            {"bodies", bodies}};
  }

  ImageRgb8 OverlayLocked() const {
    ImageRgb8 overlay = DrawTrackerOverlay(canvas.view(), engine->tracker());
    if (last_frame.kind == LiveScanKind::kRoi) {
      for (const ScanRegion& r : last_frame.regions) DrawRectangle(&overlay, r, Rgb8{255, 0, 255});
    }
    return overlay;
  }

  void Publish(const LiveStep* step) {
    auto next = std::make_shared<ServeSnapshot>();
    const nlohmann::json state = StateLocked(running);
    next->frame = frames - 1;
    next->state_json = state.dump();
    if (step) {
      next->scan_end_ms = engine->paced().scan_end_ms();
      nlohmann::json event = state;
      event["scan_end_ms"] = next->scan_end_ms;
      event["frame_url"] = "/api/frame.png?n=" + std::to_string(next->frame);
      next->event_json = event.dump();
      next->overlay_png = RgbPng(OverlayLocked());
    } else {
      std::lock_guard<std::mutex> lock(snapshot_mutex);
      next->overlay_png = snapshot->overlay_png;
      next->scan_end_ms = snapshot->scan_end_ms;
      next->event_json = snapshot->event_json;
    }
    {
      std::lock_guard<std::mutex> lock(snapshot_mutex);
      next->sequence = snapshot->sequence + (step ? 1 : 0);
      snapshot = std::move(next);
    }
    snapshot_cv.notify_all();
  }

  // Restarts the engine with one change; the reason when it cannot start.
  std::string RestartLocked(const LiveOptions& live, const std::vector<EdgeModel>& new_models,
                            const std::vector<SE3>& poses, const std::string& action) {
    const std::string problem = live.Problem();
    if (!problem.empty()) return action + ": " + problem;
    try {
      engine->Restart(live, new_models, poses);
    } catch (const InvalidArgument& e) {
      return action + ": " + WithoutLocation(e.what());
    }
    options.live = live;
    models = new_models;
    for (int b = 0; b < static_cast<int>(poses.size()); ++b) {
      last_poses[b].result = BodyTrackResult{};
      last_poses[b].result.camera_from_model = poses[b];
      last_poses[b].has_truth = false;
    }
    Publish(nullptr);
    return {};
  }

  std::string Control(const nlohmann::json& j);
  std::string ResetPose(const nlohmann::json& j);
  std::string Save(const nlohmann::json& j);
};

namespace {

// The reason when `j` has keys other than `allowed`.
std::string UnknownKey(const nlohmann::json& j, std::initializer_list<const char*> allowed, const std::string& action) {
  for (const auto& item : j.items()) {
    if (std::none_of(allowed.begin(), allowed.end(), [&](const char* k) { return item.key() == k; })) {
      return action + ": unknown key \"" + item.key() + "\"";
    }
  }
  return {};
}

bool FiniteNumber(const nlohmann::json& j) { return j.is_number() && std::isfinite(j.get<double>()); }

std::string BodyIndex(const nlohmann::json& j, int bodies, const std::string& action, int* body) {
  if (!j.contains("body") || !j["body"].is_number_integer()) return action + ": \"body\" must be a body index";
  *body = j["body"].get<int>();
  if (*body < 0 || *body >= bodies) {
    return action + ": body " + std::to_string(*body) + " does not exist (" + std::to_string(bodies) + " bodies)";
  }
  return {};
}

}  // namespace

std::string ServeSession::Impl::ResetPose(const nlohmann::json& j) {
  const std::string action = "reset_pose";
  if (std::string e = UnknownKey(j, {"action", "body", "pose", "shift_px", "rotate_deg"}, action); !e.empty()) return e;
  int body = 0;
  if (std::string e = BodyIndex(j, static_cast<int>(models.size()), action, &body); !e.empty()) return e;
  const bool has_pose = j.contains("pose"), has_move = j.contains("shift_px") || j.contains("rotate_deg");
  if (has_pose == has_move) return action + ": give \"pose\", or \"shift_px\" and/or \"rotate_deg\"";
  std::vector<SE3> poses = engine->tracker().poses();
  if (has_pose) {
    try {
      poses[body] = PoseFromJsonValue(j["pose"], "reset_pose: pose");
    } catch (const std::exception& e) {
      return WithoutLocation(e.what());
    }
  } else {
    Eigen::Vector2d shift = Eigen::Vector2d::Zero();
    double angle_deg = 0;
    if (j.contains("shift_px")) {
      const nlohmann::json& s = j["shift_px"];
      if (!s.is_array() || s.size() != 2 || !FiniteNumber(s[0]) || !FiniteNumber(s[1])) {
        return action + ": \"shift_px\" must be [du, dv], finite pixels";
      }
      shift = {s[0].get<double>(), s[1].get<double>()};
    }
    if (j.contains("rotate_deg")) {
      if (!FiniteNumber(j["rotate_deg"])) return action + ": \"rotate_deg\" must be a finite number of degrees";
      angle_deg = j["rotate_deg"].get<double>();
    }
    // The image-plane move about the centre's projection, at the centre's depth: in the camera
    // frame a rotation about the optical axis (u right, v down: clockwise on the image) through
    // the centre, then a lateral shift of shift * pixel size.
    const Eigen::Vector3d centre = poses[body] * models[body].centre_in_model;
    const double pixel_m = PixelSizeAt(engine->camera(), centre);
    const SO3 spin = SO3::Exp(Eigen::Vector3d(0, 0, angle_deg * kRadPerDeg));
    const Eigen::Vector3d lateral(shift.x() * pixel_m, shift.y() * pixel_m, 0.0);
    poses[body] = SE3(spin, centre + lateral - spin * centre) * poses[body];
  }
  // The body must stay in view: some vertex of its model inside the image.
  const Camera& camera = engine->camera();
  const bool in_view = std::any_of(models[body].mesh.vertices.begin(), models[body].mesh.vertices.end(),
                                   [&](const Eigen::Vector3d& v) {
                                     const Eigen::Vector2d p = Project(camera, poses[body] * v);
                                     return p.allFinite() && p.x() >= 0 && p.y() >= 0 && p.x() <= Width(camera) - 1 &&
                                            p.y() <= Height(camera) - 1;
                                   });
  if (!in_view) {
    return action + ": body " + std::to_string(body) + " would be outside the " + std::to_string(Width(camera)) + "x" +
           std::to_string(Height(camera)) + " image";
  }
  try {
    engine->ResetPose(body, poses[body]);
  } catch (const InvalidArgument& e) {
    return action + ": " + WithoutLocation(e.what());
  }
  last_poses[body].result = BodyTrackResult{};
  last_poses[body].result.camera_from_model = poses[body];
  // Until the loop has found it near this pose (LiveSession::ResetPose), the body is not measured.
  last_poses[body].result.status = engine->supports_roi() ? TrackStatus::kLost : TrackStatus::kOk;
  if (engine->supports_roi()) last_poses[body].result.reason = "searching near the pose set by hand";
  last_poses[body].has_truth = false;
  Publish(nullptr);
  return {};
}

std::string ServeSession::Impl::Save(const nlohmann::json& j) {
  const std::string action = "save";
  if (std::string e = UnknownKey(j, {"action", "dir"}, action); !e.empty()) return e;
  if (!j.contains("dir") || !j["dir"].is_string()) return action + ": \"dir\" must be a folder name";
  const std::string dir = j["dir"].get<std::string>();
  const std::optional<std::filesystem::path> target = ResolveUnder(data_dir, dir);
  if (!target) return action + ": \"" + dir + "\" is not a folder inside the data folder (relative, no \"..\")";
  try {
    CreateDirectories(*target);
    poses_spool.CopyTo(*target / "poses.jsonl");
    frames_spool.CopyTo(*target / "frames.jsonl");
    nlohmann::json s = settings;
    s["roi"] = options.live.roi;
    s["target_hz"] = options.live.target_hz;
    s["speed"] = options.speed;
    s["charge_compute"] = options.live.charge_compute;
    s["frames"] = frames;
    s["t_s"] = last_frame.t_s;
    s["bodies"] = names;
    WriteFileAtomic(*target / "settings.json", s.dump(2) + "\n");
  } catch (const std::exception& e) {
    return action + ": " + WithoutLocation(e.what());
  }
  return {};
}

std::string ServeSession::Impl::Control(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("action") || !j["action"].is_string()) {
    return "control: expected a JSON object with an \"action\" string";
  }
  const std::string action = j["action"].get<std::string>();
  if (action == "start" || action == "pause" || action == "step") {
    if (std::string e = UnknownKey(j, {"action"}, action); !e.empty()) return e;
    if (action == "step") {
      running = false;
      engine->paced().Anchor();
      StepLocked();
      return error.empty() ? std::string() : "step: " + error;
    }
    {
      std::lock_guard<std::mutex> lock(run_mutex);
      if (action == "start") {
        error.clear();
        engine->paced().Anchor();
      }
      running = action == "start";
    }
    run_cv.notify_all();
    Publish(nullptr);
    return {};
  }
  if (action == "roi") {
    if (std::string e = UnknownKey(j, {"action", "on", "target_hz"}, action); !e.empty()) return e;
    if (!engine->supports_roi()) return "roi: a replay tracks its files whole; ROI scanning needs --scenario";
    if (!j.contains("on") || !j["on"].is_boolean()) return "roi: \"on\" must be true or false";
    LiveOptions live = options.live;
    live.roi = j["on"].get<bool>();
    if (j.contains("target_hz")) {
      if (!FiniteNumber(j["target_hz"]) || j["target_hz"].get<double>() < 0) {
        return "roi: \"target_hz\" must be a finite number >= 0 (0: the fixed lambda)";
      }
      live.target_hz = j["target_hz"].get<double>();
    }
    if (!live.roi) live.target_hz = options.live.target_hz;  // kept for the next switch on
    return RestartLocked(live, models, engine->tracker().poses(), action);
  }
  if (action == "reset_pose") return ResetPose(j);
  if (action == "load_model") {
    if (std::string e = UnknownKey(j, {"action", "body", "path"}, action); !e.empty()) return e;
    int body = 0;
    if (std::string e = BodyIndex(j, static_cast<int>(models.size()), action, &body); !e.empty()) return e;
    if (!j.contains("path") || !j["path"].is_string()) return "load_model: \"path\" must be an STL file name";
    const std::string path = j["path"].get<std::string>();
    const std::optional<std::filesystem::path> file = ResolveUnder(data_dir, path);
    if (!file) return "load_model: \"" + path + "\" is not a file inside the data folder (relative, no \"..\")";
    std::vector<EdgeModel> next = models;
    try {
      next[body] = ReplayEngine::ReadModel(*file, options.live.tracker);
    } catch (const std::exception& e) {
      return std::string("load_model: ") + WithoutLocation(e.what());
    }
    return RestartLocked(options.live, next, engine->tracker().poses(), action);
  }
  if (action == "save") return Save(j);
  return "control: unknown action \"" + action + "\" (start, pause, step, roi, reset_pose, load_model, save)";
}

ServeSession::ServeSession(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ServeSession::~ServeSession() = default;

std::unique_ptr<ServeSession> ServeSession::Simulated(const Scenario& scenario, std::string scenario_path,
                                                      const ServeSessionOptions& options,
                                                      const ConstraintSet& constraints) {
  SEMVIS_CHECK(options.Problem().empty(), "serve options: " << options.Problem());
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->source = "scenario";
  for (const SceneBody& b : scenario.scene.bodies) impl->names.push_back(b.name);
  impl->settings = {{"source", "scenario"}, {"scenario", scenario_path}, {"seed", scenario.sem.seed}};
  auto engine = std::make_unique<SimulatedEngine>(scenario, options.live, options.speed, constraints, &impl->models);
  impl->Init(std::move(engine));
  return std::unique_ptr<ServeSession>(new ServeSession(std::move(impl)));
}

std::unique_ptr<ServeSession> ServeSession::Replay(ReplayInput input, const ServeSessionOptions& options) {
  SEMVIS_CHECK(options.Problem().empty(), "serve options: " << options.Problem());
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->options.live.roi = false;
  impl->options.live.target_hz = 0;
  impl->source = "replay";
  nlohmann::json models = nlohmann::json::array(), images = nlohmann::json::array();
  for (const auto& m : input.models) {
    impl->names.push_back(m.stem().string());
    models.push_back(m.string());
  }
  for (const auto& f : input.images) images.push_back(f.string());
  impl->settings = {{"source", "replay"}, {"models", models}, {"images", images}};
  auto engine = std::make_unique<ReplayEngine>(input, options.speed, &impl->models);
  impl->Init(std::move(engine));
  return std::unique_ptr<ServeSession>(new ServeSession(std::move(impl)));
}

std::string ServeSession::Control(std::string_view text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    return std::string("control: malformed JSON: ") + e.what();
  }
  std::lock_guard<std::mutex> lock(impl_->engine_mutex);
  return impl_->Control(j);
}

bool ServeSession::running() const { return impl_->running; }
void ServeSession::Start() { Control(R"({"action":"start"})"); }
void ServeSession::Pause() { Control(R"({"action":"pause"})"); }

std::shared_ptr<const ServeSnapshot> ServeSession::Latest() const {
  std::lock_guard<std::mutex> lock(impl_->snapshot_mutex);
  return impl_->snapshot;
}

std::shared_ptr<const ServeSnapshot> ServeSession::WaitNewer(std::uint64_t after, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->snapshot_mutex);
  impl_->snapshot_cv.wait_for(lock, timeout, [&] { return impl_->closed || impl_->snapshot->sequence > after; });
  return impl_->snapshot;
}

std::string ServeSession::RawPng() const {
  std::lock_guard<std::mutex> lock(impl_->engine_mutex);
  if (impl_->frames == 0) return {};
  const ImageU16& c = impl_->canvas;
  cv::Mat mat(c.height(), c.width(), CV_16UC1, const_cast<std::uint16_t*>(c.data()));
  return EncodePng(mat);
}

std::string ServeSession::StateJson() const {
  std::lock_guard<std::mutex> lock(impl_->snapshot_mutex);
  return impl_->snapshot->state_json;
}

void ServeSession::Close() { impl_->Close(); }
bool ServeSession::closed() const { return impl_->IsClosed(); }

}  // namespace semvis
