// camera: perspective and parallel cameras, SemOptics and camera JSON (camera/*.h).
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cmath>
#include <sstream>

#include "convert.h"
#include "semvis/camera/camera.h"
#include "semvis/camera/camera_io.h"
#include "semvis/camera/sem_optics.h"

namespace semvis::python {
namespace {

// (N, 3) points -> (N, 2) pixels, through camera_from_model when given. Behind a perspective
// camera the pixel is NaN (camera.h).
py::array_t<double> ProjectPoints(const Camera& camera, py::handle points,
                                  const std::optional<SE3>& camera_from_model) {
  const Eigen::MatrixXd p = Rows(points, "points", 3);
  Eigen::MatrixXd out(p.rows(), 2);
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    const Eigen::Vector3d x = p.row(i).transpose();
    out.row(i) = (camera_from_model ? ProjectModelPoint(camera, *camera_from_model, x) : Project(camera, x))
                     .transpose();
  }
  return ToNumpy(out);
}

// (N, 2) pixels -> rays (origins, unit directions) in the camera frame, or with `depth` (a
// number or (N,)) the points on the rays at camera-frame z = depth (metres).
py::object Unproject(const Camera& camera, py::handle pixels, py::handle depth) {
  const Eigen::MatrixXd px = Rows(pixels, "pixels", 2);
  const Eigen::Index n = px.rows();
  Eigen::MatrixXd origins(n, 3), directions(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Ray ray = PixelRay(camera, px.row(i).transpose());
    origins.row(i) = ray.origin.transpose();
    directions.row(i) = ray.direction.transpose();
  }
  if (depth.is_none()) return py::make_tuple(ToNumpy(origins), ToNumpy(directions));
  const py::array_t<double> d = RealArray(depth, "depth");
  if (!(d.ndim() == 0 || (d.ndim() == 1 && d.shape(0) == n))) {
    ThrowValueError("depth: expected a number or an (N,) array with N = " + std::to_string(n) +
                    ", got shape " + ShapeText(d));
  }
  Eigen::MatrixXd points(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double z = d.ndim() == 0 ? *d.data() : d.at(i);
    if (!std::isfinite(z)) ThrowValueError("depth: expected finite numbers (metres)");
    const double s = (z - origins(i, 2)) / directions(i, 2);
    points.row(i) = origins.row(i) + s * directions.row(i);
  }
  return ToNumpy(points);
}

template <typename C>
void AddCommon(py::class_<C>& c) {
  c.def("check", &C::Check, "True when the intrinsics are finite with positive focal length/scale and size.")
      .def("project",
           [](const C& self, py::handle points, std::optional<SE3> camera_from_model) {
             return ProjectPoints(Camera(self), points, camera_from_model);
           },
           py::arg("points"), py::arg("camera_from_model") = py::none(),
           "Projects points (N, 3), metres, to pixels (N, 2). Points are in the camera frame, or "
           "in the model frame when camera_from_model (SE3) is given. Behind a perspective camera "
           "(z <= 0) the pixel is NaN.")
      .def("unproject",
           [](const C& self, py::handle pixels, py::handle depth) { return Unproject(Camera(self), pixels, depth); },
           py::arg("pixels"), py::arg("depth") = py::none(),
           "Viewing rays of pixels (N, 2) in the camera frame: (origins (N, 3), unit directions "
           "(N, 3)), metres; perspective rays start at the centre, parallel rays at z = 0 along +z. "
           "With depth (metres, a number or (N,)): the points (N, 3) on the rays at z = depth.")
      .def("to_json", [](const C& self) { return CameraToJson(Camera(self)); },
           "The camera JSON text (camera/camera_io.h).")
      .def_property_readonly("is_parallel", [](const C& self) { return IsParallel(Camera(self)); },
                             "True for the parallel (orthographic) camera.")
      .def("pixel_size_at",
           [](const C& self, py::handle p) { return PixelSizeAt(Camera(self), Fixed<3>(p, "p_in_camera")); },
           py::arg("p_in_camera"), "Metres per pixel at a camera-frame point: |z| / fu or 1 / k.")
      .def("__repr__", [](const C& self) { return CameraToJson(Camera(self)); });
}

void BindCameras(py::module_& m) {
  py::class_<PerspectiveCamera> perspective(
      m, "PerspectiveCamera",
      "Pinhole SEM camera (eq. 3.5-3.8): u = fu x/z + s y/z + u0, v = fv y/z + v0. fu, fv, s, "
      "u0, v0 in pixels; width, height in pixels; points in the camera frame (metres, z > 0 "
      "toward the specimen).");
  perspective
      .def(py::init([](double fu, double fv, double u0, double v0, int width, int height, double s) {
             PerspectiveCamera c{fu, fv, s, u0, v0, width, height};
             if (!c.Check()) ThrowValueError("PerspectiveCamera: expected finite values, fu > 0, fv > 0, width > 0, height > 0");
             return c;
           }),
           py::arg("fu"), py::arg("fv"), py::arg("u0"), py::arg("v0"), py::arg("width"),
           py::arg("height"), py::arg("s") = 0.0, "ValueError for non-finite values, fu or fv <= 0, or an empty size.")
      .def_readonly("fu", &PerspectiveCamera::fu, "Focal length along u, pixels.")
      .def_readonly("fv", &PerspectiveCamera::fv, "Focal length along v, pixels.")
      .def_readonly("s", &PerspectiveCamera::s, "Skew, pixels.")
      .def_readonly("u0", &PerspectiveCamera::u0, "Principal point u, pixels.")
      .def_readonly("v0", &PerspectiveCamera::v0, "Principal point v, pixels.")
      .def_readonly("width", &PerspectiveCamera::width, "Image width, pixels.")
      .def_readonly("height", &PerspectiveCamera::height, "Image height, pixels.");
  AddCommon(perspective);

  py::class_<ParallelCamera> parallel(
      m, "ParallelCamera",
      "Parallel (scaled orthographic) SEM camera (eq. 3.9, 4.34): u = k x + s y + u0, v = k y + v0, "
      "k in pixels per metre, u0, v0 in pixels.");
  parallel
      .def(py::init([](double k, double u0, double v0, int width, int height, double s) {
             ParallelCamera c{k, s, u0, v0, width, height};
             if (!c.Check()) ThrowValueError("ParallelCamera: expected finite values, k > 0, width > 0, height > 0");
             return c;
           }),
           py::arg("k"), py::arg("u0"), py::arg("v0"), py::arg("width"), py::arg("height"), py::arg("s") = 0.0,
           "ValueError for non-finite values, k <= 0, or an empty size.")
      .def_readonly("k", &ParallelCamera::k, "Scale, pixels per metre.")
      .def_readonly("s", &ParallelCamera::s, "Skew, pixels per metre.")
      .def_readonly("u0", &ParallelCamera::u0, "Principal point u, pixels.")
      .def_readonly("v0", &ParallelCamera::v0, "Principal point v, pixels.")
      .def_readonly("width", &ParallelCamera::width, "Image width, pixels.")
      .def_readonly("height", &ParallelCamera::height, "Image height, pixels.");
  AddCommon(parallel);

  m.def("camera_from_json", [](const std::string& text) { return CameraFromJson(text, "camera"); },
        py::arg("text"), "A camera from its JSON text; ValueError naming the key of a bad value.");
  m.def("read_camera", [](const std::filesystem::path& path) { return ReadCameraFile(path); }, py::arg("path"),
        "Reads a camera JSON file (camera/camera_io.h); OSError when unreadable, ValueError naming "
        "the file and key of a bad value.");
  m.def("write_camera", [](const std::filesystem::path& path, const Camera& camera) { WriteCameraFile(path, camera); },
        py::arg("path"), py::arg("camera"), "Writes a camera JSON file atomically.");
  m.def("read_pose", [](const std::filesystem::path& path) { return ReadPoseFile(path); }, py::arg("path"),
        "Reads a pose JSON file (camera_from_model, metres) as SE3.");
  m.def("pose_to_json", [](const SE3& pose) { return PoseToJson(pose); }, py::arg("pose"),
        "The pose JSON text of an SE3 (rotation rows, translation in metres).");
}

void BindSemOptics(py::module_& m) {
  py::class_<SemOptics>(m, "SemOptics",
                        "The SEM focal model (eq. 3.7): f = lambda M (d_w + d_o) width, in pixels. "
                        "lambda_per_m: 1 / the reference display width (1/m); offset_m: lens to "
                        "scan pivot d_o (m); aperture_half_angle_rad: beam half-angle (rad).")
      .def(py::init([](double lambda_per_m, double offset_m, double aperture_half_angle_rad) {
             SemOptics o{lambda_per_m, offset_m, aperture_half_angle_rad};
             if (!o.Check()) ThrowValueError("SemOptics: expected finite values, lambda_per_m > 0, aperture_half_angle_rad > 0");
             return o;
           }),
           py::arg("lambda_per_m") = SemOptics{}.lambda_per_m, py::arg("offset_m") = SemOptics{}.offset_m,
           py::arg("aperture_half_angle_rad") = SemOptics{}.aperture_half_angle_rad)
      .def_readonly("lambda_per_m", &SemOptics::lambda_per_m, "1 / reference display width, 1/m.")
      .def_readonly("offset_m", &SemOptics::offset_m, "Lens-to-pivot offset d_o, m.")
      .def_readonly("aperture_half_angle_rad", &SemOptics::aperture_half_angle_rad, "Beam half-angle, rad.")
      .def("focal_length_px", &SemOptics::FocalLengthPx, py::arg("magnification"), py::arg("wd_m"), py::arg("width"),
           "Eq. 3.7 in pixels for magnification M, working distance wd_m (m), image width (px).")
      .def("pixel_size_m", &SemOptics::PixelSizeM, py::arg("magnification"), py::arg("width"),
           "Metres per pixel at the working plane: 1 / (lambda M width).")
      .def("perspective", &SemOptics::Perspective, py::arg("magnification"), py::arg("wd_m"), py::arg("width"),
           py::arg("height"), "The PerspectiveCamera (principal point at the image centre).")
      .def("parallel", &SemOptics::Parallel, py::arg("magnification"), py::arg("wd_m"), py::arg("width"),
           py::arg("height"), "The ParallelCamera, k = 1 / pixel size.")
      .def("depth_of_field_m", &SemOptics::DepthOfFieldM, py::arg("magnification"), py::arg("width"),
           "Depth range (m) over which the beam spreads over less than one pixel.")
      .def("regime",
           [](const SemOptics& o, double magnification, double wd_m, int width, int height, double depth_range_m,
              double tolerance_px) {
             const SemOptics::RegimeAnswer a = o.Regime(magnification, wd_m, width, height, depth_range_m, tolerance_px);
             py::dict d;
             d["max_error_px"] = a.max_error_px;
             d["parallel_ok"] = a.parallel_ok;
             d["switch_magnification"] = a.switch_magnification;
             d["depth_range_m"] = a.depth_range_m;
             return d;
           },
           py::arg("magnification"), py::arg("wd_m"), py::arg("width"), py::arg("height"),
           py::arg("depth_range_m") = 0.0, py::arg("tolerance_px") = 1.0,
           "Sec. 3.3: may the parallel model replace the perspective one? A dict: max_error_px, "
           "parallel_ok, switch_magnification, depth_range_m (m; 0 uses the depth of field).");
}

}  // namespace

void BindCamera(py::module_& m) {
  BindCameras(m);
  BindSemOptics(m);
}

}  // namespace semvis::python
