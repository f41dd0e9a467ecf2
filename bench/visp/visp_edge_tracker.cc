#include "visp_edge_tracker.h"

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/core/vpMath.h>
#include <visp3/mbt/vpMbGenericTracker.h>
#include <visp3/me/vpMe.h>

#include <exception>

#include "visp_util.h"

namespace semvis::visp_bench {

struct VispEdgeTracker::Impl {
  vpMbGenericTracker tracker{1, vpMbGenericTracker::EDGE_TRACKER};
  vpImage<unsigned char> image;
  vpHomogeneousMatrix pose;
};

VispEdgeTracker::VispEdgeTracker(const VispSettings& s, int width, int height) : impl_(new Impl) {
  impl_->image.resize(static_cast<unsigned>(height), static_cast<unsigned>(width));
  vpCameraParameters cam;
  cam.initPersProjWithoutDistortion(s.px, s.py, s.u0, s.v0);
  vpMbGenericTracker& t = impl_->tracker;
  if (!s.library_defaults) {
    vpMe me;
    me.setMaskSize(5);
    me.setMaskNumber(180);
    me.setRange(static_cast<unsigned>(s.range_px));
    me.setThreshold(s.threshold);
    me.setMu1(s.mu);
    me.setMu2(s.mu);
    me.setSampleStep(s.sample_step_px);
    t.setMovingEdge(me);
    t.setAngleAppear(vpMath::rad(s.angle_deg));
    t.setAngleDisappear(vpMath::rad(s.angle_deg));
    t.setScanLineVisibilityTest(s.scanline);
  }
  t.setCameraParameters(cam);
  t.setDisplayFeatures(false);
  // loadModel prints a summary of the model on stdout; keep stdout for the caller's table.
  WithoutStdout([&] { t.loadModel(s.cao_path); });
}

VispEdgeTracker::~VispEdgeTracker() = default;

unsigned char* VispEdgeTracker::image() { return impl_->image.bitmap; }

void VispEdgeTracker::Init(const Eigen::Matrix4d& camera_from_model) {
  for (unsigned r = 0; r < 4; ++r) {
    for (unsigned c = 0; c < 4; ++c) impl_->pose[r][c] = camera_from_model(r, c);
  }
  impl_->tracker.initFromPose(impl_->image, impl_->pose);
}

bool VispEdgeTracker::Track(std::string* reason) {
  try {
    impl_->tracker.track(impl_->image);
    impl_->tracker.getPose(impl_->pose);
    return true;
  } catch (const std::exception& e) {
    *reason = e.what();
  }
  // Go on from the last pose, as a user would after the exception.
  try {
    impl_->tracker.initFromPose(impl_->image, impl_->pose);
  } catch (const std::exception&) {
  }
  return false;
}

Eigen::Matrix4d VispEdgeTracker::Pose() const {
  Eigen::Matrix4d h;
  for (unsigned r = 0; r < 4; ++r) {
    for (unsigned c = 0; c < 4; ++c) h(r, c) = impl_->pose[r][c];
  }
  return h;
}

}  // namespace semvis::visp_bench

namespace semvis::visp_bench {
int VispEdgeTracker::NumFeatures() const { return static_cast<int>(impl_->tracker.getNbFeaturesEdge()); }
}  // namespace semvis::visp_bench
