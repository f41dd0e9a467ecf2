// semvis_calib_eval: issue 14's calibration figures on the simulated SEM (docs/
// calibration_results.md). Not a ctest: minutes. Sections (all by default, or --section NAME):
//   table31  Table 3.1 analogue: 100x, WD 15 mm, 500 / 1000 / 1500 px, --seeds noise seeds each:
//            mean f, relative sigma over seeds, bias vs the simulator's f, mean covariance sigma,
//            reprojection rms;
//   fig311   Fig. 3.11: 100x..1000x at WD 15 mm (1000 px, the specimen scaled by 100 / M so it
//            looks alike in pixels): f, sigma f, regime, and the switch magnification that
//            SemOptics::Regime (the simulator's depth of field) gives;
//   speed    one calibration of 7 images of 1024 x 1024 (wall time).
//   contrast f bias with the default SE contrast against a surface-fixed texture (500 px).
// Series: --scenario (default specimen_tilt_100x_wd15.json; calib_textured_100x_wd15.json is the
// surface-textured specimen), 5 frames -6..+6 deg, slow scan (--dwell-ns, 100 us).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "semvis/calib/tilt_calibration.h"
#include "semvis/calib/tilt_series_sim.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/file.h"
#include "semvis/eval/eval_util.h"

namespace semvis {
namespace {

using eval::Fmt;

struct Args {
  std::string section;
  int seeds = 20;
  double dwell_ns = 100000;
  std::vector<int> sizes = {500, 1000, 1500};
  std::filesystem::path scenario =
      std::filesystem::path(SEMVIS_EVAL_SOURCE_DIR) / "scenarios" / "specimen_tilt_100x_wd15.json";
};

struct Stats {
  double mean = 0, std = 0;
};

Stats MeanStd(const std::vector<double>& v) {
  Stats s;
  for (double x : v) s.mean += x / v.size();
  for (double x : v) s.std += (x - s.mean) * (x - s.mean);
  s.std = v.size() > 1 ? std::sqrt(s.std / (v.size() - 1)) : 0.0;
  return s;
}

TiltCalibrationResult Run(const SimulatedTiltSeries& s) {
  return CalibrateTiltSeries(s.images, s.tilts_deg, TiltCalibrationOptions{});
}

void Table31(const Args& a) {
  std::printf("\n## Table 3.1 analogue (100x, WD 15 mm, %d seeds, dwell %.0f us, %s)\n\n", a.seeds,
              a.dwell_ns / 1000, a.scenario.filename().string().c_str());
  std::printf("| size | f truth px | mean f px | rel. sigma over seeds %% | bias %% | mean cov. sigma %% "
              "| reproj. rms px | failed |\n|---|---|---|---|---|---|---|---|\n");
  for (int size : a.sizes) {
    std::vector<double> f, sigma, rms;
    double truth = 0;
    int failed = 0;
    for (int seed = 1; seed <= a.seeds; ++seed) {
      TiltSeriesSimOptions o;
      o.size_px = size;
      o.seed = seed;
      o.dwell_ns = a.dwell_ns;
      const SimulatedTiltSeries s = SimulateTiltSeries(a.scenario, o);
      truth = s.f_px;
      const TiltCalibrationResult r = Run(s);
      if (r.status != CalibrationStatus::kOk) {
        ++failed;
        continue;
      }
      f.push_back(r.calibration.f_px);
      sigma.push_back(r.calibration.f_sigma_px);
      rms.push_back(r.calibration.reprojection_rms_px);
      std::fprintf(stderr, "table31 %d px seed %d: f %.1f +- %.1f (truth %.1f) rms %.3f\n", size,
                   seed, f.back(), sigma.back(), truth, rms.back());
    }
    const Stats fs = MeanStd(f);
    std::printf("| %d | %s | %s | %s | %s | %s | %s | %d |\n", size, Fmt("%.0f", truth).c_str(),
                Fmt("%.0f", fs.mean).c_str(), Fmt("%.2f", 100 * fs.std / fs.mean).c_str(),
                Fmt("%+.2f", 100 * (fs.mean / truth - 1)).c_str(),
                Fmt("%.2f", 100 * MeanStd(sigma).mean / fs.mean).c_str(),
                Fmt("%.3f", MeanStd(rms).mean).c_str(), failed);
    std::fflush(stdout);
  }
}

void Fig311(const Args& a) {
  const SemOptics optics;  // the scenario's optics are the defaults
  const SemOptics::RegimeAnswer rule = optics.Regime(100, 15e-3, 1000, 1000, 0.0);
  std::printf("\n## Fig. 3.11 sweep (WD 15 mm, 1000 px, specimen scaled by 100/M, %d seeds, %s)\n\n"
              "Depth-of-field switch (SemOptics::Regime, 1 px): %.0fx\n\n",
              a.seeds, a.scenario.filename().string().c_str(), rule.switch_magnification);
  std::printf("| M | f truth px | mean f px | rel. sigma over seeds %% | mean cov. sigma %% | bias %% | "
              "regimes (persp./par.) | DOF rule |\n|---|---|---|---|---|---|---|---|\n");
  for (int m = 100; m <= 1000; m += 100) {
    std::vector<double> f, sigma;
    int perspective = 0, parallel = 0;
    double truth = 0;
    for (int seed = 1; seed <= a.seeds; ++seed) {
      TiltSeriesSimOptions o;
      o.size_px = 1000;
      o.seed = seed;
      o.dwell_ns = a.dwell_ns;
      o.magnification = m;
      o.specimen_scale = 100.0 / m;
      const SimulatedTiltSeries s = SimulateTiltSeries(a.scenario, o);
      truth = s.f_px;
      const TiltCalibrationResult r = Run(s);
      if (r.status != CalibrationStatus::kOk) continue;
      f.push_back(r.calibration.f_px);
      sigma.push_back(r.calibration.f_sigma_px);
      (r.calibration.regime == Regime::kPerspective ? perspective : parallel)++;
      std::fprintf(stderr, "fig311 %dx seed %d: f %.0f +- %.0f (truth %.0f) %s\n", m, seed,
                   f.back(), sigma.back(), truth, r.calibration.evidence.reason.c_str());
    }
    const Stats fs = MeanStd(f);
    const bool rule_parallel = optics.Regime(m, 15e-3, 1000, 1000, 0.0).parallel_ok;
    std::printf("| %d | %s | %s | %s | %s | %s | %d / %d | %s |\n", m, Fmt("%.0f", truth).c_str(),
                Fmt("%.0f", fs.mean).c_str(), Fmt("%.2f", 100 * fs.std / fs.mean).c_str(),
                Fmt("%.2f", 100 * MeanStd(sigma).mean / fs.mean).c_str(),
                Fmt("%+.1f", 100 * (fs.mean / truth - 1)).c_str(), perspective, parallel,
                rule_parallel ? "parallel" : "perspective");
    std::fflush(stdout);
  }
}

// Which part of the image model biases f: the default SE contrast (facet tilt yield, edges)
// against a texture fixed to the surface with the tilt-dependent terms off.
void Contrast(const Args& a) {
  std::printf("\n## f bias by contrast model (100x, WD 15 mm, 500 px, %d seeds)\n\n"
              "| contrast | mean f / truth | rel. sigma over seeds %% | mean cov. sigma %% | rms px |\n"
              "|---|---|---|---|---|\n", a.seeds);
  for (int variant = 0; variant < 2; ++variant) {
    std::vector<double> ratio, sigma, rms;
    for (int seed = 1; seed <= a.seeds; ++seed) {
      TiltSeriesSimOptions o;
      o.size_px = 500;
      o.seed = seed;
      o.dwell_ns = a.dwell_ns;
      if (variant == 1) {
        o.patch = nlohmann::json::parse(
            R"({"contrast": {"tilt_exponent": 0, "edge_gain": 0},
                "bodies": [{"texture": {"amplitude": 0.6, "grain_um": 15, "seed": 5}}]})");
      }
      SimulatedTiltSeries s = [&] {
        if (variant == 0) return SimulateTiltSeries(a.scenario, o);
        // merge_patch replaces arrays whole: patch the body in place instead.
        nlohmann::json j = nlohmann::json::parse(ReadFile(a.scenario));
        j["contrast"]["tilt_exponent"] = 0;
        j["contrast"]["edge_gain"] = 0;
        j["bodies"][0]["texture"] = {{"amplitude", 0.6}, {"grain_um", 15}, {"seed", 5}};
        const std::filesystem::path tmp =
            std::filesystem::temp_directory_path() / "semvis_calib_eval_surface.json";
        WriteFileAtomic(tmp, j.dump());
        TiltSeriesSimOptions plain = o;
        plain.patch = nlohmann::json::object();
        return SimulateTiltSeries(tmp, plain);
      }();
      const TiltCalibrationResult r = Run(s);
      if (r.status != CalibrationStatus::kOk) continue;
      ratio.push_back(r.calibration.f_px / s.f_px);
      sigma.push_back(r.calibration.f_sigma_px / r.calibration.f_px);
      rms.push_back(r.calibration.reprojection_rms_px);
      std::fprintf(stderr, "contrast %d seed %d: f/truth %.4f sigma %.4f rms %.3f\n", variant, seed,
                   ratio.back(), sigma.back(), rms.back());
    }
    const Stats rs = MeanStd(ratio);
    std::printf("| %s | %s | %s | %s | %s |\n",
                variant == 0 ? "default SE contrast" : "surface texture, no tilt yield or edges",
                Fmt("%.4f", rs.mean).c_str(), Fmt("%.2f", 100 * rs.std / rs.mean).c_str(),
                Fmt("%.2f", 100 * MeanStd(sigma).mean).c_str(), Fmt("%.3f", MeanStd(rms).mean).c_str());
    std::fflush(stdout);
  }
}

void Speed(const Args& a) {
  TiltSeriesSimOptions o;
  o.size_px = 1024;
  o.frames = 7;
  o.step_deg = 2;
  o.dwell_ns = a.dwell_ns;
  const SimulatedTiltSeries s = SimulateTiltSeries(a.scenario, o);
  const auto t0 = std::chrono::steady_clock::now();
  const TiltCalibrationResult r = Run(s);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("\n## Speed\n\n7 images of 1024 x 1024 (-6..+6 deg in 2 deg steps): %.2f s, %d points, "
              "%d observations, status %s\n",
              seconds, r.tracks, r.observations,
              r.status == CalibrationStatus::kOk ? "ok" : r.reason.c_str());
}

}  // namespace
}  // namespace semvis

int main(int argc, char** argv) {
  semvis::Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--section" && has_value) {
      a.section = argv[++i];
    } else if (arg == "--seeds" && has_value) {
      a.seeds = std::atoi(argv[++i]);
    } else if (arg == "--dwell-ns" && has_value) {
      a.dwell_ns = std::atof(argv[++i]);
    } else if (arg == "--scenario" && has_value) {
      a.scenario = argv[++i];
    } else if (arg == "--sizes" && has_value) {
      a.sizes.clear();
      for (char* t = std::strtok(argv[++i], ","); t; t = std::strtok(nullptr, ",")) {
        a.sizes.push_back(std::atoi(t));
      }
    } else {
      std::fprintf(stderr,
                   "usage: semvis_calib_eval [--section table31|fig311|speed|contrast] [--seeds N] "
                   "[--dwell-ns D] [--sizes 500,1000,1500] [--scenario FILE]\n");
      return 2;
    }
  }
  if (a.seeds < 1 || a.dwell_ns <= 0 || a.sizes.empty()) {
    std::fprintf(stderr, "semvis_calib_eval: --seeds, --dwell-ns and --sizes must be positive\n");
    return 2;
  }
  try {
    if (a.section.empty() || a.section == "table31") semvis::Table31(a);
    if (a.section.empty() || a.section == "fig311") semvis::Fig311(a);
    if (a.section.empty() || a.section == "speed") semvis::Speed(a);
    if (a.section == "contrast") semvis::Contrast(a);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "semvis_calib_eval: %s\n", e.what());
    return 1;
  }
  return 0;
}
