#include "semvis/serve/server.h"

#include <gtest/gtest.h>

#include <atomic>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/scenario.h"
#include "semvis/serve/recon_browser.h"
#include "semvis/serve/serve_session.h"
#include "semvis/serve/serve_test_util.h"

// Last: <resolv.h>, which httplib includes, defines `_res`, a parameter name in Eigen.
#include <httplib.h>

namespace semvis {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A web root (index.html, app.js, a symlink out to /etc), a data folder, a reconstruction,
// a paused deterministic session on the static gripper, and a server on a free port.
class ServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    base_ = fs::temp_directory_path() / ("semvis_server_test_" + std::to_string(::getpid()));
    fs::remove_all(base_);
    CreateDirectories(base_ / "web" / "js");
    CreateDirectories(base_ / "data");
    std::ofstream(base_ / "web" / "index.html") << "<!doctype html><title>semvis</title>";
    std::ofstream(base_ / "web" / "js" / "app.js") << "export const x = 1;";
    std::ofstream(base_ / "secret.txt") << "secret";
    fs::create_directory_symlink("/etc", base_ / "web" / "etc");
    fs::create_symlink(base_ / "secret.txt", base_ / "web" / "secret.txt");
    testing::WriteTinyReconstruction(base_ / "recon");
    recon_ = new ReconFolder(base_ / "recon");
    ScenarioOverrides overrides;
    overrides.seed = 11;
    const Scenario scenario = ReadScenario(fs::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_200x.json", overrides);
    ServeSessionOptions options;
    options.live.charge_compute = false;
    options.speed = 0;
    options.data_dir = base_ / "data";
    session_ = ServeSession::Simulated(scenario, "gripper_static_200x.json", options).release();
  }
  static void TearDownTestSuite() {
    delete session_;
    delete recon_;
    fs::remove_all(base_);
  }

  ViewerServerOptions Options(const std::string& token = "") const {
    ViewerServerOptions o;
    o.port = 0;
    o.web_root = base_ / "web";
    o.token = token;
    return o;
  }

  static fs::path base_;
  static ReconFolder* recon_;
  static ServeSession* session_;
};
fs::path ServerTest::base_;
ReconFolder* ServerTest::recon_ = nullptr;
ServeSession* ServerTest::session_ = nullptr;

httplib::Result Post(httplib::Client& c, const std::string& body) {
  return c.Post("/api/control", body, "application/json");
}

TEST_F(ServerTest, StaticFilesAndNoWayOut) {
  ViewerServer server(Options(), session_, recon_);
  httplib::Client c("127.0.0.1", server.Start());
  auto r = c.Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body, "<!doctype html><title>semvis</title>");
  EXPECT_EQ(r->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_EQ(r->get_header_value("Cache-Control"), "no-store");
  r = c.Get("/js/app.js");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("Content-Type"), "text/javascript; charset=utf-8");
  if (fs::exists("/usr/share/javascript/three/three.module.js")) {
    r = c.Get("/vendor/three/three.module.js");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    EXPECT_GT(r->body.size(), 100000u);
  }
  // `..` (plain, encoded, doubly encoded, with backslashes), absolute paths and symlinks out.
  for (const char* path : {"/../secret.txt", "/js/../../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E%2Fsecret.txt",
                           "/%252e%252e/secret.txt", "/..%5csecret.txt", "//etc/passwd", "/etc/passwd",
                           "/secret.txt", "/vendor/three/../../../../etc/passwd",
                           "/vendor/three/%2e%2e/%2e%2e/%2e%2e/%2e%2e/etc/passwd", "/missing.js"}) {
    r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 404) << path;
    EXPECT_EQ(r->body.find("root:"), std::string::npos) << path;
    EXPECT_EQ(r->body.find("secret\n"), std::string::npos) << path;
  }
  r = c.Get("/api/nothing");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

TEST_F(ServerTest, StateControlFrameAndBadInput) {
  ViewerServer server(Options(), session_, recon_);
  httplib::Client c("127.0.0.1", server.Start());
  auto r = Post(c, R"({"action": "step"})");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const int frame = json::parse(r->body)["frame"];
  r = c.Get("/api/state");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/json");
  const json state = json::parse(r->body);
  EXPECT_EQ(state["frame"], frame);
  EXPECT_EQ(state["bodies"][0]["status"], "ok");
  for (const char* key : {"t_s", "running", "roi", "target_hz", "measured_hz", "estimated_hz", "image", "truth"}) {
    EXPECT_TRUE(state.contains(key)) << key;
  }
  for (const char* key : {"index", "name", "status", "reason", "pose", "rms_px", "sigma_px", "error_px", "outline"}) {
    EXPECT_TRUE(state["bodies"][0].contains(key)) << key;
  }
  r = c.Get("/api/frame.png?n=0");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(r->body.substr(0, 4), "\x89PNG");
  EXPECT_EQ(static_cast<int>(r->body[25]), 2);  // IHDR colour type: RGB
  r = c.Get("/api/frame.png?raw=1");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->body.substr(0, 4), "\x89PNG");
  EXPECT_EQ(static_cast<int>(r->body[24]), 16);  // bit depth: the scan's counts
  EXPECT_EQ(static_cast<int>(r->body[25]), 0);   // grey

  // Bad control values: 400, one line, and the session is unaffected.
  const std::string before = c.Get("/api/state")->body;
  for (const char* body : {"{oops", R"({"action": "roi", "on": true, "target_hz": -1})",
                           R"({"action": "reset_pose", "body": 9, "shift_px": [1, 1]})", R"({"action": "warp"})",
                           R"({"action": "save", "dir": "../../tmp/x"})", ""}) {
    r = Post(c, body);
    ASSERT_TRUE(r) << body;
    EXPECT_EQ(r->status, 400) << body;
    ASSERT_FALSE(r->body.empty()) << body;
    EXPECT_EQ(r->body.find('\n'), r->body.size() - 1) << body << ": " << r->body;
    EXPECT_EQ(c.Get("/api/state")->body, before) << body;
  }
  r = Post(c, R"({"action": "save", "dir": "run1"})");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  for (const char* file : {"poses.jsonl", "frames.jsonl", "settings.json"}) {
    EXPECT_TRUE(fs::is_regular_file(base_ / "data" / "run1" / file)) << file;
  }
}

// Reads `events` SSE events from /api/events, then disconnects.
std::vector<json> ReadEvents(int port, int events, const std::string& token = "") {
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(60, 0);
  std::vector<json> out;
  std::string buffer;
  httplib::Headers headers;
  if (!token.empty()) headers.emplace("Authorization", "Bearer " + token);
  c.Get("/api/events", headers, [&](const char* data, std::size_t n) {
    buffer.append(data, n);
    for (std::size_t end; (end = buffer.find("\n\n")) != std::string::npos;) {
      const std::string message = buffer.substr(0, end);
      buffer.erase(0, end + 2);
      const std::size_t at = message.find("data: ");
      if (message.rfind("event: frame\n", 0) == 0 && at != std::string::npos) out.push_back(json::parse(message.substr(at + 6)));
    }
    return static_cast<int>(out.size()) < events;  // false: disconnect
  });
  return out;
}

TEST_F(ServerTest, EventsStreamFramesAndADisconnectDoesNotStopTheSession) {
  ViewerServer server(Options(), session_, recon_);
  const int port = server.Start();
  httplib::Client c("127.0.0.1", port);
  ASSERT_EQ(Post(c, R"({"action": "start"})")->status, 200);
  const std::vector<json> events = ReadEvents(port, 3);
  ASSERT_EQ(events.size(), 3u);
  for (std::size_t i = 1; i < events.size(); ++i) EXPECT_GT(events[i]["frame"], events[i - 1]["frame"]);
  EXPECT_EQ(events[2]["frame_url"], "/api/frame.png?n=" + std::to_string(events[2]["frame"].get<int>()));
  EXPECT_GT(events[2]["scan_end_ms"].get<double>(), 1.6e12);
  EXPECT_EQ(events[2]["bodies"][0]["status"], "ok");
  // The client has gone: the session keeps stepping.
  const int after = json::parse(c.Get("/api/state")->body)["frame"];
  const auto later = session_->WaitNewer(session_->Latest()->sequence + 1, std::chrono::seconds(60));
  EXPECT_GT(later->frame, after);
  EXPECT_TRUE(json::parse(c.Get("/api/state")->body)["running"]);
  ASSERT_EQ(Post(c, R"({"action": "pause"})")->status, 200);
}

TEST_F(ServerTest, PauseOnDisconnectWhenAsked) {
  ViewerServerOptions o = Options();
  o.pause_on_disconnect = true;
  ViewerServer server(o, session_, recon_);
  const int port = server.Start();
  httplib::Client c("127.0.0.1", port);
  ASSERT_EQ(Post(c, R"({"action": "start"})")->status, 200);
  EXPECT_EQ(ReadEvents(port, 2).size(), 2u);
  bool paused = false;
  for (int i = 0; i < 100 && !paused; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    paused = !session_->running();
  }
  EXPECT_TRUE(paused);
}

TEST_F(ServerTest, TokenRequiredOffLoopback) {
  const std::string token = "0123456789abcdef0123456789abcdef";
  ViewerServer server(Options(token), session_, recon_);
  const int port = server.Start();
  httplib::Client c("127.0.0.1", port);
  for (const char* path : {"/", "/js/app.js", "/api/state", "/api/frame.png", "/api/events", "/api/recon"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 401) << path;
  }
  auto r = Post(c, R"({"action": "step"})");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = c.Get("/api/state?token=wrong");
  EXPECT_EQ(r->status, 401);
  r = c.Get("/api/state", {{"Authorization", "Bearer " + token.substr(0, 31) + "0"}});
  EXPECT_EQ(r->status, 401);
  r = c.Get("/api/state", {{"Authorization", "Bearer " + token}});
  EXPECT_EQ(r->status, 200);
  // The first page load with ?token= sets the cookie that the page's other requests carry.
  r = c.Get("/?token=" + token);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const std::string cookie = r->get_header_value("Set-Cookie");
  EXPECT_EQ(cookie.rfind("semvis_token=" + token + ";", 0), 0u) << cookie;
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos);
  r = c.Get("/js/app.js", {{"Cookie", "semvis_token=" + token}});
  EXPECT_EQ(r->status, 200);
  // The event stream opens with the token (its status, before any event).
  int status = 0;
  httplib::Client e("127.0.0.1", port);
  e.Get("/api/events", {{"Authorization", "Bearer " + token}},
        [&](const httplib::Response& response) {
          status = response.status;
          return false;
        },
        [](const char*, std::size_t) { return false; });
  EXPECT_EQ(status, 200);
}

TEST_F(ServerTest, Reconstruction) {
  ViewerServer server(Options(), nullptr, recon_);
  httplib::Client c("127.0.0.1", server.Start());
  auto r = c.Get("/api/recon");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200);
  const json s = json::parse(r->body);
  EXPECT_EQ(s["points"], 3);
  EXPECT_TRUE(s["has_mesh"]);
  EXPECT_EQ(s["cameras"].size(), 2u);
  r = c.Get("/api/recon/points.bin");
  EXPECT_EQ(r->body.size(), 72u);
  EXPECT_EQ(r->get_header_value("Content-Type"), "application/octet-stream");
  r = c.Get("/api/recon/mesh.bin");
  EXPECT_EQ(r->body.size(), 48u);
  r = c.Get("/api/recon/track?point=0");
  ASSERT_EQ(r->status, 200);
  EXPECT_EQ(json::parse(r->body)["observations"].size(), 2u);
  for (const char* bad : {"/api/recon/track?point=3", "/api/recon/track?point=-1", "/api/recon/track?point=abc",
                          "/api/recon/track?point=1x", "/api/recon/track", "/api/recon/track?point=99999999999999"}) {
    r = c.Get(bad);
    ASSERT_TRUE(r) << bad;
    EXPECT_EQ(r->status, 400) << bad;
  }
  // No session was given: its API says so.
  EXPECT_EQ(c.Get("/api/state")->status, 404);
}

TEST_F(ServerTest, PortInUseIsAClearError) {
  ViewerServer first(Options(), session_, recon_);
  ViewerServerOptions o = Options();
  o.port = first.Start();
  ViewerServer second(o, session_, recon_);
  try {
    second.Start();
    FAIL() << "bound a port in use";
  } catch (const RuntimeError& e) {
    EXPECT_NE(std::string(e.what()).find("127.0.0.1:" + std::to_string(o.port) + ": cannot listen"), std::string::npos)
        << e.what();
  }
  o.bind = "0.0.0.0";
  EXPECT_THROW(ViewerServer(o, session_, recon_), InvalidArgument);  // off loopback without a token
  o = Options();
  o.web_root = base_ / "missing";
  EXPECT_THROW(ViewerServer(o, session_, recon_), InvalidArgument);
}

}  // namespace
}  // namespace semvis
