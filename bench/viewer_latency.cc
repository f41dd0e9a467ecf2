// bench_viewer_latency: the server side of the viewer's latency (issue 18): from the end of a
// simulated scan (the server's "scan_end_ms", taken when the paced simulated SEM returns the
// scan, as an instrument would) to (a) the frame's event received by an SSE client and (b) its
// overlay PNG fetched by that client, over loopback TCP, as the page does. The page's own
// figure (decode and draw, tests/web/viewer_bench.js) adds the browser's part.
//
//   bench_viewer_latency [--scenario FILE] [--roi-hz H (0: full frames)] [--seconds S]
//                        [--warmup-s W] [--seed N]
// Prints one JSON line: frames, the event rate, and the median / p90 / max of both latencies (ms).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "semvis/microscope/scenario.h"
#include "semvis/serve/serve_session.h"
#include "semvis/serve/server.h"

// Last: <resolv.h>, which httplib includes, defines `_res`, a parameter name in Eigen.
#include <httplib.h>

namespace {

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * (v.size() - 1) + 0.5)];
}

nlohmann::json Figures(const std::vector<double>& v) {
  return {{"median_ms", Quantile(v, 0.5)}, {"p90_ms", Quantile(v, 0.9)}, {"max_ms", Quantile(v, 1.0)}};
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenario_path = std::string(SEMVIS_SOURCE_DIR) + "/scenarios/gripper_rectangle.json";
  double roi_hz = 20, seconds = 20, warmup_s = 2;
  long seed = 1;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--scenario") scenario_path = v;
    else if (a == "--roi-hz") roi_hz = std::atof(v.c_str());
    else if (a == "--seconds") seconds = std::atof(v.c_str());
    else if (a == "--warmup-s") warmup_s = std::atof(v.c_str());
    else if (a == "--seed") seed = std::atol(v.c_str());
    else {
      std::fprintf(stderr, "bench_viewer_latency: unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  semvis::ScenarioOverrides overrides;
  overrides.seed = static_cast<std::uint64_t>(seed);
  const semvis::Scenario scenario = semvis::ReadScenario(scenario_path, overrides);
  semvis::ServeSessionOptions options;
  options.live.roi = roi_hz > 0;
  options.live.target_hz = roi_hz;
  options.live.charge_compute = true;  // as `semvis serve` runs: the host's time is on the clock
  options.speed = 1;
  auto session = semvis::ServeSession::Simulated(scenario, scenario_path, options);
  semvis::ViewerServerOptions server_options;
  server_options.port = 0;
  server_options.web_root = semvis::DefaultWebRoot(argv[0]);
  if (!std::filesystem::is_directory(server_options.web_root)) server_options.web_root = std::filesystem::temp_directory_path();
  semvis::ViewerServer server(server_options, session.get(), nullptr);
  const int port = server.Start();
  session->Start();

  std::vector<double> event_ms, png_ms;
  int frames = 0;
  const double start_ms = NowMs();
  double first_ms = 0, last_ms = 0;
  httplib::Client events("127.0.0.1", port), frames_client("127.0.0.1", port);
  events.set_read_timeout(30, 0);
  std::string buffer;
  events.Get("/api/events", [&](const char* data, std::size_t n) {
    const double received = NowMs();
    buffer.append(data, n);
    for (std::size_t end; (end = buffer.find("\n\n")) != std::string::npos;) {
      const std::string message = buffer.substr(0, end);
      buffer.erase(0, end + 2);
      const std::size_t at = message.find("data: ");
      if (message.rfind("event: frame\n", 0) != 0 || at == std::string::npos) continue;
      const nlohmann::json e = nlohmann::json::parse(message.substr(at + 6));
      if (received - start_ms < warmup_s * 1e3) continue;
      const double scan_end = e["scan_end_ms"].get<double>();
      const auto png = frames_client.Get(e["frame_url"].get<std::string>());
      const double fetched = NowMs();
      if (!png || png->status != 200) continue;
      event_ms.push_back(received - scan_end);
      png_ms.push_back(fetched - scan_end);
      if (frames++ == 0) first_ms = received;
      last_ms = received;
    }
    return NowMs() - start_ms < (warmup_s + seconds) * 1e3;
  });
  session->Pause();
  server.Stop();
  session->Close();
  const nlohmann::json out = {{"bench", "viewer_latency"},
                              {"scenario", scenario_path},
                              {"roi_hz", roi_hz},
                              {"frames", frames},
                              {"event_rate_hz", frames > 1 ? (frames - 1) / ((last_ms - first_ms) / 1e3) : 0.0},
                              {"scan_end_to_event", Figures(event_ms)},
                              {"scan_end_to_png", Figures(png_ms)}};
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
