// `semvis optics-fit CALIB.json... -o optics.json`: lambda and d_o of eq. 3.7 from calibrations
// at several magnifications and working distances (thesis Fig. 3.14; calib/optics_fit.h).
// Parallel-regime calibrations hold no focal length and are left out, each with a warning; a
// calibration without its magnification or working distance is an error naming the file.
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/calibration.h"
#include "semvis/calib/optics_fit.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/log.h"

namespace semvis::apps {

int RunOpticsFit(int argc, char** argv) {
  CLI::App app("lambda and d_o of the SEM focal model f = lambda M (d_w + d_o) (eq. 3.7) from calibrations "
               "at several magnifications and working distances, with uncertainties and outliers",
               "semvis optics-fit");
  std::vector<std::string> files;
  std::string output;
  OpticsFitOptions options;
  app.add_option("CALIBRATIONS", files, "calib.json files from semvis calibrate")->required();
  app.add_option("-o,--output", output, "optics.json (written atomically)")->required();
  app.add_option("--min-calibrations", options.min_samples, "fewest calibrations to fit")
      ->check(CLI::Range(3, 100000))
      ->capture_default_str();
  app.add_option("--confidence", options.confidence, "level of the intervals")->capture_default_str();
  app.add_option("--outlier-threshold", options.outlier_threshold,
                 "flag calibrations this many robust sigmas off the fit")
      ->capture_default_str();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  CheckOutputFile(output);

  std::vector<OpticsSample> samples;
  nlohmann::json skipped = nlohmann::json::array();
  for (const std::string& file : files) {
    const Calibration c = ReadCalibrationFile(file);
    if (c.regime == Regime::kParallel) {
      LogWarning(file + ": parallel regime, no focal length: left out of the fit");
      skipped.push_back({{"file", file}, {"reason", "parallel regime"}});
      continue;
    }
    SEMVIS_CHECK(c.magnification, file << ": no magnification: it cannot enter the lambda / d_o fit");
    SEMVIS_CHECK(c.working_distance_m, file << ": no working distance: it cannot enter the lambda / d_o fit");
    samples.push_back({file, c.f_px, c.f_sigma_px, *c.magnification, *c.working_distance_m, c.width});
  }
  const OpticsFitResult r = FitOptics(samples, options);
  WriteOpticsFitFile(output, r);
  const nlohmann::json summary = {{"output", output},
                                  {"calibrations", samples.size()},
                                  {"skipped", skipped},
                                  {"lambda_per_m", r.lambda_per_m},
                                  {"lambda_ci_per_m", {r.lambda_lo_per_m, r.lambda_hi_per_m}},
                                  {"offset_m", r.offset_m},
                                  {"offset_ci_m", {r.offset_lo_m, r.offset_hi_m}},
                                  {"reduced_chi2", r.reduced_chi2},
                                  {"outliers", r.outliers}};
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
