// `semvis`: one table from subcommand to RunX (as COLMAP's exe/colmap.cc). Errors reach
// the user as one line; exit 2 for bad input or usage, 1 for failures at run time.
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"

namespace {

struct Command {
  const char* name;
  int (*run)(int, char**);
  const char* help;
};

constexpr Command kCommands[] = {
    {"camera", semvis::apps::RunCamera, "SEM camera for a magnification and working distance"},
    {"scan-time", semvis::apps::RunScanTime, "scan duration and frame rate (Table 4.1)"},
    {"info", semvis::apps::RunInfo, "image size and SEM metadata of an image file, as JSON"},
    {"model", semvis::apps::RunModel, "write a CAD model (gripper, probe, pollen, from-mask, ...) as STL"},
    {"track", semvis::apps::RunTrack, "track rigid bodies through SEM images (model-based edges)"},
    {"live", semvis::apps::RunLive, "live closed-loop tracking on the simulated SEM, full frame or regions of interest"},
    {"serve", semvis::apps::RunServe, "the live viewer in the browser: a tracking session, its controls and a reconstruction"},
    {"plot", semvis::apps::RunPlot, "plot tracked poses against frame number (PNG)"},
    {"force", semvis::apps::RunForce, "force sensing: spring stiffness from tracked probe and cantilever poses (sec. 4.9.1)"},
    {"mesh-info", semvis::apps::RunMeshInfo, "triangles, edge classes, bounding box of an STL model, as JSON"},
    {"simulate", semvis::apps::RunSimulate, "render a scenario with the simulated SEM: TIFF frames, ground truth"},
    {"factorize", semvis::apps::RunFactorize, "missing-data matrix factorization (CBC + VarPro) of a measurement matrix"},
    {"reconstruct", semvis::apps::RunReconstruct, "3D point cloud from an SEM tilt/rotation series (features, tracks, factorization)"},
    {"dense", semvis::apps::RunDense, "dense point cloud from a reconstruct result: rectified pairs, SGBM, multi-view fusion"},
    {"calibrate", semvis::apps::RunCalibrate, "target-free calibration (f, regime, residual map) from one tilt series (sec. 3.4)"},
    {"drift", semvis::apps::RunDrift, "drift of one field over a time series: rate, linearity, uniformity, correction (sec. 3.5)"},
    {"optics-fit", semvis::apps::RunOpticsFit, "lambda and d_o of eq. 3.7 from calibrations at several (M, d_w), with intervals"},
    {"profile", semvis::apps::RunProfile, "profile, roughness Sa/Sq and step height on a height map (TIFF)"},
};

// Library errors read "semvis/<module>/<file>.cc:<line>: <message>"; users get the message.
void PrintUsage(std::FILE* out) {
  std::fprintf(out, "usage: semvis COMMAND [options]   (semvis COMMAND --help)\n\ncommands:\n");
  for (const Command& c : kCommands) std::fprintf(out, "  %-12s %s\n", c.name, c.help);
}

}  // namespace

int main(int argc, char** argv) {
  using namespace semvis::apps;
  if (argc < 2) {
    PrintUsage(stderr);
    return kExitUsage;
  }
  if (!std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    PrintUsage(stdout);
    return kExitOk;
  }
  for (const Command& c : kCommands) {
    if (std::strcmp(argv[1], c.name) != 0) continue;
    const std::string name = std::string("semvis ") + c.name;
    try {
      return c.run(argc - 1, argv + 1);
    } catch (const semvis::InvalidArgument& e) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), semvis::WithoutLocation(e.what()));
      return kExitUsage;
    } catch (const semvis::IoError& e) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), semvis::WithoutLocation(e.what()));
      return kExitUsage;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), semvis::WithoutLocation(e.what()));
      return kExitFailure;
    }
  }
  std::fprintf(stderr, "semvis: unknown command '%s' (see 'semvis --help')\n", argv[1]);
  return kExitUsage;
}
