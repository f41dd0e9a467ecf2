// The C++ side of bench/python_overhead.py: builds the tracker from the same files the Python
// side reads (camera JSON, STL models, pose JSON per body, one frame) and tracks the frame N times
// in a row, timed around Tracker::Track only; prints {"ms_per_track": ..., "translations": [...]}.
// Usage: bench_python_overhead CAMERA FRAME N MODEL INIT [MODEL INIT ...]
#include <chrono>
#include <cstdio>
#include <exception>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/camera/camera_io.h"
#include "semvis/core/check.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/track/tracker.h"

int main(int argc, char** argv) {
  if (argc < 6 || (argc - 4) % 2 != 0) {
    std::fprintf(stderr, "usage: %s CAMERA FRAME N MODEL INIT [MODEL INIT ...]\n", argv[0]);
    return 2;
  }
  try {
    const semvis::Camera camera = semvis::ReadCameraFile(argv[1]);
    const semvis::SemImage frame = semvis::ReadSemImage(argv[2]);
    const int n = std::stoi(argv[3]);
    SEMVIS_CHECK(n >= 1, "N must be >= 1, got " << n);
    std::vector<semvis::EdgeModel> models;
    std::vector<semvis::SE3> poses;
    for (int i = 4; i < argc; i += 2) {
      models.push_back(semvis::BuildEdgeModel(semvis::ReadStl(argv[i]).mesh));
      poses.push_back(semvis::ReadPoseFile(argv[i + 1]));
    }
    semvis::Tracker tracker(camera, std::move(models), poses, semvis::TrackerOptions{});
    double seconds = 0;
    semvis::TrackResult result;
    for (int k = 0; k < n; ++k) {
      const auto start = std::chrono::steady_clock::now();
      result = tracker.Track(frame.pixels.view());
      seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    nlohmann::json out = {{"ms_per_track", seconds * 1e3 / n}, {"translations", nlohmann::json::array()}};
    for (const semvis::BodyTrackResult& b : result.bodies) {
      const Eigen::Vector3d& t = b.camera_from_model.translation();
      out["translations"].push_back({t.x(), t.y(), t.z()});
    }
    std::printf("%s\n", out.dump().c_str());
    return 0;
  } catch (const semvis::InvalidArgument& e) {
    std::fprintf(stderr, "%s\n", semvis::WithoutLocation(e.what()));
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", semvis::WithoutLocation(e.what()));
    return 1;
  }
}
