#include "semvis/render/ray_caster.h"

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {

void RayCaster::SetBodies(std::vector<RenderBody> bodies) {
  body_bvh_.assign(bodies.size(), nullptr);
  for (std::size_t b = 0; b < bodies.size(); ++b) {
    const TriangleMesh* mesh = bodies[b].mesh;
    SEMVIS_CHECK(mesh != nullptr, "RayCaster::SetBodies: bodies[" << b << "] has no mesh");
    const Entry* found = nullptr;
    for (const Entry& e : cache_) {
      if (e.mesh == mesh && e.num_vertices == mesh->vertices.size() &&
          e.num_triangles == mesh->triangles.size()) {
        found = &e;
        break;
      }
    }
    if (found == nullptr) {
      std::erase_if(cache_, [&](const Entry& e) { return e.mesh == mesh; });
      cache_.push_back({mesh, mesh->vertices.size(), mesh->triangles.size(),
                        std::make_shared<const Bvh>(*mesh)});
      found = &cache_.back();
    }
    body_bvh_[b] = found->bvh.get();
  }
  bodies_ = std::move(bodies);
}

void RayCaster::SetPose(int body_index, const SE3& camera_from_model) {
  SEMVIS_CHECK(body_index >= 0 && body_index < static_cast<int>(bodies_.size()),
               "RayCaster::SetPose: body_index " << body_index << " outside [0, "
                                                 << bodies_.size() << ")");
  bodies_[body_index].camera_from_model = camera_from_model;
}

void RayCaster::ClearCache() {
  cache_.clear();
  std::vector<RenderBody> bodies = std::move(bodies_);
  bodies_.clear();
  SetBodies(std::move(bodies));
}

bool RayCaster::Cast(const Ray& ray, double t_min, double t_max, SceneHit* hit) const {
  SEMVIS_CHECK(hit != nullptr, "RayCaster::Cast: hit must not be null");
  double closest = t_max;
  int best = -1;
  Bvh::Hit best_hit;
  for (std::size_t b = 0; b < bodies_.size(); ++b) {
    const SE3& camera_from_model = bodies_[b].camera_from_model;
    const Eigen::Matrix3d& r = camera_from_model.rotation();
    const Eigen::Vector3d origin = r.transpose() * (ray.origin - camera_from_model.translation());
    const Eigen::Vector3d dir = r.transpose() * ray.direction;
    Bvh::Hit h;
    if (body_bvh_[b]->Intersect(origin, dir, t_min, closest, &h)) {
      closest = h.t;
      best = static_cast<int>(b);
      best_hit = h;
    }
  }
  if (best < 0) return false;
  const RenderBody& body = bodies_[best];
  const TriangleMesh& mesh = *body.mesh;
  const Eigen::Vector3i& tri = mesh.triangles[best_hit.triangle];
  const Eigen::Vector3d& a = mesh.vertices[tri[0]];
  Eigen::Vector3d n =
      body.camera_from_model.rotation() * (mesh.vertices[tri[1]] - a).cross(mesh.vertices[tri[2]] - a);
  n.normalize();
  if (n.dot(ray.direction) > 0.0) n = -n;
  hit->t = best_hit.t;
  hit->body_index = best;
  hit->body_id = body.id;
  hit->triangle = best_hit.triangle;
  hit->b1 = best_hit.b1;
  hit->b2 = best_hit.b2;
  hit->p_in_camera = ray.origin + best_hit.t * ray.direction;
  hit->normal_in_camera = n;
  return true;
}

bool RayCaster::Occluded(const Ray& ray, double t_min, double t_max) const {
  for (std::size_t b = 0; b < bodies_.size(); ++b) {
    const SE3& camera_from_model = bodies_[b].camera_from_model;
    const Eigen::Matrix3d& r = camera_from_model.rotation();
    const Eigen::Vector3d origin = r.transpose() * (ray.origin - camera_from_model.translation());
    const Eigen::Vector3d dir = r.transpose() * ray.direction;
    if (body_bvh_[b]->Occluded(origin, dir, t_min, t_max)) return true;
  }
  return false;
}

bool IsVisibleRayCast(const Camera& camera, const RayCaster& scene,
                      const Eigen::Vector3d& p_in_camera, double tolerance_m) {
  SEMVIS_CHECK(tolerance_m >= 0.0,
               "IsVisibleRayCast: tolerance_m must be >= 0, got " << tolerance_m);
  const Eigen::Vector2d q = Project(camera, p_in_camera);
  if (!std::isfinite(q.x()) || !std::isfinite(q.y())) return false;
  const int width = Width(camera), height = Height(camera);
  if (!(q.x() >= -0.5 && q.x() < width - 0.5 && q.y() >= -0.5 && q.y() < height - 0.5)) {
    return false;
  }
  Ray ray;
  ray.origin = p_in_camera;
  double t_max;
  if (IsParallel(camera)) {
    ray.direction = -Eigen::Vector3d::UnitZ();
    t_max = std::numeric_limits<double>::infinity();
  } else {
    t_max = p_in_camera.norm();
    ray.direction = -p_in_camera / t_max;
  }
  return !scene.Occluded(ray, tolerance_m, t_max);
}

}  // namespace semvis
