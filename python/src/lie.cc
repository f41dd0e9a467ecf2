// lie: SO3, SE3, SE2 (lie/*.h). Tangents: SO3 w (rad, axis * angle); SE3 [v1 v2 v3 w1 w2 w3]
// (metres, radians; eq. 4.3); SE2 [v1 v2 w]. Updates multiply on the right (body frame).
#include <pybind11/eigen.h>

#include <sstream>

#include "convert.h"
#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"
#include "semvis/lie/so3.h"

namespace semvis::python {
namespace {

// p' = g * p for one point (D,) or many (N, D).
template <typename Group, int D>
py::array_t<double> Act(const Group& g, py::handle points) {
  const py::array_t<double> a = RealArray(points, "points");
  if (a.ndim() == 1) {
    const Eigen::Matrix<double, D, 1> p = g * Fixed<D>(points, "point");
    return ToNumpyVector(p);
  }
  const Eigen::MatrixXd rows = Rows(points, "points", D);
  Eigen::MatrixXd out(rows.rows(), D);
  for (Eigen::Index i = 0; i < rows.rows(); ++i) {
    out.row(i) = (g * Eigen::Matrix<double, D, 1>(rows.row(i).transpose())).transpose();
  }
  return ToNumpy(out);
}

std::string Repr(const SE3& g) {
  std::ostringstream s;
  const Eigen::Vector3d t = g.translation(), w = g.so3().Log();
  s << "SE3(rotation_vector=[" << w.x() << ", " << w.y() << ", " << w.z() << "], translation=["
    << t.x() << ", " << t.y() << ", " << t.z() << "])";
  return s.str();
}

SO3 RotationArg(py::handle rotation) {
  if (py::isinstance<SO3>(rotation)) return rotation.cast<SO3>();
  return SO3::FromMatrix(Fixed<3, 3>(rotation, "rotation"));
}

void BindSO3(py::module_& m) {
  py::class_<SO3>(m, "SO3",
                  "A rotation of 3-space (orthonormal 3x3, det +1), named target_from_source. "
                  "Tangent w = axis * angle (rad).")
      .def(py::init<>(), "The identity.")
      .def(py::init([](py::handle r) { return RotationArg(r); }), py::arg("matrix"),
           "From a 3x3 rotation matrix; ValueError when it is not one (within 1e-6, Frobenius).")
      .def_static("exp", [](py::handle w) { return SO3::Exp(Fixed<3>(w, "w")); }, py::arg("w"),
                  "Exp of a rotation vector w (3,), radians (Rodrigues).")
      .def("log", [](const SO3& r) { return ToNumpyVector(r.Log()); },
           "The rotation vector (3,), radians, stable near 0 and pi.")
      .def("matrix", [](const SO3& r) { return ToNumpy(r.matrix()); }, "The 3x3 rotation matrix.")
      .def("inverse", &SO3::Inverse, "The inverse rotation (source_from_target).")
      .def("__mul__", [](const SO3& a, const SO3& b) { return a * b; }, py::is_operator(),
           "Composition a * b.")
      .def("__mul__", [](const SO3& a, py::handle p) { return Act<SO3, 3>(a, p); }, py::is_operator(),
           "Rotates a point (3,) or points (N, 3).")
      .def_static("hat", [](py::handle w) { return ToNumpy(SO3::Hat(Fixed<3>(w, "w"))); }, py::arg("w"),
                  "The skew matrix of w (3,): hat(w) x = w x x.");
}

void BindSE3(py::module_& m) {
  py::class_<SE3>(m, "SE3",
                  "A rigid motion [R t; 0 1] (eq. 4.19), named target_from_source, translation in "
                  "metres. Twist xi = [v1 v2 v3 w1 w2 w3] (eq. 4.3): translations (m), then "
                  "rotations (rad) in the body frame; updates H <- H * exp(xi) (eq. 4.12).")
      .def(py::init<>(), "The identity.")
      .def(py::init([](py::handle rotation, py::handle translation) {
             return SE3(RotationArg(rotation), Fixed<3>(translation, "translation"));
           }),
           py::arg("rotation"), py::arg("translation"),
           "From a rotation (SO3 or 3x3 matrix) and a translation (3,), metres. ValueError for a "
           "non-rotation or non-finite values.")
      .def_static("from_matrix", [](py::handle h) { return SE3::FromMatrix(Fixed<4, 4>(h, "matrix")); },
                  py::arg("matrix"), "From a 4x4 homogeneous matrix; ValueError when not rigid.")
      .def_static("exp", [](py::handle xi) { return SE3::Exp(Fixed<6>(xi, "xi")); }, py::arg("xi"),
                  "Exp of a twist xi (6,) = [v (m), w (rad)].")
      .def("log", [](const SE3& g) { return ToNumpyVector(g.Log()); }, "The twist (6,) = [v (m), w (rad)].")
      .def("matrix", [](const SE3& g) { return ToNumpy(g.matrix()); }, "The 4x4 homogeneous matrix.")
      .def_property_readonly("rotation", [](const SE3& g) { return ToNumpy(g.rotation()); },
                             "The 3x3 rotation matrix.")
      .def_property_readonly("so3", [](const SE3& g) { return g.so3(); }, "The rotation as SO3.")
      .def_property_readonly("translation", [](const SE3& g) { return ToNumpyVector(g.translation()); },
                             "The translation (3,), metres.")
      .def("inverse", &SE3::Inverse, "The inverse motion (source_from_target).")
      .def("adjoint", [](const SE3& g) { return ToNumpy(g.Adjoint()); },
           "Ad(H) (6x6, eq. 4.20): body-frame twists to the target frame.")
      .def("__mul__", [](const SE3& a, const SE3& b) { return a * b; }, py::is_operator(),
           "Composition a * b (a_from_b * b_from_c = a_from_c).")
      .def("__mul__", [](const SE3& a, py::handle p) { return Act<SE3, 3>(a, p); }, py::is_operator(),
           "Transforms a point (3,) or points (N, 3), metres.")
      .def_static("interpolate",
                  [](const SE3& a, const SE3& b, double s) {
                    if (!(s >= 0 && s <= 1)) ThrowValueError("s: expected a number in [0, 1], got " + std::to_string(s));
                    return SE3::Interpolate(a, b, s);
                  },
                  py::arg("a"), py::arg("b"), py::arg("s"), "Geodesic a * exp(s * log(a^-1 b)), s in [0, 1].")
      .def("__repr__", &Repr);
}

void BindSE2(py::module_& m) {
  py::class_<SE2>(m, "SE2",
                  "A planar rigid motion [R t; 0 1], translation in metres. Twist [v1 v2 w] "
                  "(eq. 4.31): m, m, rad; updates multiply on the right.")
      .def(py::init<>(), "The identity.")
      .def(py::init([](double theta, py::handle t) {
             if (!std::isfinite(theta)) ThrowValueError("theta: expected a finite angle (rad)");
             return SE2(theta, Fixed<2>(t, "translation"));
           }),
           py::arg("theta"), py::arg("translation"), "From an angle (rad) and a translation (2,), metres.")
      .def_static("from_matrix", [](py::handle h) { return SE2::FromMatrix(Fixed<3, 3>(h, "matrix")); },
                  py::arg("matrix"), "From a 3x3 homogeneous matrix; ValueError when not rigid.")
      .def_static("exp", [](py::handle xi) { return SE2::Exp(Fixed<3>(xi, "xi")); }, py::arg("xi"),
                  "Exp of a twist xi (3,) = [v1 (m), v2 (m), w (rad)].")
      .def("log", [](const SE2& g) { return ToNumpyVector(g.Log()); }, "The twist (3,) = [v1, v2, w].")
      .def("matrix", [](const SE2& g) { return ToNumpy(g.matrix()); }, "The 3x3 homogeneous matrix.")
      .def_property_readonly("angle", &SE2::angle, "The rotation angle, rad.")
      .def_property_readonly("translation", [](const SE2& g) { return ToNumpyVector(g.translation()); },
                             "The translation (2,), metres.")
      .def("inverse", &SE2::Inverse, "The inverse motion.")
      .def("adjoint", [](const SE2& g) { return ToNumpy(g.Adjoint()); }, "Ad(M) (3x3, eq. 4.32).")
      .def("__mul__", [](const SE2& a, const SE2& b) { return a * b; }, py::is_operator(), "Composition a * b.")
      .def("__mul__", [](const SE2& a, py::handle p) { return Act<SE2, 2>(a, p); }, py::is_operator(),
           "Transforms a point (2,) or points (N, 2), metres.");
}

}  // namespace

void BindLie(py::module_& m) {
  BindSO3(m);
  BindSE3(m);
  BindSE2(m);
}

}  // namespace semvis::python
