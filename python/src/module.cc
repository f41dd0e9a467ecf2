// The extension module `semvis._semvis`; python/semvis/__init__.py re-exports it.
#include "convert.h"
#include "semvis/core/check.h"

namespace semvis::python {
namespace {

// semvis exceptions carry "semvis/x.cc:NN: message"; Python users get the message alone, the
// line the CLI prints.
void TranslateExceptions(std::exception_ptr p) {
  try {
    if (p) std::rethrow_exception(p);
  } catch (const InvalidArgument& e) {
    PyErr_SetString(PyExc_ValueError, WithoutLocation(e.what()));
  } catch (const IoError& e) {
    PyErr_SetString(PyExc_OSError, WithoutLocation(e.what()));
  } catch (const RuntimeError& e) {
    PyErr_SetString(PyExc_RuntimeError, WithoutLocation(e.what()));
  }
}

}  // namespace
}  // namespace semvis::python

PYBIND11_MODULE(_semvis, m) {
  using namespace semvis::python;
  m.doc() =
      "semvis: the scanning electron microscope as a visual sensor (SEM imaging model, "
      "model-based tracking, live ROI scanning, structure from motion, a simulated SEM).\n\n"
      "Units: SI inside (metres, seconds, radians), pixels in images; pixel (0, 0) is the "
      "centre of the top-left pixel. Poses are named target_from_source (camera_from_model). "
      "Images are numpy arrays (height, width). Errors: ValueError for bad arguments, OSError "
      "for unreadable or unwritable files, RuntimeError for failures at run time.";
  py::register_exception_translator(&semvis::python::TranslateExceptions);
  BindCore(m);
  BindLie(m);
  BindCamera(m);
  BindMesh(m);
  BindMicroscope(m);
  BindCalib(m);
  BindTrack(m);
  BindSfm(m);
  BindLive(m);
}
