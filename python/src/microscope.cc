// microscope: SEM image files with metadata, scan requests and results, the simulated SEM
// (microscope/*.h). Images come back as numpy views of the C++ buffers (zero-copy, kept alive
// by the object that owns them).
#include "microscope.h"

#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <limits>

#include "semvis/microscope/replay.h"
#include "semvis/microscope/sem_tiff.h"

namespace semvis::python {

std::vector<double> ScanRowTimes(const ScanResult& scan) {
  std::vector<double> times;
  scan.RowTimes(&times);
  return times;
}

namespace {

py::dict MetadataDict(const SemMetadata& metadata) {
  nlohmann::json j;
  to_json(j, metadata);
  return FromJson(j);
}

SemMetadata MetadataFromDict(py::handle dict) {
  SemMetadata metadata;
  if (dict.is_none()) return metadata;
  if (!py::isinstance<py::dict>(dict)) ThrowTypeError("metadata: expected a dict or None");
  from_json(ToJson(dict, "metadata"), metadata);
  return metadata;
}

void BindSemImage(py::module_& m) {
  py::class_<SemImage>(m, "SemImage", "An SEM image file: grey pixels and the instrument metadata.")
      .def_property_readonly(
          "image", [](py::object self) { return ImageViewArray(self.cast<SemImage&>().pixels, self); },
          "The pixels, a (height, width) uint16 view (no copy; 8-bit files keep 0..255).")
      .def_readonly("bit_depth", &SemImage::bit_depth, "8 or 16: the file's own depth.")
      .def_property_readonly("metadata", [](const SemImage& s) { return MetadataDict(s.metadata); },
                             "SEM metadata, SI units (magnification, working_distance_m, pixel_size_m, "
                             "hfw_m, dwell_s, beam_energy_ev, ...); None where unknown; raw vendor keys in 'raw'.");
  m.def(
      "read_image",
      [](const std::filesystem::path& path) {
        py::gil_scoped_release release;
        return ReadSemImage(path);
      },
      py::arg("path"),
      "Reads an image file with its SEM metadata (TIFF tags: ours, Zeiss, FEI; PNG/JPEG/PGM "
      "without). Returns a SemImage (.image, .bit_depth, .metadata). OSError naming the file "
      "when it is missing, not an image, too large or corrupt.");
  m.def(
      "write_sem_tiff",
      [](const std::filesystem::path& path, py::handle image, py::handle metadata, int bit_depth) {
        const ImageU16 pixels = ImageCopy<std::uint16_t>(image, "image");
        const SemMetadata meta = MetadataFromDict(metadata);
        py::gil_scoped_release release;
        WriteSemTiff(path, pixels, meta, bit_depth);
      },
      py::arg("path"), py::arg("image"), py::arg("metadata") = py::none(), py::arg("bit_depth") = 16,
      "Writes a grey TIFF with the metadata dict (keys as in SemImage.metadata) as semvis JSON, "
      "atomically. image: (height, width) uint16.");
  m.def(
      "read_frame_times",
      [](const std::filesystem::path& image_file, int height) -> py::object {
        const std::optional<FrameTimes> t = ReadFrameTimes(image_file, height);
        if (!t) return py::none();
        return py::make_tuple(t->mid_s, ToNumpyVector(Eigen::Map<const Eigen::VectorXd>(
                                            t->row_times_s.data(), static_cast<Eigen::Index>(t->row_times_s.size()))));
      },
      py::arg("image_file"), py::arg("height"),
      "Scan times of a recorded frame from its FRAME_lines.json sidecar (semvis simulate): "
      "(mid_s, row_times_s (height,), NaN for unscanned rows), seconds; None without a sidecar.");
}

void BindScanTypes(py::module_& m) {
  py::class_<ScanRegion>(m, "ScanRegion", "A rectangle of the virtual image grid (pixels) scanned with one dwell (s).")
      .def(py::init([](int u0, int v0, int width, int height, double dwell_s) {
             return ScanRegion{u0, v0, width, height, dwell_s};
           }),
           py::arg("u0"), py::arg("v0"), py::arg("width"), py::arg("height"), py::arg("dwell_s"))
      .def_readwrite("u0", &ScanRegion::u0, "Left column, pixels.")
      .def_readwrite("v0", &ScanRegion::v0, "Top row, pixels.")
      .def_readwrite("width", &ScanRegion::width, "Width, pixels.")
      .def_readwrite("height", &ScanRegion::height, "Height, pixels.")
      .def_readwrite("dwell_s", &ScanRegion::dwell_s, "Dwell per pixel, seconds.")
      .def("__repr__", [](const ScanRegion& r) {
        return "ScanRegion(u0=" + std::to_string(r.u0) + ", v0=" + std::to_string(r.v0) + ", width=" +
               std::to_string(r.width) + ", height=" + std::to_string(r.height) + ", dwell_s=" +
               std::to_string(r.dwell_s) + ")";
      });
  py::class_<ScanRequest>(m, "ScanRequest",
                          "A full frame or a queue of regions on an image_width x image_height grid; "
                          "image pixel (u, v) is field address field_origin + step (u, v) (app. A.1).")
      .def(py::init<>())
      .def_static("full_frame", &ScanRequest::FullFrame, py::arg("width"), py::arg("height"), py::arg("dwell_s"),
                  py::arg("step") = 1, "One region over the whole grid at field origin (0, 0); dwell in seconds.")
      .def_readwrite("image_width", &ScanRequest::image_width, "Grid width, pixels.")
      .def_readwrite("image_height", &ScanRequest::image_height, "Grid height, pixels.")
      .def_readwrite("field_origin_x", &ScanRequest::field_origin_x, "Field address of pixel (0, 0), x.")
      .def_readwrite("field_origin_y", &ScanRequest::field_origin_y, "Field address of pixel (0, 0), y.")
      .def_readwrite("step", &ScanRequest::step, "Field addresses per image pixel, >= 1.")
      .def_readwrite("regions", &ScanRequest::regions, "The regions, scanned in order (a list of ScanRegion).")
      .def("pixel_count", &ScanRequest::PixelCount, "Pixels scanned (sum of region areas).")
      .def("line_count", &ScanRequest::LineCount, "Lines scanned (sum of region heights).");

  py::class_<ScanResult>(m, "ScanResult",
                         "One scan: the virtual image (unscanned pixels 0), its mask, line times "
                         "(seconds on the controller's clock) and metadata.")
      .def_property_readonly(
          "image", [](py::object self) { return ImageViewArray(self.cast<ScanResult&>().image, self); },
          "The image, (height, width) uint16 counts: a view of the C++ buffer (no copy) that keeps this result alive.")
      .def_property_readonly(
          "mask", [](py::object self) { return ImageViewArray(self.cast<ScanResult&>().mask, self); },
          "The scan mask, (height, width) uint8, 1 where scanned: a view of the C++ buffer (no copy).")
      .def_property_readonly(
          "image_buffer_address", [](const ScanResult& r) { return reinterpret_cast<std::uintptr_t>(r.image.data()); },
          "Address of the C++ image buffer (equals image.ctypes.data: the array is not a copy).")
      .def_readonly("bit_depth", &ScanResult::bit_depth, "Significant bits of the image.")
      .def_readonly("start_s", &ScanResult::start_s, "Request start, seconds.")
      .def_readonly("duration_s", &ScanResult::duration_s, "Scan duration, seconds.")
      .def_property_readonly("mid_time_s", &ScanResult::MidTime, "start_s + duration_s / 2, seconds.")
      .def_readonly("complete", &ScanResult::complete, "False when the controller reported lost lines.")
      .def_readonly("fault", &ScanResult::fault, "What the controller reported; empty when nothing.")
      .def_property_readonly("metadata", [](const ScanResult& r) { return MetadataDict(r.metadata); },
                             "SEM metadata of the scan, SI units (None where unknown).")
      .def("pixel_time", &ScanResult::PixelTime, py::arg("u"), py::arg("v"),
           "Scan time (dwell centre, s) of pixel (u, v); NaN if not scanned.")
      .def("row_times",
           [](const ScanResult& r) {
             const std::vector<double> t = ScanRowTimes(r);
             return ToNumpyVector(Eigen::Map<const Eigen::VectorXd>(t.data(), static_cast<Eigen::Index>(t.size())));
           },
           "Per image row, the time (s) of its line's middle pixel; NaN for rows not scanned.")
      .def_property_readonly(
          "lines",
          [](const ScanResult& r) {
            const auto n = static_cast<py::ssize_t>(r.lines.size());
            py::array_t<int> region(n), v(n), u_begin(n), u_end(n);
            py::array_t<double> start(n), dwell(n);
            for (py::ssize_t i = 0; i < n; ++i) {
              const ScanLine& l = r.lines[i];
              region.mutable_at(i) = l.region, v.mutable_at(i) = l.v;
              u_begin.mutable_at(i) = l.u_begin, u_end.mutable_at(i) = l.u_end;
              start.mutable_at(i) = l.start_s, dwell.mutable_at(i) = l.dwell_s;
            }
            py::dict d;
            d["region"] = region, d["v"] = v, d["u_begin"] = u_begin, d["u_end"] = u_end;
            d["start_s"] = start, d["dwell_s"] = dwell;
            return d;
          },
          "Every scanned line in scan order, as arrays: region, v, u_begin, u_end (pixels "
          "u_begin..u_end-1), start_s and dwell_s (seconds).");
}

ScenarioOverrides Overrides(std::optional<int> frames, std::optional<std::uint64_t> seed,
                            std::optional<double> speed_m_per_s, std::optional<double> dwell_s) {
  ScenarioOverrides o;
  o.frames = frames;
  o.seed = seed;
  o.speed_m_per_s = speed_m_per_s;
  o.dwell_s = dwell_s;
  return o;
}

std::unique_ptr<PySimulatedSem> MakeSimulator(py::handle scenario, const std::optional<std::filesystem::path>& base_dir,
                                              const ScenarioOverrides& overrides) {
  auto sim = std::make_unique<PySimulatedSem>();
  if (py::isinstance<py::dict>(scenario)) {
    const std::string text = ToJson(scenario, "scenario").dump();
    const std::filesystem::path base = base_dir ? *base_dir : std::filesystem::current_path();
    py::gil_scoped_release release;
    sim->scenario = ParseScenario(text, "scenario", base, overrides);
  } else if (const std::optional<std::string> path = PathArg(scenario)) {
    py::gil_scoped_release release;
    sim->scenario = ReadScenario(*path, overrides);
  } else {
    ThrowTypeError("scenario: expected a scenario file path or a dict, got " +
                   TypeName(scenario));
  }
  sim->sem = std::make_unique<SimulatedSem>(sim->scenario.scene, sim->scenario.sem);
  if (sim->scenario.faults.Enabled()) {
    sim->faults = std::make_unique<FaultInjectingController>(*sim->sem, sim->scenario.faults);
  }
  return sim;
}

ScanResult Scan(PySimulatedSem& sim, const std::optional<ScanRequest>& request) {
  const ScanRequest r = request ? *request : sim.scenario.FrameRequest();
  py::gil_scoped_release release;
  std::unique_lock lock(sim.busy, std::try_to_lock);
  if (!lock.owns_lock()) throw RuntimeError("SimulatedSem.scan: already scanning in another thread");
  return sim.controller().Scan(r);
}

void BindSimulatedSem(py::module_& m) {
  py::class_<PySimulatedSem>(m, "SimulatedSem",
                             "The simulated SEM (microscope/simulated_sem.h): renders its scene with SE "
                             "contrast, noise and drift, each pixel at its own scan time, behind the "
                             "scan-controller interface. Times in seconds on its own clock.")
      .def(py::init([](py::handle scenario, std::optional<std::filesystem::path> base_dir) {
             return MakeSimulator(scenario, base_dir, ScenarioOverrides{});
           }),
           py::arg("scenario"), py::arg("base_dir") = py::none(),
           "From a scenario file path or dict (microscope/scenario.h; file units such as speed_um_s). "
           "A dict's relative STL paths resolve against base_dir (default: the current folder). "
           "ValueError with the JSON path for a bad key or value, OSError for a missing STL.")
      .def_static(
          "from_scenario",
          [](py::handle scenario, std::optional<std::filesystem::path> base_dir, std::optional<int> frames,
             std::optional<std::uint64_t> seed, std::optional<double> speed_m_per_s, std::optional<double> dwell_s) {
            return MakeSimulator(scenario, base_dir, Overrides(frames, seed, speed_m_per_s, dwell_s));
          },
          py::arg("scenario"), py::arg("base_dir") = py::none(), py::arg("frames") = py::none(),
          py::arg("seed") = py::none(), py::arg("speed_m_per_s") = py::none(), py::arg("dwell_s") = py::none(),
          "As the constructor, with the overrides of `semvis simulate`: frames, noise seed, the speed "
          "(m/s) of every rectangle/circle path, and the dwell (s).")
      .def("scan", &Scan, py::arg("request") = py::none(),
           "Scans a ScanRequest (default: the scenario's frame request) and advances the clock by its "
           "duration; with the scenario's faults, through the fault injector (ScanResult.complete, "
           ".fault). Runs without the GIL. ValueError for a request the controller rejects.")
      .def("frame_request", [](const PySimulatedSem& s) { return s.scenario.FrameRequest(); },
           "The scenario's request for one frame (full frame or its regions, at its dwell).")
      .def("full_frame_request", [](const PySimulatedSem& s, double dwell_s) { return s.sem->FullFrameRequest(dwell_s); },
           py::arg("dwell_s"), "The full camera image at dwell_s (seconds, quantized).")
      .def("camera", [](const PySimulatedSem& s, const std::optional<ScanRequest>& r) {
             return s.sem->RequestCamera(r ? *r : s.scenario.FrameRequest());
           },
           py::arg("request") = py::none(), "The camera that images a request's grid (default: the frame request's).")
      .def("ground_truth",
           [](const PySimulatedSem& s, double t_s) {
             py::list out;
             for (const BodyPose& p : s.sem->GroundTruth(t_s)) out.append(py::make_tuple(p.name, p.camera_from_model));
             return out;
           },
           py::arg("t_s"), "[(body name, camera_from_model SE3)] of every body at time t_s (drift included).")
      .def_property_readonly("busy",
                             [](PySimulatedSem& s) {
                               std::unique_lock lock(s.busy, std::try_to_lock);
                               return !lock.owns_lock();
                             },
                             "True while scan() runs in another thread (without the GIL).")
      .def_property_readonly("now_s", [](const PySimulatedSem& s) { return s.sem->now_s(); }, "The clock, seconds.")
      .def("advance_to", [](PySimulatedSem& s, double t_s) { s.sem->AdvanceTo(t_s); }, py::arg("t_s"),
           "Moves the clock to t_s (s); no-op when t_s <= now_s.")
      .def_property_readonly("frames", [](const PySimulatedSem& s) { return s.scenario.frames; },
                             "Frames of the scenario's sequence.")
      .def_property_readonly("frame_interval_s", [](const PySimulatedSem& s) { return s.scenario.frame_interval_s; },
                             "Time between frame starts (0: back to back), seconds.")
      .def_property_readonly("body_names",
                             [](const PySimulatedSem& s) {
                               std::vector<std::string> names;
                               for (const SceneBody& b : s.scenario.scene.bodies) names.push_back(b.name);
                               return names;
                             },
                             "The scene's body names, in order.")
      .def_property_readonly("body_meshes",
                             [](const PySimulatedSem& s) {
                               std::vector<TriangleMesh> meshes;
                               for (const SceneBody& b : s.scenario.scene.bodies) meshes.push_back(*b.mesh);
                               return meshes;
                             },
                             "The scene's body meshes (model frames, metres), in order.");
}

}  // namespace

void BindMicroscope(py::module_& m) {
  BindSemImage(m);
  BindScanTypes(m);
  BindSimulatedSem(m);
}

}  // namespace semvis::python
