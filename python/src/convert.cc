#include "convert.h"

#include <cmath>
#include <sstream>

namespace semvis::python {

void ThrowTypeError(const std::string& message) { throw py::type_error(message); }
void ThrowValueError(const std::string& message) { throw py::value_error(message); }

std::string TypeName(py::handle object) { return py::str(py::type::handle_of(object).attr("__name__")); }

std::optional<std::string> PathArg(py::handle object) {
  if (!py::isinstance<py::str>(object) && !py::hasattr(object, "__fspath__")) return std::nullopt;
  return py::str(py::module_::import("os").attr("fspath")(object)).cast<std::string>();
}

std::string ShapeText(const py::array& array) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) s << (i ? ", " : "") << array.shape(i);
  s << (array.ndim() == 1 ? ",)" : ")");
  return s.str();
}

py::array_t<double> RealArray(py::handle object, const std::string& name) {
  if (object.is_none()) ThrowTypeError(name + ": expected an array of numbers, got None");
  py::array array;
  try {
    array = py::module_::import("numpy").attr("asarray")(object);
  } catch (const py::error_already_set&) {
    ThrowTypeError(name + ": expected an array of numbers, got " +
                   TypeName(object));
  }
  const char kind = array.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u' && kind != 'f') {
    ThrowTypeError(name + ": expected an array of real numbers, got dtype " +
                   std::string(py::str(array.dtype())));
  }
  return py::array_t<double, py::array::forcecast>::ensure(array);
}

namespace {

void CheckFinite(const Eigen::MatrixXd& m, const std::string& name) {
  if (!m.allFinite()) ThrowValueError(name + ": expected finite numbers, got NaN or infinity");
}

}  // namespace

Eigen::MatrixXd Rows(py::handle object, const std::string& name, int cols) {
  const py::array_t<double> a = RealArray(object, name);
  if (a.ndim() != 2 || a.shape(1) != cols) {
    ThrowValueError(name + ": expected an (N, " + std::to_string(cols) + ") array, got shape " +
                    ShapeText(a));
  }
  const auto r = a.unchecked<2>();
  Eigen::MatrixXd m(a.shape(0), cols);
  for (py::ssize_t i = 0; i < a.shape(0); ++i)
    for (int j = 0; j < cols; ++j) m(i, j) = r(i, j);
  CheckFinite(m, name);
  return m;
}

Eigen::MatrixXd FixedMatrix(py::handle object, const std::string& name, int rows, int cols) {
  const py::array_t<double> a = RealArray(object, name);
  const bool vector = cols == 1;
  const bool ok = vector ? a.ndim() == 1 && a.shape(0) == rows
                         : a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols;
  if (!ok) {
    ThrowValueError(name + ": expected shape (" + std::to_string(rows) +
                    (vector ? "," : ", " + std::to_string(cols)) + "), got " + ShapeText(a));
  }
  Eigen::MatrixXd m(rows, cols);
  if (vector) {
    const auto r = a.unchecked<1>();
    for (int i = 0; i < rows; ++i) m(i, 0) = r(i);
  } else {
    const auto r = a.unchecked<2>();
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) m(i, j) = r(i, j);
  }
  CheckFinite(m, name);
  return m;
}

py::array_t<double> ToNumpy(const Eigen::MatrixXd& m) {
  py::array_t<double> a({m.rows(), m.cols()});
  auto w = a.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) w(i, j) = m(i, j);
  return a;
}

py::array_t<double> ToNumpyVector(const Eigen::VectorXd& v) {
  py::array_t<double> a(v.size());
  auto w = a.mutable_unchecked<1>();
  for (Eigen::Index i = 0; i < v.size(); ++i) w(i) = v(i);
  return a;
}

namespace {

template <typename T>
const char* DtypeName() {
  if constexpr (std::is_same_v<T, std::uint8_t>) return "uint8";
  if constexpr (std::is_same_v<T, std::uint16_t>) return "uint16";
  return "float32";
}

}  // namespace

template <typename T>
ImageView<T> ImageArg(py::handle object, const std::string& name) {
  if (!py::isinstance<py::array>(object)) {
    ThrowTypeError(name + ": expected a (height, width) numpy array of " + DtypeName<T>() + ", got " +
                   TypeName(object));
  }
  const py::array array = py::reinterpret_borrow<py::array>(object);
  if (!py::isinstance<py::array_t<T>>(array)) {  // equivalent dtypes (numpy's EquivTypes)
    ThrowTypeError(name + ": expected a (height, width) array of dtype " + DtypeName<T>() + ", got dtype " +
                   std::string(py::str(array.dtype())));
  }
  if (array.ndim() != 2) {
    ThrowValueError(name + ": expected a (height, width) array, got shape " + ShapeText(array));
  }
  const py::ssize_t item = sizeof(T);
  const py::ssize_t height = array.shape(0), width = array.shape(1);
  if (width > 0 && height > 1 && (array.strides(1) != item || array.strides(0) < width * item ||
                                  array.strides(0) % item != 0)) {
    ThrowValueError(name + ": expected rows of contiguous pixels (strides (k*" + std::to_string(item) +
                    ", " + std::to_string(item) + ") with k >= width), got strides (" +
                    std::to_string(array.strides(0)) + ", " + std::to_string(array.strides(1)) +
                    "); pass numpy.ascontiguousarray(" + name + ")");
  }
  if (width > 0 && height == 1 && array.strides(1) != item) {
    ThrowValueError(name + ": expected contiguous pixels; pass numpy.ascontiguousarray(" + name + ")");
  }
  if (width > (1 << 20) || height > (1 << 20)) {
    ThrowValueError(name + ": image of " + ShapeText(array) + " pixels is too large");
  }
  const int stride = height > 1 ? static_cast<int>(array.strides(0) / item) : static_cast<int>(width);
  return ImageView<T>(static_cast<const T*>(array.data()), static_cast<int>(width),
                      static_cast<int>(height), stride);
}

template <typename T>
Image<T> ImageCopy(py::handle object, const std::string& name) {
  const ImageView<T> view = ImageArg<T>(object, name);
  Image<T> image(view.width(), view.height());
  for (int v = 0; v < view.height(); ++v)
    std::copy(view.row(v), view.row(v) + view.width(), image.row(v));
  return image;
}

template <typename T>
py::array ImageViewArray(Image<T>& image, py::handle owner) {
  return py::array_t<T>({static_cast<py::ssize_t>(image.height()), static_cast<py::ssize_t>(image.width())},
                        {static_cast<py::ssize_t>(image.width() * sizeof(T)), static_cast<py::ssize_t>(sizeof(T))},
                        image.data(), owner);
}

template ImageView<std::uint8_t> ImageArg(py::handle, const std::string&);
template ImageView<std::uint16_t> ImageArg(py::handle, const std::string&);
template Image<std::uint8_t> ImageCopy(py::handle, const std::string&);
template Image<std::uint16_t> ImageCopy(py::handle, const std::string&);
template py::array ImageViewArray(Image<std::uint8_t>&, py::handle);
template py::array ImageViewArray(Image<std::uint16_t>&, py::handle);

namespace {

// `path` is the JSON path inside the object ("bodies[0].pose"), empty at its root.
nlohmann::json ToJsonAt(py::handle object, const std::string& source, const std::string& path) {
  const auto where = [&] { return path.empty() ? source : source + ": " + path; };
  if (object.is_none()) return nullptr;
  if (py::isinstance<py::bool_>(object)) return object.cast<bool>();
  if (py::isinstance<py::int_>(object)) {
    try {
      return object.cast<long long>();
    } catch (const py::cast_error&) {
      ThrowValueError(where() + ": integer out of range");
    }
  }
  if (py::isinstance<py::float_>(object)) {
    const double x = object.cast<double>();
    if (!std::isfinite(x)) ThrowValueError(where() + ": expected a finite number, got " + std::string(py::repr(object)));
    return x;
  }
  if (py::isinstance<py::str>(object)) return object.cast<std::string>();
  if (py::isinstance<py::dict>(object)) {
    nlohmann::json out = nlohmann::json::object();
    for (auto item : py::reinterpret_borrow<py::dict>(object)) {
      if (!py::isinstance<py::str>(item.first)) {
        ThrowTypeError(where() + ": keys must be strings, got " + std::string(py::repr(item.first)));
      }
      const std::string key = item.first.cast<std::string>();
      out[key] = ToJsonAt(item.second, source, path.empty() ? key : path + "." + key);
    }
    return out;
  }
  if (py::isinstance<py::array>(object)) return ToJsonAt(object.attr("tolist")(), source, path);
  if (py::hasattr(object, "dtype") && py::hasattr(object, "item")) {
    return ToJsonAt(object.attr("item")(), source, path);  // numpy scalar types
  }
  if (py::isinstance<py::list>(object) || py::isinstance<py::tuple>(object)) {
    nlohmann::json out = nlohmann::json::array();
    int i = 0;
    for (auto item : object) out.push_back(ToJsonAt(item, source, path + "[" + std::to_string(i++) + "]"));
    return out;
  }
  ThrowTypeError(where() + ": expected a dict, list, number, string, bool or None, got " +
                 TypeName(object));
}

}  // namespace

nlohmann::json ToJson(py::handle object, const std::string& source) { return ToJsonAt(object, source, ""); }

py::object FromJson(const nlohmann::json& value) {
  switch (value.type()) {
    case nlohmann::json::value_t::null: return py::none();
    case nlohmann::json::value_t::boolean: return py::bool_(value.get<bool>());
    case nlohmann::json::value_t::number_integer: return py::int_(value.get<long long>());
    case nlohmann::json::value_t::number_unsigned: return py::int_(value.get<unsigned long long>());
    case nlohmann::json::value_t::number_float: return py::float_(value.get<double>());
    case nlohmann::json::value_t::string: return py::str(value.get<std::string>());
    case nlohmann::json::value_t::array: {
      py::list out;
      for (const auto& item : value) out.append(FromJson(item));
      return out;
    }
    case nlohmann::json::value_t::object: {
      py::dict out;
      for (auto it = value.begin(); it != value.end(); ++it) out[py::str(it.key())] = FromJson(it.value());
      return out;
    }
    default: return py::none();
  }
}

}  // namespace semvis::python
