#include "semvis/microscope/scenario.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "semvis/core/check.h"

namespace semvis {
namespace {

const std::filesystem::path kScenarios = std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios";

std::string Minimal(const std::string& bodies, const std::string& extra = "") {
  return R"({"microscope": {"magnification": 500, "working_distance_mm": 10, "width": 128, "height": 96},)" +
         extra + R"("bodies": )" + bodies + "}";
}

// The message of the InvalidArgument/IoError that parsing `text` throws.
template <typename E>
std::string ErrorOf(const std::string& text, const std::filesystem::path& dir = ".") {
  try {
    ParseScenario(text, "test.json", dir);
  } catch (const E& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Scenario, ParsesMicroscopeBodiesAndUnits) {
  const Scenario s = ParseScenario(
      Minimal(R"([{"name": "g", "generator": "gripper", "options": {"gap_um": 30},
                   "pose": {"translation_um": [0, -100, -25], "rotation_deg": [0, 0, 90]},
                   "trajectory": [{"type": "circle", "radius_um": 50, "speed_um_s": 55}],
                   "opening": {"amplitude_um": 5, "period_s": 2}}])",
              R"("drift": {"velocity_nm_per_min": [0, 30]}, "sequence": {"frames": 7}, )"),
      "test.json", ".");
  EXPECT_EQ(s.frames, 7);
  EXPECT_DOUBLE_EQ(s.scene.magnification, 500);
  EXPECT_EQ(Width(s.scene.camera), 128);
  EXPECT_EQ(Height(s.scene.camera), 96);
  EXPECT_FALSE(IsParallel(s.scene.camera));
  EXPECT_DOUBLE_EQ(s.dwell_s, 500e-9);
  EXPECT_NEAR(s.scene.drift.velocity_m_per_s.y(), 30e-9 / 60, 1e-20);
  ASSERT_EQ(s.scene.bodies.size(), 2u);
  EXPECT_EQ(s.scene.bodies[0].name, "g_left");
  EXPECT_EQ(s.scene.bodies[1].name, "g_right");
  // Circle (base) * pose * opening (local, along the model x axis, arms apart).
  const Trajectory& right = s.scene.bodies[1].trajectory;
  EXPECT_EQ(right.motions().size(), 3u);
  const CirclePath& circle = std::get<CirclePath>(right.motions()[0]);
  EXPECT_DOUBLE_EQ(circle.speed_m_per_s, 55e-6);
  EXPECT_DOUBLE_EQ(circle.radius_m, 50e-6);
  const double t_open = 1.0;  // half a period: fully open
  const Eigen::Vector3d l = s.scene.bodies[0].trajectory.Pose(t_open).translation();
  const Eigen::Vector3d r = right.Pose(t_open).translation();
  // The pose turns model x onto world y: the arms separate by 2 * 5 um along y.
  EXPECT_NEAR((r - l).y(), 10e-6, 1e-12);
  EXPECT_NEAR((r - l).x(), 0, 1e-12);
}

// A rotational drift of 6 deg/min turns a world point on the x axis, 100 um from the optical
// axis, by 6 degrees in 1 min about camera z, towards +y, while the axis itself stays put.
TEST(Scenario, RotationalDriftTurnsTheSpecimenAboutTheOpticalAxis) {
  const Scenario s = ParseScenario(
      Minimal(R"([{"name": "c", "generator": "cantilever"}])",
              R"("drift": {"velocity_nm_per_min": [0, 0], "rotation_deg_per_min": 6}, )"),
      "test.json", ".");
  const double six_deg = 6 * std::acos(-1.0) / 180;
  EXPECT_NEAR(s.scene.drift.rotation_rad_per_s, six_deg / 60, 1e-15);
  EXPECT_FALSE(s.scene.drift.IsZero());
  const Eigen::Vector3d on_axis = s.scene.camera_from_world * Eigen::Vector3d::Zero();
  EXPECT_LT((s.scene.CameraFromWorld(60.0) * Eigen::Vector3d::Zero() - on_axis).norm(), 1e-15);
  const Eigen::Vector3d p_in_world(100e-6, 0, 0);
  const Eigen::Vector3d before = s.scene.CameraFromWorld(0.0) * p_in_world - on_axis;
  const Eigen::Vector3d after = s.scene.CameraFromWorld(60.0) * p_in_world - on_axis;
  EXPECT_NEAR(std::atan2(after.y(), after.x()) - std::atan2(before.y(), before.x()), six_deg, 1e-12);
  EXPECT_NEAR(after.norm(), before.norm(), 1e-15);
  EXPECT_THROW(ParseScenario(Minimal(R"([{"name": "c", "generator": "cantilever"}])",
                                     R"("drift": {"rotation_deg_per_min": "x"}, )"),
                             "test.json", "."),
               InvalidArgument);
}

TEST(Scenario, OverridesReplaceFramesSeedSpeedAndDwell) {
  ScenarioOverrides o;
  o.frames = 3;
  o.seed = 99;
  o.speed_m_per_s = 138e-6;
  o.dwell_s = 1e-6;
  const Scenario s = ParseScenario(
      Minimal(R"([{"generator": "sphere", "trajectory": [{"type": "rectangle", "speed_um_s": 28}]}])"),
      "test.json", ".", o);
  EXPECT_EQ(s.frames, 3);
  EXPECT_EQ(s.sem.seed, 99u);
  EXPECT_DOUBLE_EQ(s.dwell_s, 1e-6);
  EXPECT_DOUBLE_EQ(std::get<RectanglePath>(s.scene.bodies[0].trajectory.motions()[0]).speed_m_per_s, 138e-6);
}

TEST(Scenario, ErrorsNameTheJsonPathAndTheExpectation) {
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere"},
      {"generator": "sphere", "trajectory": [{"type": "rectangle", "speed_um_s": "fast"}]}])"))
                .find("test.json: bodies[1].trajectory[0].speed_um_s: expected a number"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "yeild": 0.3}])")).find("bodies[0].yeild: unknown key"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "cube"}])")).find("bodies[0].generator: expected one of"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "trajectory": [{"type": "circle", "radius_um": -1}]}])"))
                .find("bodies[0].trajectory[0].radius_um: expected a positive number"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(R"({"bodies": []})").find("test.json: (top level): missing \"microscope\""),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(R"({"microscope": {"magnification": "500x"}, "bodies": []})")
                .find("microscope.magnification: expected a number"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal("[]", R"("sequence": {"regions": [[100, 0, 64, 64]]}, )"))
                .find("sequence.regions[0]: region outside the 128x96 image"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>("{not json").find("test.json: not valid JSON"), std::string::npos);
  // Found by fuzz/scenario_fuzzer (kept in fuzz/regressions/scenario): nlohmann throws
  // out_of_range, not parse_error, for a number beyond a double, and it escaped.
  EXPECT_NE(ErrorOf<InvalidArgument>(R"({"description": 1e999})").find("test.json: not valid JSON: "), std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "pose": {"translation_um": [1, 2]}}])"))
                .find("bodies[0].pose.translation_um: expected an array of 3 numbers"),
            std::string::npos);
}

// A few bytes of options could ask the generators for tens of millions of triangles (or
// steps) before any check (fuzz/scenario_fuzzer runs with 200 k triangles).
TEST(Scenario, GeneratorSizesAreCheckedAgainstTheLimitsBeforeGenerating) {
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "options": {"frequency": 1000}}])"))
                .find("bodies[0].options: would make about 20000000 triangles, over the scenario limit of 8000000"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "pollen", "options": {"frequency": 200, "cells": 100000}}])"))
                .find("bodies[0].options: would take about 40000000000 steps, over the scenario limit of 4000000000"),
            std::string::npos);
  ScenarioOverrides small;
  small.limits.max_triangles = 3000;
  const std::string two = Minimal(R"([{"generator": "sphere"}, {"generator": "sphere"}])");  // 1280 each
  EXPECT_EQ(ParseScenario(two, "test.json", ".", small).scene.bodies.size(), 2u);
  small.limits.max_triangles = 2000;
  try {
    ParseScenario(two, "test.json", ".", small);
    FAIL() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("bodies[1].options: would make about 1280 triangles, over the scenario "
                                         "limit of 2000 for all bodies"),
              std::string::npos) << e.what();
  }
}

TEST(Scenario, BodyTextureIsParsedAndChecked) {
  const Scenario plain = ParseScenario(Minimal(R"([{"generator": "sphere"}])"), "test.json", ".");
  EXPECT_EQ(plain.scene.bodies.at(0).texture.amplitude, 0.0);
  const Scenario textured = ParseScenario(
      Minimal(R"([{"generator": "sphere", "texture": {"amplitude": 0.6, "grain_um": 0.5, "seed": 9}}])"),
      "test.json", ".");
  const BodyTexture& t = textured.scene.bodies.at(0).texture;
  EXPECT_DOUBLE_EQ(t.amplitude, 0.6);
  EXPECT_NEAR(t.grain_size_m, 0.5e-6, 1e-15);
  EXPECT_EQ(t.seed, 9u);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "texture": {"amplitude": 1.5}}])"))
                .find("bodies[0].texture.amplitude: expected a number in [0, 1)"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "sphere", "texture": {"grain": 1}}])"))
                .find("bodies[0].texture.grain: unknown key"),
            std::string::npos);
  // The shipped pollen series carry the exine texture the reconstruction evaluation uses.
  const Scenario pollen = ReadScenario(kScenarios / "pollen_nanohelix_36.json");
  EXPECT_DOUBLE_EQ(pollen.scene.bodies.at(0).texture.amplitude, 0.6);
}

TEST(Scenario, ReliefGeneratorTakesKindAndCapHeight) {
  const Scenario s = ParseScenario(
      Minimal(R"([{"generator": "relief", "options": {"kind": "sphere", "size_um": 60, "spacing_um": 1,
                   "sphere_radius_um": 10, "sphere_cap_height_um": 4}}])"),
      "test.json", ".");
  double top = -1;
  for (const Eigen::Vector3d& v : s.scene.bodies.at(0).mesh->vertices) top = std::max(top, v.z());
  EXPECT_NEAR(top, 4e-6, 1e-12);  // the cap's apex on the grid vertex at the origin
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "relief", "options": {"kind": "cone"}}])"))
                .find("bodies[0].options.kind: expected flat, steps, sphere or groove"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(R"([{"generator": "relief", "options": {"depth_um": 1}}])"))
                .find("bodies[0].options.depth_um: unknown option"),
            std::string::npos);
  EXPECT_NE(ErrorOf<InvalidArgument>(Minimal(
                R"([{"generator": "relief", "options": {"kind": "groove", "groove_width_um": 60}}])"))
                .find("invalid relief options"),
            std::string::npos);
  // The shipped relief series are 7 frames of 1024 x 1024 with a texture on the specimen.
  for (const char* name : {"relief_steps_1024.json", "relief_sphere_1024.json", "relief_groove_1024.json",
                           "relief_pollen_1024.json"}) {
    const Scenario r = ReadScenario(kScenarios / name);
    EXPECT_EQ(r.frames, 7) << name;
    EXPECT_GT(r.scene.bodies.at(0).texture.amplitude, 0) << name;
  }
}

TEST(Scenario, FaultsAreParsedWithFileUnitsAndChecked) {
  // The black level follows the microscope's brightness, with or without a faults object.
  const std::string dim = R"({"microscope": {"magnification": 500, "width": 64, "height": 48, "brightness": 3000},)";
  const Scenario none = ParseScenario(dim + R"("bodies": []})", "test.json", ".");
  EXPECT_FALSE(none.faults.Enabled());
  EXPECT_DOUBLE_EQ(none.faults.black_level_counts, 3000);
  const Scenario given = ParseScenario(dim + R"("faults": {"seed": 2}, "bodies": []})", "test.json", ".");
  EXPECT_DOUBLE_EQ(given.faults.black_level_counts, 3000);
  EXPECT_FALSE(given.faults.Enabled());
  const Scenario s = ParseScenario(
      Minimal("[]", R"("faults": {"seed": 3, "dropped_lines": {"probability": 0.1, "burst_lines": 2},
                                  "region_timeout": {"probability": 0.05, "timeout_ms": 30},
                                  "partial_scan": {"min_kept": 0.3, "max_kept": 0.5},
                                  "charging_burst": {"probability": 0.02, "duration_s": 2, "gain": -0.4,
                                                     "blob_counts": 5000},
                                  "beam_blanked": {"probability": 0.01, "noise_counts": 150},
                                  "schedule": [{"scan": 7, "kind": "partial_scan"}]}, )"),
      "test.json", ".");
  const ScanFaultOptions& f = s.faults;
  EXPECT_TRUE(f.Enabled());
  EXPECT_EQ(f.seed, 3u);
  EXPECT_DOUBLE_EQ(f.black_level_counts, 4000);
  EXPECT_DOUBLE_EQ(f.Probability(ScanFaultKind::kDroppedLines), 0.1);
  EXPECT_EQ(f.dropped_lines.burst_lines, 2);
  EXPECT_DOUBLE_EQ(f.dropped_lines.fraction, ScanFaultOptions{}.dropped_lines.fraction);
  EXPECT_DOUBLE_EQ(f.region_timeout.timeout_s, 0.03);
  EXPECT_DOUBLE_EQ(f.Probability(ScanFaultKind::kPartialScan), 0);
  EXPECT_DOUBLE_EQ(f.partial_scan.max_kept, 0.5);
  EXPECT_DOUBLE_EQ(f.charging_burst.gain, -0.4);
  EXPECT_DOUBLE_EQ(f.charging_burst.blob_counts, 5000);
  EXPECT_DOUBLE_EQ(f.beam_blanked.noise_counts, 150);
  ASSERT_EQ(f.schedule.size(), 1u);
  EXPECT_EQ(f.schedule[0].scan, 7u);
  EXPECT_EQ(f.schedule[0].kind, ScanFaultKind::kPartialScan);

  auto error = [](const std::string& faults) {
    return ErrorOf<InvalidArgument>(Minimal("[]", R"("faults": )" + faults + ", "));
  };
  EXPECT_NE(error(R"({"beam_blanked": {"probability": 2}})").find("test.json: faults.beam_blanked.probability: expected a number in [0, 1]"),
            std::string::npos);
  EXPECT_NE(error(R"({"dropped_line": {}})").find("faults.dropped_line: unknown key"), std::string::npos);
  EXPECT_NE(error(R"({"schedule": [{"scan": 1, "kind": "blank"}]})").find("faults.schedule[0].kind: unknown scan fault \"blank\""),
            std::string::npos);
  EXPECT_NE(error(R"({"partial_scan": {"min_kept": 0.8, "max_kept": 0.4}})").find("faults: partial_scan.min_kept and max_kept"),
            std::string::npos);
}

TEST(Scenario, StlBodiesAreReadRelativeToTheScenarioAndErrorsNameTheFile) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_scenario_test";
  std::filesystem::create_directories(dir / "models");
  {
    std::ofstream f(dir / "models" / "tet.stl");
    f << "solid t\n";
    const char* facets[4][3] = {{"0 0 0", "1 0 0", "0 1 0"}, {"0 0 0", "0 0 1", "1 0 0"},
                                {"0 0 0", "0 1 0", "0 0 1"}, {"1 0 0", "0 0 1", "0 1 0"}};
    for (const auto& t : facets) {
      f << "facet normal 0 0 0\nouter loop\n";
      for (const char* v : t) f << "vertex " << v << "\n";
      f << "endloop\nendfacet\n";
    }
    f << "endsolid t\n";
  }
  const Scenario s = ParseScenario(Minimal(R"([{"name": "tet", "stl": "models/tet.stl", "stl_unit": "um"}])"),
                                   "test.json", dir);
  ASSERT_EQ(s.scene.bodies.size(), 1u);
  EXPECT_EQ(s.scene.bodies[0].mesh->triangles.size(), 4u);
  EXPECT_NEAR(ComputeBoundingBox(*s.scene.bodies[0].mesh).size().x(), 1e-6, 1e-15);

  const std::string missing = ErrorOf<IoError>(Minimal(R"([{"stl": "models/none.stl"}])"), dir);
  EXPECT_NE(missing.find("bodies[0].stl"), std::string::npos) << missing;
  EXPECT_NE(missing.find("none.stl"), std::string::npos) << missing;
  { std::ofstream(dir / "models" / "broken.stl") << "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n"; }
  const std::string broken = ErrorOf<IoError>(Minimal(R"([{"stl": "models/broken.stl"}])"), dir);
  EXPECT_NE(broken.find("broken.stl"), std::string::npos) << broken;
  std::filesystem::remove_all(dir);
}

TEST(Scenario, EveryShippedScenarioParses) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kScenarios)) {
    if (entry.path().extension() != ".json") continue;
    ScenarioOverrides o;
    const Scenario s = ReadScenario(entry.path(), o);
    EXPECT_FALSE(s.scene.bodies.empty()) << entry.path();
    EXPECT_GE(s.frames, 1) << entry.path();
    ++count;
  }
  EXPECT_GE(count, 10);
  const Scenario pollen = ReadScenario(kScenarios / "pollen_nanohelix.json");
  EXPECT_TRUE(IsParallel(pollen.scene.camera));
  EXPECT_EQ(pollen.frames, 36);
  const auto& g = std::get<GoniometerMotion>(pollen.scene.bodies[0].trajectory.motions().back());
  EXPECT_NEAR(GoniometerAngle(g, 35.5) * 180 / 3.14159265358979323846, 350.0, 1e-5);  // step_um has 9 digits
  const Scenario g200 = ReadScenario(kScenarios / "gripper_static_200x.json");
  EXPECT_NEAR(g200.scene.pixel_size_m, 1.143e-6, 1e-9);  // Table 4.3
}

}  // namespace
}  // namespace semvis
