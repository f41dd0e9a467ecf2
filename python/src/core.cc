// core: image files (core/image_io.h). SEM images with their metadata: microscope.cc.
#include <pybind11/stl/filesystem.h>

#include "convert.h"
#include "semvis/core/image_io.h"

namespace semvis::python {
namespace {

ImageRgb8 RgbCopy(const py::array& array) {
  if (!py::isinstance<py::array_t<std::uint8_t>>(array) || array.ndim() != 3 || array.shape(2) != 3) {
    ThrowValueError("image: expected a (height, width, 3) uint8 array, got shape " + ShapeText(array));
  }
  const auto r = py::array_t<std::uint8_t>::ensure(array).unchecked<3>();
  ImageRgb8 image(static_cast<int>(array.shape(1)), static_cast<int>(array.shape(0)));
  for (int v = 0; v < image.height(); ++v)
    for (int u = 0; u < image.width(); ++u) image(u, v) = Rgb8{r(v, u, 0), r(v, u, 1), r(v, u, 2)};
  return image;
}

void WriteImageArray(const std::filesystem::path& path, py::handle object) {
  if (!py::isinstance<py::array>(object)) {
    ThrowTypeError("image: expected a numpy array (uint8 or uint16 (height, width), or uint8 "
                   "(height, width, 3)), got " +
                   TypeName(object));
  }
  const py::array array = py::reinterpret_borrow<py::array>(object);
  if (array.ndim() == 3) {
    const ImageRgb8 rgb = RgbCopy(array);
    py::gil_scoped_release release;
    WriteImage(path, rgb);
  } else if (py::isinstance<py::array_t<std::uint16_t>>(array)) {
    const ImageU16 image = ImageCopy<std::uint16_t>(array, "image");
    py::gil_scoped_release release;
    WriteImage(path, image);
  } else {
    const ImageU8 image = ImageCopy<std::uint8_t>(array, "image");
    py::gil_scoped_release release;
    WriteImage(path, image);
  }
}

}  // namespace

void BindCore(py::module_& m) {
  m.def(
      "read_gray_image",
      [](const std::filesystem::path& path) {
        GrayImage image = [&] {
          py::gil_scoped_release release;
          return ReadGrayImage(path);
        }();
        auto* owner = new ImageU16(std::move(image.pixels));
        py::capsule keep(owner, [](void* p) { delete static_cast<ImageU16*>(p); });
        return py::make_tuple(ImageViewArray(*owner, keep), image.bit_depth);
      },
      py::arg("path"),
      "Reads a PNG, PGM, TIFF or JPEG file as one grey channel (colour and palette files are "
      "converted). Returns (image, bit_depth): a (height, width) uint16 array (8-bit files keep "
      "0..255) that owns the decoded buffer without a copy, and the file's depth, 8 or 16. "
      "OSError when the file is missing or unreadable. For SEM metadata use read_image.");
  m.def("write_image", &WriteImageArray, py::arg("path"), py::arg("image"),
        "Writes an image atomically (temp file + rename); the format follows the extension "
        "(.png, .pgm, .tif, .tiff, .jpg). image: (height, width) uint8 or uint16, or (height, "
        "width, 3) uint8 RGB. TypeError/ValueError for other arrays, OSError when writing fails.");
}

}  // namespace semvis::python
