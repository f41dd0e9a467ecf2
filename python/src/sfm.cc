// sfm: structure from motion of an SEM series (sfm/pipeline.h), as `semvis reconstruct` runs it
// (features, factorization, metric upgrade, BA, Poisson mesh, depth reversal), and the
// missing-data factorization alone (sfm/factorization.h).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <set>

#include "convert.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/sfm/factorization.h"
#include "semvis/sfm/pipeline.h"

namespace semvis::python {
namespace {

// Reads `options` of reconstruct(); every key optional, unknown keys are ValueErrors naming
// the JSON path (like the JSON readers of the library).
class OptionReader {
 public:
  OptionReader(const nlohmann::json& object, std::string path) : object_(object), path_(std::move(path)) {
    if (!object_.is_object()) ThrowValueError(path_ + "expected a dict");
  }
  template <typename T>
  void Get(const char* key, T* value) {
    seen_.insert(key);
    const auto it = object_.find(key);
    if (it == object_.end()) return;
    const bool ok = std::is_same_v<T, bool> ? it->is_boolean()
                    : std::is_integral_v<T> ? it->is_number_integer()
                                            : it->is_number();
    if (!ok) ThrowValueError(path_ + key + ": expected " + (std::is_same_v<T, bool> ? "a bool" : "a number"));
    *value = it->get<T>();
  }
  std::string String(const char* key, std::string fallback, std::initializer_list<const char*> allowed) {
    seen_.insert(key);
    const auto it = object_.find(key);
    if (it == object_.end()) return fallback;
    std::string names;
    for (const char* a : allowed) {
      if (it->is_string() && it->get<std::string>() == a) return a;
      names += (names.empty() ? "" : ", ") + std::string(a);
    }
    ThrowValueError(path_ + key + ": expected one of " + names);
  }
  const nlohmann::json* Object(const char* key) {
    seen_.insert(key);
    const auto it = object_.find(key);
    return it == object_.end() ? nullptr : &*it;
  }
  void CheckNoUnknownKeys() const {
    for (const auto& item : object_.items()) {
      if (!seen_.count(item.key())) ThrowValueError(path_ + item.key() + ": unknown key");
    }
  }

 private:
  const nlohmann::json& object_;
  std::string path_;
  std::set<std::string> seen_;
};

struct PyOptions {
  ReconstructionOptions reconstruction;
  bool mesh = true;
  SurfaceMeshOptions mesh_options;
};

int DecimateCode(const std::string& value) { return value == "auto" ? 0 : value == "on" ? 2 : 1; }

PyOptions ReconstructOptionsArg(py::handle options) {
  PyOptions o;
  o.reconstruction.matching.window = 3;  // `semvis reconstruct --window` default
  if (options.is_none()) return o;
  if (!py::isinstance<py::dict>(options)) ThrowTypeError("options: expected a dict or None");
  const nlohmann::json j = ToJson(options, "options");
  OptionReader r(j, "options: ");
  const std::string camera = r.String("camera", "parallel", {"parallel", "auto", "perspective"});
  o.reconstruction.camera = camera == "auto"          ? CameraChoice::kAuto
                            : camera == "perspective" ? CameraChoice::kPerspective
                                                      : CameraChoice::kParallel;
  r.Get("pixel_size_m", &o.reconstruction.pixel_size_m);
  r.Get("focal_length_px", &o.reconstruction.focal_length_px);
  r.Get("magnification", &o.reconstruction.magnification);
  r.Get("working_distance_m", &o.reconstruction.working_distance_m);
  r.Get("window", &o.reconstruction.matching.window);
  r.Get("match_wraparound", &o.reconstruction.match_wraparound);
  r.Get("bundle_adjustment", &o.reconstruction.bundle_adjustment);
  r.Get("mesh", &o.mesh);
  r.Get("mesh_points", &o.mesh_options.max_points);
  if (const nlohmann::json* f = r.Object("features")) {
    OptionReader fr(*f, "options: features.");
    FeatureOptions& features = o.reconstruction.features;
    fr.Get("sift_contrast_threshold", &features.sift_contrast_threshold);
    fr.Get("akaze_threshold", &features.akaze_threshold);
    fr.Get("max_sift", &features.max_sift);
    fr.Get("max_akaze", &features.max_akaze);
    features.sift_decimate = DecimateCode(fr.String("sift_decimate", "auto", {"auto", "on", "off"}));
    features.akaze_decimate = DecimateCode(fr.String("akaze_decimate", "auto", {"auto", "on", "off"}));
    fr.CheckNoUnknownKeys();
  }
  r.CheckNoUnknownKeys();
  if (o.reconstruction.matching.window < 1) ThrowValueError("options: window: expected >= 1");
  if (!(o.reconstruction.pixel_size_m >= 0)) ThrowValueError("options: pixel_size_m: expected >= 0 (metres; 0: pixels)");
  if (!o.mesh_options.Check()) {
    ThrowValueError("options: mesh_points: expected 0 or at least " + std::to_string(o.mesh_options.min_points));
  }
  return o;
}

// Images as the CLI feeds them: 8-bit grey; uint16 arrays and files stretched by StretchToU8.
// From files, the first one's SEM metadata gives the pixel size (unless set) and, for
// perspective cameras, the magnification and working distance.
std::vector<ImageU8> ImagesArg(py::handle images, PyOptions* options) {
  if (!py::isinstance<py::list>(images) && !py::isinstance<py::tuple>(images)) {
    ThrowTypeError("images: expected a list of arrays or file paths");
  }
  std::vector<ImageU8> out;
  int i = 0;
  for (auto item : images) {
    const std::string name = "images[" + std::to_string(i++) + "]";
    if (const std::optional<std::string> path = PathArg(item)) {
      const SemImage image = [&] {
        py::gil_scoped_release release;
        return ReadSemImage(*path);
      }();
      if (out.empty()) {
        const SemMetadata& m = image.metadata;
        ReconstructionOptions& r = options->reconstruction;
        if (r.pixel_size_m == 0 && std::isfinite(m.pixel_size_m) && m.pixel_size_m > 0) r.pixel_size_m = m.pixel_size_m;
        if (r.camera == CameraChoice::kPerspective) {
          if (r.magnification == 0 && std::isfinite(m.magnification)) r.magnification = m.magnification;
          if (r.working_distance_m == 0 && std::isfinite(m.working_distance_m)) r.working_distance_m = m.working_distance_m;
        }
      }
      out.push_back(StretchToU8(image.pixels));
    } else if (py::isinstance<py::array_t<std::uint16_t>>(item)) {
      out.push_back(StretchToU8(ImageCopy<std::uint16_t>(item, name)));
    } else {
      out.push_back(ImageCopy<std::uint8_t>(item, name));
    }
  }
  return out;
}

struct PyReconstruction {
  Reconstruction rec;
  SurfaceMeshResult mesh;
  DepthOrder depth_order;
  bool meshed = false;
};

PyReconstruction RunReconstruct(py::handle images, py::handle options) {
  PyOptions o = ReconstructOptionsArg(options);
  const std::vector<ImageU8> series = ImagesArg(images, &o);
  py::gil_scoped_release release;
  PyReconstruction out;
  out.rec = Reconstruct(series, o.reconstruction);
  if (out.rec.no_overlap) throw InvalidArgument(out.rec.message);
  if (!out.rec.ok) throw RuntimeError("reconstruction failed: " + out.rec.message);
  if (o.mesh) {
    out.meshed = true;
    out.mesh = MeshReconstruction(out.rec, o.mesh_options);
    if (out.mesh.ok) {
      out.depth_order = ResolveDepthReversal(out.rec, out.mesh.mesh, series[0].width(), series[0].height());
    }
  }
  return out;
}

py::dict CamerasDict(const Reconstruction& rec) {
  const auto n = static_cast<py::ssize_t>(rec.frames.size());
  py::array_t<double> rotations({n, py::ssize_t{3}, py::ssize_t{3}}), scales(n), translations({n, py::ssize_t{2}}),
      angles(n), rms(n), perspective_t({n, py::ssize_t{3}});
  py::array_t<int> image_index(n), observations(n);
  auto rw = rotations.mutable_unchecked<3>();
  auto tw = translations.mutable_unchecked<2>();
  auto pw = perspective_t.mutable_unchecked<2>();
  for (py::ssize_t f = 0; f < n; ++f) {
    const ReconstructedFrame& fr = rec.frames[f];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) rw(f, i, j) = fr.camera_from_world(i, j);
      pw(f, i) = fr.translation[i];
    }
    scales.mutable_at(f) = fr.scale;
    tw(f, 0) = fr.translation_px.x(), tw(f, 1) = fr.translation_px.y();
    angles.mutable_at(f) = fr.angle_rad;
    rms.mutable_at(f) = fr.rms_px;
    image_index.mutable_at(f) = fr.image_index;
    observations.mutable_at(f) = fr.observations;
  }
  py::dict d;
  d["camera_from_world"] = rotations;
  d["scale"] = scales;
  d["translation_px"] = translations;
  d["translation"] = perspective_t;
  d["angle_rad"] = angles;
  d["rms_px"] = rms;
  d["image_index"] = image_index;
  d["observations"] = observations;
  return d;
}

void BindReconstruction(py::module_& m) {
  py::class_<PyReconstruction>(
      m, "Reconstruction",
      "A reconstruction (sfm/reconstruction.h): scaled-orthographic cameras u = scale R[:2] X + t "
      "(pixels), points in world units (metres with a pixel size, else pixels: see units), frame 0's "
      "camera frame as the world.")
      .def_property_readonly("points",
                             [](const PyReconstruction& r) {
                               Eigen::MatrixXd p(r.rec.points.size(), 3);
                               for (std::size_t i = 0; i < r.rec.points.size(); ++i) p.row(i) = r.rec.points[i].position.transpose();
                               return ToNumpy(p);
                             },
                             "Point positions (N, 3), world units.")
      .def_property_readonly("colors",
                             [](const PyReconstruction& r) {
                               py::array_t<std::uint8_t> c({static_cast<py::ssize_t>(r.rec.points.size()), py::ssize_t{3}});
                               auto w = c.mutable_unchecked<2>();
                               for (std::size_t i = 0; i < r.rec.points.size(); ++i) {
                                 const Rgb8 col = r.rec.points[i].colour;
                                 w(i, 0) = col.r, w(i, 1) = col.g, w(i, 2) = col.b;
                               }
                               return c;
                             },
                             "Point colours (N, 3) uint8: mean grey over the observations.")
      .def_property_readonly("point_errors_px",
                             [](const PyReconstruction& r) {
                               Eigen::VectorXd e(r.rec.points.size());
                               for (std::size_t i = 0; i < r.rec.points.size(); ++i) e[i] = r.rec.points[i].reprojection_error_px;
                               return ToNumpyVector(e);
                             },
                             "RMS reprojection error of each point (N,), pixels.")
      .def_property_readonly("track_lengths",
                             [](const PyReconstruction& r) {
                               py::array_t<int> t(static_cast<py::ssize_t>(r.rec.points.size()));
                               for (std::size_t i = 0; i < r.rec.points.size(); ++i) t.mutable_at(i) = r.rec.points[i].track_length;
                               return t;
                             },
                             "Frames that observe each point (N,).")
      .def_property_readonly("cameras", [](const PyReconstruction& r) { return CamerasDict(r.rec); },
                             "Per frame, as arrays: camera_from_world (F, 3, 3), scale (F,) pixels per "
                             "world unit, translation_px (F, 2), translation (F, 3; perspective), angle_rad "
                             "(F,) about the fitted axis, rms_px (F,), image_index (F,), observations (F,).")
      .def_property_readonly("observations",
                             [](const PyReconstruction& r) {
                               return py::make_tuple(ToNumpy(r.rec.observations.m), ToNumpy(r.rec.observations.w));
                             },
                             "The kept observations (M, W): (2F, N) pixels and mask; rows 2f, 2f+1 are frame f, "
                             "column k is point k.")
      .def_property_readonly("rms_px", [](const PyReconstruction& r) { return r.rec.rms_px; },
                             "Final reprojection RMS over all kept observations, pixels.")
      .def_property_readonly("affine_rms_px", [](const PyReconstruction& r) { return r.rec.affine_rms_px; },
                             "Rank-4 factorization RMS after the outlier loop, pixels.")
      .def_property_readonly("units", [](const PyReconstruction& r) { return r.rec.units; }, "'m' or 'px'.")
      .def_property_readonly("world_unit_m", [](const PyReconstruction& r) { return r.rec.world_unit_m; },
                             "Metres per world unit (0: unknown).")
      .def_property_readonly("axis", [](const PyReconstruction& r) { return ToNumpyVector(r.rec.axis); },
                             "The fitted rotation axis (3,), world frame.")
      .def_property_readonly("axis_rms_rad", [](const PyReconstruction& r) { return r.rec.axis_rms_rad; },
                             "RMS of the relative rotations off the axis, rad.")
      .def_property_readonly("left_out_frames", [](const PyReconstruction& r) { return r.rec.left_out_frames; },
                             "Input images not connected to the largest part.")
      .def_property_readonly("message", [](const PyReconstruction& r) { return r.rec.message; },
                             "Notes of the pipeline (frames left out, units).")
      .def_property_readonly("camera_model", [](const PyReconstruction& r) { return r.rec.camera_model; },
                             "'scaled orthographic' or 'perspective'.")
      .def_property_readonly("mesh", [](const PyReconstruction& r) -> py::object {
                               if (!r.meshed || !r.mesh.ok) return py::none();
                               return py::cast(r.mesh.mesh);
                             },
                             "The Poisson surface (TriangleMesh, world units), or None when not made.")
      .def_property_readonly("mesh_message", [](const PyReconstruction& r) { return r.mesh.message; },
                             "Why the mesh failed, or notes.")
      .def_property_readonly("front_fraction", [](const PyReconstruction& r) { return r.depth_order.Fraction(); },
                             "Fraction of observed points in front of the mesh (depth-order test; 0: untested).");
  m.def("reconstruct", &RunReconstruct, py::arg("images"), py::arg("options") = py::none(),
        "Structure from motion of an SEM series (secs. 5.1, 5.3), as `semvis reconstruct` runs it: "
        "SIFT + AKAZE, windowed matching, RANSAC, tracks, CBC factorization with the 8 -> 1 px "
        "outlier loop, metric upgrade, bundle adjustment, track completion and least-squares "
        "matching, then the Poisson mesh and the depth-reversal test.\n"
        "images: a list (at least 3) of (height, width) arrays (uint8 as is; uint16 stretched to 8 "
        "bits as the CLI does) or file paths (read as the CLI reads them; the first file's pixel "
        "size sets the units).\n"
        "options: dict of camera ('parallel' | 'auto' | 'perspective'), pixel_size_m, "
        "focal_length_px, magnification, working_distance_m, window (3), match_wraparound, "
        "bundle_adjustment, mesh (True), mesh_points, features {sift_contrast_threshold, "
        "akaze_threshold, max_sift, max_akaze, sift_decimate, akaze_decimate ('auto'|'on'|'off')}.\n"
        "Releases the GIL. ValueError for bad input or a series without overlap, RuntimeError "
        "when the reconstruction fails.");
}

void BindFactorize(py::module_& m) {
  py::class_<FactorizationResult>(m, "FactorizationResult",
                                  "min ||W .* (M - A B^T)|| (eq. 5.6): A (2F, R) cameras, B (P, R) points.")
      .def_property_readonly("a", [](const FactorizationResult& r) { return ToNumpy(r.a); }, "Cameras A (2F, R).")
      .def_property_readonly("b", [](const FactorizationResult& r) { return ToNumpy(r.b); },
                             "Points B (P, R); affine: last column ones.")
      .def_readonly("rms", &FactorizationResult::rms, "sqrt(||W .* (M - A B^T)||^2 / nnz(W)), pixels.")
      .def_readonly("iterations", &FactorizationResult::iterations, "LM iterations of the returned run.")
      .def_readonly("converged", &FactorizationResult::converged, "The returned run met the tolerance.")
      .def_readonly("start_rms", &FactorizationResult::start_rms, "RMS of the batch start, pixels.")
      .def_readonly("message", &FactorizationResult::message, "Notes or why not converged.");
  m.def(
      "factorize",
      [](py::handle M, py::handle W, int rank, bool affine, int restarts, std::uint64_t seed) {
        const py::array_t<double> m_array = RealArray(M, "M");
        if (m_array.ndim() != 2) ThrowValueError("M: expected a (2F, P) array, got shape " + ShapeText(m_array));
        MeasurementMatrix data;
        data.m = Rows(M, "M", static_cast<int>(m_array.shape(1)));
        const py::array_t<double> w_array = RealArray(W, "W");
        if (w_array.ndim() != 2 || w_array.shape(0) != m_array.shape(0) || w_array.shape(1) != m_array.shape(1)) {
          ThrowValueError("W: expected M's shape " + ShapeText(m_array) + ", got " + ShapeText(w_array));
        }
        data.w = Rows(W, "W", static_cast<int>(w_array.shape(1)));
        FactorizationOptions options;
        options.rank = rank;
        options.affine = affine;
        options.restarts = restarts;
        options.seed = seed;
        if (!options.Check()) ThrowValueError("factorize: expected rank >= 1 (affine: >= 2) and restarts >= 0");
        py::gil_scoped_release release;
        return Factorize(data, options);
      },
      py::arg("M"), py::arg("W"), py::arg("rank") = 4, py::arg("affine") = true, py::arg("restarts") = 0,
      py::arg("seed") = 1,
      "Missing-data factorization (sec. 5.1.2): M (2F, P) image coordinates (pixels; two rows per "
      "frame), W (2F, P) mask of 0/1. Batch start (Tomasi-Kanade on complete data, else Camera "
      "Basis Constraints), then VarPro/LM refinement. affine: B's last column fixed to ones. "
      "ValueError for malformed data.");
}

}  // namespace

void BindSfm(py::module_& m) {
  BindReconstruction(m);
  BindFactorize(m);
}

}  // namespace semvis::python
