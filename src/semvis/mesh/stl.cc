#include "semvis/mesh/stl.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <system_error>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

constexpr std::size_t kHeaderBytes = 80;
constexpr std::size_t kBinaryPrefixBytes = 84;  // header + uint32 count
constexpr std::size_t kFacetBytes = 50;         // 12 float32 + uint16 attribute

// Triangle soup as parsed: three vertices per facet, plus the stored normal.
struct Soup {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3d> normals;
  bool saw_endsolid = true;
};

std::uint32_t ReadU32(const char* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  if constexpr (std::endian::native == std::endian::big) v = __builtin_bswap32(v);
  return v;
}

float ReadF32(const char* p) {
  const std::uint32_t bits = ReadU32(p);
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

void AppendU32(std::uint32_t v, std::string* out) {
  if constexpr (std::endian::native == std::endian::big) v = __builtin_bswap32(v);
  char b[4];
  std::memcpy(b, &v, 4);
  out->append(b, 4);
}

void AppendF32(float f, std::string* out) {
  std::uint32_t bits;
  std::memcpy(&bits, &f, 4);
  AppendU32(bits, out);
}

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

bool LooksLikeText(std::string_view bytes) {
  const std::size_t n = std::min<std::size_t>(bytes.size(), 4096);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(bytes[i]);
    if (!(IsSpace(static_cast<char>(c)) || (c >= 0x20 && c < 0x7f))) return false;
  }
  return true;
}

bool EqualsNoCase(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

bool StartsWithSolid(std::string_view bytes) {
  std::size_t i = 0;
  while (i < bytes.size() && IsSpace(bytes[i])) ++i;
  if (bytes.size() - i < 5 || !EqualsNoCase(bytes.substr(i, 5), "solid")) return false;
  return bytes.size() - i == 5 || IsSpace(bytes[i + 5]);
}

std::string Printable(std::string_view token) {
  std::string s(token.substr(0, 40));
  for (char& c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  }
  if (token.size() > 40) s += "...";
  return s;
}

std::string Trimmed(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && (IsSpace(s[b]) || s[b] == '\0')) ++b;
  while (e > b && (IsSpace(s[e - 1]) || s[e - 1] == '\0')) --e;
  return Printable(s.substr(b, std::min<std::size_t>(e - b, 200)));
}

// Whitespace tokenizer over ASCII STL with line numbers for messages.
class Tokenizer {
 public:
  Tokenizer(std::string_view bytes, std::string_view source) : bytes_(bytes), source_(source) {}

  bool AtEnd() {
    SkipSpace();
    return pos_ >= bytes_.size();
  }
  // The line of the next token.
  int NextLine() {
    SkipSpace();
    return line_;
  }

  // Empty at the end of the input.
  std::string_view Next() {
    SkipSpace();
    const std::size_t start = pos_;
    while (pos_ < bytes_.size() && !IsSpace(bytes_[pos_]) && bytes_[pos_] != '\0') ++pos_;
    return bytes_.substr(start, pos_ - start);
  }

  std::string RestOfLine() {
    const std::size_t start = pos_;
    while (pos_ < bytes_.size() && bytes_[pos_] != '\n') ++pos_;
    return Trimmed(bytes_.substr(start, pos_ - start));
  }

  void Expect(std::string_view keyword, std::size_t facet) {
    const int line = NextLine();
    const std::string_view token = Next();
    if (token.empty()) {
      SEMVIS_CHECK_IO(false, source_ << ": truncated ASCII STL: end of file in facet " << facet
                                     << " (line " << line << "), expected '" << keyword << "'");
    }
    SEMVIS_CHECK_IO(EqualsNoCase(token, keyword),
                    source_ << ": line " << line << ": expected '" << keyword << "' in facet "
                            << facet << ", found '" << Printable(token) << "'");
  }

  double Number(std::size_t facet, const char* what) {
    const int line = NextLine();
    std::string_view token = Next();
    SEMVIS_CHECK_IO(!token.empty(), source_ << ": truncated ASCII STL: end of file in facet "
                                            << facet << " (line " << line << "), expected "
                                            << what);
    std::string_view digits = token;
    if (digits.size() > 1 && digits[0] == '+') digits.remove_prefix(1);
    double value = 0;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    SEMVIS_CHECK_IO(ec == std::errc() && end == digits.data() + digits.size(),
                    source_ << ": line " << line << ": facet " << facet << ": " << what
                            << " is not a number: '" << Printable(token) << "'");
    return value;
  }

 private:
  void SkipSpace() {
    while (pos_ < bytes_.size() && (IsSpace(bytes_[pos_]) || bytes_[pos_] == '\0')) {
      if (bytes_[pos_] == '\n') ++line_;
      ++pos_;
    }
  }

  std::string_view bytes_;
  std::string_view source_;
  std::size_t pos_ = 0;
  int line_ = 1;
};

Soup ParseAscii(std::string_view bytes, std::string_view source, const StlReadOptions& options,
                std::string* name) {
  Soup soup;
  Tokenizer tok(bytes, source);
  std::size_t facet = 0;
  bool first_solid = true;
  while (!tok.AtEnd()) {
    const int line = tok.NextLine();
    const std::string_view solid = tok.Next();
    SEMVIS_CHECK_IO(EqualsNoCase(solid, "solid"),
                    source << ": line " << line << ": expected 'solid', found '"
                           << Printable(solid) << "'");
    const std::string solid_name = tok.RestOfLine();
    if (first_solid) *name = solid_name;
    first_solid = false;
    bool ended = false;
    while (!ended) {
      const int keyword_line = tok.NextLine();
      const std::string_view keyword = tok.Next();
      if (keyword.empty()) {
        soup.saw_endsolid = false;
        return soup;
      }
      if (EqualsNoCase(keyword, "endsolid")) {
        tok.RestOfLine();
        ended = true;
        continue;
      }
      SEMVIS_CHECK_IO(EqualsNoCase(keyword, "facet"),
                      source << ": line " << keyword_line
                             << ": expected 'facet' or 'endsolid', found '" << Printable(keyword)
                             << "'");
      SEMVIS_CHECK_IO(facet < options.max_triangles,
                      source << ": more than " << options.max_triangles
                             << " triangles (the limit max_triangles)");
      tok.Expect("normal", facet);
      Eigen::Vector3d normal;
      for (int k = 0; k < 3; ++k) normal[k] = tok.Number(facet, "a normal component");
      tok.Expect("outer", facet);
      tok.Expect("loop", facet);
      int count = 0;
      while (true) {
        const int vertex_line = tok.NextLine();
        const std::string_view v = tok.Next();
        SEMVIS_CHECK_IO(!v.empty(), source << ": truncated ASCII STL: end of file in facet "
                                           << facet << " (line " << vertex_line << ")");
        if (EqualsNoCase(v, "endloop")) break;
        SEMVIS_CHECK_IO(EqualsNoCase(v, "vertex"),
                        source << ": line " << vertex_line << ": expected 'vertex' or 'endloop' in facet "
                               << facet << ", found '" << Printable(v) << "'");
        SEMVIS_CHECK_IO(count < 3, source << ": line " << vertex_line << ": facet " << facet
                                          << " has more than 3 vertices");
        Eigen::Vector3d p;
        for (int k = 0; k < 3; ++k) p[k] = tok.Number(facet, "a vertex coordinate");
        SEMVIS_CHECK_IO(p.allFinite(), source << ": line " << vertex_line << ": facet " << facet
                                              << " has a non-finite (NaN or inf) vertex coordinate");
        soup.vertices.push_back(p);
        ++count;
      }
      SEMVIS_CHECK_IO(count == 3, source << ": facet " << facet << " has " << count
                                         << " vertices (expected 3)");
      tok.Expect("endfacet", facet);
      soup.normals.push_back(normal.allFinite() ? normal : Eigen::Vector3d::Zero());
      ++facet;
    }
  }
  return soup;
}

Soup ParseBinary(std::string_view bytes, std::string_view source, const StlReadOptions& options,
                 std::string* name) {
  SEMVIS_CHECK_IO(bytes.size() >= kBinaryPrefixBytes,
                  source << ": not an STL file: no 'solid' keyword (ASCII) and only "
                         << bytes.size() << " bytes, less than the 84-byte binary header");
  const std::uint64_t n = ReadU32(bytes.data() + kHeaderBytes);
  const std::uint64_t expected = kBinaryPrefixBytes + kFacetBytes * n;
  SEMVIS_CHECK_IO(n > 0, source << ": binary STL with no triangles (header count is 0)");
  SEMVIS_CHECK_IO(n <= options.max_triangles,
                  source << ": binary STL header says " << n << " triangles, more than the limit "
                         << options.max_triangles);
  SEMVIS_CHECK_IO(expected <= bytes.size(),
                  source << ": truncated binary STL: header says " << n << " triangles ("
                         << expected << " bytes) but the file has " << bytes.size() << " bytes");
  SEMVIS_CHECK_IO(expected == bytes.size(),
                  source << ": wrong triangle count in binary STL: header says " << n
                         << " triangles (" << expected << " bytes) but the file has "
                         << bytes.size() << " bytes");
  *name = Trimmed(bytes.substr(0, kHeaderBytes));
  Soup soup;
  soup.vertices.reserve(3 * n);
  soup.normals.reserve(n);
  const char* p = bytes.data() + kBinaryPrefixBytes;
  for (std::uint64_t f = 0; f < n; ++f, p += kFacetBytes) {
    Eigen::Vector3d normal(ReadF32(p), ReadF32(p + 4), ReadF32(p + 8));
    soup.normals.push_back(normal.allFinite() ? normal : Eigen::Vector3d::Zero());
    for (int k = 0; k < 3; ++k) {
      const char* q = p + 12 + 12 * k;
      const Eigen::Vector3d v(ReadF32(q), ReadF32(q + 4), ReadF32(q + 8));
      SEMVIS_CHECK_IO(v.allFinite(), source << ": binary STL facet " << f
                                            << " has a non-finite (NaN or inf) vertex coordinate");
      soup.vertices.push_back(v);
    }
  }
  return soup;
}

int CountNonManifoldEdges(const TriangleMesh& mesh) {
  std::vector<std::uint64_t> keys;
  keys.reserve(mesh.triangles.size() * 3);
  for (const Eigen::Vector3i& t : mesh.triangles) {
    for (int i = 0; i < 3; ++i) {
      const auto a = static_cast<std::uint64_t>(t[i]), b = static_cast<std::uint64_t>(t[(i + 1) % 3]);
      keys.push_back(std::min(a, b) << 32 | std::max(a, b));
    }
  }
  std::sort(keys.begin(), keys.end());
  int count = 0;
  for (std::size_t i = 0; i < keys.size();) {
    std::size_t j = i;
    while (j < keys.size() && keys[j] == keys[i]) ++j;
    if (j - i > 2) ++count;
    i = j;
  }
  return count;
}

StlReadResult Finish(Soup soup, std::string_view source, const StlReadOptions& options) {
  StlReadResult result;
  const std::size_t num_facets = soup.normals.size();
  SEMVIS_CHECK_IO(num_facets > 0, source << ": STL file has no triangles");
  TriangleMesh& mesh = result.mesh;
  mesh.vertices = std::move(soup.vertices);
  mesh.triangles.resize(num_facets);
  int flipped_normals = 0;
  for (std::size_t f = 0; f < num_facets; ++f) {
    const int i = static_cast<int>(3 * f);
    mesh.triangles[f] = Eigen::Vector3i(i, i + 1, i + 2);
    const Eigen::Vector3d winding = (mesh.vertices[i + 1] - mesh.vertices[i])
                                        .cross(mesh.vertices[i + 2] - mesh.vertices[i]);
    if (winding.dot(soup.normals[f]) < 0) ++flipped_normals;
  }
  WeldVertices(options.weld_tolerance_m, &mesh);

  // Degenerate: a repeated vertex after welding, or collinear up to rounding.
  std::vector<char> keep(num_facets, 1);
  for (std::size_t f = 0; f < num_facets && options.drop_degenerate; ++f) {
    const Eigen::Vector3i& t = mesh.triangles[f];
    const Eigen::Vector3d &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    const double longest2 =
        std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const bool repeated = t[0] == t[1] || t[1] == t[2] || t[2] == t[0];
    if (repeated || (b - a).cross(c - a).norm() <= 1e-12 * longest2) {
      keep[f] = 0;
      ++result.dropped_degenerate;
    }
  }
  // Duplicates: the same three vertices in any order; the first one stays.
  result.dropped_duplicate += MarkRepeatedTriangles(mesh, &keep);
  std::size_t kept = 0;
  for (std::size_t f = 0; f < num_facets; ++f) {
    if (keep[f]) mesh.triangles[kept++] = mesh.triangles[f];
  }
  mesh.triangles.resize(kept);
  SEMVIS_CHECK_IO(kept > 0, source << ": no usable triangles: all " << num_facets
                                   << " are degenerate (zero area) or duplicates");
  // Drop vertices that only dropped triangles used.
  std::vector<int> remap(mesh.vertices.size(), -1);
  std::vector<Eigen::Vector3d> vertices;
  for (Eigen::Vector3i& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      if (remap[t[k]] < 0) {
        remap[t[k]] = static_cast<int>(vertices.size());
        vertices.push_back(mesh.vertices[t[k]]);
      }
      t[k] = remap[t[k]];
    }
  }
  mesh.vertices = std::move(vertices);

  result.non_manifold_edges = CountNonManifoldEdges(mesh);
  const std::string src(source);
  if (result.dropped_degenerate > 0) {
    result.warnings.push_back(src + ": dropped " + std::to_string(result.dropped_degenerate) +
                              " degenerate (zero-area) triangles");
  }
  if (result.dropped_duplicate > 0) {
    result.warnings.push_back(src + ": dropped " + std::to_string(result.dropped_duplicate) +
                              " duplicate triangles");
  }
  if (result.non_manifold_edges > 0) {
    result.warnings.push_back(src + ": " + std::to_string(result.non_manifold_edges) +
                              " non-manifold edges (more than two triangles), kept and classified sharp");
  }
  if (flipped_normals > 0) {
    result.warnings.push_back(src + ": " + std::to_string(flipped_normals) +
                              " stored facet normals point against the winding; the winding is used");
  }
  if (!soup.saw_endsolid) {
    result.warnings.push_back(src + ": ASCII STL ends without 'endsolid' (truncated file?)");
  }
  return result;
}

std::string CleanName(const std::string& name) {
  std::string s = name.empty() ? std::string("semvis") : name;
  for (char& c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '_';
  }
  return s;
}

}  // namespace

bool StlReadOptions::Check() const {
  return std::isfinite(weld_tolerance_m) && weld_tolerance_m >= 0 && max_triangles > 0 &&
         max_triangles <= std::numeric_limits<std::uint32_t>::max() && max_file_bytes > 0;
}

StlReadResult ParseStl(std::string_view bytes, std::string_view source,
                       const StlReadOptions& options) {
  SEMVIS_CHECK(options.Check(), source << ": invalid StlReadOptions (weld tolerance "
                                       << options.weld_tolerance_m << ", max_triangles "
                                       << options.max_triangles << ")");
  SEMVIS_CHECK_IO(!bytes.empty(), source << ": empty file");
  SEMVIS_CHECK_IO(bytes.size() <= options.max_file_bytes,
                  source << ": too large (" << bytes.size() << " bytes, limit "
                         << options.max_file_bytes << ")");
  std::string name;
  const bool ascii_candidate = StartsWithSolid(bytes) && LooksLikeText(bytes);
  bool binary_consistent = false;
  if (bytes.size() >= kBinaryPrefixBytes) {
    const std::uint64_t n = ReadU32(bytes.data() + kHeaderBytes);
    binary_consistent = n > 0 && kBinaryPrefixBytes + kFacetBytes * n == bytes.size();
  }
  Soup soup;
  bool binary = !ascii_candidate;
  if (ascii_candidate && binary_consistent) {
    // A text-looking file whose size fits the binary layout (binary headers often begin
    // with "solid"): text that parses completely wins, otherwise it is binary.
    try {
      soup = ParseAscii(bytes, source, options, &name);
    } catch (const IoError&) {
      binary = true;
    }
  } else if (ascii_candidate) {
    soup = ParseAscii(bytes, source, options, &name);
  }
  if (binary) soup = ParseBinary(bytes, source, options, &name);
  StlReadResult result = Finish(std::move(soup), source, options);
  result.binary = binary;
  result.name = name;
  return result;
}

StlReadResult ReadStl(const std::filesystem::path& path, const StlReadOptions& options) {
  SEMVIS_CHECK(options.Check(), path.string() << ": invalid StlReadOptions");
  std::error_code ec;
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(path, ec), path.string() << ": no such file");
  const std::uint64_t size = std::filesystem::file_size(path, ec);
  SEMVIS_CHECK_IO(!ec, path.string() << ": cannot read size: " << ec.message());
  SEMVIS_CHECK_IO(size <= options.max_file_bytes,
                  path.string() << ": too large for an STL model (" << size << " bytes, limit "
                                << options.max_file_bytes << ")");
  const std::string bytes = ReadFile(path, static_cast<std::size_t>(options.max_file_bytes));
  return ParseStl(bytes, path.string(), options);
}

std::string StlBytes(const TriangleMesh& mesh, bool binary, const std::string& name) {
  SEMVIS_CHECK(!mesh.empty(), "WriteStl: the mesh '" << name << "' has no triangles");
  SEMVIS_CHECK(mesh.triangles.size() <= std::numeric_limits<std::uint32_t>::max(),
               "WriteStl: too many triangles for STL: " << mesh.triangles.size());
  const int nv = static_cast<int>(mesh.vertices.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    SEMVIS_CHECK(mesh.triangles[t].minCoeff() >= 0 && mesh.triangles[t].maxCoeff() < nv,
                 "WriteStl: triangle " << t << " indexes a vertex outside 0.." << nv - 1);
  }
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    SEMVIS_CHECK(mesh.vertices[i].allFinite(), "WriteStl: vertex " << i << " is not finite");
  }
  const std::string clean = CleanName(name);
  std::string out;
  if (binary) {
    out.reserve(kBinaryPrefixBytes + kFacetBytes * mesh.triangles.size());
    // Not beginning with "solid", so that naive readers do not take it for ASCII.
    std::string header = "semvis binary STL: " + clean;
    header.resize(kHeaderBytes, '\0');
    out += header;
    AppendU32(static_cast<std::uint32_t>(mesh.triangles.size()), &out);
    for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
      const Eigen::Vector3d n = TriangleNormal(mesh, t);
      for (int k = 0; k < 3; ++k) AppendF32(static_cast<float>(n[k]), &out);
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d& v = mesh.vertices[mesh.triangles[t][i]];
        for (int k = 0; k < 3; ++k) AppendF32(static_cast<float>(v[k]), &out);
      }
      out.append(2, '\0');
    }
    return out;
  }
  out.reserve(64 + 260 * mesh.triangles.size());
  out += "solid " + clean + "\n";
  char line[256];
  for (int t = 0; t < static_cast<int>(mesh.triangles.size()); ++t) {
    const Eigen::Vector3d n = TriangleNormal(mesh, t);
    std::snprintf(line, sizeof line, "  facet normal %.9g %.9g %.9g\n    outer loop\n", n.x(),
                  n.y(), n.z());
    out += line;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d& v = mesh.vertices[mesh.triangles[t][i]];
      std::snprintf(line, sizeof line, "      vertex %.17g %.17g %.17g\n", v.x(), v.y(), v.z());
      out += line;
    }
    out += "    endloop\n  endfacet\n";
  }
  out += "endsolid " + clean + "\n";
  return out;
}

void WriteStl(const std::filesystem::path& path, const TriangleMesh& mesh, bool binary,
              const std::string& name) {
  WriteFileAtomic(path, StlBytes(mesh, binary, name));
}

}  // namespace semvis
