// Option-driven CAD models of the tools and specimens in the thesis, in metres.
//
// Every generator returns closed (watertight), outward-wound meshes (positive
// SignedVolume). Flat faces are triangulated so that their interior edges are
// coplanar (ClassifyEdges: invisible); curved surfaces are faceted finely enough that
// their facet edges are silhouette edges at the default 30 degree sharp angle.
// Frames and bounding boxes are stated per generator; random models are deterministic
// under their seed on every platform (own integer-to-double mapping, no std distributions).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis {

// Extrusion of a simple polygon (x, y in metres; CCW or CW, not self-intersecting,
// concave allowed) over z in [-thickness/2, +thickness/2]. The caps are triangulated by
// ear clipping. Consecutive duplicate and collinear points are removed first. Throws
// InvalidArgument for fewer than 3 distinct points, a self-intersecting polygon or a
// thickness <= 0.
TriangleMesh MakePrism(const std::vector<Eigen::Vector2d>& polygon, double thickness_m);

// Ear clipping of a simple polygon: triangles index `polygon`, counter-clockwise in x-y
// whatever the input orientation. Exposed for tests and for model_from_mask.
std::vector<Eigen::Vector3i> TriangulatePolygon(const std::vector<Eigen::Vector2d>& polygon);
// Twice the signed area (positive for counter-clockwise).
double SignedArea2(const std::vector<Eigen::Vector2d>& polygon);

// FemtoTools-like microgripper: two separate arms in the x-y plane, z the thickness
// (z in [-thickness/2, thickness/2]). The tips point along -y: the tip ends lie on y = 0,
// the arms run to y = length. The origin is midway between the tips; the inner (jaw)
// faces are at x = -gap/2 (left arm) and x = +gap/2 (right arm), parallel over
// jaw_length, then the inner edges flare outward by `flare` at the base. Each arm widens
// from tip_width at y = 0 to base_width at y = length.
// Bounding box of both arms: x in +-(gap/2 + flare + base_width), y in [0, length].
struct GripperOptions {
  double length_m = 1.0e-3;
  double tip_width_m = 50e-6;
  double base_width_m = 200e-6;
  double thickness_m = 50e-6;
  double gap_m = 40e-6;  // between the jaw faces at the tips
  double jaw_length_m = 150e-6;
  double flare_m = 100e-6;
  bool Check() const;
};
struct GripperModel {
  TriangleMesh left_arm, right_arm;  // x < 0 and x > 0
};
GripperModel MakeGripper(const GripperOptions& options = {});

// AFM cantilever on the end of its chip. The beam runs along +x from the chip face at
// x = 0 to x = beam_length, y in +-beam_width/2, z in [0, beam_thickness]. A square
// pyramid tip stands on the beam's lower face (z = 0) with its base centre tip_setback
// from the free end and its apex at z = -tip_height (the tip points along -z, at the
// sample). The chip block is x in [-chip_length, 0], y in +-chip_width/2,
// z in [-chip_below, chip_thickness - chip_below]. One closed body.
struct CantileverOptions {
  double beam_length_m = 225e-6;
  double beam_width_m = 30e-6;
  double beam_thickness_m = 3e-6;
  double tip_height_m = 15e-6;
  double tip_base_m = 10e-6;     // side of the square base
  double tip_setback_m = 10e-6;  // free end to base centre
  double chip_length_m = 100e-6;  // the part of the chip in the model
  double chip_width_m = 120e-6;
  double chip_thickness_m = 50e-6;
  double chip_below_m = 5e-6;
  bool Check() const;
};
TriangleMesh MakeCantilever(const CantileverOptions& options = {});

// Etched tungsten probe: a surface of revolution about +x with the apex at the origin:
// a spherical cap of tip_radius, a cone tangent to it out to the shank diameter over
// taper_length, then the cylindrical shank to x = length, closed by a flat disc.
// Bounding box: x in [0, length], y and z in +-shank_diameter/2.
struct ProbeOptions {
  double shank_diameter_m = 125e-6;
  double tip_radius_m = 0.5e-6;
  double taper_length_m = 300e-6;  // apex to the start of the shank
  double length_m = 1.0e-3;
  int segments = 32;   // around the axis
  int tip_rings = 4;   // rings on the spherical cap
  bool Check() const;
};
TriangleMesh MakeProbe(const ProbeOptions& options = {});

// Icosphere centred at the origin: an icosahedron, each face split into
// frequency^2 triangles, vertices pushed to the sphere; 20 frequency^2 triangles.
// Vertices lie on the sphere of diameter_m (bounding box about diameter_m per axis).
struct SphereOptions {
  double diameter_m = 30e-6;  // glass sphere
  int frequency = 8;          // 1280 triangles
  bool Check() const;
};
TriangleMesh MakeSphere(const SphereOptions& options = {});

// Pollen grain centred at the origin: an icosphere (20 frequency^2 triangles, 50000 by
// default) displaced radially to form a reticulate relief: ridges (muri) of ridge_height
// along the borders of a spherical Voronoi network of `cells` seeded centres, falling off
// smoothly over ridge_width on each side. Radius = diameter/2 - ridge_height + relief,
// so the ridge tops reach diameter/2 and the cell floors lie ridge_height lower.
struct PollenOptions {
  double diameter_m = 30e-6;
  int cells = 100;
  double ridge_height_m = 1.0e-6;
  double ridge_width_m = 0.8e-6;  // half width of a ridge at its foot
  int frequency = 50;             // 50000 triangles
  std::uint64_t seed = 1;
  bool Check() const;
};
TriangleMesh MakePollen(const PollenOptions& options = {});

// Rough, nearly planar calibration specimen: a plate with a height-field top surface
// z = h(x, y) >= 0 made of `bumps` Gaussian bumps (heights uniform in
// [min_bump_height, max_bump_height], 1-sigma radii in [min_bump_sigma, max_bump_sigma],
// centres uniform on the plate) plus uniform per-vertex roughness in [0, roughness];
// x and y in +-size/2, the flat bottom at z = -thickness. Grid spacing `spacing_m`.
struct SpecimenOptions {
  double size_x_m = 200e-6;
  double size_y_m = 200e-6;
  double thickness_m = 10e-6;
  double spacing_m = 2e-6;
  int bumps = 150;
  double min_bump_height_m = 0.5e-6;
  double max_bump_height_m = 3e-6;
  double min_bump_sigma_m = 2e-6;
  double max_bump_sigma_m = 6e-6;
  double roughness_m = 0.1e-6;
  std::uint64_t seed = 1;
  bool Check() const;
};
TriangleMesh MakeSpecimen(const SpecimenOptions& options = {});

// Specimens with known relief for dense reconstruction and metrology (issue 17): a square plate,
// x and y in +-size/2, whose top is the height field z = ReliefHeight(options, x, y) >= -depth
// sampled on a grid of `spacing` (a vertex on every grid line), over a flat bottom at
// z = -thickness. The substrate (top plane) is z = 0.
//   kFlat:   the plane alone.
//   kSteps:  three rectangular pads on the substrate side by side along x (ReliefPads), of
//            heights 1, 2 and 3 step_height: x centred at -0.3, 0, +0.3 size, 0.2 size wide,
//            |y| <= 0.25 size (30% of the area); each wall ramps down over one spacing outside
//            the pad (the grid's own steepest wall). Edges lie on grid lines when size is a
//            multiple of 20 spacings.
//   kSphere: a spherical cap of sphere_radius centred at (0, 0, sphere_centre_z) (centre below
//            the substrate for sphere_centre_z < 0), z = max(0, c + sqrt(R^2 - r^2)).
//   kGroove: a V-groove along y centred on x = 0, groove_width wide at the top, walls at
//            groove_wall_deg to the substrate (default 54.74 deg, KOH-etched Si {111}),
//            depth GrooveDepth = width/2 tan(wall).
enum class ReliefKind { kFlat, kSteps, kSphere, kGroove };
struct ReliefOptions {
  ReliefKind kind = ReliefKind::kSteps;
  double size_m = 100e-6;
  double thickness_m = 20e-6;
  double spacing_m = 0.5e-6;
  double step_height_m = 0.5e-6;
  double sphere_radius_m = 20e-6;
  double sphere_centre_z_m = -10e-6;
  double groove_width_m = 20e-6;
  double groove_wall_deg = 54.7356;
  bool Check() const;
};
struct ReliefPad {
  double x0_m, x1_m, y0_m, y1_m, height_m;
};
std::array<ReliefPad, 3> ReliefPads(const ReliefOptions& options);
double GrooveDepth(const ReliefOptions& options);
// The analytic top surface; the mesh interpolates it linearly between grid vertices.
double ReliefHeight(const ReliefOptions& options, double x_m, double y_m);
TriangleMesh MakeRelief(const ReliefOptions& options = {});

}  // namespace semvis
