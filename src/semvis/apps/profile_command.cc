// `semvis profile HEIGHT.tif`: measurements on a height map (metrology/surface_metrics.h).
//   --from U,V --to U,V [--spacing PX] [-o profile.csv]  a profile along the line (pixels);
//                                                       without -o the CSV goes to stdout
//   --region U0,V0,U1,V1                                 Sa, Sq, Sp, Sv, Sz, Ssk, Sku (ISO 25178)
//   --step U0,V0,U1,V1 --step U0,V0,U1,V1                step height B - A (ISO 5436-1 style)
// The measurements' summary is one JSON object on stdout (when the CSV is not printed there).
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/metrology/height_map_io.h"
#include "semvis/metrology/surface_metrics.h"

namespace semvis::apps {
namespace {

// "a,b,..." into exactly `count` numbers; `what` names the option in the error.
std::vector<double> ParseNumbers(const std::string& text, std::size_t count, const std::string& what) {
  std::vector<double> out;
  std::stringstream s(text);
  std::string item;
  while (std::getline(s, item, ',')) {
    std::size_t used = 0;
    double x = NAN;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    SEMVIS_CHECK(used == item.size() && std::isfinite(x),
                 what << " expects " << count << " comma-separated numbers, got \"" << text << "\"");
    out.push_back(x);
  }
  SEMVIS_CHECK(out.size() == count,
               what << " expects " << count << " comma-separated numbers, got \"" << text << "\"");
  return out;
}

PixelRegion ParseRegion(const std::string& text, const std::string& what) {
  const std::vector<double> v = ParseNumbers(text, 4, what);
  for (double x : v) {
    SEMVIS_CHECK(x == std::floor(x) && std::abs(x) < 1e9, what << " expects whole pixels, got \"" << text << "\"");
  }
  return {static_cast<int>(v[0]), static_cast<int>(v[1]), static_cast<int>(v[2]), static_cast<int>(v[3])};
}

nlohmann::json RoughnessJson(const Roughness& r) {
  return {{"pixels", r.pixels}, {"sa_m", r.sa_m}, {"sq_m", r.sq_m}, {"sp_m", r.sp_m},
          {"sv_m", r.sv_m},     {"sz_m", r.sz_m}, {"ssk", r.ssk},   {"sku", r.sku}};
}

nlohmann::json StepJson(const StepHeight& s) {
  return {{"height_m", s.height_m},
          {"height_sigma_m", s.height_sigma_m},
          {"mean_difference_m", s.mean_difference_m},
          {"residual_sigma_m", s.residual_sigma_m},
          {"pixels_a", s.pixels_a},
          {"pixels_b", s.pixels_b}};
}

nlohmann::json ProfileJson(const std::vector<ProfileSample>& p, const std::string& csv) {
  double lo = INFINITY, hi = -INFINITY;
  int valid = 0;
  for (const ProfileSample& s : p) {
    if (!std::isfinite(s.height_m)) continue;
    lo = std::min(lo, s.height_m);
    hi = std::max(hi, s.height_m);
    ++valid;
  }
  nlohmann::json j = {{"samples", p.size()}, {"valid", valid}, {"length_m", p.back().distance_m}, {"csv", csv}};
  if (valid > 0) {
    j["min_m"] = lo;
    j["max_m"] = hi;
  }
  return j;
}

}  // namespace

int RunProfile(int argc, char** argv) {
  CLI::App app("Profile, roughness (ISO 25178 Sa/Sq) and step height (ISO 5436-1) on a height map",
               "semvis profile");
  std::string path, from, to, region, out_csv;
  std::vector<std::string> steps;
  double spacing_px = 1.0;
  app.add_option("heightmap", path, "32-bit float height TIFF (semvis dense, or any with a pixel size)")
      ->required();
  app.add_option("--from", from, "profile start U,V (pixels)");
  app.add_option("--to", to, "profile end U,V (pixels)");
  app.add_option("--spacing", spacing_px, "profile sample spacing (pixels)")->capture_default_str();
  app.add_option("-o,--output", out_csv, "profile CSV (default: stdout)");
  app.add_option("--region", region, "roughness over U0,V0,U1,V1 (pixels, inclusive)");
  app.add_option("--step", steps, "step height: two regions U0,V0,U1,V1, reference A first, then B")
      ->expected(1)
      ->take_all();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  const bool profile = !from.empty() || !to.empty();
  SEMVIS_CHECK(!profile || (!from.empty() && !to.empty()), "a profile needs both --from and --to");
  SEMVIS_CHECK(profile || !region.empty() || !steps.empty(),
               "nothing to measure: give --from/--to, --region or two --step regions");
  SEMVIS_CHECK(steps.empty() || steps.size() == 2, "--step needs exactly two regions (A and B), got "
                                                       << steps.size());
  SEMVIS_CHECK(!profile || !out_csv.empty() || (region.empty() && steps.empty()),
               "with --region or --step, write the profile to a file with -o");
  SEMVIS_CHECK(std::isfinite(spacing_px) && spacing_px > 0, "--spacing must be > 0 pixels, got " << spacing_px);

  const HeightMap map = ReadHeightTiff(path);
  const auto on_map = [&](auto&& measure) {
    try {
      return measure();
    } catch (const InvalidArgument& e) {
      SEMVIS_CHECK(false, path << ": " << WithoutLocation(e.what()));
      throw;
    }
  };
  nlohmann::json summary = {{"file", path},
                            {"width", map.height_m.width()},
                            {"height", map.height_m.height()},
                            {"pixel_size_m", map.pixel_size_m}};
  if (profile) {
    const std::vector<double> a = ParseNumbers(from, 2, "--from"), b = ParseNumbers(to, 2, "--to");
    const std::vector<ProfileSample> p =
        on_map([&] { return ExtractProfile(map, {a[0], a[1]}, {b[0], b[1]}, spacing_px); });
    if (out_csv.empty()) {
      std::printf("distance_m,u_px,v_px,height_m\n");
      for (const ProfileSample& s : p) std::printf("%.10g,%.10g,%.10g,%.10g\n", s.distance_m, s.u, s.v, s.height_m);
      return kExitOk;
    }
    WriteProfileCsv(out_csv, p);
    summary["profile"] = ProfileJson(p, out_csv);
  }
  if (!region.empty()) {
    const PixelRegion r = ParseRegion(region, "--region");
    summary["roughness"] = RoughnessJson(on_map([&] { return MeasureRoughness(map, r); }));
  }
  if (!steps.empty()) {
    const PixelRegion ra = ParseRegion(steps[0], "--step"), rb = ParseRegion(steps[1], "--step");
    summary["step_height"] = StepJson(on_map([&] { return MeasureStepHeight(map, ra, rb); }));
  }
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
