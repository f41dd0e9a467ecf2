// `semvis mesh-info FILE.stl`: reads (and welds) an STL model and prints its size, edge
// classes (thesis sec. 4.2), bounding box and whether it is closed, as JSON. Reader
// warnings (dropped triangles, non-manifold edges) go to stderr.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/core/check.h"
#include "semvis/mesh/mesh.h"
#include "semvis/mesh/stl.h"

namespace semvis::apps {

int RunMeshInfo(int argc, char** argv) {
  CLI::App app("Size, edge classes, bounding box (metres) and closedness of an STL model, as JSON",
               "semvis mesh-info");
  std::string path;
  double sharp_deg = 30, coplanar_deg = 1, weld_m = 0;
  app.add_option("file", path, "STL file (ASCII or binary)")->required();
  app.add_option("--sharp-angle-deg", sharp_deg, "fold angle above which an edge is sharp")
      ->capture_default_str();
  app.add_option("--coplanar-angle-deg", coplanar_deg, "fold angle below which an edge is invisible")
      ->capture_default_str();
  app.add_option("--weld-tolerance", weld_m, "merge vertices closer than this (metres; 0: exact)")
      ->capture_default_str();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;

  EdgeClassOptions edge_options;
  edge_options.sharp_angle_rad = sharp_deg * std::numbers::pi / 180;
  edge_options.coplanar_angle_rad = coplanar_deg * std::numbers::pi / 180;
  SEMVIS_CHECK(edge_options.Check(), "need 0 <= --coplanar-angle-deg <= --sharp-angle-deg <= 180, got "
                                         << coplanar_deg << " and " << sharp_deg);
  StlReadOptions read_options;
  read_options.weld_tolerance_m = weld_m;
  SEMVIS_CHECK(read_options.Check(), "--weld-tolerance must be a finite number >= 0, got " << weld_m);

  const StlReadResult read = ReadStl(path, read_options);
  for (const std::string& w : read.warnings) std::fprintf(stderr, "semvis mesh-info: warning: %s\n", w.c_str());
  const TriangleMesh& mesh = read.mesh;
  const EdgeClassCounts edges = CountEdgeClasses(ClassifyEdges(mesh, edge_options));
  const BoundingBox box = ComputeBoundingBox(mesh);
  const nlohmann::json out = {
      {"file", path},
      {"format", read.binary ? "binary" : "ascii"},
      {"triangles", mesh.triangles.size()},
      {"vertices", mesh.vertices.size()},
      {"edges",
       {{"sharp", edges.sharp},
        {"silhouette", edges.silhouette},
        {"invisible", edges.invisible},
        {"boundary", edges.boundary},
        {"non_manifold", edges.non_manifold}}},
      {"bbox_min", {box.min.x(), box.min.y(), box.min.z()}},
      {"bbox_max", {box.max.x(), box.max.y(), box.max.z()}},
      {"watertight", IsWatertight(mesh)},
      {"signed_volume_m3", SignedVolume(mesh)},
      {"surface_area_m2", SurfaceArea(mesh)},
      {"dropped_degenerate", read.dropped_degenerate},
      {"dropped_duplicate", read.dropped_duplicate}};
  std::printf("%s\n", out.dump(2).c_str());
  return kExitOk;
}

}  // namespace semvis::apps
