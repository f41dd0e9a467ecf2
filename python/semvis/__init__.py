"""semvis: the scanning electron microscope as a visual sensor.

The extension module ``semvis._semvis`` (C++, pybind11) binds the library's own types layer by
layer: core (image files), lie (SO3, SE3, SE2), camera (PerspectiveCamera, ParallelCamera,
SemOptics, camera JSON), mesh (TriangleMesh, STL, generators, model_from_mask), microscope
(read_image, ScanRequest, ScanResult, SimulatedSem), calib (fit_optics, measure_drift,
calib.json dicts), track (Tracker), sfm (reconstruct, factorize) and live (LiveSession). Images are numpy arrays (height, width); SI units inside,
pixels in images; poses are named target_from_source (camera_from_model).

Errors: ValueError for bad arguments (semvis InvalidArgument), OSError for files (IoError),
RuntimeError for failures at run time, each with the library's one-line message; TypeError for
arguments of the wrong type or dtype.
"""

from . import _semvis
from ._semvis import *  # noqa: F401,F403  (the bound API is the package's API)

__all__ = [name for name in dir(_semvis) if not name.startswith("_")]
