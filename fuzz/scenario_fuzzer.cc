// libFuzzer entry: ParseScenario on arbitrary bytes, relative STL paths resolved in a
// temporary folder holding one small model (tetra.stl). A parsed scenario must pass
// Scene::Check, have a positive finite dwell, at least one frame and every region inside the
// image; InvalidArgument and IoError are the accepted errors. Meshes are bounded by
// ScenarioLimits, set low here (200 k triangles, 3e7 generator steps) so that one input
// stays well under a second with the sanitizers.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <unistd.h>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/log.h"
#include "semvis/microscope/scenario.h"

namespace {

std::filesystem::path g_base_dir;

void CheckScenario(const semvis::Scenario& s) {
  s.scene.Check();  // throws: a finding
  if (s.frames < 1 || !(s.dwell_s > 0) || !std::isfinite(s.dwell_s)) __builtin_trap();
  const semvis::ScanRequest request = s.FrameRequest();
  for (const semvis::ScanRegion& r : request.regions) {
    if (r.u0 < 0 || r.v0 < 0 || r.width <= 0 || r.height <= 0 || r.u0 + r.width > request.image_width ||
        r.v0 + r.height > request.image_height) {
      __builtin_trap();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_base_dir = std::filesystem::temp_directory_path() /
               ("semvis_scenario_fuzz_" + std::to_string(::getpid()));
  semvis::CreateDirectories(g_base_dir);
  semvis::WriteFileAtomic(g_base_dir / "tetra.stl",
                          "solid t\n"
                          "facet normal 0 0 -1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\nvertex 1 0 0\n"
                          "endloop\nendfacet\n"
                          "facet normal 0 -1 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 0 1\n"
                          "endloop\nendfacet\n"
                          "facet normal -1 0 0\nouter loop\nvertex 0 0 0\nvertex 0 0 1\nvertex 0 1 0\n"
                          "endloop\nendfacet\n"
                          "facet normal 1 1 1\nouter loop\nvertex 1 0 0\nvertex 0 1 0\nvertex 0 0 1\n"
                          "endloop\nendfacet\nendsolid t\n");
  semvis::SetLogLevel(semvis::LogLevel::kError);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    semvis::ScenarioOverrides overrides;
    overrides.limits.max_triangles = 200'000;
    overrides.limits.max_generator_work = 3e7;
    CheckScenario(semvis::ParseScenario(text, "fuzz.json", g_base_dir, overrides));
  } catch (const semvis::InvalidArgument&) {
  } catch (const semvis::IoError&) {
  }
  return 0;
}
