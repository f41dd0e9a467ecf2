#include "semvis/serve/serve_session.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/camera/camera_io.h"
#include "semvis/core/image_io.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kScenarios = fs::path(SEMVIS_SOURCE_DIR) / "scenarios";

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() / ("semvis_serve_" + name + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    CreateDirectories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

std::vector<std::string> Lines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// Deterministic (no compute time on the clock) and unpaced, so runs can be compared.
ServeSessionOptions Deterministic(const fs::path& data_dir, bool roi, double target_hz) {
  ServeSessionOptions o;
  o.live.roi = roi;
  o.live.target_hz = target_hz;
  o.live.charge_compute = false;
  o.speed = 0;
  o.data_dir = data_dir;
  return o;
}

Scenario ReadWithSeed(const std::string& name, std::uint64_t seed) {
  ScenarioOverrides overrides;
  overrides.seed = seed;
  Scenario s = ReadScenario(kScenarios / name, overrides);
  s.faults.seed = seed;
  return s;
}

json Control(ServeSession& session, const json& j) {
  const std::string problem = session.Control(j.dump());
  EXPECT_EQ(problem, "") << j.dump();
  return json::parse(session.StateJson());
}

// The issue's bar: the page and the CLI give the same poses on the same scenario and seed.
// `semvis live` (the executable) and the serve session's steps, saved, line for line.
TEST(ServeSession, SamePosesAsSemvisLive) {
  TempDir dir("same_as_live");
  const std::string scenario = (kScenarios / "gripper_rectangle_roi.json").string();
  const std::string command = std::string(SEMVIS_EXE) + " live " + scenario +
                              " --roi --target-hz 30 --duration 0.4 --seed 7 --no-compute-time -o " +
                              (dir.path / "cli").string() + " > " + (dir.path / "cli.json").string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const std::vector<std::string> cli_poses = Lines(dir.path / "cli" / "poses.jsonl");
  const std::vector<std::string> cli_frames = Lines(dir.path / "cli" / "frames.jsonl");
  ASSERT_GE(cli_frames.size(), 8u);

  auto session = ServeSession::Simulated(ReadWithSeed("gripper_rectangle_roi.json", 7), scenario,
                                         Deterministic(dir.path, true, 30));
  for (std::size_t i = 0; i < cli_frames.size(); ++i) Control(*session, {{"action", "step"}});
  Control(*session, {{"action", "save"}, {"dir", "served"}});
  const std::vector<std::string> served_poses = Lines(dir.path / "served" / "poses.jsonl");
  const std::vector<std::string> served_frames = Lines(dir.path / "served" / "frames.jsonl");
  ASSERT_EQ(served_poses.size(), cli_poses.size());
  for (std::size_t i = 0; i < cli_poses.size(); ++i) {
    EXPECT_EQ(served_poses[i], cli_poses[i]) << "poses.jsonl line " << i + 1;  // every digit
  }
  // Frames too, but for the host's compute time (wall clock) that --no-compute-time keeps off
  // the simulated clock.
  ASSERT_EQ(served_frames.size(), cli_frames.size());
  for (std::size_t i = 0; i < cli_frames.size(); ++i) {
    json a = json::parse(served_frames[i]), b = json::parse(cli_frames[i]);
    a.erase("compute_s");
    b.erase("compute_s");
    EXPECT_EQ(a, b) << "frames.jsonl line " << i + 1;
  }
  const json settings = json::parse(ReadFile(dir.path / "served" / "settings.json"));
  EXPECT_EQ(settings["frames"], cli_frames.size());
  EXPECT_EQ(settings["roi"], true);
  EXPECT_EQ(settings["seed"], 7);
}

TEST(ServeSession, StateBeforeAndAfterSteps) {
  TempDir dir("state");
  auto session = ServeSession::Simulated(ReadWithSeed("gripper_static_200x.json", 1), "static",
                                         Deterministic(dir.path, false, 0));
  json s = json::parse(session->StateJson());
  EXPECT_EQ(s["frame"], -1);
  EXPECT_FALSE(s["running"]);
  EXPECT_TRUE(s["truth"]);
  EXPECT_EQ(s["image"]["width"], 500);
  ASSERT_EQ(s["bodies"].size(), 2u);  // the gripper's two arms
  EXPECT_TRUE(s["bodies"][0]["error_px"].is_null());
  EXPECT_TRUE(session->Latest()->overlay_png.empty());
  EXPECT_TRUE(session->RawPng().empty());

  for (int i = 0; i < 3; ++i) s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["frame"], 2);
  EXPECT_EQ(s["kind"], "full");
  const json& body = s["bodies"][0];
  EXPECT_EQ(body["status"], "ok");
  EXPECT_LT(body["error_px"].get<double>(), 0.5);
  EXPECT_GT(body["sigma_px"].get<double>(), 0.0);
  EXPECT_LT(body["sigma_px"].get<double>(), 0.5);
  EXPECT_GT(body["rms_px"].get<double>(), 0.0);
  EXPECT_EQ(body["pose"]["rotation"].size(), 3u);
  // The outline: polylines of the visible edges, a few hundred pixels of them inside the image
  // (the arms reach beyond its bottom edge).
  double length = 0;
  auto inside = [](const json& p) {
    return p[0].get<double>() >= 0 && p[0].get<double>() <= 499 && p[1].get<double>() >= 0 && p[1].get<double>() <= 499;
  };
  for (const json& line : body["outline"]) {
    for (std::size_t k = 1; k < line.size(); ++k) {
      if (!inside(line[k]) || !inside(line[k - 1])) continue;
      length += std::hypot(line[k][0].get<double>() - line[k - 1][0].get<double>(),
                           line[k][1].get<double>() - line[k - 1][1].get<double>());
    }
  }
  EXPECT_GT(length, 300.0);
  const auto snapshot = session->Latest();
  EXPECT_EQ(snapshot->sequence, 3u);
  ASSERT_GT(snapshot->overlay_png.size(), 8u);
  EXPECT_EQ(snapshot->overlay_png.substr(1, 3), "PNG");
  const json event = json::parse(snapshot->event_json);
  EXPECT_EQ(event["frame_url"], "/api/frame.png?n=2");
  EXPECT_GT(event["scan_end_ms"].get<double>(), 1.6e12);  // ms since the epoch (after 2020)
  EXPECT_EQ(session->RawPng().substr(1, 3), "PNG");
}

// Every bad control value is refused with a reason naming it, and changes nothing.
TEST(ServeSession, BadControlChangesNothing) {
  TempDir dir("bad_control");
  std::ofstream(dir.path / "not_a_model.stl") << "solid nothing\n";
  auto session = ServeSession::Simulated(ReadWithSeed("gripper_static_200x.json", 2), "static",
                                         Deterministic(dir.path, false, 0));
  Control(*session, {{"action", "step"}});
  const std::string before = session->StateJson();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"{not json", "malformed JSON"},
      {"[1,2]", "\"action\""},
      {R"({"action": "fly"})", "unknown action \"fly\""},
      {R"({"action": "start", "speed": 2})", "unknown key \"speed\""},
      {R"({"action": "roi"})", "\"on\""},
      {R"({"action": "roi", "on": 1})", "\"on\""},
      {R"({"action": "roi", "on": true, "target_hz": -5})", "target_hz"},
      {R"({"action": "roi", "on": true, "target_hz": "fast"})", "target_hz"},
      {R"({"action": "reset_pose", "body": 3, "shift_px": [1, 2]})", "body 3 does not exist"},
      {R"({"action": "reset_pose", "body": "gripper", "shift_px": [1, 2]})", "\"body\""},
      {R"({"action": "reset_pose", "body": 0})", "give \"pose\""},
      {R"({"action": "reset_pose", "body": 0, "shift_px": [1]})", "shift_px"},
      {R"({"action": "reset_pose", "body": 0, "shift_px": [1, null]})", "shift_px"},
      {R"({"action": "reset_pose", "body": 0, "rotate_deg": "x"})", "rotate_deg"},
      {R"({"action": "reset_pose", "body": 0, "pose": {"rotation": 1}})", "pose"},
      {R"({"action": "reset_pose", "body": 0, "shift_px": [5000, 0]})", "reset_pose"},  // off the image
      {R"({"action": "load_model", "body": 0, "path": "../x.stl"})", "inside the data folder"},
      {R"({"action": "load_model", "body": 0, "path": "/etc/passwd"})", "inside the data folder"},
      {R"({"action": "load_model", "body": 0, "path": "missing.stl"})", "missing.stl"},
      {R"({"action": "load_model", "body": 0, "path": "not_a_model.stl"})", "not_a_model.stl"},
      {R"({"action": "save"})", "\"dir\""},
      {R"({"action": "save", "dir": "../escape"})", "inside the data folder"},
      {R"({"action": "save", "dir": "/tmp/escape"})", "inside the data folder"},
  };
  for (const auto& [body, expected] : cases) {
    const std::string problem = session->Control(body);
    EXPECT_NE(problem.find(expected), std::string::npos) << body << " -> " << problem;
    EXPECT_EQ(problem.find('\n'), std::string::npos) << body;
    EXPECT_EQ(session->StateJson(), before) << body;
  }
  EXPECT_FALSE(fs::exists(dir.path.parent_path() / "escape"));
  // ... and the session goes on as before.
  const json s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["frame"], 1);
  EXPECT_EQ(s["bodies"][0]["status"], "ok");
}

// The page's drag: the outline moves by the shift at once, and the tracker re-converges onto
// the truth (issue 18: within 0.5 px).
TEST(ServeSession, ResetPoseByDragReconverges) {
  TempDir dir("reset");
  auto session = ServeSession::Simulated(ReadWithSeed("gripper_static_200x.json", 3), "static",
                                         Deterministic(dir.path, false, 0));
  json s;
  for (int i = 0; i < 2; ++i) s = Control(*session, {{"action", "step"}});
  const double u_before = s["bodies"][0]["outline"][0][0][0].get<double>();
  const double v_before = s["bodies"][0]["outline"][0][0][1].get<double>();
  s = Control(*session, {{"action", "reset_pose"}, {"body", 0}, {"shift_px", {20, 0}}, {"rotate_deg", 0}});
  EXPECT_NEAR(s["bodies"][0]["outline"][0][0][0].get<double>() - u_before, 20.0, 0.05);
  EXPECT_NEAR(s["bodies"][0]["outline"][0][0][1].get<double>() - v_before, 0.0, 0.05);
  EXPECT_EQ(s["bodies"][0]["status"], "lost");  // searched for from the new pose, not yet measured
  double error = NAN;
  for (int i = 0; i < 8; ++i) {
    s = Control(*session, {{"action", "step"}});


    if (!s["bodies"][0]["error_px"].is_null() && s["bodies"][0]["status"] == "ok") {
      error = s["bodies"][0]["error_px"].get<double>();
    }
  }
  EXPECT_LT(error, 0.5);
  // A rotation about the centre's projection keeps the centre where it was.
  s = Control(*session, {{"action", "reset_pose"}, {"body", 0}, {"rotate_deg", 10}});
  s = Control(*session, {{"action", "reset_pose"}, {"body", 0}, {"rotate_deg", -10}});
  for (int i = 0; i < 4; ++i) s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["bodies"][0]["status"], "ok");
  EXPECT_LT(s["bodies"][0]["error_px"].get<double>(), 0.5);
}

TEST(ServeSession, RoiRaisesTheRate) {
  TempDir dir("roi");
  auto session = ServeSession::Simulated(ReadWithSeed("gripper_static_200x.json", 4), "static",
                                         Deterministic(dir.path, false, 0));
  json s;
  for (int i = 0; i < 2; ++i) s = Control(*session, {{"action", "step"}});
  const double full_hz = s["measured_hz"].get<double>();
  s = Control(*session, {{"action", "roi"}, {"on", true}, {"target_hz", 5 * full_hz}});
  EXPECT_TRUE(s["roi"]);
  EXPECT_DOUBLE_EQ(s["target_hz"].get<double>(), 5 * full_hz);
  for (int i = 0; i < 5; ++i) s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["kind"], "roi");
  EXPECT_GT(s["measured_hz"].get<double>(), 4.5 * full_hz);
  EXPECT_EQ(s["bodies"][0]["status"], "ok");
  s = Control(*session, {{"action", "roi"}, {"on", false}});
  EXPECT_FALSE(s["roi"]);
  EXPECT_TRUE(s["target_hz"].is_null());
  s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["kind"], "full");
}

TEST(ServeSession, RunsOnItsThreadAndLoadsAModel) {
  TempDir dir("run");
  auto session = ServeSession::Simulated(ReadWithSeed("gripper_static_200x.json", 5), "static",
                                         Deterministic(dir.path, false, 0));
  Control(*session, {{"action", "start"}});
  auto snapshot = session->WaitNewer(2, std::chrono::seconds(60));
  EXPECT_GE(snapshot->sequence, 3u);
  EXPECT_TRUE(json::parse(session->StateJson())["running"]);
  Control(*session, {{"action", "pause"}});
  const std::uint64_t paused_at = session->Latest()->sequence;
  EXPECT_EQ(session->WaitNewer(paused_at, std::chrono::milliseconds(300))->sequence, paused_at);
  EXPECT_FALSE(json::parse(session->StateJson())["running"]);

  // The scenario's own mesh, written as STL, is a valid replacement: tracking goes on.
  const Scenario scenario = ReadWithSeed("gripper_static_200x.json", 5);
  WriteStl(dir.path / "gripper.stl", *scenario.scene.bodies[0].mesh);
  json s = Control(*session, {{"action", "load_model"}, {"body", 0}, {"path", "gripper.stl"}});
  for (int i = 0; i < 2; ++i) s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["bodies"][0]["status"], "ok");
  EXPECT_LT(s["bodies"][0]["error_px"].get<double>(), 0.5);
  session->Close();
  EXPECT_TRUE(session->closed());
}


// --replay is `semvis track`'s path: the same files, model, camera and start give the same
// poses as the executable, digit for digit; past the last file the session pauses and says so.
TEST(ServeSession, ReplayGivesTheSamePosesAsSemvisTrack) {
  TempDir dir("replay");
  const Scenario scenario = ReadWithSeed("gripper_static_200x.json", 6);
  SimulatedSem sem(scenario.scene, scenario.sem);
  const ScanRequest full = ScanRequest::FullFrame(Width(scenario.scene.camera), Height(scenario.scene.camera),
                                                  scenario.dwell_s);
  const SE3 start = sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(full))[0].camera_from_model;
  ReplayInput input;
  for (int f = 0; f < 4; ++f) {
    input.images.push_back(dir.path / ("frame_" + std::to_string(f) + ".png"));
    WriteImage(input.images.back(), sem.Scan(full).image);
  }
  input.camera = sem.RequestCamera(full);
  WriteCameraFile(dir.path / "camera.json", input.camera);
  WriteStl(dir.path / "gripper.stl", *scenario.scene.bodies[0].mesh);
  WriteFileAtomic(dir.path / "start.json", PoseToJson(start));
  input.models = {dir.path / "gripper.stl"};
  input.initial_camera_from_model = {ReadPoseFile(dir.path / "start.json")};

  std::string command = std::string(SEMVIS_EXE) + " track --camera " + (dir.path / "camera.json").string() +
                        " --model " + (dir.path / "gripper.stl").string() + " --init " +
                        (dir.path / "start.json").string() + " -o " + (dir.path / "cli.jsonl").string();
  for (const fs::path& f : input.images) command += " " + f.string();
  command += " > " + (dir.path / "cli.json").string();
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const std::vector<std::string> cli = Lines(dir.path / "cli.jsonl");
  ASSERT_EQ(cli.size(), 4u);

  auto session = ServeSession::Replay(input, Deterministic(dir.path, false, 0));
  json s;
  for (int f = 0; f < 4; ++f) s = Control(*session, {{"action", "step"}});
  EXPECT_EQ(s["source"], "replay");
  EXPECT_FALSE(s["truth"]);
  EXPECT_TRUE(s["bodies"][0]["error_px"].is_null());
  EXPECT_EQ(s["bodies"][0]["status"], "ok");
  const std::string end = session->Control(R"({"action": "step"})");
  EXPECT_NE(end.find("all 4 frames tracked"), std::string::npos) << end;
  EXPECT_NE(session->Control(R"({"action": "roi", "on": true})").find("needs --scenario"), std::string::npos);
  Control(*session, {{"action", "save"}, {"dir", "served"}});
  const std::vector<std::string> served = Lines(dir.path / "served" / "poses.jsonl");
  ASSERT_EQ(served.size(), cli.size());
  for (std::size_t i = 0; i < cli.size(); ++i) {
    json a = json::parse(served[i]);
    a.erase("t_s");  // the live lines' pose time; semvis track has none without line times
    EXPECT_EQ(a.dump(), cli[i]) << "line " << i + 1;
  }
  // A folder of no images, and a model count that does not match the poses.
  ReplayInput empty = input;
  empty.images.clear();
  EXPECT_THROW(ServeSession::Replay(empty, Deterministic(dir.path, false, 0)), InvalidArgument);
  ReplayInput two = input;
  two.models.push_back(input.models[0]);
  EXPECT_THROW(ServeSession::Replay(two, Deterministic(dir.path, false, 0)), InvalidArgument);
}

}  // namespace
}  // namespace semvis
