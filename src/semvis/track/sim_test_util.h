// Test helper: the scenario's bodies as tracker models and their true poses at the middle of
// the first full frame, for tests that track the simulated SEM in process.
#pragma once

#include <vector>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/visible_edges.h"

namespace semvis::testing {

struct TrackingStart {
  ScanRequest request;
  Camera camera;
  std::vector<EdgeModel> models;
  std::vector<SE3> initial;
};

inline TrackingStart StartTracking(const Scenario& scenario, const SimulatedSem& sem) {
  TrackingStart s;
  s.request = scenario.FrameRequest();
  s.camera = sem.RequestCamera(s.request);
  for (const SceneBody& b : scenario.scene.bodies) s.models.push_back(BuildEdgeModel(*b.mesh));
  for (const BodyPose& p : sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(s.request))) {
    s.initial.push_back(p.camera_from_model);
  }
  return s;
}

}  // namespace semvis::testing
