// `semvis camera`: the SEM camera (eq. 3.7) for a magnification and working distance, its
// pixel size, depth of field and projection regime (sec. 3.3), as one JSON object.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/camera/camera_json.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"

namespace semvis::apps {
namespace {

// kPositive prints the whole double range; say what is wrong instead.
const CLI::Validator kPositive(
    [](std::string& text) -> std::string {
      try {
        std::size_t used = 0;
        const double x = std::stod(text, &used);
        if (used == text.size() && std::isfinite(x) && x > 0) return "";
      } catch (const std::exception&) {
      }
      return "expected a positive number, got '" + text + "'";
    },
    "POSITIVE");

}  // namespace

int RunCamera(int argc, char** argv) {
  CLI::App app("SEM camera for a magnification and working distance (thesis eq. 3.7, sec. 3.3)",
               "semvis camera");
  SemOptics optics;
  double magnification = 0, wd_m = 0, depth_range_m = 0, tolerance_px = 1.0;
  int width = 0, height = 0;
  std::string model = "auto";
  app.add_option("--magnification", magnification, "vendor magnification M")
      ->required()
      ->check(kPositive);
  app.add_option("--working-distance", wd_m, "working distance d_w (metres)")
      ->required()
      ->check(kPositive);
  app.add_option("--width", width, "image width (px)")->required()->check(kPositive);
  app.add_option("--height", height, "image height (px)")->required()->check(kPositive);
  app.add_option("--lambda", optics.lambda_per_m,
                 "1 / reference display width (1/m); f_px = lambda*M*(d_w+d_o)*width")
      ->capture_default_str();
  app.add_option("--offset", optics.offset_m, "lens-to-pivot offset d_o (metres)")
      ->capture_default_str();
  app.add_option("--aperture-half-angle", optics.aperture_half_angle_rad,
                 "beam convergence half-angle (rad)")
      ->capture_default_str();
  app.add_option("--depth-range", depth_range_m,
                 "depth range of the scene (metres); <= 0: the depth of field")
      ->capture_default_str();
  app.add_option("--tolerance-px", tolerance_px, "largest acceptable model error (px)")
      ->check(kPositive)
      ->capture_default_str();
  app.add_option("--model", model, "camera model")
      ->check(CLI::IsMember({"perspective", "parallel", "auto"}))
      ->capture_default_str();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  SEMVIS_CHECK(optics.Check(), "--lambda and --aperture-half-angle must be positive numbers, "
                               "--offset a finite number");
  const SemOptics::RegimeAnswer regime =
      optics.Regime(magnification, wd_m, width, height, depth_range_m, tolerance_px);
  const bool parallel = model == "parallel" || (model == "auto" && regime.parallel_ok);
  const Camera camera = parallel ? Camera(optics.Parallel(magnification, wd_m, width, height))
                                 : Camera(optics.Perspective(magnification, wd_m, width, height));
  SEMVIS_CHECK(CheckCamera(camera) && std::isfinite(optics.PixelSizeM(magnification, width)),
               "--magnification " << magnification << " at --working-distance " << wd_m
                                  << " m gives no finite camera (pixel size "
                                  << optics.PixelSizeM(magnification, width) << " m)");

  nlohmann::json out;
  out["camera"] = CameraToJsonValue(camera);
  out["pixel_size_m"] = optics.PixelSizeM(magnification, width);
  out["depth_of_field_m"] = optics.DepthOfFieldM(magnification, width);
  // JSON has no infinity: a depth range beyond the pivot distance reports null.
  nlohmann::json max_error = nullptr;
  if (std::isfinite(regime.max_error_px)) max_error = regime.max_error_px;
  out["regime"] = {{"depth_range_m", regime.depth_range_m},
                   {"max_error_px", max_error},
                   {"parallel_ok", regime.parallel_ok},
                   {"switch_magnification", regime.switch_magnification},
                   {"tolerance_px", tolerance_px}};
  std::printf("%s\n", out.dump(2).c_str());
  return kExitOk;
}

}  // namespace semvis::apps
