#include "semvis/mesh/cao.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <unistd.h>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

template <typename E, typename F>
void ExpectError(F call, std::initializer_list<const char*> fragments) {
  try {
    call();
    ADD_FAILURE() << "no exception";
  } catch (const E& e) {
    for (const char* f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
  }
}

CaoReadResult Parse(const std::string& text) { return ParseCao(text, "t.cao", fs::path()); }

// A 1 x 2 x 3 box with outward faces, from points; sections empty otherwise.
const char* kBox =
    "#CAO\nV1\n# points\n8\n"
    "0 0 0\n1 0 0\n1 2 0\n0 2 0\n"
    "0 0 3   # trailing comment\n1 0 3\n1 2 3\n0 2 3\n"
    "0\n0\n6\n"
    "4 0 3 2 1 name=bottom\n"  // -z
    "4 4 5 6 7\n"              // +z
    "4 0 1 5 4\n"              // -y
    "4 2 3 7 6\n"              // +y
    "4 1 2 6 5\n"              // +x
    "4 0 4 7 3\n"              // -x
    "0\n0\n";

double Area(const TriangleMesh& mesh) {
  double a = 0;
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) a += TriangleArea(mesh, t);
  return a;
}

TEST(Cao, BoxFromPointsIsClosedAndOutward) {
  const CaoReadResult r = Parse(kBox);
  EXPECT_EQ(r.faces, 6);
  EXPECT_EQ(r.mesh.vertices.size(), 8u);
  EXPECT_EQ(r.mesh.triangles.size(), 12u);
  EXPECT_TRUE(IsWatertight(r.mesh));
  EXPECT_NEAR(SignedVolume(r.mesh), 6.0, 1e-12);
  EXPECT_NEAR(Area(r.mesh), 2 * (2 + 3 + 6), 1e-12);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(r.mesh));
  EXPECT_EQ(c.sharp, 12);
  EXPECT_EQ(c.invisible, 6);  // one diagonal per face
  EXPECT_TRUE(r.warnings.empty());
  ASSERT_EQ(r.face_names.size(), 6u);
  EXPECT_EQ(r.face_names[0], "bottom");
  EXPECT_EQ(r.face_names[1], "t.cao:17");
  ASSERT_EQ(r.triangle_face.size(), 12u);
  for (int t = 0; t < 12; ++t) EXPECT_EQ(r.triangle_face[t], t / 2);
}

TEST(Cao, WindingFollowsTheFile) {
  const char* ccw = "V1\n4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0\n0\n1\n4 0 1 2 3\n";
  const char* cw = "V1\n4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0\n0\n1\n4 3 2 1 0\n";
  for (const auto& [text, z] : {std::pair{ccw, 1.0}, std::pair{cw, -1.0}}) {
    const CaoReadResult r = Parse(text);
    ASSERT_EQ(r.mesh.triangles.size(), 2u);
    for (int t = 0; t < 2; ++t) EXPECT_NEAR(TriangleNormal(r.mesh, t).z(), z, 1e-12);
    // An open face: its four sides are boundary edges, the diagonal invisible.
    const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(r.mesh));
    EXPECT_EQ(c.boundary, 4);
    EXPECT_EQ(c.invisible, 1);
  }
}

TEST(Cao, ConcaveTiltedFaceKeepsItsArea) {
  // An L of area 3 in the plane z = x (tilted 45 deg): true area 3 sqrt(2).
  const char* text =
      "V1\n6\n0 0 0\n2 0 2\n2 1 2\n1 1 1\n1 2 1\n0 2 0\n0\n0\n1\n6 0 1 2 3 4 5\n0\n0\n";
  const CaoReadResult r = Parse(text);
  EXPECT_EQ(r.mesh.triangles.size(), 4u);
  EXPECT_NEAR(Area(r.mesh), 3 * std::sqrt(2.0), 1e-12);
  const Eigen::Vector3d expected = Eigen::Vector3d(-1, 0, 1).normalized();
  for (int t = 0; t < 4; ++t) EXPECT_NEAR(TriangleNormal(r.mesh, t).dot(expected), 1.0, 1e-12);
}

TEST(Cao, FaceFromLinesChainsShuffledSegments) {
  // Lines out of order and in both directions; the face starts along line 2 (0 -> 1).
  const char* text =
      "V1\n4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n"
      "5\n2 3\n3 0\n0 1\n2 1\n0 2\n"  // line 4 (a diagonal) is in no face
      "1\n4 2 3 0 1 name=top\n0\n0\n0\n";
  const CaoReadResult r = Parse(text);
  EXPECT_EQ(r.faces, 1);
  ASSERT_EQ(r.mesh.triangles.size(), 2u);
  for (int t = 0; t < 2; ++t) EXPECT_NEAR(TriangleNormal(r.mesh, t).z(), 1.0, 1e-12);
  EXPECT_NEAR(Area(r.mesh), 1.0, 1e-12);
  EXPECT_EQ(r.skipped_segments, 1);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("1 line(s) in no face"), std::string::npos) << r.warnings[0];
}

TEST(Cao, CylindersCirclesAndTwoPointFacesAreSkippedWithWarnings) {
  const char* text =
      "V1\n5\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n0\n0\n2\n3 0 1 2\n2 0 4\n"
      "1\n0 4 0.5 name=cyl\n2\n0.5 0 1 3\n0.25 0 1 3\n";
  const CaoReadResult r = Parse(text);
  EXPECT_EQ(r.faces, 1);
  EXPECT_EQ(r.skipped_segments, 1);
  EXPECT_EQ(r.skipped_cylinders, 1);
  EXPECT_EQ(r.skipped_circles, 2);
  EXPECT_EQ(r.warnings.size(), 3u);
  EXPECT_EQ(r.mesh.vertices.size(), 3u);  // unused points dropped
}

TEST(Cao, OlderFilesEndBeforeTheCylinders) {
  const CaoReadResult r = Parse("V1\n3\n0 0 0\n1 0 0\n0 1 0\n0\n0\n1\n3 0 1 2\n");
  EXPECT_EQ(r.mesh.triangles.size(), 1u);
  EXPECT_TRUE(r.warnings.empty());
}

TEST(Cao, RepeatedFacesAreDroppedOnce) {
  // The same triangle once per side (a thin wall modelled twice): one copy stays.
  const CaoReadResult r = Parse("V1\n3\n0 0 0\n1 0 0\n0 1 0\n0\n0\n2\n3 0 1 2\n3 2 1 0\n");
  EXPECT_EQ(r.mesh.triangles.size(), 1u);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.back().find("repeated"), std::string::npos);
}

class CaoFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("semvis_cao_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_ / "parts");
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path Write(const std::string& name, const std::string& text) {
    WriteFileAtomic(dir_ / name, text);
    return dir_ / name;
  }
  fs::path dir_;
};

TEST_F(CaoFiles, LoadIncludesPartsRelativeToTheFileAndWeldsThem) {
  // Two halves of a square meeting on the line x = 1: welded, so the shared side is an
  // interior (invisible) edge.
  Write("parts/left.cao", "V1\n4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0\n0\n1\n4 0 1 2 3\n0\n0\n");
  Write("parts/right.cao", "V1\n4\n1 0 0\n2 0 0\n2 1 0\n1 1 0\n0\n0\n1\n4 0 1 2 3\n0\n0\n");
  const fs::path main = Write("main.cao",
                              "V1\nload(\"parts/left.cao\")\nload( \"parts/right.cao\" )\n0\n0\n0\n0\n0\n0\n");
  const CaoReadResult r = ReadCao(main);
  EXPECT_EQ(r.files.size(), 3u);
  EXPECT_EQ(r.faces, 2);
  EXPECT_EQ(r.mesh.vertices.size(), 6u);
  EXPECT_EQ(r.mesh.triangles.size(), 4u);
  const EdgeClassCounts c = CountEdgeClasses(ClassifyEdges(r.mesh));
  EXPECT_EQ(c.boundary, 6);
  EXPECT_EQ(c.invisible, 3);
}

TEST_F(CaoFiles, LoadCyclesAreSkippedAndMissingFilesNamed) {
  Write("a.cao", "V1\nload(\"b.cao\")\n3\n0 0 0\n1 0 0\n0 1 0\n0\n0\n1\n3 0 1 2\n");
  Write("b.cao", "V1\nload(\"a.cao\")\n3\n0 0 1\n1 0 1\n0 1 1\n0\n0\n1\n3 0 1 2\n");
  const CaoReadResult r = ReadCao(dir_ / "a.cao");
  EXPECT_EQ(r.mesh.triangles.size(), 2u);
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("cycle"), std::string::npos) << r.warnings[0];
  EXPECT_NE(r.warnings[0].find("b.cao:2"), std::string::npos) << r.warnings[0];

  const fs::path broken = Write("broken.cao", "V1\nload(\"missing.cao\")\n0\n0\n0\n0\n");
  ExpectError<IoError>([&] { ReadCao(broken); }, {"broken.cao:2", "load(\"missing.cao\")"});
  ExpectError<IoError>([&] { ReadCao(dir_ / "none.cao"); }, {"none.cao"});
}

TEST(Cao, BadInputNamesTheFileLineAndToken) {
  struct Case {
    std::string text;
    std::vector<const char*> fragments;
  };
  const std::string square = "4\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
  const std::vector<Case> cases = {
      {"", {"t.cao", "empty"}},
      {"# only a comment\n", {"empty"}},
      {"4\n0 0 0\n", {"t.cao:1", "expected the version line V1", "'4'"}},
      {"V2\n" + square, {"t.cao:1", "unsupported .cao version 'V2'"}},
      {"V1\n", {"ends after the version line"}},
      {"V1\nfour\n", {"t.cao:2", "number of points", "'four'"}},
      {"V1\n-3\n", {"t.cao:2", "number of points", "'-3'"}},
      {"V1\n0\n0\n0\n0\n", {"t.cao:2", "no points"}},
      {"V1\n3\n0 0 0\n1 0 x1\n", {"t.cao:4", "point 1", "'x1'", "not a finite number"}},
      {"V1\n3\n0 0 0\n1 0 nan\n", {"t.cao:4", "'nan'"}},
      {"V1\n3\n0 0 0\n1 0 1e300\n", {"t.cao:4", "coordinate beyond"}},
      {"V1\n3\n0 0 0\n1 0\n", {"t.cao:4", "expected x y z, found 2"}},
      {"V1\n3\n0 0 0\n1 0 0\n", {"expected 3 points", "ends after 2"}},
      {"V1\n" + square, {"ends after the points"}},
      {"V1\n" + square + "1\n0 9\n", {"t.cao:8", "line 0", "point index 9 out of range", "4 points"}},
      {"V1\n" + square + "1\n0 -1\n", {"t.cao:8", "index -1 out of range"}},
      {"V1\n" + square + "1\n0 a\n", {"t.cao:8", "'a' is not a point index"}},
      {"V1\n" + square + "0\n1\n3 0 1 2\n", {"t.cao:9", "line index 0 out of range"}},
      {"V1\n" + square + "3\n0 1\n1 2\n2 0\n1\n3 0 1 0\n", {"t.cao:12", "do not"}},
      {"V1\n" + square + "0\n0\n1\n4 0 1 2\n", {"t.cao:10", "declares 4 indices but the line has 3"}},
      {"V1\n" + square + "0\n0\n1\n4 0 1 2 name=x\n", {"t.cao:10", "'name=x' is not a point index"}},
      // A pentagram: self-intersecting with a non-zero Newell area.
      {"V1\n5\n1 0 0\n0.309 0.951 0\n-0.809 0.588 0\n-0.809 -0.588 0\n0.309 -0.951 0\n0\n0\n1\n5 0 2 4 1 3\n",
       {"t.cao:11", "face from points 0", "cannot triangulate"}},
      // A bow tie: its two halves cancel, so it has zero area and is skipped.
      {"V1\n" + square + "0\n0\n1\n4 0 2 1 3\n", {"no polygon face", "1 empty face"}},
      {"V1\n" + square + "0\n0\n1\n99999 0\n", {"t.cao:10", "more than the limit 4096"}},
      {"V1\n" + square + "0\n0\n0\n", {"no polygon face"}},
      {"V1\n" + square + "0\n0\n1\n4 0 1 2 3\n1\n0 1 -2\n", {"t.cao:12", "cylinder 0", "radius must be positive"}},
      {"V1\n" + square + "0\n0\n1\n4 0 1 2 3\n0\n1\n0.5 0 1 7\n", {"t.cao:13", "circle 0", "out of range"}},
      {"V1\nload(parts.cao)\n0\n", {"t.cao:2", "expected load(\"file.cao\")"}},
      {"V1\n2000000\n", {"t.cao:2", "more than the limit 1000000"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    try {
      Parse(c.text);
      ADD_FAILURE() << "no exception";
    } catch (const IoError& e) {
      for (const char* f : c.fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
    }
  }
  // A face of two lines is a segment: skipped, which leaves no face.
  ExpectError<IoError>([&] { Parse("V1\n" + square + "2\n0 1\n2 3\n1\n2 0 1\n0\n0\n"); }, {"no polygon face"});
  ExpectError<IoError>([&] { Parse("V1\n" + square + "3\n0 1\n2 3\n3 0\n1\n3 0 1 2\n"); },
                       {"t.cao:12", "none continues from point 1"});
  // Limits come from the options.
  CaoReadOptions small;
  small.max_points = 3;
  ExpectError<IoError>([&] { ParseCao("V1\n" + square, "t.cao", fs::path(), small); },
                       {"t.cao:2", "4 points, more than the limit 3"});
  small.max_face_points = 2;
  ExpectError<InvalidArgument>([&] { ParseCao("V1\n" + square, "t.cao", fs::path(), small); }, {"CaoReadOptions"});
}

TEST(Cao, MutatedFilesEitherParseOrThrowIoError) {
  // Byte-level mutations of a valid file (seeded): every outcome is a consistent mesh or one
  // IoError, never another exception or a crash.
  const std::string valid = std::string(kBox) + "1\n0 6 0.1\n1\n0.1 0 1 2\n";
  std::mt19937_64 rng(12);
  const std::string alphabet = "0123456789-+.eE \n#Vloadname=x\"()";
  int parsed = 0, rejected = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    std::string text = valid;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t at = rng() % (text.size() + 1);
      const char c = alphabet[rng() % alphabet.size()];
      switch (rng() % 3) {
        case 0: if (at < text.size()) text[at] = c; break;
        case 1: text.insert(at, 1, c); break;
        default: if (at < text.size()) text.erase(at, 1); break;
      }
    }
    try {
      const CaoReadResult r = Parse(text);
      for (const Eigen::Vector3i& t : r.mesh.triangles) {
        for (int k = 0; k < 3; ++k) ASSERT_LT(static_cast<std::size_t>(t[k]), r.mesh.vertices.size());
      }
      ASSERT_FALSE(r.mesh.triangles.empty());
      ++parsed;
    } catch (const IoError&) {
      ++rejected;
    }
  }
  // Both outcomes occur, so the mutations reach past the first line.
  EXPECT_GT(parsed, 100);
  EXPECT_GT(rejected, 100);
}

TEST(Cao, IsCaoPathByExtension) {
  EXPECT_TRUE(IsCaoPath("a/b/chateau.cao"));
  EXPECT_TRUE(IsCaoPath("X.CAO"));
  EXPECT_FALSE(IsCaoPath("x.stl"));
  EXPECT_FALSE(IsCaoPath("cao"));
}

}  // namespace
}  // namespace semvis
