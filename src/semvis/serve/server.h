// The HTTP server of `semvis serve` (issue 18; the API is docs/viewer.md): the page's static
// files, three.js from Debian, the session's REST API and its Server-Sent-Events stream, and
// the reconstruction browser. cpp-httplib (Debian's libcpp-httplib-dev) runs it on a thread
// pool; no httplib type appears here.
//
// Security: with a non-empty token every request must carry it (token.h: Bearer header,
// ?token= or the cookie a ?token= request sets), else 401; static paths are resolved inside
// their folder (path_safety.h), else 404. Control errors are 400 with one line (the session is
// unchanged). A client that disconnects ends only its own stream.
#pragma once

#include <filesystem>
#include <memory>
#include <string>

namespace semvis {

class ServeSession;
class ReconFolder;

struct ViewerServerOptions {
  std::string bind = "127.0.0.1";
  int port = 8080;                        // 0: any free port
  std::filesystem::path web_root;         // the page (index.html, ...); must exist
  std::filesystem::path three_root = "/usr/share/javascript/three";  // Debian's libjs-three
  std::string token;                      // non-empty: required on every request
  bool pause_on_disconnect = false;       // pause the session when its last event client goes
  int threads = 32;                       // each open event stream holds one
  std::string Problem() const;            // empty when valid, else the field and its value
};

// The page's folder for an executable at `executable`: <prefix>/share/semvis/web when the
// executable is <prefix>/bin/semvis and that folder exists, else the install prefix's, else the
// source tree's web/ (compiled in); the first that holds index.html, or the source tree's.
std::filesystem::path DefaultWebRoot(const std::filesystem::path& executable);

class ViewerServer {
 public:
  // `session` and `recon` may be null (a server for a reconstruction only, or a session only);
  // both must outlive the server.
  ViewerServer(const ViewerServerOptions& options, ServeSession* session, const ReconFolder* recon);
  ~ViewerServer();  // Stop()
  ViewerServer(const ViewerServer&) = delete;
  ViewerServer& operator=(const ViewerServer&) = delete;

  // Binds and starts serving on a thread; returns the port. Throws InvalidArgument for bad
  // options and RuntimeError naming the address and port when it cannot bind (in use).
  int Start();
  // Ends the event streams (within a second) and the server; idempotent.
  void Stop();

  struct Impl;  // server.cc

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace semvis
