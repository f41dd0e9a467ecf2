// Issue 17 item 2: the real brassica series, reconstructed as `semvis reconstruct` does it
// (default options, mesh and depth order included), gives byte-identical points.ply,
// cameras.json and mesh.ply on a second run and on 1 instead of 2 worker threads. Before the
// fix two runs differed in the last digits (Ceres' multi-threaded sums) and the mesh changed
// from run to run (CGAL's surface mesher orders by address).
#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "semvis/features/features.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/sfm/export.h"
#include "semvis/sfm/pipeline.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

struct OutputBytes {
  std::string points_ply, cameras_json, mesh_ply;
  int points = 0;
  bool mesh_ok = false;
};

// The CLI's sequence (apps/reconstruct_command.cc): Reconstruct, MeshReconstruction,
// ResolveDepthReversal, then the files' bytes.
OutputBytes ReconstructSeries(const std::vector<ImageU8>& images,
                              const std::vector<std::string>& names, int threads) {
  ReconstructionOptions options;
  options.features.threads = threads;
  options.matching.threads = threads;
  options.refinement.threads = threads;
  Reconstruction rec = Reconstruct(images, options);
  EXPECT_TRUE(rec.ok) << rec.message;
  OutputBytes out;
  SurfaceMeshResult mesh = MeshReconstruction(rec, SurfaceMeshOptions{});
  out.mesh_ok = mesh.ok;
  if (mesh.ok) {
    ResolveDepthReversal(rec, mesh.mesh, images[0].width(), images[0].height());
    out.mesh_ply = MeshPlyBytes(mesh.mesh, PlyFormat::kBinary);
  }
  out.points_ply = PointsPlyText(rec);
  out.cameras_json = CamerasJsonText(rec, names);
  out.points = static_cast<int>(rec.points.size());
  return out;
}

TEST(Reproducible, BrassicaGivesTheSameFilesTwiceAndOnOneOrTwoThreads) {
  const fs::path dir = fs::path(SEMVIS_SHARED_DIR) / "data" / "real" / "brassica";
  if (!fs::exists(dir)) GTEST_SKIP() << "no real series at " << dir;
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() == ".jpg") names.push_back(entry.path().string());
  }
  std::sort(names.begin(), names.end());
  ASSERT_EQ(names.size(), 4u);
  std::vector<ImageU8> images;
  for (const std::string& name : names) images.push_back(StretchToU8(ReadSemImage(name).pixels));

  const OutputBytes first = ReconstructSeries(images, names, 2);
  const OutputBytes second = ReconstructSeries(images, names, 2);
  const OutputBytes one_thread = ReconstructSeries(images, names, 1);
  // The figures of docs/reconstruction_results.md, as a guard that this is the real result.
  EXPECT_EQ(first.points, 7320);
  ASSERT_TRUE(first.mesh_ok);
  for (const OutputBytes* other : {&second, &one_thread}) {
    const char* which = other == &second ? "second run" : "1 thread";
    EXPECT_TRUE(other->points_ply == first.points_ply) << which << ": points.ply differs";
    EXPECT_TRUE(other->cameras_json == first.cameras_json) << which << ": cameras.json differs";
    EXPECT_TRUE(other->mesh_ply == first.mesh_ply) << which << ": mesh.ply differs";
  }
}

}  // namespace
}  // namespace semvis
