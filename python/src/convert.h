// Shared pieces of the Python bindings (python/src/*.cc, one file per layer): argument
// conversion with one-line errors that name the argument and the expected shape, zero-copy
// numpy views of semvis images, and JSON <-> Python objects for option dicts.
//
// Errors: a wrong type or dtype is a TypeError, a wrong shape, stride or value a ValueError
// ("points: expected an (N, 3) array, got shape (4,)"). semvis::InvalidArgument becomes
// ValueError, semvis::IoError OSError, semvis::RuntimeError RuntimeError, each with the
// library's one-line message (core/check.h WithoutLocation: no file:line).
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "semvis/core/image.h"

namespace semvis::python {

namespace py = pybind11;

// Raises Python's TypeError / ValueError with `message` (pybind11 translates them).
[[noreturn]] void ThrowTypeError(const std::string& message);
[[noreturn]] void ThrowValueError(const std::string& message);

// The name of an object's type, for messages ("list", "NoneType").
std::string TypeName(py::handle object);

// A str or os.PathLike as a path; nullopt for anything else.
std::optional<std::string> PathArg(py::handle object);

// "(4,)", "(3, 2)": the shape as numpy prints it.
std::string ShapeText(const py::array& array);

// A float64 copy of any real array-like (lists, int and float arrays); TypeError for anything
// else (strings, complex, object arrays), naming `name`.
py::array_t<double> RealArray(py::handle object, const std::string& name);

// An (N, cols) array of finite numbers as N x cols; ValueError naming `name` otherwise.
Eigen::MatrixXd Rows(py::handle object, const std::string& name, int cols);

// A fixed-size vector or matrix of finite numbers: shape (R,) when C == 1, else (R, C).
Eigen::MatrixXd FixedMatrix(py::handle object, const std::string& name, int rows, int cols);
template <int R, int C = 1>
Eigen::Matrix<double, R, C> Fixed(py::handle object, const std::string& name) {
  return FixedMatrix(object, name, R, C);
}

// Arrays out (copies): Eigen to numpy, 1D for vectors.
py::array_t<double> ToNumpy(const Eigen::MatrixXd& m);
py::array_t<double> ToNumpyVector(const Eigen::VectorXd& v);

// A read-only view of a 2D numpy array of T, without copying: dtype T (TypeError otherwise),
// two dimensions, unit column stride and a row stride that is a whole number of elements
// (ValueError otherwise). Valid while `array` lives and is not resized.
template <typename T>
ImageView<T> ImageArg(py::handle array, const std::string& name);
// The same as an owning image (copy), for library calls that take Image<T>.
template <typename T>
Image<T> ImageCopy(py::handle array, const std::string& name);

// A writable (H, W) numpy view of `image`'s buffer that keeps `owner` (the Python object that
// holds the image) alive: zero-copy.
template <typename T>
py::array ImageViewArray(Image<T>& image, py::handle owner);

// Python object -> JSON, walking dicts (string keys), lists, tuples, numpy arrays and scalars,
// numbers, strings, bools and None. `source` names the object in messages, as the library's
// JSON readers name a file: TypeError names the JSON path of an unsupported value, ValueError
// that of a NaN or infinite number ("scenario: bodies[0].pose.translation_um[1]: ...").
nlohmann::json ToJson(py::handle object, const std::string& source);
py::object FromJson(const nlohmann::json& value);

// One bound layer each (module.cc calls them in layer order).
void BindCore(py::module_& m);
void BindLie(py::module_& m);
void BindCamera(py::module_& m);
void BindMesh(py::module_& m);
void BindMicroscope(py::module_& m);
void BindTrack(py::module_& m);
void BindCalib(py::module_& m);
void BindSfm(py::module_& m);
void BindLive(py::module_& m);

}  // namespace semvis::python
