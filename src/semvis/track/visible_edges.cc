#include "semvis/track/visible_edges.h"

#include <algorithm>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// Length of the ray from the parallel camera's source plane to the point; any value larger
// than the scene depth works, and the hit test is relative to it.
constexpr double kParallelRayLength_m = 1.0;
// A face must be at least this far in front of a sample to hide it. Sub-nanometre: far below
// any pixel, far above the rounding of a ray meeting the sample's own faces exactly there.
constexpr double kOcclusionMargin_m = 1e-10;

bool IsTrackable(EdgeClass c) { return c != EdgeClass::kInvisible; }

// Beam direction at a camera-frame point (from the source towards the specimen).
Eigen::Vector3d BeamDirection(const Camera& camera, const Eigen::Vector3d& p_in_camera) {
  if (IsParallel(camera)) return Eigen::Vector3d::UnitZ();
  return p_in_camera.normalized();
}

}  // namespace

bool SamplingOptions::Check() const {
  return std::isfinite(spacing_px) && spacing_px >= min_spacing_px && min_spacing_px > 0 &&
         target_samples_per_body >= 0 && std::isfinite(border_px) && border_px >= 0;
}

EdgeModel BuildEdgeModel(TriangleMesh mesh, const EdgeClassOptions& options) {
  SEMVIS_CHECK(!mesh.empty(), "model mesh has no triangles");
  SEMVIS_CHECK(options.Check(), "invalid edge class options");
  EdgeModel model;
  for (const MeshEdge& e : ClassifyEdges(mesh, options)) {
    if (IsTrackable(e.edge_class)) model.edges.push_back(e);
  }
  SEMVIS_CHECK(!model.edges.empty(), "model has no sharp, boundary or silhouette edges to track");
  model.face_normals.resize(mesh.triangles.size());
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
    model.face_normals[t] = TriangleNormal(mesh, t);
  }
  const BoundingBox box = ComputeBoundingBox(mesh);
  model.centre_in_model = 0.5 * (box.min + box.max);
  model.radius_m = 0.5 * box.size().norm();
  model.bvh = Bvh(mesh);
  model.mesh = std::move(mesh);
  return model;
}

bool IsPointVisible(const Camera& camera, std::span<const EdgeModel> models,
                    std::span<const SE3> camera_from_model, const Eigen::Vector3d& p_in_camera) {
  // Ray from the source to the point, parametrised so that t = 1 at the point.
  Eigen::Vector3d origin_in_camera, dir_in_camera;
  if (IsParallel(camera)) {
    dir_in_camera = Eigen::Vector3d(0, 0, kParallelRayLength_m);
    origin_in_camera = p_in_camera - dir_in_camera;
  } else {
    origin_in_camera = Eigen::Vector3d::Zero();
    dir_in_camera = p_in_camera;
  }
  const double t_max = 1.0 - kOcclusionMargin_m / dir_in_camera.norm();
  for (std::size_t b = 0; b < models.size(); ++b) {
    const SE3& pose = camera_from_model[b];
    const Eigen::Matrix3d rt = pose.rotation().transpose();
    const Eigen::Vector3d origin = rt * (origin_in_camera - pose.translation());
    const Eigen::Vector3d dir = rt * dir_in_camera;
    if (models[b].bvh.Occluded(origin, dir, 0.0, t_max)) return false;
  }
  return true;
}

void SampleVisibleEdges(const Camera& camera, std::span<const EdgeModel> models,
                        std::span<const SE3> camera_from_model, const SamplingOptions& options,
                        std::vector<double>* spacing_per_body, std::vector<EdgeSample>* samples) {
  SEMVIS_CHECK(models.size() == camera_from_model.size(), "one pose per model is needed");
  SEMVIS_CHECK(options.Check(), "invalid sampling options");
  samples->clear();
  spacing_per_body->resize(models.size(), options.spacing_px);
  const double umin = options.border_px, vmin = options.border_px;
  const double umax = Width(camera) - 1.0 - options.border_px;
  const double vmax = Height(camera) - 1.0 - options.border_px;

  for (std::size_t b = 0; b < models.size(); ++b) {
    const EdgeModel& model = models[b];
    const SE3& pose = camera_from_model[b];
    const double spacing = std::max(options.min_spacing_px, (*spacing_per_body)[b]);
    const std::size_t first = samples->size();
    for (const MeshEdge& edge : model.edges) {
      const Eigen::Vector3d& a_m = model.mesh.vertices[edge.v0];
      const Eigen::Vector3d& b_m = model.mesh.vertices[edge.v1];
      const Eigen::Vector3d a_c = pose * a_m;
      const Eigen::Vector3d b_c = pose * b_m;
      const Eigen::Vector2d a_px = Project(camera, a_c);
      const Eigen::Vector2d b_px = Project(camera, b_c);
      if (!a_px.allFinite() || !b_px.allFinite()) continue;
      const Eigen::Vector2d along = b_px - a_px;
      const double length_px = along.norm();
      if (length_px < 0.5 * spacing) continue;
      // Silhouette edges count only on the outline: their faces turn opposite ways to the beam.
      if (edge.edge_class == EdgeClass::kSilhouette) {
        const Eigen::Vector3d mid = 0.5 * (a_c + b_c);
        const Eigen::Vector3d beam = BeamDirection(camera, mid);
        const double f0 = (pose.rotation() * model.face_normals[edge.t0]).dot(beam);
        const double f1 = (pose.rotation() * model.face_normals[edge.t1]).dot(beam);
        if (f0 * f1 > 0) continue;
      }
      const Eigen::Vector2d normal(-along.y() / length_px, along.x() / length_px);
      const int n = std::max(1, static_cast<int>(length_px / spacing));
      for (int i = 0; i < n; ++i) {
        // A straight edge projects to a straight line in both models, so sampling the 3D
        // segment keeps every sample exactly on the edge and the normal exact.
        const double s = (i + 0.5) / n;
        const Eigen::Vector3d p_c = (1.0 - s) * a_c + s * b_c;
        const Eigen::Vector2d px = Project(camera, p_c);
        if (!(px.x() >= umin && px.x() <= umax && px.y() >= vmin && px.y() <= vmax)) continue;
        if (!IsPointVisible(camera, models, camera_from_model, p_c)) continue;
        samples->push_back({(1.0 - s) * a_m + s * b_m, px, normal, static_cast<int>(b)});
      }
    }
    // Adapt the spacing towards the target count for the next call (and this body's count
    // changes little between iterations, so one step is enough).
    if (options.target_samples_per_body > 0) {
      const double count = static_cast<double>(samples->size() - first);
      if (count > 0) {
        const double ratio = count / options.target_samples_per_body;
        (*spacing_per_body)[b] = std::clamp(spacing * ratio, options.min_spacing_px, 1e4);
      }
    }
  }
}

}  // namespace semvis
