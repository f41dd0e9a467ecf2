// Simulated image series with ground truth for the reconstruction tests and semvis_sfm_eval
// (header only, in eval/ because it drives the simulator of semvis::microscope, which
// semvis::sfm does not link; its users link both).
//
// SimulatePollenSeries scans every frame of a scenario at its frame times (full frames,
// StretchToU8) and keeps each body-0 pose camera_from_model at the frame's mid time. The
// pollen exine texture (scene.h BodyTexture) is set on body 0 unless the scenario set one:
// the scenario format has no key for it yet.
#pragma once

#include <memory>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/features/features.h"
#include "semvis/lie/se3.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {

// Relief and material contrast of a pollen exine below the mesh resolution: +-35% yield over
// 0.25 um grains (2.2 px at 2000x and 512 px), SIFT/AKAZE blobs a few pixels across.
inline BodyTexture PollenExineTexture() {
  BodyTexture t;
  t.amplitude = 0.6;
  t.grain_size_m = 0.5e-6;
  t.seed = 5;
  return t;
}

struct SimulatedSeries {
  std::vector<ImageU8> images;
  std::vector<SE3> camera_from_model;        // body 0, per frame
  std::shared_ptr<const TriangleMesh> mesh;  // body 0, model frame
  Camera camera;
  double pixel_size_m = 0;
};

inline SimulatedSeries SimulatePollenSeries(Scenario scenario, bool exine_texture = true) {
  SEMVIS_CHECK(!scenario.scene.bodies.empty(), "SimulatePollenSeries: the scenario has no body");
  if (exine_texture && scenario.scene.bodies[0].texture.amplitude == 0) {
    scenario.scene.bodies[0].texture = PollenExineTexture();
  }
  SimulatedSeries out;
  SimulatedSem sem(scenario.scene, scenario.sem);
  const ScanRequest request = scenario.FrameRequest();
  out.camera = sem.RequestCamera(request);
  out.mesh = scenario.scene.bodies[0].mesh;
  out.pixel_size_m = scenario.scene.pixel_size_m;
  for (int k = 0; k < scenario.frames; ++k) {
    sem.AdvanceTo(scenario.sem.start_s + k * scenario.frame_interval_s);
    const ScanResult scan = sem.Scan(request);
    out.images.push_back(StretchToU8(scan.image));
    out.camera_from_model.push_back(sem.GroundTruth(scan.MidTime())[0].camera_from_model);
  }
  return out;
}

}  // namespace semvis
