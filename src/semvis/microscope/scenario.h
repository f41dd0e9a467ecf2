// Scenario files: JSON descriptions of a simulated SEM session (scene, trajectories,
// microscope settings, sequence), read into a Scene and SimulatedSemOptions.
//
// Units at this file boundary carry their name (`speed_um_s`, `dwell_ns`,
// `working_distance_mm`); inside they become SI. Unknown keys are errors (typos would be
// silently ignored otherwise). Errors name the file, the JSON path and the expectation:
//   "scenario.json: bodies[1].trajectory[0].speed_um_s: expected a number".
// Layout (every key optional unless marked *; see scenarios/*.json for complete examples):
//   description: string
//   microscope: {magnification*, working_distance_mm (10), width (512), height (512),
//                projection ("perspective" | "parallel" | "auto"), dwell_ns (500),
//                beam_current_pa (32), beam_energy_kv (20), detector_noise_se (0.5),
//                brightness (4000), contrast (40000), bit_depth (16), shot_noise (true),
//                seed (1), optics: {lambda_per_m, offset_mm, aperture_half_angle_mrad}}
//   contrast:   {tilt_exponent, max_tilt_deg, edge_gain, edge_decay_px, edge_max_distance_px,
//                sharp_edges, sharp_edge_angle_deg, detector_shading, detector_direction,
//                blur_sigma_px, blur_sigma_nm, background_yield}
//   substrate:  {enabled, offset_um, yield, texture, grain_um, seed}
//   drift:      {velocity_nm_per_min [x, y], rotation_deg_per_min (about the optical axis),
//                vibration_amplitude_nm [x, y],
//                vibration_frequency_hz, vibration_phase_deg, line_jitter_px}
//   charging:   {enabled, gain_amplitude, offset_amplitude, time_scale_s, seed}
//   sequence:   {frames (1), frame_interval_s (0: back to back), regions [[u0, v0, w, h], ...]}
//   faults:     {seed (1), black_level_counts (brightness), schedule [{scan*, kind*}, ...],
//                dropped_lines {probability, fraction, burst_lines},
//                region_timeout {probability, timeout_ms}, partial_scan {probability,
//                min_kept, max_kept}, charging_burst {probability, duration_s, ramp_s, gain,
//                offset_counts, blob_counts, blob_radius_px}, beam_blanked {probability,
//                noise_counts}}: scan faults for a FaultInjectingController (scan_faults.h,
//                defaults there; every probability 0 unless given)
//   bodies*:    [{name, stl | generator*, stl_unit ("m" | "mm" | "um"), options {...},
//                 yield (0.5), texture {amplitude, grain_um, seed}, smooth_shading (false:
//                 facet normals; true: interpolated vertex normals, scene.h), pose,
//                 trajectory [motion...], local [motion...], opening}]
// A body's world_from_model(t) = trajectory motions * pose * local motions (trajectory.h);
// world is the specimen frame of scene.h (origin at the working plane on the optical axis,
// x right, y down, z along the beam). pose: {translation_um [x, y, z], rotation_deg
// [rx, ry, rz] (rotation vector, degrees)}. Motions: {"type": "static" | "waypoints" |
// "rectangle" | "circle" | "opening" | "rotation" | "goniometer" | "vibration", ...} with
// the fields of trajectory.h in file units (width_um, speed_um_s, angle0_deg, rate_deg_s,
// deg_per_um, rate_um_s, step_um, ...). `stl` is relative to the scenario file's folder.
// Generators: gripper (two bodies NAME_left and NAME_right; `opening` moves them apart along
// the model x axis), cantilever, probe, sphere, pollen, specimen, relief; `options` take the
// generators' fields with _um for lengths (gap_um, length_um, diameter_um, ...); relief takes
// kind ("flat" | "steps" | "sphere" | "groove"), groove_wall_deg, and sphere_cap_height_um
// (radius + centre z) for the centre height.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/camera/sem_optics.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/scene.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {

struct Scenario {
  std::string description;
  Scene scene;
  SimulatedSemOptions sem;
  SemOptics optics;
  double dwell_s = 500e-9;
  int frames = 1;
  double frame_interval_s = 0;       // 0: frames back to back
  std::vector<ScanRegion> regions;   // empty: full frames (dwell_s each)
  ScanFaultOptions faults;           // for a FaultInjectingController around the SEM; off by default
  // The request of one frame (full frame or the regions, at dwell_s).
  ScanRequest FrameRequest() const;
};

// Bounds on the meshes a scenario makes, checked on the generator options before a mesh is
// generated (a 4 KB file asking for an icosphere of frequency 1000 would take 20 M triangles):
// the triangles of all bodies together (generated and STL), and the generators' own work
// (pollen: vertices x cells; specimen: grid points x bumps). Exceeding one is an
// InvalidArgument naming the body's options.
struct ScenarioLimits {
  long max_triangles = 8'000'000;
  double max_generator_work = 4e9;
};

// Command-line overrides applied while reading.
struct ScenarioOverrides {
  ScenarioLimits limits;
  std::optional<int> frames;
  std::optional<std::uint64_t> seed;
  std::optional<double> speed_m_per_s;  // replaces the speed of every rectangle/circle path
  std::optional<double> path_start_s;   // ... and its start time (at rest before it)
  std::optional<double> dwell_s;
};

// `source` names the text in messages; `base_dir` resolves relative STL paths.
// Throws InvalidArgument (bad values, with the JSON path) or IoError (missing/broken STL).
Scenario ParseScenario(std::string_view json_text, std::string_view source,
                       const std::filesystem::path& base_dir,
                       const ScenarioOverrides& overrides = {});
Scenario ReadScenario(const std::filesystem::path& path, const ScenarioOverrides& overrides = {});

}  // namespace semvis
