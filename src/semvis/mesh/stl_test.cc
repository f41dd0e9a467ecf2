#include "semvis/mesh/stl.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <limits>
#include <string>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

TriangleMesh Probe() {
  ProbeOptions o;
  o.segments = 12;
  o.tip_rings = 2;
  return MakeProbe(o);
}

// Expects `call` to throw E with a message containing every fragment.
template <typename E, typename F>
void ExpectError(F call, std::initializer_list<const char*> fragments) {
  try {
    call();
    ADD_FAILURE() << "no exception";
  } catch (const E& e) {
    for (const char* f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
  }
}

std::string AsciiFacets(const std::string& body) { return "solid t\n" + body + "endsolid t\n"; }
std::string Facet(const char* a, const char* b, const char* c, const char* normal = "0 0 1") {
  return std::string("facet normal ") + normal + "\n outer loop\n  vertex " + a + "\n  vertex " + b +
         "\n  vertex " + c + "\n endloop\nendfacet\n";
}

void SetU32(std::string* bytes, std::size_t at, std::uint32_t v) { std::memcpy(bytes->data() + at, &v, 4); }
void SetF32(std::string* bytes, std::size_t at, float v) { std::memcpy(bytes->data() + at, &v, 4); }

TEST(Stl, BinaryAndAsciiRoundTrip) {
  const TriangleMesh mesh = Probe();
  const fs::path dir = fs::temp_directory_path() / "semvis_stl_test";
  CreateDirectories(dir);
  for (const bool binary : {true, false}) {
    const fs::path path = dir / (binary ? "probe_bin.stl" : "probe_ascii.stl");
    WriteStl(path, mesh, binary, "probe");
    const StlReadResult read = ReadStl(path);
    EXPECT_EQ(read.binary, binary);
    EXPECT_TRUE(read.warnings.empty()) << read.warnings.front();
    ASSERT_EQ(read.mesh.triangles.size(), mesh.triangles.size());
    EXPECT_EQ(read.mesh.vertices.size(), mesh.vertices.size());
    EXPECT_TRUE(IsWatertight(read.mesh));
    // Binary is float32: about 1e-7 relative of 1 mm; ASCII has 17 digits: exact.
    const double tol = binary ? 1e-10 : 0.0;
    double worst = 0;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      for (int i = 0; i < 3; ++i) {
        worst = std::max(worst, (read.mesh.vertices[read.mesh.triangles[t][i]] -
                                 mesh.vertices[mesh.triangles[t][i]]).cwiseAbs().maxCoeff());
      }
    }
    EXPECT_LE(worst, tol);
    EXPECT_EQ(read.name, binary ? "semvis binary STL: probe" : "probe");
  }
  fs::remove_all(dir);
}

TEST(Stl, BinaryWhoseHeaderBeginsWithSolid) {
  std::string bytes = StlBytes(Probe(), true);
  std::memcpy(bytes.data(), "solid fooled you", 16);
  const StlReadResult r = ParseStl(bytes, "solid.stl");
  EXPECT_TRUE(r.binary);
  EXPECT_EQ(r.mesh.triangles.size(), Probe().triangles.size());
}

TEST(Stl, AsciiDetailsMultipleSolidsAndWelding) {
  const std::string two =
      AsciiFacets(Facet("0 0 0", "1 0 0", "0 1 0")) + "  SOLID second\n" +
      Facet("1 0 0", "1 1 0", "0 1 0", "+0 0 1.0E0") + "endsolid second\n";
  const StlReadResult r = ParseStl(two, "two.stl");
  EXPECT_FALSE(r.binary);
  EXPECT_EQ(r.mesh.triangles.size(), 2u);
  EXPECT_EQ(r.mesh.vertices.size(), 4u);
  EXPECT_TRUE(r.warnings.empty());

  // Near-coincident vertices weld only with a tolerance.
  const std::string near = AsciiFacets(Facet("0 0 0", "1 0 0", "0 1 0") + Facet("1.0000001 0 0", "1 1 0", "0 1 0"));
  EXPECT_EQ(ParseStl(near, "near.stl").mesh.vertices.size(), 5u);
  StlReadOptions weld;
  weld.weld_tolerance_m = 1e-6;
  EXPECT_EQ(ParseStl(near, "near.stl", weld).mesh.vertices.size(), 4u);
}

TEST(Stl, EmptyTruncatedAndWrongCountAreErrors) {
  ExpectError<IoError>([] { ParseStl("", "e.stl"); }, {"e.stl", "empty"});
  ExpectError<IoError>([] { ParseStl("hello", "h.stl"); }, {"h.stl", "not an STL"});
  const std::string good = StlBytes(Probe(), true);
  ExpectError<IoError>([&] { ParseStl(good.substr(0, good.size() - 7), "cut.stl"); },
                       {"cut.stl", "truncated binary STL"});
  std::string fewer = good;
  SetU32(&fewer, 80, static_cast<std::uint32_t>(Probe().triangles.size() - 1));
  ExpectError<IoError>([&] { ParseStl(fewer, "count.stl"); }, {"count.stl", "wrong triangle count"});
  std::string zero = good.substr(0, 84);
  SetU32(&zero, 80, 0);
  ExpectError<IoError>([&] { ParseStl(zero, "zero.stl"); }, {"zero.stl", "no triangles"});

  const std::string ascii = StlBytes(Probe(), false);
  ExpectError<IoError>([&] { ParseStl(ascii.substr(0, ascii.size() / 2), "half.stl"); },
                       {"half.stl", "truncated ASCII STL"});
  ExpectError<IoError>([] { ParseStl("solid x\nendsolid x\n", "none.stl"); }, {"none.stl", "no triangles"});
  // Cut exactly after a facet: readable, with a warning.
  const std::string no_end = "solid t\n" + Facet("0 0 0", "1 0 0", "0 1 0");
  const StlReadResult r = ParseStl(no_end, "noend.stl");
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("endsolid"), std::string::npos);
}

TEST(Stl, MalformedAsciiAndNonFiniteCoordinates) {
  ExpectError<IoError>([] { ParseStl(AsciiFacets(Facet("0 0 0", "1 0 nan", "0 1 0")), "nan.stl"); },
                       {"nan.stl", "line 5", "non-finite"});
  ExpectError<IoError>([] { ParseStl(AsciiFacets(Facet("0 0 0", "inf 0 0", "0 1 0")), "inf.stl"); },
                       {"inf.stl", "non-finite"});
  ExpectError<IoError>([] { ParseStl(AsciiFacets(Facet("0 0 0", "1 0 x", "0 1 0")), "x.stl"); },
                       {"x.stl", "not a number", "'x'"});
  const std::string four = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                           "vertex 0 1 0\nvertex 1 1 0\nendloop\nendfacet\nendsolid\n";
  ExpectError<IoError>([&] { ParseStl(four, "four.stl"); }, {"four.stl", "more than 3 vertices"});
  ExpectError<IoError>([] { ParseStl("solid t\nfacett normal 0 0 1\n", "kw.stl"); },
                       {"kw.stl", "line 2", "expected 'facet' or 'endsolid'"});

  std::string binary = StlBytes(Probe(), true);
  SetF32(&binary, 84 + 50 * 3 + 12 + 4, std::numeric_limits<float>::quiet_NaN());
  ExpectError<IoError>([&] { ParseStl(binary, "bnan.stl"); }, {"bnan.stl", "facet 3", "non-finite"});
  SetF32(&binary, 84 + 50 * 3 + 12 + 4, std::numeric_limits<float>::infinity());
  ExpectError<IoError>([&] { ParseStl(binary, "binf.stl"); }, {"binf.stl", "non-finite"});
}

TEST(Stl, DegenerateAndDuplicateTrianglesAreDroppedWithWarnings) {
  const std::string body = Facet("0 0 0", "1 0 0", "0 1 0") +
                           Facet("0 0 0", "1 0 0", "2 0 0") +      // collinear
                           Facet("0 1 0", "0 1 0", "1 0 0") +      // repeated vertex
                           Facet("1 0 0", "0 1 0", "0 0 0") +      // same triangle, rotated
                           Facet("0 0 0", "0 1 0", "1 0 0", "0 0 -1");  // reversed winding
  const StlReadResult r = ParseStl(AsciiFacets(body), "dd.stl");
  EXPECT_EQ(r.mesh.triangles.size(), 1u);
  EXPECT_EQ(r.mesh.vertices.size(), 3u);  // (2,0,0) was used only by a dropped triangle
  EXPECT_EQ(r.dropped_degenerate, 2);
  EXPECT_EQ(r.dropped_duplicate, 2);
  ASSERT_EQ(r.warnings.size(), 2u);
  EXPECT_NE(r.warnings[0].find("dropped 2 degenerate"), std::string::npos);
  EXPECT_NE(r.warnings[1].find("dropped 2 duplicate"), std::string::npos);

  StlReadOptions keep;
  keep.drop_degenerate = false;
  EXPECT_EQ(ParseStl(AsciiFacets(body), "dd.stl", keep).mesh.triangles.size(), 3u);

  ExpectError<IoError>([] { ParseStl(AsciiFacets(Facet("0 0 0", "1 1 1", "2 2 2")), "flat.stl"); },
                       {"flat.stl", "no usable triangles"});
}

TEST(Stl, NonManifoldEdgesAreKeptWithAWarning) {
  const std::string body = Facet("0 0 0", "0 0 1", "1 0 0.5") + Facet("0 0 1", "0 0 0", "-1 0.1 0.5") +
                           Facet("0 0 0", "0 0 1", "0 1 0.5");
  const StlReadResult r = ParseStl(AsciiFacets(body), "nm.stl");
  EXPECT_EQ(r.mesh.triangles.size(), 3u);
  EXPECT_EQ(r.non_manifold_edges, 1);
  bool warned = false;
  for (const std::string& w : r.warnings) warned |= w.find("1 non-manifold edges") != std::string::npos;
  EXPECT_TRUE(warned);
  EXPECT_EQ(CountEdgeClasses(ClassifyEdges(r.mesh)).non_manifold, 1);
}

TEST(Stl, StoredNormalsAgainstTheWindingAreReported) {
  const StlReadResult r = ParseStl(AsciiFacets(Facet("0 0 0", "1 0 0", "0 1 0", "0 0 -1")), "n.stl");
  ASSERT_EQ(r.warnings.size(), 1u);
  EXPECT_NE(r.warnings[0].find("1 stored facet normals"), std::string::npos);
}

TEST(Stl, LimitsAreCheckedBeforeAllocating) {
  StlReadOptions tight;
  tight.max_triangles = 10;
  std::string huge(84, '\0');
  SetU32(&huge, 80, 1'000'000'000u);
  ExpectError<IoError>([&] { ParseStl(huge, "huge.stl", tight); }, {"huge.stl", "more than the limit 10"});
  ExpectError<IoError>([&] { ParseStl(huge, "huge.stl"); }, {"huge.stl", "more than the limit"});
  ExpectError<IoError>([&] { ParseStl(StlBytes(Probe(), false), "many.stl", tight); },
                       {"many.stl", "more than 10 triangles"});

  const fs::path dir = fs::temp_directory_path() / "semvis_stl_limits";
  CreateDirectories(dir);
  WriteStl(dir / "p.stl", Probe());
  StlReadOptions small_file;
  small_file.max_file_bytes = 1000;
  ExpectError<IoError>([&] { ReadStl(dir / "p.stl", small_file); }, {"p.stl", "too large"});
  ExpectError<IoError>([&] { ReadStl(dir / "missing.stl"); }, {"missing.stl", "no such file"});
  fs::remove_all(dir);

  StlReadOptions invalid;
  invalid.weld_tolerance_m = -1;
  EXPECT_FALSE(invalid.Check());
  EXPECT_THROW(ParseStl("solid", "o.stl", invalid), InvalidArgument);
  EXPECT_THROW(StlBytes(TriangleMesh{}), InvalidArgument);
}

// Seeds must parse; regression inputs (from the fuzzer) must either parse or throw one of
// our two input errors: never crash, hang or throw anything else.
TEST(Stl, FuzzCorpusAndRegressions) {
  StlReadOptions tight;
  tight.max_triangles = 10000;
  tight.max_file_bytes = 1 << 20;
  const fs::path root = fs::path(SEMVIS_SOURCE_DIR) / "fuzz";
  int seeds = 0, regressions = 0;
  for (const auto& entry : fs::directory_iterator(root / "corpus" / "stl")) {
    const std::string bytes = ReadFile(entry.path());
    EXPECT_NO_THROW(ParseStl(bytes, entry.path().string(), tight)) << entry.path();
    ++seeds;
  }
  for (const auto& entry : fs::directory_iterator(root / "regressions" / "stl")) {
    const std::string bytes = ReadFile(entry.path());
    try {
      const StlReadResult r = ParseStl(bytes, entry.path().string(), tight);
      EXPECT_FALSE(r.mesh.empty());
    } catch (const IoError&) {
    } catch (const InvalidArgument&) {
    }
    ++regressions;
  }
  EXPECT_GE(seeds, 4);
  EXPECT_GE(regressions, 1);
}

}  // namespace
}  // namespace semvis
