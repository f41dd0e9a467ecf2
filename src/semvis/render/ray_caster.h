// Ray casting against a scene of rigid bodies in the camera frame, one BVH per mesh
// (bvh.h): the exact counterpart of the z-buffer (raster.h) for visibility, shadowing and
// picking.
//
// A ray p(t) = origin + t * direction in the camera frame (metres) is mapped into each
// body's model frame by model_from_camera; t is unchanged by the rigid map, so hits of
// different bodies compare directly. Faces are double-sided.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/render/bvh.h"
#include "semvis/render/raster.h"

namespace semvis {

struct SceneHit {
  double t = 0;
  int body_index = -1;  // index into the bodies given to SetBodies
  int body_id = -1;
  int triangle = -1;
  double b1 = 0, b2 = 0;  // barycentric weights of the triangle's 2nd and 3rd vertex
  Eigen::Vector3d p_in_camera = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal_in_camera = Eigen::Vector3d::Zero();  // unit, facing the ray origin
};

class RayCaster {
 public:
  // Keeps the bodies (meshes must outlive the caster). A BVH is built for each mesh it has
  // not seen (by address and size); meshes seen before keep theirs, so calling this every
  // frame with new poses is cheap. Call ClearCache() when a mesh's contents change.
  void SetBodies(std::vector<RenderBody> bodies);
  void SetPose(int body_index, const SE3& camera_from_model);
  void ClearCache();
  const std::vector<RenderBody>& bodies() const { return bodies_; }

  // Nearest hit over all bodies with t in (t_min, t_max).
  bool Cast(const Ray& ray_in_camera, double t_min, double t_max, SceneHit* hit) const;
  bool Cast(const Ray& ray_in_camera, double t_max, SceneHit* hit) const {
    return Cast(ray_in_camera, 0.0, t_max, hit);
  }
  // Any hit with t in (t_min, t_max).
  bool Occluded(const Ray& ray_in_camera, double t_min, double t_max) const;

 private:
  struct Entry {
    const TriangleMesh* mesh = nullptr;
    std::size_t num_vertices = 0, num_triangles = 0;
    std::shared_ptr<const Bvh> bvh;
  };
  std::vector<RenderBody> bodies_;
  std::vector<const Bvh*> body_bvh_;
  std::vector<Entry> cache_;
};

// Exact visibility of a point in the camera frame: the segment from the point towards the
// camera (perspective: to the centre of projection; parallel: along -z to infinity) hits no
// surface farther than tolerance_m from the point. False outside the image or for z <= 0
// (perspective).
bool IsVisibleRayCast(const Camera& camera, const RayCaster& scene,
                      const Eigen::Vector3d& p_in_camera, double tolerance_m);

}  // namespace semvis
