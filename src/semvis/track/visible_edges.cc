#include "semvis/track/visible_edges.h"

#include <algorithm>
#include <cmath>
#include <limits>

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
  model.closed = IsWatertight(mesh) && SignedVolume(mesh) > 0.0;
  model.mesh = std::move(mesh);
  return model;
}

namespace {

// Pixel rectangle that contains the projection of a body's bounding box at a pose; `all` when
// that cannot be bounded (a perspective corner at or behind the camera centre).
struct PixelBounds {
  double umin = -INFINITY, umax = INFINITY, vmin = -INFINITY, vmax = INFINITY;
  bool Contains(const Eigen::Vector2d& px) const {
    return px.x() >= umin && px.x() <= umax && px.y() >= vmin && px.y() <= vmax;
  }
};

// Bodies whose bounds are kept on the stack per call; any further ones are always ray cast.
constexpr int kMaxBoundedBodies = 16;
// Widening of the projected box: covers the rounding of projecting a point on the viewing ray
// instead of the sample itself, far below a pixel.
constexpr double kBoundsMarginPx = 1e-3;

PixelBounds ProjectedBounds(const Camera& camera, const EdgeModel& model, const SE3& pose) {
  PixelBounds out;
  if (model.bvh.empty()) {  // nothing to hit: an empty rectangle
    out.umin = out.vmin = INFINITY;
    out.umax = out.vmax = -INFINITY;
    return out;
  }
  const Eigen::Vector3d& lo = model.bvh.bounds_min();
  const Eigen::Vector3d& hi = model.bvh.bounds_max();
  double umin = INFINITY, umax = -INFINITY, vmin = INFINITY, vmax = -INFINITY;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                                 (i & 4) ? hi.z() : lo.z());
    const Eigen::Vector3d c = pose * corner;
    if (!IsParallel(camera) && !(c.z() > 0.0)) return PixelBounds{};
    const Eigen::Vector2d px = Project(camera, c);
    if (!px.allFinite()) return PixelBounds{};
    umin = std::min(umin, px.x());
    umax = std::max(umax, px.x());
    vmin = std::min(vmin, px.y());
    vmax = std::max(vmax, px.y());
  }
  out.umin = umin - kBoundsMarginPx;
  out.umax = umax + kBoundsMarginPx;
  out.vmin = vmin - kBoundsMarginPx;
  out.vmax = vmax + kBoundsMarginPx;
  return out;
}

// IsPointVisible with the sample's pixel and the bodies' projected bounds (`bounds[b]` for
// b < num_bounds; others unbounded).
bool IsVisible(const Camera& camera, std::span<const EdgeModel> models,
               std::span<const SE3> camera_from_model, const Eigen::Vector3d& p_in_camera,
               const Eigen::Vector2d& pixel, const PixelBounds* bounds, int num_bounds) {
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
    if (static_cast<int>(b) < num_bounds && !bounds[b].Contains(pixel)) continue;
    const SE3& pose = camera_from_model[b];
    const Eigen::Matrix3d rt = pose.rotation().transpose();
    const Eigen::Vector3d origin = rt * (origin_in_camera - pose.translation());
    const Eigen::Vector3d dir = rt * dir_in_camera;
    if (models[b].bvh.Occluded(origin, dir, 0.0, t_max)) return false;
  }
  return true;
}

// True when the beam source lies outside the body's bounding box, which the hidden-edge
// shortcut needs (the ray must enter the solid from outside).
bool SourceOutside(const Camera& camera, const EdgeModel& model, const SE3& pose) {
  if (model.bvh.empty()) return false;
  const Eigen::Vector3d& lo = model.bvh.bounds_min();
  const Eigen::Vector3d& hi = model.bvh.bounds_max();
  if (IsParallel(camera)) return (hi - lo).norm() < 0.5 * kParallelRayLength_m;
  const Eigen::Vector3d c = pose.rotation().transpose() * -pose.translation();
  return (c.array() < lo.array()).any() || (c.array() > hi.array()).any();
}

// EdgeSample::body_side: the sides of the edge's faces, by the projected distance of each
// triangle's third vertex from the edge's line.
struct EdgeSides {
  int body_side = 0;
  bool grazing_wall = false;
};
EdgeSides BodySide(const Camera& camera, const EdgeModel& model, const SE3& pose, const MeshEdge& edge,
                   const Eigen::Vector2d& a_px, const Eigen::Vector2d& normal) {
  constexpr double kWidePx = 1.0;
  EdgeSides out;
  int sides[2] = {0, 0};
  bool front[2] = {false, false};
  for (int k = 0; k < 2; ++k) {
    const int t = k == 0 ? edge.t0 : edge.t1;
    if (t < 0) continue;
    const Eigen::Vector3i& tri = model.mesh.triangles[t];
    int third = tri[0];
    for (int j = 0; j < 3; ++j) {
      if (tri[j] != edge.v0 && tri[j] != edge.v1) third = tri[j];
    }
    const Eigen::Vector3d p_c = pose * model.mesh.vertices[third];
    const Eigen::Vector2d p_px = Project(camera, p_c);
    if (!p_px.allFinite()) continue;
    const double d = (p_px - a_px).dot(normal);
    const bool facing = (pose.rotation() * model.face_normals[t]).dot(BeamDirection(camera, p_c)) < 0;
    if (std::abs(d) < kWidePx) {
      out.grazing_wall = out.grazing_wall || facing || !model.closed;
      continue;
    }
    sides[k] = d > 0 ? 1 : -1;
    front[k] = facing;
  }
  if (sides[0] == 0 || sides[1] == 0 || sides[0] == sides[1]) {
    out.body_side = sides[0] != 0 ? sides[0] : sides[1];
  } else if (model.closed && front[0] != front[1]) {
    out.body_side = front[0] ? sides[0] : sides[1];
  }  // else a crease seen from both sides: 0
  return out;
}

}  // namespace

bool IsPointVisible(const Camera& camera, std::span<const EdgeModel> models,
                    std::span<const SE3> camera_from_model, const Eigen::Vector3d& p_in_camera) {
  return IsVisible(camera, models, camera_from_model, p_in_camera, Eigen::Vector2d::Zero(),
                   nullptr, 0);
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
  const bool parallel = IsParallel(camera);
  PixelBounds bounds[kMaxBoundedBodies];
  const int num_bounds = static_cast<int>(std::min<std::size_t>(models.size(), kMaxBoundedBodies));
  for (int b = 0; b < num_bounds; ++b) bounds[b] = ProjectedBounds(camera, models[b], camera_from_model[b]);

  for (std::size_t b = 0; b < models.size(); ++b) {
    const EdgeModel& model = models[b];
    const SE3& pose = camera_from_model[b];
    const double spacing = std::max(options.min_spacing_px, (*spacing_per_body)[b]);
    const std::size_t first = samples->size();
    const bool hidden_edges_known = model.closed && SourceOutside(camera, model, pose);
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
      } else if (hidden_edges_known && edge.t0 >= 0 && edge.t1 >= 0) {
        // Both faces turned away from the beam over the whole edge (n . p is linear along it
        // under perspective, so its two ends decide): hidden by this body itself.
        const Eigen::Vector3d n0 = pose.rotation() * model.face_normals[edge.t0];
        const Eigen::Vector3d n1 = pose.rotation() * model.face_normals[edge.t1];
        const bool away = parallel ? n0.z() > 0 && n1.z() > 0
                                   : n0.dot(a_c) > 0 && n0.dot(b_c) > 0 && n1.dot(a_c) > 0 &&
                                         n1.dot(b_c) > 0;
        if (away) continue;
      }
      const Eigen::Vector2d normal(-along.y() / length_px, along.x() / length_px);
      const EdgeSides sides = BodySide(camera, model, pose, edge, a_px, normal);
      const int edge_index = static_cast<int>(&edge - model.edges.data());
      const int n = std::max(1, static_cast<int>(length_px / spacing));
      for (int i = 0; i < n; ++i) {
        // A straight edge projects to a straight line in both models, so sampling the 3D
        // segment keeps every sample exactly on the edge and the normal exact.
        const double s = (i + 0.5) / n;
        const Eigen::Vector3d p_c = (1.0 - s) * a_c + s * b_c;
        const Eigen::Vector2d px = Project(camera, p_c);
        if (!(px.x() >= umin && px.x() <= umax && px.y() >= vmin && px.y() <= vmax)) continue;
        if (!IsVisible(camera, models, camera_from_model, p_c, px, bounds, num_bounds)) continue;
        samples->push_back({(1.0 - s) * a_m + s * b_m, px, normal, static_cast<int>(b), edge_index,
                            sides.body_side, sides.grazing_wall});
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

double MeanSampleDisplacementPx(const Camera& camera, std::span<const EdgeSample> samples, int body,
                                const SE3& camera_from_model_a, const SE3& camera_from_model_b) {
  double sum = 0.0;
  int n = 0;
  for (const EdgeSample& s : samples) {
    if (s.body != body) continue;
    sum += (Project(camera, camera_from_model_a * s.p_in_model) -
            Project(camera, camera_from_model_b * s.p_in_model)).norm();
    ++n;
  }
  return n > 0 ? sum / n : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace semvis
