// `semvis model KIND`: writes a generated CAD model (mesh/generators.h) or a planar model
// traced from a mask image (mesh/model_from_mask.h, thesis app. B) as STL, and prints a
// one-line JSON summary of what it wrote.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/mesh/generators.h"
#include "semvis/mesh/model_from_mask.h"
#include "semvis/mesh/stl.h"

namespace semvis::apps {
namespace {

// "x1,y1 x2,y2 ..." in metres.
std::vector<Eigen::Vector2d> ParsePolygon(const std::string& text) {
  std::vector<Eigen::Vector2d> polygon;
  std::istringstream in(text);
  std::string pair;
  while (in >> pair) {
    const std::size_t comma = pair.find(',');
    double x = 0, y = 0;
    bool ok = comma != std::string::npos;
    if (ok) {
      try {
        std::size_t used_x = 0, used_y = 0;
        const std::string xs = pair.substr(0, comma), ys = pair.substr(comma + 1);
        x = std::stod(xs, &used_x);
        y = std::stod(ys, &used_y);
        ok = used_x == xs.size() && used_y == ys.size();
      } catch (const std::exception&) {
        ok = false;
      }
    }
    SEMVIS_CHECK(ok, "--polygon: '" << pair << "' is not a point 'x,y' (metres)");
    polygon.emplace_back(x, y);
  }
  SEMVIS_CHECK(polygon.size() >= 3, "--polygon needs at least 3 points 'x,y', got " << polygon.size());
  return polygon;
}

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

std::filesystem::path WithSuffix(const std::filesystem::path& path, const std::string& suffix) {
  std::filesystem::path out = path;
  out.replace_filename(path.stem().string() + suffix + path.extension().string());
  return out;
}

}  // namespace

int RunModel(int argc, char** argv) {
  CLI::App app(
      "Writes a CAD model as STL (metres) and prints a one-line JSON summary.\n"
      "KIND: gripper (writes FILE_left.stl and FILE_right.stl, one per arm), cantilever, probe,\n"
      "sphere, pollen, specimen, relief-steps, relief-sphere, relief-groove (the relief\n"
      "specimens with analytic heights, ReliefOptions' defaults), prism (--polygon, --thickness), from-mask (--mask,\n"
      "--pixel-size, --thickness, --tolerance-px). Sizes default to the library's Options\n"
      "(see semvis/mesh/generators.h); options that a KIND does not use are an error.",
      "semvis model");
  std::string kind, output, polygon_text, mask;
  bool ascii = false;
  double diameter_m = 0, thickness_m = 0, pixel_size_m = 0, tolerance_px = 1.0, gap_m = 0,
         length_m = 0;
  int segments = 0, frequency = 0, cells = 0;
  std::uint64_t seed = 1;
  app.add_option("kind", kind, "model kind")
      ->required()
      ->check(CLI::IsMember({"gripper", "cantilever", "probe", "sphere", "pollen", "specimen",
                             "relief-steps", "relief-sphere", "relief-groove", "prism", "from-mask"}));
  app.add_option("-o,--output", output, "output STL file")->required();
  app.add_flag("--ascii", ascii, "write ASCII STL (default binary)");
  app.add_option("--diameter", diameter_m, "sphere/pollen diameter, probe shank diameter (metres)");
  app.add_option("--thickness", thickness_m, "prism/from-mask/gripper thickness (metres)");
  app.add_option("--polygon", polygon_text, "prism outline \"x1,y1 x2,y2 ...\" in METRES, CCW or CW");
  app.add_option("--mask", mask, "from-mask: binary mask image, nonzero = object");
  app.add_option("--pixel-size", pixel_size_m, "from-mask: pixel size (metres per pixel)");
  app.add_option("--tolerance-px", tolerance_px, "from-mask: outline simplification (px)")
      ->capture_default_str();
  app.add_option("--gap", gap_m, "gripper: gap between the tips (metres)");
  app.add_option("--length", length_m, "gripper arm / probe length (metres)");
  app.add_option("--segments", segments, "probe: facets around the axis");
  app.add_option("--frequency", frequency, "sphere/pollen: icosphere subdivision (20 f^2 triangles)");
  app.add_option("--cells", cells, "pollen: cells of the reticulate network");
  app.add_option("--seed", seed, "pollen/specimen: random seed")->check(CLI::NonNegativeNumber);
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  const std::map<std::string, std::set<std::string>> allowed = {
      {"gripper", {"--thickness", "--gap", "--length"}},
      {"cantilever", {}},
      {"probe", {"--diameter", "--length", "--segments"}},
      {"sphere", {"--diameter", "--frequency"}},
      {"pollen", {"--diameter", "--frequency", "--cells", "--seed"}},
      {"specimen", {"--seed"}},
      {"relief-steps", {}},
      {"relief-sphere", {}},
      {"relief-groove", {}},
      {"prism", {"--polygon", "--thickness"}},
      {"from-mask", {"--mask", "--pixel-size", "--thickness", "--tolerance-px"}}};
  for (const char* name : {"--diameter", "--thickness", "--polygon", "--mask", "--pixel-size",
                           "--tolerance-px", "--gap", "--length", "--segments", "--frequency",
                           "--cells", "--seed"}) {
    SEMVIS_CHECK(app.count(name) == 0 || allowed.at(kind).count(name),
                 name << " does not apply to 'model " << kind << "'");
  }
  auto given = [&](const char* name) { return app.count(name) > 0; };

  std::vector<std::pair<std::filesystem::path, TriangleMesh>> meshes;
  nlohmann::json extra = nlohmann::json::object();
  if (kind == "gripper") {
    GripperOptions o;
    if (given("--thickness")) o.thickness_m = thickness_m;
    if (given("--gap")) o.gap_m = gap_m;
    if (given("--length")) o.length_m = length_m;
    GripperModel g = MakeGripper(o);
    meshes.emplace_back(WithSuffix(output, "_left"), std::move(g.left_arm));
    meshes.emplace_back(WithSuffix(output, "_right"), std::move(g.right_arm));
    extra["gap_m"] = o.gap_m;
  } else if (kind == "cantilever") {
    meshes.emplace_back(output, MakeCantilever());
  } else if (kind == "probe") {
    ProbeOptions o;
    if (given("--diameter")) o.shank_diameter_m = diameter_m;
    if (given("--length")) o.length_m = length_m;
    if (given("--segments")) o.segments = segments;
    meshes.emplace_back(output, MakeProbe(o));
  } else if (kind == "sphere") {
    SphereOptions o;
    if (given("--diameter")) o.diameter_m = diameter_m;
    if (given("--frequency")) o.frequency = frequency;
    meshes.emplace_back(output, MakeSphere(o));
  } else if (kind == "pollen") {
    PollenOptions o;
    if (given("--diameter")) o.diameter_m = diameter_m;
    if (given("--frequency")) o.frequency = frequency;
    if (given("--cells")) o.cells = cells;
    o.seed = seed;
    meshes.emplace_back(output, MakePollen(o));
    extra["seed"] = seed;
  } else if (kind == "specimen") {
    SpecimenOptions o;
    o.seed = seed;
    meshes.emplace_back(output, MakeSpecimen(o));
    extra["seed"] = seed;
  } else if (kind.rfind("relief-", 0) == 0) {
    ReliefOptions o;
    o.kind = kind == "relief-steps" ? ReliefKind::kSteps : kind == "relief-sphere" ? ReliefKind::kSphere
                                                                                    : ReliefKind::kGroove;
    meshes.emplace_back(output, MakeRelief(o));
  } else if (kind == "prism") {
    SEMVIS_CHECK(given("--polygon") && given("--thickness"),
                 "model prism needs --polygon \"x1,y1 x2,y2 ...\" (metres) and --thickness (metres)");
    meshes.emplace_back(output, MakePrism(ParsePolygon(polygon_text), thickness_m));
  } else {  // from-mask
    SEMVIS_CHECK(given("--mask") && given("--pixel-size") && given("--thickness"),
                 "model from-mask needs --mask FILE, --pixel-size (m/px) and --thickness (metres)");
    ModelFromMaskOptions o;
    o.pixel_size_m = pixel_size_m;
    o.thickness_m = thickness_m;
    o.tolerance_px = tolerance_px;
    SEMVIS_CHECK(o.Check(), "--pixel-size and --thickness must be positive and --tolerance-px >= 0");
    ModelFromMaskResult r = ModelFromMaskFile(mask, o);
    nlohmann::json polygon = nlohmann::json::array();
    for (const Eigen::Vector2d& p : r.polygon_px) polygon.push_back({p.x(), p.y()});
    extra["polygon_px"] = polygon;
    extra["area_px"] = r.area_px;
    extra["components"] = r.components;
    meshes.emplace_back(output, std::move(r.mesh));
  }

  // Every path is checked before the first is written: a gripper never leaves one arm.
  for (const auto& entry : meshes) CheckOutputFile(entry.first);
  nlohmann::json files = nlohmann::json::array();
  int triangles = 0;
  for (const auto& [path, mesh] : meshes) {
    WriteStl(path, mesh, !ascii, "semvis " + kind);
    const BoundingBox box = ComputeBoundingBox(mesh);
    files.push_back({{"path", path.string()},
                     {"triangles", mesh.triangles.size()},
                     {"vertices", mesh.vertices.size()},
                     {"bbox_min", Vec(box.min)},
                     {"bbox_max", Vec(box.max)},
                     {"watertight", IsWatertight(mesh)}});
    triangles += static_cast<int>(mesh.triangles.size());
  }
  nlohmann::json out = {{"kind", kind}, {"format", ascii ? "ascii" : "binary"},
                        {"files", files}, {"triangles", triangles}};
  out.update(extra);
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
