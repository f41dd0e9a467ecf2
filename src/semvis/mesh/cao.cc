#include "semvis/mesh/cao.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <exception>
#include <system_error>
#include <utility>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;

constexpr double kMaxCoordinate = 1e6;  // metres

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v' || c == '\0';
}

std::string Printable(std::string_view token) {
  std::string s(token.substr(0, 40));
  for (char& c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
  }
  if (token.size() > 40) s += "...";
  return s;
}

// One record: the whitespace-separated tokens of a line that is neither blank nor a comment.
struct Record {
  std::vector<std::string_view> tokens;
  std::string_view text;  // the whole line
  int line = 0;
};

class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}

  // The next record; false at the end of the text.
  bool Next(Record* record) {
    while (pos_ < text_.size()) {
      const std::size_t end = std::min(text_.find('\n', pos_), text_.size());
      const std::string_view line = text_.substr(pos_, end - pos_);
      pos_ = end + 1;
      ++line_;
      std::size_t first = 0;
      while (first < line.size() && IsSpace(line[first])) ++first;
      if (first == line.size() || line[first] == '#') continue;
      record->tokens.clear();
      record->text = line;
      record->line = line_;
      for (std::size_t i = first; i < line.size();) {
        while (i < line.size() && IsSpace(line[i])) ++i;
        const std::size_t start = i;
        while (i < line.size() && !IsSpace(line[i])) ++i;
        if (i > start) record->tokens.push_back(line.substr(start, i - start));
      }
      return true;
    }
    return false;
  }
  int line() const { return line_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int line_ = 0;
};

struct Segment {
  int a = 0, b = 0;  // local point indices
};

class Parser {
 public:
  Parser(const CaoReadOptions& options, CaoReadResult* result) : options_(options), result_(result) {}

  // `stack`: the files being read (for cycles), innermost last.
  void ParseFile(std::string_view text, const std::string& source, const fs::path& base_dir,
                 std::vector<fs::path>* stack) {
    LineReader reader(text);
    Record r;
    SEMVIS_CHECK_IO(reader.Next(&r), source << ": empty .cao file (expected the version line V1)");
    const std::string_view version = r.tokens[0];
    SEMVIS_CHECK_IO(version.size() >= 2 && (version[0] == 'V' || version[0] == 'v'),
                    Where(source, r.line) << ": expected the version line V1, found '" << Printable(version)
                                          << "'");
    SEMVIS_CHECK_IO(version.substr(1) == "1", Where(source, r.line) << ": unsupported .cao version '"
                                                                    << Printable(version)
                                                                    << "' (only V1 is read)");

    SEMVIS_CHECK_IO(reader.Next(&r), source << ": ends after the version line (expected the number of points)");
    bool loaded = false;
    while (!r.tokens.empty() && (r.tokens[0].starts_with("load") || r.tokens[0].starts_with("Load"))) {
      Load(r, source, base_dir, stack);
      loaded = true;
      SEMVIS_CHECK_IO(reader.Next(&r), source << ": ends after its load() lines (expected the number of points)");
    }

    // Points.
    const std::size_t num_points = Count(r, source, "points", options_.max_points);
    SEMVIS_CHECK_IO(num_points > 0 || loaded,
                    Where(source, r.line) << ": no points (and no load() of another file)");
    const int offset = static_cast<int>(vertices_.size());
    for (std::size_t k = 0; k < num_points; ++k) {
      NextOrFail(&reader, &r, source, "points", num_points, k);
      SEMVIS_CHECK_IO(r.tokens.size() >= 3, Where(source, r.line) << ": point " << k << ": expected x y z, found "
                                                                  << r.tokens.size() << " token(s)");
      Eigen::Vector3d p;
      for (int c = 0; c < 3; ++c) p[c] = Number(r.tokens[c], source, r.line, "point", k);
      // Beyond 1000 km the file's unit is wrong, and products of such coordinates could
      // overflow in the triangulation.
      SEMVIS_CHECK_IO(p.cwiseAbs().maxCoeff() <= kMaxCoordinate,
                      Where(source, r.line) << ": point " << k << ": coordinate beyond " << kMaxCoordinate
                                            << " m (metres expected)");
      vertices_.push_back(p);
    }

    // Segments.
    SEMVIS_CHECK_IO(reader.Next(&r), source << ": ends after the points (expected the number of lines)");
    const std::size_t num_segments = Count(r, source, "lines", options_.max_records);
    std::vector<Segment> segments;
    std::vector<char> segment_used;
    for (std::size_t k = 0; k < num_segments; ++k) {
      NextOrFail(&reader, &r, source, "lines", num_segments, k);
      SEMVIS_CHECK_IO(r.tokens.size() >= 2, Where(source, r.line) << ": line " << k
                                                                  << ": expected two point indices, found "
                                                                  << r.tokens.size() << " token(s)");
      Segment s;
      s.a = Index(r.tokens[0], num_points, source, r.line, "line", k, "point");
      s.b = Index(r.tokens[1], num_points, source, r.line, "line", k, "point");
      segments.push_back(s);
      segment_used.push_back(0);
    }

    // Faces from segments.
    SEMVIS_CHECK_IO(reader.Next(&r), source << ": ends after the lines (expected the number of faces from lines)");
    const std::size_t num_line_faces = Count(r, source, "faces from lines", options_.max_records);
    std::vector<int> ids, loop;
    for (std::size_t k = 0; k < num_line_faces; ++k) {
      NextOrFail(&reader, &r, source, "faces from lines", num_line_faces, k);
      const std::size_t n = FaceSize(r, source, "face from lines", k);
      ids.clear();
      for (std::size_t i = 0; i < n; ++i) {
        ids.push_back(Index(r.tokens[1 + i], num_segments, source, r.line, "face from lines", k, "line"));
        segment_used[ids.back()] = 1;
      }
      if (n < 3) {
        ++result_->skipped_segments;
        Warn(Where(source, r.line) + ": face from " + std::to_string(n) +
             " line(s) skipped (a mesh has no bare lines)");
        continue;
      }
      ChainLoop(segments, ids, source, r.line, k, &loop);
      AddFace(loop, offset, FaceName(r, n, source), source, r.line, "face from lines", k);
    }
    int standalone = 0;
    for (char used : segment_used) standalone += used ? 0 : 1;
    if (standalone > 0) {
      result_->skipped_segments += standalone;
      Warn(source + ": " + std::to_string(standalone) +
           " line(s) in no face skipped (a mesh has no bare lines)");
    }

    // Faces from points.
    SEMVIS_CHECK_IO(reader.Next(&r),
                    source << ": ends after the faces from lines (expected the number of faces from points)");
    const std::size_t num_point_faces = Count(r, source, "faces from points", options_.max_records);
    for (std::size_t k = 0; k < num_point_faces; ++k) {
      NextOrFail(&reader, &r, source, "faces from points", num_point_faces, k);
      const std::size_t n = FaceSize(r, source, "face from points", k);
      ids.clear();
      for (std::size_t i = 0; i < n; ++i) {
        ids.push_back(Index(r.tokens[1 + i], num_points, source, r.line, "face from points", k, "point"));
      }
      if (n < 3) {
        ++(n == 2 ? result_->skipped_segments : result_->skipped_faces);
        Warn(Where(source, r.line) + ": face of " + std::to_string(n) + " point(s) skipped");
        continue;
      }
      AddFace(ids, offset, FaceName(r, n, source), source, r.line, "face from points", k);
    }

    // Cylinders and circles: optional sections, checked, then skipped.
    if (!reader.Next(&r)) return;
    const std::size_t num_cylinders = Count(r, source, "cylinders", options_.max_records);
    for (std::size_t k = 0; k < num_cylinders; ++k) {
      NextOrFail(&reader, &r, source, "cylinders", num_cylinders, k);
      SEMVIS_CHECK_IO(r.tokens.size() >= 3, Where(source, r.line) << ": cylinder " << k
                                                                  << ": expected two point indices and a radius");
      Index(r.tokens[0], num_points, source, r.line, "cylinder", k, "point");
      Index(r.tokens[1], num_points, source, r.line, "cylinder", k, "point");
      const double radius = Number(r.tokens[2], source, r.line, "cylinder", k);
      SEMVIS_CHECK_IO(radius > 0, Where(source, r.line) << ": cylinder " << k << ": radius must be positive, got "
                                                        << radius);
    }
    if (num_cylinders > 0) {
      result_->skipped_cylinders += static_cast<int>(num_cylinders);
      Warn(source + ": " + std::to_string(num_cylinders) +
           " cylinder(s) skipped (not supported: only polygon faces become mesh triangles)");
    }
    if (!reader.Next(&r)) return;
    const std::size_t num_circles = Count(r, source, "circles", options_.max_records);
    for (std::size_t k = 0; k < num_circles; ++k) {
      NextOrFail(&reader, &r, source, "circles", num_circles, k);
      SEMVIS_CHECK_IO(r.tokens.size() >= 4, Where(source, r.line) << ": circle " << k
                                                                  << ": expected a radius and three point indices");
      const double radius = Number(r.tokens[0], source, r.line, "circle", k);
      SEMVIS_CHECK_IO(radius > 0, Where(source, r.line) << ": circle " << k << ": radius must be positive, got "
                                                        << radius);
      for (int i = 1; i <= 3; ++i) Index(r.tokens[i], num_points, source, r.line, "circle", k, "point");
    }
    if (num_circles > 0) {
      result_->skipped_circles += static_cast<int>(num_circles);
      Warn(source + ": " + std::to_string(num_circles) +
           " circle(s) skipped (not supported: only polygon faces become mesh triangles)");
    }
    if (reader.Next(&r)) Warn(Where(source, r.line) + ": text after the circles section ignored");
  }

  // Welds, drops degenerate and repeated triangles and unused points.
  void Finish(std::string_view source) {
    TriangleMesh& mesh = result_->mesh;
    mesh.vertices = std::move(vertices_);
    mesh.triangles = std::move(triangles_);
    SEMVIS_CHECK_IO(!mesh.triangles.empty(),
                    source << ": no polygon face to track (" << result_->skipped_segments << " segment(s), "
                           << result_->skipped_cylinders << " cylinder(s), " << result_->skipped_circles
                           << " circle(s) and " << result_->skipped_faces << " empty face(s) skipped)");
    WeldVertices(0.0, &mesh);
    std::vector<char> keep(mesh.triangles.size(), 1);
    int degenerate = 0;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      const Eigen::Vector3i& v = mesh.triangles[t];
      if (v[0] == v[1] || v[1] == v[2] || v[2] == v[0]) {
        keep[t] = 0;
        ++degenerate;
      }
    }
    // A face listed twice, or once per side of a thin wall, would give non-manifold edges
    // whose diagonals ClassifyEdges calls sharp; keep the first copy.
    const int repeated = MarkRepeatedTriangles(mesh, &keep);
    std::size_t kept = 0;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      if (!keep[t]) continue;
      triangle_face_[kept] = triangle_face_[t];
      mesh.triangles[kept++] = mesh.triangles[t];
    }
    mesh.triangles.resize(kept);
    triangle_face_.resize(kept);
    result_->triangle_face = std::move(triangle_face_);
    SEMVIS_CHECK_IO(kept > 0, source << ": no usable triangle: every face is degenerate or repeated");
    if (degenerate > 0) {
      Warn(std::string(source) + ": " + std::to_string(degenerate) +
           " triangle(s) with a repeated point dropped (faces that list one position twice)");
    }
    if (repeated > 0) {
      Warn(std::string(source) + ": " + std::to_string(repeated) +
           " repeated triangle(s) dropped (a face listed twice or once per side)");
    }
    WeldVertices(0.0, &mesh);  // again, for what it also does: drop the points no triangle uses
  }

 private:
  static std::string Where(const std::string& source, int line) { return source + ":" + std::to_string(line); }

  void Warn(std::string message) { result_->warnings.push_back(std::move(message)); }

  static void NextOrFail(LineReader* reader, Record* r, const std::string& source, const char* section,
                         std::size_t count, std::size_t k) {
    SEMVIS_CHECK_IO(reader->Next(r), source << ":" << reader->line() << ": expected " << count << " " << section
                                            << ", the file ends after " << k);
  }

  static std::size_t Count(const Record& r, const std::string& source, const char* section, std::size_t limit) {
    const std::string_view token = r.tokens[0];
    long long value = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
    SEMVIS_CHECK_IO(ec == std::errc() && end == token.data() + token.size() && value >= 0,
                    Where(source, r.line) << ": expected the number of " << section << ", found '" << Printable(token)
                                          << "'");
    SEMVIS_CHECK_IO(static_cast<unsigned long long>(value) <= limit,
                    Where(source, r.line) << ": " << value << " " << section << ", more than the limit " << limit);
    return static_cast<std::size_t>(value);
  }

  static double Number(std::string_view token, const std::string& source, int line, const char* what,
                       std::size_t k) {
    std::string_view digits = token;
    if (digits.size() > 1 && digits[0] == '+') digits.remove_prefix(1);
    double value = 0;
    const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
    SEMVIS_CHECK_IO(ec == std::errc() && end == digits.data() + digits.size() && std::isfinite(value),
                    Where(source, line) << ": " << what << " " << k << ": '" << Printable(token)
                                        << "' is not a finite number");
    return value;
  }

  static int Index(std::string_view token, std::size_t count, const std::string& source, int line,
                   const char* what, std::size_t k, const char* of) {
    long long value = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
    SEMVIS_CHECK_IO(ec == std::errc() && end == token.data() + token.size(),
                    Where(source, line) << ": " << what << " " << k << ": '" << Printable(token)
                                        << "' is not a " << of << " index");
    SEMVIS_CHECK_IO(value >= 0 && static_cast<unsigned long long>(value) < count,
                    Where(source, line) << ": " << what << " " << k << ": " << of << " index " << value
                                        << " out of range (the file has " << count << " " << of << "s)");
    return static_cast<int>(value);
  }

  // The `name=` after a face's n indices (quotes stripped), else "file:line".
  static std::string FaceName(const Record& r, std::size_t n, const std::string& source) {
    for (std::size_t i = n + 1; i < r.tokens.size(); ++i) {
      std::string_view t = r.tokens[i];
      if (!t.starts_with("name=")) continue;
      t.remove_prefix(5);
      if (t.size() >= 2 && t.front() == '"' && t.back() == '"') t = t.substr(1, t.size() - 2);
      if (!t.empty()) return Printable(t);
    }
    return Where(source, r.line);
  }

  // A face record's size n, checked against its tokens and the limit.
  std::size_t FaceSize(const Record& r, const std::string& source, const char* what, std::size_t k) const {
    const std::string_view token = r.tokens[0];
    long long n = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), n);
    SEMVIS_CHECK_IO(ec == std::errc() && end == token.data() + token.size() && n >= 0,
                    Where(source, r.line) << ": " << what << " " << k << ": expected its number of indices, found '"
                                          << Printable(token) << "'");
    SEMVIS_CHECK_IO(static_cast<unsigned long long>(n) <= options_.max_face_points,
                    Where(source, r.line) << ": " << what << " " << k << ": " << n
                                          << " indices, more than the limit " << options_.max_face_points);
    SEMVIS_CHECK_IO(r.tokens.size() >= static_cast<std::size_t>(n) + 1,
                    Where(source, r.line) << ": " << what << " " << k << ": declares " << n << " indices but the line has "
                                          << r.tokens.size() - 1);
    return static_cast<std::size_t>(n);
  }

  // The points of a face given by segments, in loop order from the first segment's start.
  static void ChainLoop(const std::vector<Segment>& segments, const std::vector<int>& ids, const std::string& source,
                        int line, std::size_t k, std::vector<int>* loop) {
    const std::size_t n = ids.size();
    std::vector<char> taken(n, 0);
    loop->assign({segments[ids[0]].a, segments[ids[0]].b});
    taken[0] = 1;
    for (std::size_t step = 1; step < n; ++step) {
      const int tail = loop->back();
      std::size_t found = n;
      for (std::size_t j = 0; j < n && found == n; ++j) {
        if (!taken[j] && (segments[ids[j]].a == tail || segments[ids[j]].b == tail)) found = j;
      }
      SEMVIS_CHECK_IO(found < n, Where(source, line) << ": face from lines " << k
                                                     << ": its lines do not form one closed loop (none continues from point "
                                                     << tail << ")");
      taken[found] = 1;
      const Segment& s = segments[ids[found]];
      loop->push_back(s.a == tail ? s.b : s.a);
    }
    SEMVIS_CHECK_IO(loop->back() == loop->front(), Where(source, line)
                                                       << ": face from lines " << k
                                                       << ": its lines do not close (the loop ends at point "
                                                       << loop->back() << ", not at " << loop->front() << ")");
    loop->pop_back();
  }

  // Triangulates one face (local point indices) in the plane of its Newell normal.
  void AddFace(const std::vector<int>& local, int offset, std::string name, const std::string& source, int line,
               const char* what, std::size_t k) {
    const std::size_t n = local.size();
    Eigen::Vector3d normal = Eigen::Vector3d::Zero(), centre = Eigen::Vector3d::Zero();
    Eigen::Vector3d lo = vertices_[offset + local[0]], hi = lo;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& p = vertices_[offset + local[i]];
      const Eigen::Vector3d& q = vertices_[offset + local[(i + 1) % n]];
      normal += p.cross(q);  // Newell: twice the vector area
      centre += p;
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    centre /= static_cast<double>(n);
    const double size = (hi - lo).norm();
    if (!(normal.norm() > 1e-12 * size * size)) {
      ++result_->skipped_faces;
      Warn(Where(source, line) + ": " + what + " " + std::to_string(k) + ": zero area, skipped");
      return;
    }
    normal.normalize();
    double off_plane = 0;
    for (int i : local) off_plane = std::max(off_plane, std::abs((vertices_[offset + i] - centre).dot(normal)));
    if (off_plane > 0.01 * size) {
      Warn(Where(source, line) + ": " + what + " " + std::to_string(k) + ": not planar (a point lies " +
           std::to_string(off_plane) + " m off its plane), triangulated as projected");
    }
    // (u, v, normal) right-handed, so the face's counter-clockwise turn about its normal is
    // counter-clockwise in (u, v) and TriangulatePolygon keeps the winding.
    Eigen::Vector3d axis = Eigen::Vector3d::Zero();
    Eigen::Index smallest = 0;
    normal.cwiseAbs().minCoeff(&smallest);
    axis[smallest] = 1;
    const Eigen::Vector3d u = axis.cross(normal).normalized();
    const Eigen::Vector3d v = normal.cross(u);
    std::vector<Eigen::Vector2d> flat(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d d = vertices_[offset + local[i]] - centre;
      flat[i] = Eigen::Vector2d(d.dot(u), d.dot(v));
    }
    std::vector<Eigen::Vector3i> triangles;
    try {
      triangles = TriangulatePolygon(flat);
    } catch (const std::exception& e) {
      SEMVIS_CHECK_IO(false, Where(source, line) << ": " << what << " " << k << ": cannot triangulate: "
                                                 << WithoutLocation(e.what()));
    }
    SEMVIS_CHECK_IO(triangles_.size() + triangles.size() <= options_.max_triangles,
                    Where(source, line) << ": more than " << options_.max_triangles
                                        << " triangles (the limit max_triangles)");
    for (const Eigen::Vector3i& t : triangles) {
      triangles_.emplace_back(offset + local[t[0]], offset + local[t[1]], offset + local[t[2]]);
      triangle_face_.push_back(static_cast<int>(result_->face_names.size()));
    }
    result_->face_names.push_back(std::move(name));
    ++result_->faces;
  }

  void Load(const Record& r, const std::string& source, const fs::path& base_dir, std::vector<fs::path>* stack) {
    // load("path"), spaces allowed around the parentheses.
    const std::string_view text = r.text;
    const std::size_t open = text.find('(');
    const std::size_t q0 = text.find('"', open == std::string_view::npos ? 0 : open);
    const std::size_t q1 = q0 == std::string_view::npos ? q0 : text.find('"', q0 + 1);
    const std::size_t close = q1 == std::string_view::npos ? q1 : text.find(')', q1);
    SEMVIS_CHECK_IO(open != std::string_view::npos && q0 != std::string_view::npos &&
                        q1 != std::string_view::npos && close != std::string_view::npos && q1 > q0 + 1,
                    Where(source, r.line) << ": expected load(\"file.cao\"), found '" << Printable(text) << "'");
    const fs::path name(std::string(text.substr(q0 + 1, q1 - q0 - 1)));
    const fs::path path = name.is_absolute() ? name : base_dir / name;
    std::error_code ec;
    fs::path canonical = fs::weakly_canonical(path, ec);
    if (ec) canonical = path.lexically_normal();
    if (std::find(stack->begin(), stack->end(), canonical) != stack->end()) {
      Warn(Where(source, r.line) + ": load(\"" + name.string() + "\") skipped: it is already being read (a cycle)");
      return;
    }
    SEMVIS_CHECK_IO(static_cast<int>(stack->size()) <= options_.max_load_depth,
                    Where(source, r.line) << ": load() nested deeper than " << options_.max_load_depth);
    SEMVIS_CHECK_IO(static_cast<int>(result_->files.size()) < options_.max_files,
                    Where(source, r.line) << ": more than " << options_.max_files << " files loaded");
    result_->files.push_back(path);
    std::string text_of_file;
    try {
      text_of_file = ReadFile(path, options_.max_file_bytes);
    } catch (const IoError& e) {
      SEMVIS_CHECK_IO(false, Where(source, r.line) << ": load(\"" << name.string() << "\"): "
                                                   << WithoutLocation(e.what()));
    }
    stack->push_back(canonical);
    ParseFile(text_of_file, path.string(), path.parent_path(), stack);
    stack->pop_back();
  }

  const CaoReadOptions& options_;
  CaoReadResult* result_;
  std::vector<Eigen::Vector3d> vertices_;
  std::vector<Eigen::Vector3i> triangles_;
  std::vector<int> triangle_face_;
};

}  // namespace

bool CaoReadOptions::Check() const {
  return max_points > 0 && max_records > 0 && max_face_points >= 3 && max_triangles > 0 && max_file_bytes > 0 &&
         max_load_depth >= 0 && max_files > 0;
}

CaoReadResult ParseCao(std::string_view text, std::string_view source, const std::filesystem::path& base_dir,
                       const CaoReadOptions& options) {
  SEMVIS_CHECK(options.Check(), "CaoReadOptions: every limit must be positive (max_face_points >= 3)");
  CaoReadResult result;
  Parser parser(options, &result);
  std::vector<fs::path> stack;
  parser.ParseFile(text, std::string(source), base_dir, &stack);
  parser.Finish(source);
  return result;
}

CaoReadResult ReadCao(const std::filesystem::path& path, const CaoReadOptions& options) {
  SEMVIS_CHECK(options.Check(), "CaoReadOptions: every limit must be positive (max_face_points >= 3)");
  const std::string text = ReadFile(path, options.max_file_bytes);
  CaoReadResult result;
  result.files.push_back(path);
  Parser parser(options, &result);
  std::error_code ec;
  fs::path canonical = fs::weakly_canonical(path, ec);
  if (ec) canonical = path.lexically_normal();
  std::vector<fs::path> stack = {canonical};
  parser.ParseFile(text, path.string(), path.parent_path(), &stack);
  parser.Finish(path.string());
  return result;
}

bool IsCaoPath(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return ext == ".cao";
}

}  // namespace semvis
