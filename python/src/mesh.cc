// mesh: triangle meshes, edge classes, STL files, the generators and model-from-mask (mesh/*.h).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <initializer_list>
#include <variant>

#include "convert.h"
#include "semvis/mesh/generators.h"
#include "semvis/mesh/mesh.h"
#include "semvis/mesh/model_from_mask.h"
#include "semvis/mesh/stl.h"

namespace semvis::python {
namespace {

// One field of an options struct settable by keyword (generators and friends).
template <typename O>
struct Field {
  const char* name;
  std::variant<double O::*, int O::*, std::uint64_t O::*, bool O::*> member;
};

// Options from keyword arguments; ValueError for an unknown name, TypeError for a wrong type,
// ValueError when the options' Check() fails.
template <typename O>
O FromKwargs(const py::kwargs& kwargs, std::initializer_list<Field<O>> fields, const std::string& function) {
  O options;
  for (auto item : kwargs) {
    const std::string key = item.first.cast<std::string>();
    const Field<O>* field = nullptr;
    std::string known;
    for (const Field<O>& f : fields) {
      known += (known.empty() ? "" : ", ") + std::string(f.name);
      if (key == f.name) field = &f;
    }
    if (!field) ThrowValueError(function + ": unknown option '" + key + "' (known: " + known + ")");
    try {
      std::visit([&](auto member) { options.*member = item.second.cast<std::remove_reference_t<decltype(options.*member)>>(); },
                 field->member);
    } catch (const py::cast_error&) {
      ThrowTypeError(function + ": " + key + ": expected a number, got " + std::string(py::repr(item.second)));
    }
  }
  if (!options.Check()) ThrowValueError(function + ": invalid options (lengths must be positive, counts in range)");
  return options;
}

TriangleMesh MeshFromArrays(py::handle vertices, py::handle triangles) {
  const Eigen::MatrixXd v = Rows(vertices, "vertices", 3);
  const Eigen::MatrixXd t = Rows(triangles, "triangles", 3);
  TriangleMesh mesh;
  for (Eigen::Index i = 0; i < v.rows(); ++i) mesh.vertices.push_back(v.row(i).transpose());
  for (Eigen::Index i = 0; i < t.rows(); ++i) {
    Eigen::Vector3i tri;
    for (int j = 0; j < 3; ++j) {
      const double x = t(i, j);
      if (x != std::floor(x) || x < 0 || x >= static_cast<double>(v.rows())) {
        ThrowValueError("triangles[" + std::to_string(i) + "]: expected vertex indices in [0, " +
                        std::to_string(v.rows()) + "), got " + std::to_string(x));
      }
      tri[j] = static_cast<int>(x);
    }
    mesh.triangles.push_back(tri);
  }
  return mesh;
}

py::array_t<double> VerticesArray(const TriangleMesh& mesh) {
  py::array_t<double> a({static_cast<py::ssize_t>(mesh.vertices.size()), py::ssize_t{3}});
  auto w = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
    for (int j = 0; j < 3; ++j) w(i, j) = mesh.vertices[i][j];
  return a;
}

py::array_t<int> TrianglesArray(const TriangleMesh& mesh) {
  py::array_t<int> a({static_cast<py::ssize_t>(mesh.triangles.size()), py::ssize_t{3}});
  auto w = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < mesh.triangles.size(); ++i)
    for (int j = 0; j < 3; ++j) w(i, j) = mesh.triangles[i][j];
  return a;
}

EdgeClassOptions EdgeOptions(double sharp_angle_rad, double coplanar_angle_rad) {
  EdgeClassOptions options{sharp_angle_rad, coplanar_angle_rad};
  if (!options.Check()) {
    ThrowValueError("edge classes: expected 0 <= coplanar_angle_rad <= sharp_angle_rad <= pi, got " +
                    std::to_string(coplanar_angle_rad) + ", " + std::to_string(sharp_angle_rad));
  }
  return options;
}

// Every edge once: arrays v (E, 2), t (E, 2; -1: none), num_triangles (E,), edge_class (list of
// names), angle_rad (E,).
py::dict EdgesDict(const std::vector<MeshEdge>& edges) {
  const auto n = static_cast<py::ssize_t>(edges.size());
  py::array_t<int> v({n, py::ssize_t{2}}), t({n, py::ssize_t{2}}), count(n);
  py::array_t<double> angle(n);
  py::list classes;
  auto vw = v.mutable_unchecked<2>();
  auto tw = t.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const MeshEdge& e = edges[i];
    vw(i, 0) = e.v0, vw(i, 1) = e.v1, tw(i, 0) = e.t0, tw(i, 1) = e.t1;
    count.mutable_at(i) = e.num_triangles;
    angle.mutable_at(i) = e.angle_rad;
    classes.append(EdgeClassName(e.edge_class));
  }
  py::dict d;
  d["vertices"] = v;
  d["triangles"] = t;
  d["num_triangles"] = count;
  d["edge_class"] = classes;
  d["angle_rad"] = angle;
  return d;
}

void BindTriangleMesh(py::module_& m) {
  py::class_<TriangleMesh>(m, "TriangleMesh",
                           "A triangle mesh of a rigid body: vertices (V, 3) in metres in the model "
                           "frame, triangles (T, 3) vertex indices wound counter-clockwise seen from "
                           "outside. Arrays are copies.")
      .def(py::init<>(), "An empty mesh.")
      .def(py::init(&MeshFromArrays), py::arg("vertices"), py::arg("triangles"),
           "From vertices (V, 3), metres, and triangles (T, 3) of indices in [0, V).")
      .def_property_readonly("vertices", &VerticesArray, "Vertices (V, 3), metres (a copy).")
      .def_property_readonly("triangles", &TrianglesArray, "Triangles (T, 3), int32 (a copy).")
      .def("__len__", [](const TriangleMesh& mesh) { return mesh.triangles.size(); }, "The number of triangles.")
      .def("bounding_box",
           [](const TriangleMesh& mesh) {
             const BoundingBox b = ComputeBoundingBox(mesh);
             return py::make_tuple(ToNumpyVector(b.min), ToNumpyVector(b.max));
           },
           "The bounding box (min (3,), max (3,)) over the used vertices, metres; ValueError for an empty mesh.")
      .def("signed_volume", &SignedVolume, "Signed volume, m^3 (positive for a closed outward mesh).")
      .def("surface_area", &SurfaceArea, "Surface area, m^2.")
      .def("is_watertight", &IsWatertight, "Closed, manifold and consistently wound.")
      .def("transformed",
           [](TriangleMesh mesh, const SE3& target_from_source) {
             Transform(target_from_source, &mesh);
             return mesh;
           },
           py::arg("target_from_source"), "A copy with every vertex mapped by target_from_source.")
      .def("weld",
           [](TriangleMesh& mesh, double tolerance_m) {
             if (!(tolerance_m >= 0)) ThrowValueError("tolerance_m: expected a number >= 0 (metres)");
             return WeldVertices(tolerance_m, &mesh);
           },
           py::arg("tolerance_m") = 0.0,
           "Merges vertices closer than tolerance_m (0: identical positions) in place; returns "
           "how many were removed.")
      .def("classify_edges",
           [](const TriangleMesh& mesh, double sharp_angle_rad, double coplanar_angle_rad) {
             return EdgesDict(ClassifyEdges(mesh, EdgeOptions(sharp_angle_rad, coplanar_angle_rad)));
           },
           py::arg("sharp_angle_rad") = EdgeClassOptions{}.sharp_angle_rad,
           py::arg("coplanar_angle_rad") = EdgeClassOptions{}.coplanar_angle_rad,
           "Edge classes of sec. 4.2 by the fold angle between the faces: a dict of vertices (E, 2), "
           "triangles (E, 2; -1 none), num_triangles (E,), edge_class (names: sharp, silhouette, "
           "invisible, boundary) and angle_rad (E,).")
      .def("edge_class_counts",
           [](const TriangleMesh& mesh, double sharp_angle_rad, double coplanar_angle_rad) {
             const EdgeClassCounts c =
                 CountEdgeClasses(ClassifyEdges(mesh, EdgeOptions(sharp_angle_rad, coplanar_angle_rad)));
             py::dict d;
             d["sharp"] = c.sharp, d["silhouette"] = c.silhouette, d["invisible"] = c.invisible;
             d["boundary"] = c.boundary, d["non_manifold"] = c.non_manifold;
             return d;
           },
           py::arg("sharp_angle_rad") = EdgeClassOptions{}.sharp_angle_rad,
           py::arg("coplanar_angle_rad") = EdgeClassOptions{}.coplanar_angle_rad,
           "Counts of each edge class (non_manifold is included in sharp).")
      .def("__repr__", [](const TriangleMesh& mesh) {
        return "TriangleMesh(" + std::to_string(mesh.vertices.size()) + " vertices, " +
               std::to_string(mesh.triangles.size()) + " triangles)";
      });
}

void BindStl(py::module_& m) {
  m.def(
      "read_stl",
      [](const std::filesystem::path& path, double weld_tolerance_m, bool drop_degenerate) {
        StlReadOptions options;
        options.weld_tolerance_m = weld_tolerance_m;
        options.drop_degenerate = drop_degenerate;
        if (!options.Check()) ThrowValueError("weld_tolerance_m: expected a number >= 0 (metres)");
        StlReadResult result = [&] {
          py::gil_scoped_release release;
          return ReadStl(path, options);
        }();
        const py::object warn = py::module_::import("warnings").attr("warn");
        for (const std::string& w : result.warnings) warn(path.string() + ": " + w);
        return std::move(result.mesh);
      },
      py::arg("path"), py::arg("weld_tolerance_m") = 0.0, py::arg("drop_degenerate") = true,
      "Reads an ASCII or binary STL (decided from the content) into a welded TriangleMesh; "
      "coordinates are taken as metres. Dropped and non-manifold triangles are reported as Python "
      "warnings. OSError naming the file for a missing, truncated or malformed file.");
  m.def(
      "write_stl",
      [](const std::filesystem::path& path, const TriangleMesh& mesh, bool binary, const std::string& name) {
        py::gil_scoped_release release;
        WriteStl(path, mesh, binary, name);
      },
      py::arg("path"), py::arg("mesh"), py::arg("binary") = true, py::arg("name") = "semvis",
      "Writes an STL atomically: binary float32, or ASCII with 17 significant digits. ValueError "
      "for an empty mesh.");
}

void BindGenerators(py::module_& m) {
  m.def(
      "make_prism",
      [](py::handle polygon, double thickness_m) {
        const Eigen::MatrixXd p = Rows(polygon, "polygon", 2);
        std::vector<Eigen::Vector2d> points;
        for (Eigen::Index i = 0; i < p.rows(); ++i) points.push_back(p.row(i).transpose());
        return MakePrism(points, thickness_m);
      },
      py::arg("polygon"), py::arg("thickness_m"),
      "Extrudes a simple polygon (N, 2), metres, over z in +-thickness_m/2.");
  m.def(
      "make_gripper",
      [](const py::kwargs& kwargs) {
        const GripperOptions o = FromKwargs<GripperOptions>(
            kwargs,
            {{"length_m", &GripperOptions::length_m}, {"tip_width_m", &GripperOptions::tip_width_m},
             {"base_width_m", &GripperOptions::base_width_m}, {"thickness_m", &GripperOptions::thickness_m},
             {"gap_m", &GripperOptions::gap_m}, {"jaw_length_m", &GripperOptions::jaw_length_m},
             {"flare_m", &GripperOptions::flare_m}},
            "make_gripper");
        GripperModel g = MakeGripper(o);
        return py::make_tuple(std::move(g.left_arm), std::move(g.right_arm));
      },
      "Microgripper arms (left, right): tips along -y at y = 0, jaws at x = +-gap_m/2. Keywords "
      "(metres): length_m, tip_width_m, base_width_m, thickness_m, gap_m, jaw_length_m, flare_m.");
  m.def(
      "make_cantilever",
      [](const py::kwargs& kwargs) {
        using O = CantileverOptions;
        return MakeCantilever(FromKwargs<O>(
            kwargs,
            {{"beam_length_m", &O::beam_length_m}, {"beam_width_m", &O::beam_width_m},
             {"beam_thickness_m", &O::beam_thickness_m}, {"tip_height_m", &O::tip_height_m},
             {"tip_base_m", &O::tip_base_m}, {"tip_setback_m", &O::tip_setback_m},
             {"chip_length_m", &O::chip_length_m}, {"chip_width_m", &O::chip_width_m},
             {"chip_thickness_m", &O::chip_thickness_m}, {"chip_below_m", &O::chip_below_m}},
            "make_cantilever"));
      },
      "AFM cantilever with its tip and chip; the beam runs along +x. Keywords (metres): "
      "beam_length_m, beam_width_m, beam_thickness_m, tip_height_m, tip_base_m, tip_setback_m, "
      "chip_length_m, chip_width_m, chip_thickness_m, chip_below_m.");
  m.def(
      "make_probe",
      [](const py::kwargs& kwargs) {
        using O = ProbeOptions;
        return MakeProbe(FromKwargs<O>(kwargs,
                                       {{"shank_diameter_m", &O::shank_diameter_m}, {"tip_radius_m", &O::tip_radius_m},
                                        {"taper_length_m", &O::taper_length_m}, {"length_m", &O::length_m},
                                        {"segments", &O::segments}, {"tip_rings", &O::tip_rings}},
                                       "make_probe"));
      },
      "Etched tungsten probe about +x, apex at the origin. Keywords: shank_diameter_m, "
      "tip_radius_m, taper_length_m, length_m (metres), segments, tip_rings.");
  m.def(
      "make_sphere",
      [](const py::kwargs& kwargs) {
        using O = SphereOptions;
        return MakeSphere(
            FromKwargs<O>(kwargs, {{"diameter_m", &O::diameter_m}, {"frequency", &O::frequency}}, "make_sphere"));
      },
      "Icosphere at the origin, 20 frequency^2 triangles. Keywords: diameter_m (m), frequency.");
  m.def(
      "make_pollen",
      [](const py::kwargs& kwargs) {
        using O = PollenOptions;
        const O o = FromKwargs<O>(kwargs,
                                  {{"diameter_m", &O::diameter_m}, {"cells", &O::cells},
                                   {"ridge_height_m", &O::ridge_height_m}, {"ridge_width_m", &O::ridge_width_m},
                                   {"frequency", &O::frequency}, {"seed", &O::seed}},
                                  "make_pollen");
        py::gil_scoped_release release;
        return MakePollen(o);
      },
      "Pollen grain with a reticulate relief. Keywords: diameter_m, ridge_height_m, "
      "ridge_width_m (metres), cells, frequency, seed.");
  m.def(
      "make_specimen",
      [](const py::kwargs& kwargs) {
        using O = SpecimenOptions;
        const O o = FromKwargs<O>(
            kwargs,
            {{"size_x_m", &O::size_x_m}, {"size_y_m", &O::size_y_m}, {"thickness_m", &O::thickness_m},
             {"spacing_m", &O::spacing_m}, {"bumps", &O::bumps}, {"min_bump_height_m", &O::min_bump_height_m},
             {"max_bump_height_m", &O::max_bump_height_m}, {"min_bump_sigma_m", &O::min_bump_sigma_m},
             {"max_bump_sigma_m", &O::max_bump_sigma_m}, {"roughness_m", &O::roughness_m}, {"seed", &O::seed}},
            "make_specimen");
        py::gil_scoped_release release;
        return MakeSpecimen(o);
      },
      "Rough calibration plate with Gaussian bumps. Keywords (metres): size_x_m, size_y_m, "
      "thickness_m, spacing_m, min/max_bump_height_m, min/max_bump_sigma_m, roughness_m; bumps, seed.");
}

void BindModelFromMask(py::module_& m) {
  m.def(
      "model_from_mask",
      [](py::handle mask, double pixel_size_m, double thickness_m, double tolerance_px, bool centre_on_centroid) {
        const ImageU8 image = ImageCopy<std::uint8_t>(mask, "mask");
        ModelFromMaskOptions options{pixel_size_m, thickness_m, tolerance_px, centre_on_centroid};
        if (!options.Check()) {
          ThrowValueError("model_from_mask: expected pixel_size_m > 0, thickness_m > 0, tolerance_px >= 0");
        }
        ModelFromMaskResult r = ModelFromMask(image, options);
        const auto to_rows = [](const std::vector<Eigen::Vector2d>& p) {
          Eigen::MatrixXd out(p.size(), 2);
          for (std::size_t i = 0; i < p.size(); ++i) out.row(i) = p[i].transpose();
          return ToNumpy(out);
        };
        py::dict d;
        d["mesh"] = py::cast(std::move(r.mesh));
        d["polygon_px"] = to_rows(r.polygon_px);
        d["polygon_m"] = to_rows(r.polygon_m);
        d["origin_px"] = ToNumpyVector(r.origin_px);
        d["contour_points"] = r.contour_points;
        d["components"] = r.components;
        d["area_px"] = r.area_px;
        return d;
      },
      py::arg("mask"), py::arg("pixel_size_m"), py::arg("thickness_m"), py::arg("tolerance_px") = 1.0,
      py::arg("centre_on_centroid") = false,
      "A planar model from a binary mask (uint8 (height, width), nonzero = object; app. B): the "
      "largest outer contour along pixel edges, simplified to tolerance_px, extruded over "
      "+-thickness_m/2. Model (x, y) = pixel_size_m (u - u0, v - v0). Returns a dict: mesh, "
      "polygon_px (N, 2), polygon_m (N, 2), origin_px, contour_points, components, area_px.");
}

}  // namespace

void BindMesh(py::module_& m) {
  BindTriangleMesh(m);
  BindStl(m);
  BindGenerators(m);
  BindModelFromMask(m);
}

}  // namespace semvis::python
