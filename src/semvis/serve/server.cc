#include "semvis/serve/server.h"

#include <atomic>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/serve/path_safety.h"
#include "semvis/serve/recon_browser.h"
#include "semvis/serve/serve_session.h"
#include "semvis/serve/token.h"

// Last: <resolv.h>, which httplib includes, defines `_res`, a parameter name in Eigen.
#include <httplib.h>

namespace semvis {

std::string ViewerServerOptions::Problem() const {
  std::ostringstream s;
  if (bind.empty()) s << "bind: empty address";
  else if (port < 0 || port > 65535) s << "port " << port << " (need 0..65535)";
  else if (!std::filesystem::is_directory(web_root)) s << "web_root " << web_root.string() << ": not a folder";
  else if (threads < 4) s << "threads " << threads << " (need >= 4)";
  else if (!IsLoopbackAddress(bind) && token.empty()) s << "bind " << bind << ": a non-loopback address needs a token";
  return s.str();
}

std::filesystem::path DefaultWebRoot(const std::filesystem::path& executable) {
  std::vector<std::filesystem::path> candidates;
  if (!executable.empty()) {
    std::error_code error;
    const std::filesystem::path exe = std::filesystem::canonical(executable, error);
    if (!error) candidates.push_back(exe.parent_path().parent_path() / "share" / "semvis" / "web");
  }
  candidates.emplace_back(SEMVIS_INSTALL_WEB_DIR);
  candidates.emplace_back(SEMVIS_SOURCE_WEB_DIR);
  for (const auto& c : candidates) {
    if (std::filesystem::is_regular_file(c / "index.html")) return c;
  }
  return SEMVIS_SOURCE_WEB_DIR;
}

namespace {

const char* ContentType(const std::filesystem::path& file) {
  static const std::map<std::string, const char*> kTypes = {
      {".html", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"},
      {".json", "application/json"}, {".png", "image/png"}, {".svg", "image/svg+xml"},
      {".ico", "image/x-icon"}, {".txt", "text/plain; charset=utf-8"}, {".map", "application/json"}};
  const auto it = kTypes.find(file.extension().string());
  return it == kTypes.end() ? "application/octet-stream" : it->second;
}

// One line: the reason's newlines become spaces.
void Fail(httplib::Response& res, int status, std::string reason) {
  for (char& c : reason) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  res.status = status;
  res.set_content(reason + "\n", "text/plain; charset=utf-8");
}

}  // namespace

struct ViewerServer::Impl {
  ViewerServerOptions options;
  ServeSession* session = nullptr;
  const ReconFolder* recon = nullptr;
  httplib::Server http;
  std::thread listener;
  std::atomic<bool> stopping{false};
  std::atomic<int> streams{0};
  int port = 0;

  void ServeFile(const std::filesystem::path& root, const std::string& relative, httplib::Response& res) {
    const std::optional<std::filesystem::path> file = ResolveUnder(root, relative);
    if (!file || !std::filesystem::is_regular_file(*file)) return Fail(res, 404, "not found: /" + relative);
    try {
      res.set_content(ReadFile(*file, std::size_t{256} << 20), ContentType(*file));
    } catch (const std::exception&) {
      Fail(res, 404, "not found: /" + relative);
    }
  }

  bool Authorized(const httplib::Request& req) const {
    const std::string given = RequestToken(req.get_header_value("Authorization"), req.get_param_value("token"),
                                           req.get_header_value("Cookie"));
    return TokenMatches(options.token, given);
  }

  // The event stream: the current frame first, then one event per new snapshot, a comment
  // each second without one; ends when the client goes or the server stops.
  void Events(httplib::Response& res) {
    auto last = std::make_shared<std::uint64_t>(0);
    ++streams;
    res.set_header("Cache-Control", "no-store");
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, last](std::size_t, httplib::DataSink& sink) {
          if (stopping || session->closed()) return false;
          const auto snapshot = session->WaitNewer(*last, std::chrono::milliseconds(1000));
          std::string message;
          if (snapshot->sequence > *last) {
            *last = snapshot->sequence;
            message = "event: frame\ndata: " + snapshot->event_json + "\n\n";
          } else {
            message = ": keepalive\n\n";
          }
          return !stopping && sink.write(message.data(), message.size());
        },
        [this](bool) {
          if (--streams == 0 && options.pause_on_disconnect && !stopping) session->Pause();
        });
  }

  void Routes() {
    http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      res.set_header("Cache-Control", "no-store");
      if (options.token.empty()) return httplib::Server::HandlerResponse::Unhandled;
      if (!Authorized(req)) {
        Fail(res, 401, "missing or wrong token (Authorization: Bearer T, or ?token=T)");
        return httplib::Server::HandlerResponse::Handled;
      }
      // The page's images, scripts and event stream carry the token as a cookie from here on.
      if (req.has_param("token")) {
        res.set_header("Set-Cookie", "semvis_token=" + options.token + "; Path=/; HttpOnly; SameSite=Strict");
      }
      return httplib::Server::HandlerResponse::Unhandled;
    });
    http.Get("/api/state", [this](const httplib::Request&, httplib::Response& res) {
      if (!session) return Fail(res, 404, "no session: serve was started with --open only");
      res.set_content(session->StateJson(), "application/json");
    });
    http.Get("/api/events", [this](const httplib::Request&, httplib::Response& res) {
      if (!session) return Fail(res, 404, "no session: serve was started with --open only");
      Events(res);
    });
    http.Get("/api/frame.png", [this](const httplib::Request& req, httplib::Response& res) {
      if (!session) return Fail(res, 404, "no session: serve was started with --open only");
      const std::string png = req.get_param_value("raw") == "1" ? session->RawPng() : session->Latest()->overlay_png;
      if (png.empty()) return Fail(res, 404, "no frame yet: start or step the session");
      res.set_content(png, "image/png");
    });
    http.Post("/api/control", [this](const httplib::Request& req, httplib::Response& res) {
      if (!session) return Fail(res, 404, "no session: serve was started with --open only");
      const std::string problem = session->Control(req.body);
      if (!problem.empty()) return Fail(res, 400, problem);
      res.set_content(nlohmann::json{{"ok", true}, {"frame", session->Latest()->frame}}.dump(), "application/json");
    });
    http.Get("/api/recon", [this](const httplib::Request&, httplib::Response& res) {
      if (!recon) return Fail(res, 404, "no reconstruction: start serve with --open DIR");
      res.set_content(recon->SummaryJson(), "application/json");
    });
    http.Get("/api/recon/points.bin", [this](const httplib::Request&, httplib::Response& res) {
      if (!recon) return Fail(res, 404, "no reconstruction: start serve with --open DIR");
      res.set_content(recon->PointsBinary(), "application/octet-stream");
    });
    http.Get("/api/recon/mesh.bin", [this](const httplib::Request&, httplib::Response& res) {
      if (!recon) return Fail(res, 404, "no reconstruction: start serve with --open DIR");
      if (!recon->has_mesh()) return Fail(res, 404, "the reconstruction has no mesh.ply");
      res.set_content(recon->MeshBinary(), "application/octet-stream");
    });
    http.Get("/api/recon/track", [this](const httplib::Request& req, httplib::Response& res) {
      if (!recon) return Fail(res, 404, "no reconstruction: start serve with --open DIR");
      const std::string text = req.get_param_value("point");
      std::size_t used = 0;
      long point = -1;
      try {
        point = std::stol(text, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (text.empty() || used != text.size()) return Fail(res, 400, "track: ?point= must be a point index, got \"" + text + "\"");
      try {
        res.set_content(recon->TrackJson(static_cast<int>(std::clamp(point, -1L, 1L << 30))), "application/json");
      } catch (const InvalidArgument& e) {
        Fail(res, 400, std::string("track: ") + WithoutLocation(e.what()));
      }
    });
    http.Get(R"(/api/(.*))", [](const httplib::Request& req, httplib::Response& res) {
      Fail(res, 404, "no such API: " + req.path);
    });
    http.Get("/", [this](const httplib::Request&, httplib::Response& res) { ServeFile(options.web_root, "index.html", res); });
    http.Get(R"(/vendor/three/(.+))", [this](const httplib::Request& req, httplib::Response& res) {
      ServeFile(options.three_root, req.matches[1], res);
    });
    http.Get(R"(/(.+))", [this](const httplib::Request& req, httplib::Response& res) {
      ServeFile(options.web_root, req.matches[1], res);
    });
  }
};

ViewerServer::ViewerServer(const ViewerServerOptions& options, ServeSession* session, const ReconFolder* recon)
    : impl_(std::make_unique<Impl>()) {
  SEMVIS_CHECK(options.Problem().empty(), "serve: " << options.Problem());
  impl_->options = options;
  impl_->session = session;
  impl_->recon = recon;
  const int threads = options.threads;
  impl_->http.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  impl_->http.set_payload_max_length(std::size_t{1} << 20);
  // httplib's default sets SO_REUSEPORT, with which a second server binds a port in use and the
  // kernel splits the connections between the two. SO_REUSEADDR alone: a restart need not wait
  // out TIME_WAIT, and a port in use is an error.
  impl_->http.set_socket_options([](int sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  impl_->Routes();
}

ViewerServer::~ViewerServer() { Stop(); }

int ViewerServer::Start() {
  Impl& s = *impl_;
  bool bound = false;
  if (s.options.port == 0) {
    s.port = s.http.bind_to_any_port(s.options.bind);
    bound = s.port > 0;
  } else {
    bound = s.http.bind_to_port(s.options.bind, s.options.port);
    s.port = s.options.port;
  }
  SEMVIS_CHECK_RUNTIME(bound, s.options.bind << ":" << s.options.port
                                             << ": cannot listen (the port is in use, or the address is not this host's)");
  s.listener = std::thread([&s] { s.http.listen_after_bind(); });
  // httplib's stop() does nothing before the listening thread has marked the server running, so
  // a Stop() right after Start() would leave it listening and the join hanging: wait for it.
  while (!s.http.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return s.port;
}

void ViewerServer::Stop() {
  Impl& s = *impl_;
  if (s.stopping.exchange(true)) return;
  s.http.stop();
  if (s.listener.joinable()) s.listener.join();
}

}  // namespace semvis
