#include "semvis/microscope/simulated_sem.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/render/raster.h"

namespace semvis {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Neighbouring pixel centres on the same flat-shaded body whose normals differ by more than
// this (0.5 deg) see different faces: their pixels are sub-sampled.
constexpr float kCosAntialias = 0.99996192f;

bool Finite(double x) { return std::isfinite(x); }

// Camera of a request grid: camera pixel c = a + b u with b = step / nominal_step and
// a = (field_origin - nominal_origin) / nominal_step, so u = (c - a) / b.
Camera GridCamera(const Camera& camera, double ax, double ay, double b, int width, int height) {
  return std::visit(
      [&](auto c) -> Camera {
        using T = std::decay_t<decltype(c)>;
        if constexpr (std::is_same_v<T, PerspectiveCamera>) {
          c.fu /= b;
          c.fv /= b;
        } else {
          c.k /= b;
        }
        c.s /= b;
        c.u0 = (c.u0 - ax) / b;
        c.v0 = (c.v0 - ay) / b;
        c.width = width;
        c.height = height;
        return c;
      },
      camera);
}

// Viewing rays with an unnormalised direction (z component 1), without the variant dispatch
// of PixelRay: the per-pixel loops only need plane intersections and directions.
struct PixelRays {
  explicit PixelRays(const Camera& camera) {
    std::visit(
        [&](const auto& c) {
          using T = std::decay_t<decltype(c)>;
          if constexpr (std::is_same_v<T, PerspectiveCamera>) {
            parallel = false, fu = c.fu, fv = c.fv;
          } else {
            parallel = true, fu = c.k, fv = c.k;
          }
          s = c.s, u0 = c.u0, v0 = c.v0;
        },
        camera);
  }
  Ray operator()(double u, double v) const {
    const double y = (v - v0) / fv;
    const double x = (u - u0 - s * y) / fu;
    if (parallel) return {Eigen::Vector3d(x, y, 0), Eigen::Vector3d::UnitZ()};
    return {Eigen::Vector3d::Zero(), Eigen::Vector3d(x, y, 1)};
  }
  bool parallel = false;
  double fu = 1, fv = 1, s = 0, u0 = 0, v0 = 0;
};

std::array<Eigen::Vector3d, 8> BoxCorners(const BoundingBox& box) {
  std::array<Eigen::Vector3d, 8> c;
  for (int i = 0; i < 8; ++i) {
    c[i] = Eigen::Vector3d(i & 1 ? box.max.x() : box.min.x(), i & 2 ? box.max.y() : box.min.y(),
                           i & 4 ? box.max.z() : box.min.z());
  }
  return c;
}

// Area-weighted vertex normals: the unnormalised cross product of a triangle is twice its
// area times its normal, so summing it weights each triangle by its area.
std::vector<Eigen::Vector3f> VertexNormals(const TriangleMesh& mesh) {
  std::vector<Eigen::Vector3d> sum(mesh.vertices.size(), Eigen::Vector3d::Zero());
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3d& a = mesh.vertices[t[0]];
    const Eigen::Vector3d n = (mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a);
    for (int k = 0; k < 3; ++k) sum[t[k]] += n;
  }
  std::vector<Eigen::Vector3f> out(sum.size(), Eigen::Vector3f::Zero());
  for (std::size_t v = 0; v < sum.size(); ++v) {
    const double norm = sum[v].norm();
    if (norm > 0) out[v] = (sum[v] / norm).cast<float>();
  }
  return out;
}

// The shading normal at model-frame point p of triangle t: vertex normals interpolated with
// p's barycentric coordinates (clamped into the triangle: p is a pixel centre's hit, inside
// up to rounding); the face normal where the interpolation degenerates.
Eigen::Vector3f SmoothNormal(const TriangleMesh& mesh, const std::vector<Eigen::Vector3f>& normals,
                             int t, const Eigen::Vector3d& p, const Eigen::Vector3f& face_normal) {
  const Eigen::Vector3i& tri = mesh.triangles[t];
  const Eigen::Vector3d& a = mesh.vertices[tri[0]];
  const Eigen::Vector3d e0 = mesh.vertices[tri[1]] - a, e1 = mesh.vertices[tri[2]] - a;
  const Eigen::Vector3d e2 = p - a;
  const double d00 = e0.dot(e0), d01 = e0.dot(e1), d11 = e1.dot(e1);
  const double det = d00 * d11 - d01 * d01;
  if (!(det > 0)) return face_normal;
  const double d20 = e2.dot(e0), d21 = e2.dot(e1);
  const double w1 = std::clamp((d11 * d20 - d01 * d21) / det, 0.0, 1.0);
  const double w2 = std::clamp((d00 * d21 - d01 * d20) / det, 0.0, 1.0 - w1);
  const Eigen::Vector3f n = static_cast<float>(1 - w1 - w2) * normals[tri[0]] +
                            static_cast<float>(w1) * normals[tri[1]] +
                            static_cast<float>(w2) * normals[tri[2]];
  const float norm = n.norm();
  return norm > 0 ? Eigen::Vector3f(n / norm) : face_normal;
}

}  // namespace

struct SimulatedSem::Workspace {
  RenderBuffers buffers;
  ImageF32 yield;
  ImageF32 distance;
  ImageU8 seeds;
  Image<std::int32_t> surface_id;   // body index, -1 substrate, -2 nothing
  Image<Eigen::Vector3f> normal;    // camera frame, facing the beam source
  Image<float> depth;               // of the visible surface, camera z
  std::vector<float> line;
  std::vector<Eigen::Vector2d> snapshot;
  // Anti-aliasing: sub-samples of the pixels whose footprint may hold more than one surface,
  // what each sees (as surface_id / normal / depth), and the sub-pixel edge points.
  SubsampleBuffers sub;
  std::vector<std::int32_t> sub_id;
  std::vector<Eigen::Vector3f> sub_normal;
  std::vector<double> sub_depth;
  Image<Eigen::Vector2f> crossing;  // signed distance to the nearest edge along u and v; NaN: none
  Image<EdgePoint> edge_points;

  void Resize(int width, int height) {
    if (yield.width() == width && yield.height() == height) return;
    yield.Resize(width, height);
    distance.Resize(width, height);
    seeds.Resize(width, height);
    surface_id.Resize(width, height);
    normal.Resize(width, height);
    depth.Resize(width, height);
    crossing.Resize(width, height);
    edge_points.Resize(width, height);
  }
};

bool SimulatedSemOptions::Check() const {
  return capabilities.Check() && contrast.Check() && noise.Check() && Finite(beam_energy_ev) &&
         beam_energy_ev > 0 && Finite(start_s) && Finite(band_motion_px) && band_motion_px > 0 &&
         nominal_step >= 1 && nominal_origin_x >= 0 && nominal_origin_y >= 0;
}

SimulatedSem::SimulatedSem(Scene scene, SimulatedSemOptions options)
    : scene_(std::move(scene)), options_(std::move(options)), now_s_(options_.start_s) {
  SEMVIS_CHECK(options_.Check(), "simulated SEM options are invalid (capabilities, contrast, "
                                 "noise, beam energy > 0, band motion > 0, nominal step >= 1)");
  scene_.Check();
  SEMVIS_CHECK(Finite(scene_.pixel_size_m) && scene_.pixel_size_m > 0,
               "scene pixel size must be positive");
  for (const SceneBody& body : scene_.bodies) {
    std::vector<Eigen::Vector3f> normals(body.mesh->triangles.size());
    for (std::size_t t = 0; t < normals.size(); ++t) {
      normals[t] = TriangleNormal(*body.mesh, static_cast<int>(t)).cast<float>();
    }
    model_normals_.push_back(std::move(normals));
    vertex_normals_.push_back(body.smooth_shading ? VertexNormals(*body.mesh)
                                                  : std::vector<Eigen::Vector3f>());
    const auto corners = BoxCorners(ComputeBoundingBox(*body.mesh));
    model_corners_.emplace_back(corners.begin(), corners.end());
  }
  workspace_ = std::make_unique<Workspace>();
}

SimulatedSem::~SimulatedSem() = default;

void SimulatedSem::Wait(double seconds) {
  SEMVIS_CHECK(Finite(seconds) && seconds >= 0, "wait time must be >= 0, got " << seconds);
  now_s_ += seconds;
}

void SimulatedSem::AdvanceTo(double t_s) {
  SEMVIS_CHECK(Finite(t_s), "clock time must be finite");
  now_s_ = std::max(now_s_, t_s);
}

ScanRequest SimulatedSem::FullFrameRequest(double dwell_s) const {
  ScanRequest request = ScanRequest::FullFrame(Width(scene_.camera), Height(scene_.camera),
                                               QuantizeDwell(dwell_s), options_.nominal_step);
  request.field_origin_x = options_.nominal_origin_x;
  request.field_origin_y = options_.nominal_origin_y;
  return request;
}

Camera SimulatedSem::RequestCamera(const ScanRequest& request) const {
  const double b = static_cast<double>(request.step) / options_.nominal_step;
  const double ax = static_cast<double>(request.field_origin_x - options_.nominal_origin_x) /
                    options_.nominal_step;
  const double ay = static_cast<double>(request.field_origin_y - options_.nominal_origin_y) /
                    options_.nominal_step;
  return GridCamera(scene_.camera, ax, ay, b, request.image_width, request.image_height);
}

std::vector<BodyPose> SimulatedSem::GroundTruth(double t_s) const {
  std::vector<BodyPose> poses;
  for (int i = 0; i < static_cast<int>(scene_.bodies.size()); ++i) {
    poses.push_back({scene_.bodies[i].name, scene_.CameraFromModel(i, t_s)});
  }
  return poses;
}

ScanResult SimulatedSem::Scan(const ScanRequest& request) {
  CheckRequest(request);
  const ScanCapabilities& caps = capabilities();
  const Camera camera = RequestCamera(request);
  const int width = request.image_width, height = request.image_height;
  const double zoom = static_cast<double>(request.step) / options_.nominal_step;
  const double pixel_size_m = scene_.pixel_size_m * zoom;
  const ContrastOptions& contrast = options_.contrast;
  const NoiseOptions& noise = options_.noise;
  const Substrate& substrate = scene_.substrate;
  const int num_bodies = static_cast<int>(scene_.bodies.size());

  ScanResult result;
  result.image.Resize(width, height, 0);
  result.mask.Resize(width, height, 0);
  result.start_s = now_s_;
  result.lines = ScheduleLines(request, caps, now_s_);
  result.duration_s = EstimateDuration(request);

  Workspace& ws = *workspace_;
  ws.Resize(width, height);
  stats_ = SimulatedScanStats{};

  const double blur_sigma_px =
      std::sqrt(contrast.blur_sigma_px * contrast.blur_sigma_px +
                std::pow(contrast.blur_sigma_m / pixel_size_m, 2));
  const int blur_radius = blur_sigma_px > 0.05 ? static_cast<int>(std::ceil(3.0 * blur_sigma_px)) : 0;
  const double jitter_px = scene_.drift.line_jitter_px;
  const int jitter_margin = jitter_px > 0 ? static_cast<int>(std::ceil(4.0 * jitter_px)) + 1 : 0;
  // A seed on the surface rectangle's border (whose partner beyond it is not seen) lies more
  // than edge_max_distance_px from the shaded rectangle, where its brightening is exactly 1.
  const int edge_margin =
      contrast.edge_gain > 0 ? static_cast<int>(std::ceil(contrast.edge_max_distance_px)) + 1 : 1;
  // Creases brighten only when sharp_edges; otherwise no normal difference makes a seed.
  const float seed_cos =
      contrast.sharp_edges ? static_cast<float>(std::cos(contrast.sharp_edge_angle_rad)) : -2.0f;
  const double min_cos = std::cos(contrast.max_tilt_rad);
  const PixelRays pixel_ray(camera);
  const float depth_jump_m = static_cast<float>(8.0 * pixel_size_m);

  bool moving = !scene_.drift.IsZero();
  for (const SceneBody& b : scene_.bodies) moving = moving || !b.trajectory.IsStatic();

  // Image positions of every body's box corners and of the world origin at time t.
  auto snapshot = [&](double t, std::vector<Eigen::Vector2d>* out) {
    out->clear();
    const SE3 camera_from_world = scene_.CameraFromWorld(t);
    out->push_back(Project(camera, camera_from_world.translation()));
    for (int i = 0; i < num_bodies; ++i) {
      const SE3 camera_from_model = camera_from_world * scene_.bodies[i].trajectory.Pose(t);
      for (const Eigen::Vector3d& c : model_corners_[i]) out->push_back(Project(camera, camera_from_model * c));
    }
  };
  std::vector<Eigen::Vector2d> current;
  auto moved_beyond = [&](double t) {
    snapshot(t, &current);
    for (std::size_t k = 0; k < current.size(); ++k) {
      if (!current[k].allFinite() || !ws.snapshot[k].allFinite()) continue;
      if ((current[k] - ws.snapshot[k]).norm() > options_.band_motion_px) return true;
    }
    return false;
  };

  const std::uint64_t scan_index = scan_index_;
  std::vector<RenderBody> render_bodies(num_bodies), thin_bodies;
  const auto& lines = result.lines;
  std::size_t i = 0;
  while (i < lines.size()) {
    const ScanLine& first = lines[i];
    auto line_end = [&](const ScanLine& l) { return l.start_s + (l.u_end - l.u_begin) * l.dwell_s; };
    std::size_t j = i + 1;
    if (moving) snapshot(first.start_s, &ws.snapshot);
    if (!moving || !moved_beyond(line_end(first))) {
      while (j < lines.size() && lines[j].region == first.region && lines[j].v == lines[j - 1].v + 1 &&
             (!moving || !moved_beyond(line_end(lines[j])))) {
        ++j;
      }
    }
    const ScanLine& last = lines[j - 1];
    const double t_band = 0.5 * (first.start_s + line_end(last));

    // Shaded rectangle S: the band plus what the blur (and jitter) reads; surface rectangle:
    // S plus what the edge distance of S reads. Both clamped to the image.
    const int s0 = std::max(0, first.v - blur_radius), s1 = std::min(height, last.v + 1 + blur_radius);
    const int t0 = std::max(0, first.u_begin - blur_radius - jitter_margin);
    const int t1 = std::min(width, first.u_end + blur_radius + jitter_margin);
    const int r0 = std::max(0, s0 - edge_margin), r1 = std::min(height, s1 + edge_margin);
    const int c0 = std::max(0, t0 - edge_margin), c1 = std::min(width, t1 + edge_margin);
    ++stats_.bands;
    stats_.rasterized_pixels += static_cast<long>(r1 - r0) * (c1 - c0);

    const SE3 camera_from_world = scene_.CameraFromWorld(t_band);
    const SE3 world_from_camera = camera_from_world.Inverse();
    std::vector<Eigen::Matrix3f> rotations(num_bodies);
    std::vector<SE3> model_from_camera(num_bodies);
    for (int b = 0; b < num_bodies; ++b) {
      render_bodies[b].mesh = scene_.bodies[b].mesh.get();
      render_bodies[b].camera_from_model = camera_from_world * scene_.bodies[b].trajectory.Pose(t_band);
      render_bodies[b].id = b;
      rotations[b] = render_bodies[b].camera_from_model.rotation().cast<float>();
      model_from_camera[b] = render_bodies[b].camera_from_model.Inverse();
    }
    RasterOptions raster;
    raster.row_begin = r0;
    raster.row_end = r1;
    raster.col_begin = c0;
    raster.col_end = c1;
    Rasterize(camera, render_bodies, raster, &ws.buffers);

    const Eigen::Vector3d substrate_normal = camera_from_world.rotation().col(2);
    const Eigen::Vector3d substrate_point = camera_from_world * Eigen::Vector3d(0, 0, substrate.offset_m);
    // Ray parameter of the substrate plane along a pixel ray; +inf when it is missed.
    auto substrate_hit = [&](const Ray& ray) {
      if (!substrate.enabled) return kInf;
      const double denom = substrate_normal.dot(ray.direction);
      if (std::abs(denom) <= 1e-12) return kInf;
      const double s = substrate_normal.dot(substrate_point - ray.origin) / denom;
      return s > 0 ? s : kInf;
    };

    // What a sample at (su, sv) sees, given the rasterised body, triangle and depth there:
    // body index (-1 substrate, -2 nothing), normal facing the beam source, depth (camera z).
    struct Seen {
      int id = -2;
      Eigen::Vector3f normal = Eigen::Vector3f::Zero();
      double depth = kInf;
    };
    auto see = [&](double su, double sv, int id, int t, double body_depth) {
      Seen out;
      const Ray ray = pixel_ray(su, sv);
      const double s = substrate_hit(ray);
      const double substrate_depth = std::isfinite(s) ? ray.origin.z() + s * ray.direction.z() : kInf;
      if (id >= 0 && id < num_bodies && body_depth < substrate_depth) {
        Eigen::Vector3f n = model_normals_[id][t];
        if (!vertex_normals_[id].empty()) {
          const double s_hit = (body_depth - ray.origin.z()) / ray.direction.z();
          n = SmoothNormal(*scene_.bodies[id].mesh, vertex_normals_[id], t,
                           model_from_camera[id] * (ray.origin + s_hit * ray.direction), n);
        }
        n = rotations[id] * n;
        if (n.dot(ray.direction.cast<float>()) > 0) n = -n;
        out.id = id;
        out.normal = n;
        out.depth = body_depth;
      } else if (std::isfinite(substrate_depth)) {
        out.id = -1;
        out.normal = -substrate_normal.cast<float>();
        out.depth = substrate_depth;
      }
      return out;
    };
    // SE yield of a sample with tilt, texture, shading and edge brightening (at distance_px
    // from the nearest edge).
    auto shade = [&](double su, double sv, int id, const Eigen::Vector3f& n, double depth,
                     double distance_px) {
      const Ray ray = pixel_ray(su, sv);
      if (id >= 0) {
        const SceneBody& body = scene_.bodies[id];
        double delta0 = body.yield;
        if (body.texture.amplitude > 0) {
          const double s = (depth - ray.origin.z()) / ray.direction.z();
          delta0 *= body.texture.Factor(model_from_camera[id] * (ray.origin + s * ray.direction));
        }
        double y = TiltYield(delta0, n.cast<double>().dot(ray.direction.normalized()), min_cos,
                             contrast.tilt_exponent);
        if (contrast.detector_shading > 0) y *= DetectorShading(n.cast<double>(), contrast);
        if (distance_px < contrast.edge_max_distance_px) y *= EdgeFactor(distance_px, contrast);
        return y;
      }
      if (id == -1) {
        const Eigen::Vector3d p_world = world_from_camera * (ray.origin + substrate_hit(ray) * ray.direction);
        return TiltYield(substrate.yield * substrate.Texture(p_world.x(), p_world.y()),
                         substrate_normal.dot(ray.direction.normalized()), min_cos,
                         contrast.tilt_exponent);
      }
      return contrast.background_yield;
    };

    // Pass 1, surface rectangle: what each pixel centre sees; all the edge distance needs.
    for (int v = r0; v < r1; ++v) {
      for (int u = c0; u < c1; ++u) {
        const Seen seen = see(u, v, ws.buffers.body_id(u, v), ws.buffers.triangle_id(u, v),
                              ws.buffers.depth(u, v));
        ws.surface_id(u, v) = seen.id;
        ws.normal(u, v) = seen.normal;
        ws.depth(u, v) = static_cast<float>(seen.depth);
      }
    }

    // Anti-aliasing (issue 12 item 6): a centre sample alone makes a static scene's image
    // change as it drifts by a fraction of a pixel (an outline, or a grazing face narrower
    // than a pixel, is hit or missed). Pixels whose footprint may hold more than one surface
    // (a 4-neighbour sees another one; or a triangle narrower than a pixel may overlap it)
    // are sub-sampled (raster.h), and their yield is the mean of the samples' yields.
    auto differ = [&](int ia, const Eigen::Vector3f& na, float da, int ib, const Eigen::Vector3f& nb,
                      float db, float cos_min) {
      if (ia != ib) return true;
      return ia >= 0 && (std::abs(da - db) > depth_jump_m || na.dot(nb) < cos_min);
    };
    ws.sub.Reset(width, height);
    for (int v = r0; v < r1; ++v) {
      for (int u = c0; u < c1; ++u) {
        for (const auto& [du, dv] : {std::pair{1, 0}, std::pair{0, 1}}) {
          const int un = u + du, vn = v + dv;
          if (un >= c1 || vn >= r1) continue;
          // On a smooth-shaded body the normal varies continuously: only outlines, depth jumps
          // and the creases that brighten (the seeds below, which must be sub-sampled) are
          // sub-sampled there, or the box filter of its (sub-pixel) texture would differ from
          // the centre samples beside it wherever the surface curves fast.
          const int id = ws.surface_id(u, v);
          const float cos_min =
              id >= 0 && !vertex_normals_[id].empty() ? seed_cos : std::max(kCosAntialias, seed_cos);
          if (differ(id, ws.normal(u, v), ws.depth(u, v), ws.surface_id(un, vn),
                     ws.normal(un, vn), ws.depth(un, vn), cos_min)) {
            ws.sub.Select(u, v);
            ws.sub.Select(un, vn);
          }
        }
      }
    }
    {
      RasterOptions shaded = raster;
      shaded.row_begin = s0;
      shaded.row_end = s1;
      shaded.col_begin = t0;
      shaded.col_end = t1;
      thin_bodies.clear();
      for (int b = 0; b < num_bodies; ++b) {
        // Smooth-shaded meshes tessellate a smooth surface: their small triangles change
        // nothing a centre sample misses.
        if (vertex_normals_[b].empty()) thin_bodies.push_back(render_bodies[b]);
      }
      SelectThinTrianglePixels(camera, thin_bodies, shaded, 1.0, &ws.sub);
    }
    const int num_sub = ws.sub.size();
    stats_.subsampled_pixels += num_sub;
    if (num_sub > 0) RasterizeSubsamples(camera, render_bodies, raster, &ws.sub);
    ws.sub_id.resize(static_cast<std::size_t>(num_sub) * kSubsamplesPerPixel);
    ws.sub_normal.resize(ws.sub_id.size());
    ws.sub_depth.resize(ws.sub_id.size());
    Eigen::Vector2d offsets[kSubsamplesPerPixel];
    for (int slot = 0; slot < num_sub; ++slot) {
      const Eigen::Vector2i& px = ws.sub.pixels[slot];
      SubsampleOffsets(px.x(), px.y(), offsets);
      for (int k = 0; k < kSubsamplesPerPixel; ++k) {
        const std::size_t i_s = static_cast<std::size_t>(slot) * kSubsamplesPerPixel + k;
        const Eigen::Vector2d& o = offsets[k];
        const Seen seen = see(px.x() + o.x(), px.y() + o.y(), ws.sub.body_id[i_s],
                              ws.sub.triangle_id[i_s], ws.sub.depth[i_s]);
        ws.sub_id[i_s] = seen.id;
        ws.sub_normal[i_s] = seen.normal;
        ws.sub_depth[i_s] = seen.depth;
      }
    }

    // Edge distance: to outlines (the seen surface changes) and, optionally, creases, from
    // sub-pixel edge points (contrast.h). Across an edge between the centres of A and B, the
    // samples toward B (A's half toward B and B) that see A's surface fill, for a straight
    // edge, the length from A's centre to the edge, 16 samples per pixel (exact when the edge
    // crosses both long sides of the 1.5 px strip; resolved to 1/16 px, SubsampleOffset); a
    // surface narrower than a pixel between two others is measured from its own extent, so
    // the point moves continuously as a centre enters or leaves it. With crossings f_u and
    // f_v along both axes, the edge is the line through them, at f_u f_v / hypot(f_u, f_v).
    bool any_seed = false;
    if (contrast.edge_gain > 0) {
      const float nan = std::numeric_limits<float>::quiet_NaN();
      for (int v = r0; v < r1; ++v) {
        std::fill(ws.crossing.row(v) + c0, ws.crossing.row(v) + c1, Eigen::Vector2f(nan, nan));
      }
      // Whether sample k of the pixel with this slot sees what A's centre sees. Every seed
      // pixel is sub-sampled (the selection's test includes the seeds').
      auto same_side = [&](int ua, int va, int slot, int k) {
        SEMVIS_CHECK(slot >= 0, "internal: a seed pixel is not sub-sampled");
        const std::size_t i_s = static_cast<std::size_t>(slot) * kSubsamplesPerPixel + k;
        return !differ(ws.surface_id(ua, va), ws.normal(ua, va), ws.depth(ua, va), ws.sub_id[i_s],
                       ws.sub_normal[i_s], static_cast<float>(ws.sub_depth[i_s]), seed_cos);
      };
      // Distance from A's centre toward its 4-neighbour B to the end of what A's centre sees:
      // A's surface covers an interval of the axis around A's centre; its samples that lie
      // toward B (in A's half toward B and in B, 1.5 px) fill 16 per pixel of it.
      Eigen::Vector2d offsets_b[kSubsamplesPerPixel];
      auto crossing = [&](int ua, int va, int ub, int vb) {
        const int axis = vb != va ? 1 : 0;
        const double sign = axis == 0 ? ub - ua : vb - va;
        const int sa = ws.sub.slot(ua, va), sb = ws.sub.slot(ub, vb);
        SubsampleOffsets(ua, va, offsets);
        SubsampleOffsets(ub, vb, offsets_b);
        int n = 0;
        for (int k = 0; k < kSubsamplesPerPixel; ++k) {
          n += sign * offsets[k][axis] >= 0 && same_side(ua, va, sa, k);
          n += same_side(ua, va, sb, k);
        }
        return std::min(n / 16.0f, 1.0f);
      };
      auto keep_nearest = [](float* current, float f) {
        if (std::isnan(*current) || std::abs(f) < std::abs(*current)) *current = f;
      };
      for (int v = r0; v < r1; ++v) {
        for (int u = c0; u < c1; ++u) {
          for (const auto& [du, dv] : {std::pair{1, 0}, std::pair{0, 1}}) {
            const int un = u + du, vn = v + dv;
            if (un >= c1 || vn >= r1) continue;
            if (!differ(ws.surface_id(u, v), ws.normal(u, v), ws.depth(u, v), ws.surface_id(un, vn),
                        ws.normal(un, vn), ws.depth(un, vn), seed_cos)) {
              continue;
            }
            any_seed = true;
            const float fa = crossing(u, v, un, vn), fb = crossing(un, vn, u, v);
            keep_nearest(&ws.crossing(u, v)[dv], fa);
            keep_nearest(&ws.crossing(un, vn)[dv], -fb);
          }
        }
      }
      if (any_seed) {
        for (int v = r0; v < r1; ++v) {
          for (int u = c0; u < c1; ++u) {
            const Eigen::Vector2f f = ws.crossing(u, v);
            EdgePoint& e = ws.edge_points(u, v);
            e = EdgePoint{};
            const bool has_u = !std::isnan(f.x()), has_v = !std::isnan(f.y());
            if (!has_u && !has_v) continue;
            e.valid = true;
            Eigen::Vector2f n;
            float d;
            if (has_u && has_v) {
              const float au = std::abs(f.x()), av = std::abs(f.y());
              const float su = f.x() < 0 ? -1.0f : 1.0f, sv = f.y() < 0 ? -1.0f : 1.0f;
              const float h = std::hypot(au, av);
              n = h > 0 ? Eigen::Vector2f(su * av / h, sv * au / h)
                        : Eigen::Vector2f(su, sv).normalized();
              d = h > 0 ? au * av / h : 0.0f;
            } else if (has_u) {
              n = Eigen::Vector2f(f.x() < 0 ? -1.0f : 1.0f, 0.0f);
              d = std::abs(f.x());
            } else {
              n = Eigen::Vector2f(0.0f, f.y() < 0 ? -1.0f : 1.0f);
              d = std::abs(f.y());
            }
            e.x = static_cast<float>(u) + d * n.x();
            e.y = static_cast<float>(v) + d * n.y();
            e.nx = n.x();
            e.ny = n.y();
          }
        }
        PropagateEdgePoints(c0, r0, c1, r1, contrast.edge_max_distance_px, &ws.edge_points);
      }
    }

    // Pass 2, shaded rectangle: SE yield, the mean over the sub-samples where there are some.
    for (int v = s0; v < s1; ++v) {
      for (int u = t0; u < t1; ++u) {
        const int slot = ws.sub.slot(u, v);
        const EdgePoint* edge = any_seed ? &ws.edge_points(u, v) : nullptr;
        if (slot < 0) {
          const double d = edge ? EdgePointDistance(*edge, u, v) : kInf;
          ws.yield(u, v) = static_cast<float>(
              shade(u, v, ws.surface_id(u, v), ws.normal(u, v), ws.buffers.depth(u, v), d));
          continue;
        }
        double sum = 0;
        SubsampleOffsets(u, v, offsets);
        for (int k = 0; k < kSubsamplesPerPixel; ++k) {
          const std::size_t i_s = static_cast<std::size_t>(slot) * kSubsamplesPerPixel + k;
          const Eigen::Vector2d& o = offsets[k];
          const double su = u + o.x(), sv = v + o.y();
          const double d = edge ? EdgePointDistance(*edge, su, sv) : kInf;
          sum += shade(su, sv, ws.sub_id[i_s], ws.sub_normal[i_s], ws.sub_depth[i_s], d);
        }
        ws.yield(u, v) = static_cast<float>(sum / kSubsamplesPerPixel);
      }
    }
    GaussianBlur(blur_sigma_px, t0, s0, t1, s1, &ws.yield);

    // Sample every pixel of the band's lines at its own dwell.
    for (std::size_t k = i; k < j; ++k) {
      const ScanLine& line = lines[k];
      const double n_pe = PrimaryElectrons(noise.beam_current_a, line.dwell_s);
      const double t_line = 0.5 * (line.start_s + line_end(line));
      const double gain = scene_.charging.Gain(t_line), offset = scene_.charging.Offset(t_line);
      const float* yield_row = ws.yield.row(line.v);
      double shift = 0;
      if (jitter_px > 0) {
        PixelRng jitter_rng(PixelRng::Key(options_.seed ^ 0xA5A5A5A5ull, scan_index, -1, line.v));
        shift = std::clamp(jitter_px * jitter_rng.Normal(), -4.0 * jitter_px, 4.0 * jitter_px);
      }
      std::uint16_t* out = result.image.row(line.v);
      std::uint8_t* mask = result.mask.row(line.v);
      for (int u = line.u_begin; u < line.u_end; ++u) {
        double y;
        if (shift != 0) {
          const double x = std::clamp(u - shift, static_cast<double>(t0), static_cast<double>(t1 - 1));
          const int x0 = static_cast<int>(std::floor(x));
          const double f = x - x0;
          y = x0 + 1 < t1 ? (1 - f) * yield_row[x0] + f * yield_row[x0 + 1] : yield_row[x0];
        } else {
          y = yield_row[u];
        }
        PixelRng rng(PixelRng::Key(options_.seed, scan_index, u, line.v));
        out[u] = SampleGrey(y, n_pe, gain, offset, noise, &rng);
        mask[u] = 1;
      }
      stats_.scanned_pixels += line.u_end - line.u_begin;
    }
    i = j;
  }

  SemMetadata& m = result.metadata;
  m.magnification = scene_.magnification / zoom;
  m.working_distance_m = scene_.working_distance_m;
  m.pixel_size_m = pixel_size_m;
  m.hfw_m = pixel_size_m * width;
  m.stage_tilt_rad = 0;
  m.dwell_s = QuantizeDwell(request.regions.front().dwell_s);
  m.beam_energy_ev = options_.beam_energy_ev;
  m.beam_current_a = noise.beam_current_a;
  m.detector = "SE (simulated)";
  m.vendor = "semvis";
  m.instrument = "semvis simulated SEM (Zeiss DSM 962 model)";
  m.width = width;
  m.height = height;
  m.raw["projection"] = IsParallel(camera) ? "parallel" : "perspective";
  m.raw["scan_index"] = std::to_string(scan_index);
  m.raw["bit_depth"] = std::to_string(noise.bit_depth);

  now_s_ += result.duration_s;
  ++scan_index_;
  return result;
}

ImageRgb8 ContactSheet(const std::vector<ImageU16>& frames, int columns) {
  SEMVIS_CHECK(!frames.empty(), "contact sheet: no frames");
  SEMVIS_CHECK(columns >= 1, "contact sheet: columns must be >= 1, got " << columns);
  std::vector<long> histogram(65536, 0);
  long total = 0;
  int cell_w = 0, cell_h = 0;
  for (const ImageU16& f : frames) {
    cell_w = std::max(cell_w, f.width());
    cell_h = std::max(cell_h, f.height());
    for (std::size_t k = 0; k < f.size(); ++k) ++histogram[f.data()[k]];
    total += static_cast<long>(f.size());
  }
  SEMVIS_CHECK(total > 0, "contact sheet: frames are empty");
  auto percentile = [&](double p) {
    const long target = static_cast<long>(p * (total - 1));
    long acc = 0;
    for (int g = 0; g < 65536; ++g) {
      acc += histogram[g];
      if (acc > target) return g;
    }
    return 65535;
  };
  const double lo = percentile(0.005), hi = std::max(lo + 1.0, static_cast<double>(percentile(0.995)));
  constexpr int kGutter = 4;
  const int cols = std::min<int>(columns, static_cast<int>(frames.size()));
  const int rows = static_cast<int>((frames.size() + cols - 1) / cols);
  ImageRgb8 sheet(kGutter + cols * (cell_w + kGutter), kGutter + rows * (cell_h + kGutter),
                  Rgb8{24, 24, 24});
  for (std::size_t n = 0; n < frames.size(); ++n) {
    const int ox = kGutter + static_cast<int>(n % cols) * (cell_w + kGutter);
    const int oy = kGutter + static_cast<int>(n / cols) * (cell_h + kGutter);
    const ImageU16& f = frames[n];
    for (int v = 0; v < f.height(); ++v) {
      for (int u = 0; u < f.width(); ++u) {
        const double g = std::clamp((f(u, v) - lo) / (hi - lo), 0.0, 1.0);
        const auto c = static_cast<std::uint8_t>(std::lround(255.0 * g));
        sheet(ox + u, oy + v) = Rgb8{c, c, c};
      }
    }
  }
  return sheet;
}

}  // namespace semvis
