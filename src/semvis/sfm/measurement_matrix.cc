#include "semvis/sfm/measurement_matrix.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <string_view>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/sfm/affine_camera.h"

namespace semvis {

long MeasurementMatrix::Observed() const {
  long count = 0;
  for (Eigen::Index i = 0; i < w.size(); ++i) count += w.data()[i] != 0.0;
  return count;
}

double MeasurementMatrix::MissingFraction() const {
  if (w.size() == 0) return 0.0;
  return 1.0 - static_cast<double>(Observed()) / static_cast<double>(w.size());
}

bool MeasurementMatrix::Complete() const { return w.size() > 0 && Observed() == w.size(); }

void CheckMeasurementMatrix(const MeasurementMatrix& data, bool require_frame_pairs) {
  SEMVIS_CHECK(data.m.rows() > 0 && data.m.cols() > 0, "measurement matrix is empty");
  SEMVIS_CHECK(data.m.rows() == data.w.rows() && data.m.cols() == data.w.cols(),
               "mask is " << data.w.rows() << " x " << data.w.cols()
                          << " but the measurement matrix is " << data.m.rows() << " x "
                          << data.m.cols());
  for (Eigen::Index j = 0; j < data.w.cols(); ++j) {
    for (Eigen::Index i = 0; i < data.w.rows(); ++i) {
      const double wij = data.w(i, j);
      SEMVIS_CHECK(wij == 0.0 || wij == 1.0, "mask entry (row " << i + 1 << ", column " << j + 1
                                                                 << ") is " << wij
                                                                 << ", expected 0 or 1");
      SEMVIS_CHECK(wij == 0.0 || std::isfinite(data.m(i, j)),
                   "observed entry (row " << i + 1 << ", column " << j + 1
                                          << ") is not finite: " << data.m(i, j));
    }
  }
  if (!require_frame_pairs) return;
  SEMVIS_CHECK(data.m.rows() % 2 == 0,
               "measurement matrix has " << data.m.rows() << " rows, expected two per frame");
  for (Eigen::Index j = 0; j < data.w.cols(); ++j) {
    for (Eigen::Index f = 0; f < data.w.rows() / 2; ++f) {
      SEMVIS_CHECK(data.w(2 * f, j) == data.w(2 * f + 1, j),
                   "mask rows " << 2 * f + 1 << " and " << 2 * f + 2 << " (frame " << f + 1
                                << ") disagree in column " << j + 1);
    }
  }
}

namespace {

// A token for a message: at most 24 characters, bytes outside printable ASCII as \xNN, so a
// binary file is never echoed to the terminal.
std::string Printable(std::string_view token) {
  std::string out;
  char hex[8];
  for (std::size_t i = 0; i < token.size() && i < 24; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      std::snprintf(hex, sizeof(hex), "\\x%02x", c);
      out += hex;
    }
  }
  if (token.size() > 24) out += "...";
  return out;
}

bool IsSeparator(char c) { return c == ' ' || c == '\t' || c == '\r' || c == ','; }

}  // namespace

Eigen::MatrixXd ParseMatrixText(std::string_view text, std::string_view source) {
  SEMVIS_CHECK(text.size() <= kMaxMatrixTextBytes,
               source << ": " << text.size() << " bytes, more than the limit of "
                      << kMaxMatrixTextBytes << " for a matrix text file");
  std::vector<double> values;
  Eigen::Index cols = -1;
  Eigen::Index rows = 0;
  std::size_t pos = 0;
  int line_number = 0;
  std::string line;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    line.assign(text, pos, end - pos);
    pos = end + 1;
    ++line_number;
    // strtod stops at a NUL byte, which would silently cut the line short.
    SEMVIS_CHECK(line.find('\0') == std::string::npos,
                 source << ":" << line_number << ": not a text file (NUL byte)");
    const std::size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const char* p = line.c_str();
    Eigen::Index count = 0;
    while (true) {
      while (IsSeparator(*p)) ++p;
      if (*p == '\0') break;
      char* next = nullptr;
      errno = 0;
      const double value = std::strtod(p, &next);
      const bool delimited = next != p && (*next == '\0' || IsSeparator(*next));
      if (!delimited || (errno == ERANGE && std::isinf(value))) {
        const char* stop = p;
        while (*stop && !IsSeparator(*stop)) ++stop;
        SEMVIS_CHECK(false, source << ":" << line_number << ": not a number: '"
                                   << Printable(std::string_view(p, stop - p)) << "'");
      }
      values.push_back(value);
      ++count;
      p = next;
    }
    SEMVIS_CHECK(count > 0, source << ":" << line_number << ": a row without values");
    if (cols < 0) cols = count;
    SEMVIS_CHECK(count == cols, source << ":" << line_number << ": " << count
                                       << " values, expected " << cols
                                       << " as on the first row");
    ++rows;
  }
  SEMVIS_CHECK(rows > 0, source << ": no matrix rows");
  Eigen::MatrixXd matrix(rows, cols);
  for (Eigen::Index i = 0; i < rows; ++i) {
    for (Eigen::Index j = 0; j < cols; ++j) matrix(i, j) = values[i * cols + j];
  }
  return matrix;
}

Eigen::MatrixXd ReadMatrixText(const std::filesystem::path& path) {
  return ParseMatrixText(ReadFile(path, kMaxMatrixTextBytes), path.string());
}

void WriteMatrixText(const std::filesystem::path& path, const Eigen::MatrixXd& matrix) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    char buffer[32];
    for (Eigen::Index i = 0; i < matrix.rows(); ++i) {
      for (Eigen::Index j = 0; j < matrix.cols(); ++j) {
        std::snprintf(buffer, sizeof(buffer), "%.17g", matrix(i, j));
        if (j) out << ' ';
        out << buffer;
      }
      out << '\n';
    }
  });
}

MeasurementMatrix ReadMeasurementMatrix(const std::filesystem::path& m_path,
                                        const std::filesystem::path& w_path,
                                        bool require_frame_pairs) {
  MeasurementMatrix data;
  data.m = ReadMatrixText(m_path);
  data.w = ReadMatrixText(w_path);
  try {
    CheckMeasurementMatrix(data, require_frame_pairs);
  } catch (const InvalidArgument& e) {
    // Name both files: the problem may sit in either.
    const std::string what = e.what();
    const std::size_t at = what.find(": ");
    SEMVIS_CHECK(false, m_path.string() << " with mask " << w_path.string() << ": "
                                        << (at == std::string::npos ? what : what.substr(at + 2)));
  }
  return data;
}

bool SyntheticSeriesOptions::Check() const {
  return frames >= 2 && points >= 1 && extent_px > 0.0 && std::isfinite(total_angle_rad) &&
         std::isfinite(axis_tilt_rad) && scale_jitter >= 0.0 && scale_jitter < 0.5 &&
         translation_px >= 0.0 && missing_fraction >= 0.0 && missing_fraction < 1.0 &&
         min_track_frames >= 1 && min_track_frames <= frames && noise_px >= 0.0;
}

SyntheticSeries MakeSyntheticRotationSeries(const SyntheticSeriesOptions& options) {
  SEMVIS_CHECK(options.Check(), "invalid SyntheticSeriesOptions (frames " << options.frames
                                    << ", points " << options.points << ", missing_fraction "
                                    << options.missing_fraction << ")");
  const int num_frames = options.frames;
  const int num_points = options.points;
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);

  SyntheticSeries series;
  series.b_true.resize(num_points, 4);
  for (int p = 0; p < num_points; ++p) {
    Eigen::Vector3d x;
    if (options.shape == SyntheticSeriesOptions::Shape::kSphere) {
      do {
        x = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
      } while (x.norm() < 1e-6);
      x *= options.extent_px / x.norm();
    } else {
      x = options.extent_px * Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
    }
    series.b_true.row(p) << x.transpose(), 1.0;
  }

  const Eigen::Vector3d axis =
      Eigen::AngleAxisd(options.axis_tilt_rad, Eigen::Vector3d::UnitX()) * Eigen::Vector3d::UnitY();
  series.a_true.resize(2 * num_frames, 4);
  for (int f = 0; f < num_frames; ++f) {
    const double angle = options.total_angle_rad * f / std::max(1, num_frames - 1);
    const Eigen::Matrix3d rotation = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    const double scale = 1.0 + options.scale_jitter * normal(rng);
    const Eigen::Vector2d translation(options.translation_px * normal(rng),
                                      options.translation_px * normal(rng));
    series.camera_from_world.push_back(rotation);
    series.scales.push_back(scale);
    series.a_true.block<2, 3>(2 * f, 0) = AffineCamera{rotation, scale, translation}.Linear();
    series.a_true.block<2, 1>(2 * f, 3) = translation;
  }
  series.m_true = series.a_true * series.b_true.transpose();

  // Band lengths uniform in [L/2, 3L/2] about the mean length L that gives the target
  // missing fraction; starts uniform over the frames where the band fits.
  const double mean_length = (1.0 - options.missing_fraction) * num_frames;
  const int shortest = std::clamp(static_cast<int>(std::lround(0.5 * mean_length)),
                                  options.min_track_frames, num_frames);
  const int longest =
      std::clamp(static_cast<int>(std::lround(1.5 * mean_length)), shortest, num_frames);
  std::uniform_int_distribution<int> length_distribution(shortest, longest);
  MeasurementMatrix& data = series.data;
  data.m = Eigen::MatrixXd::Zero(2 * num_frames, num_points);
  data.w = Eigen::MatrixXd::Zero(2 * num_frames, num_points);
  for (int p = 0; p < num_points; ++p) {
    const int length = length_distribution(rng);
    const int start = std::uniform_int_distribution<int>(0, num_frames - length)(rng);
    for (int f = start; f < start + length; ++f) {
      for (int r = 2 * f; r < 2 * f + 2; ++r) {
        data.w(r, p) = 1.0;
        data.m(r, p) = series.m_true(r, p) + options.noise_px * normal(rng);
      }
    }
  }
  return series;
}

MeasurementMatrix BuildMeasurementMatrix(const std::vector<Track>& tracks,
                                         const std::vector<FrameFeatures>& frames) {
  const int num_frames = static_cast<int>(frames.size());
  MeasurementMatrix data;
  data.m = Eigen::MatrixXd::Zero(2 * num_frames, static_cast<int>(tracks.size()));
  data.w = Eigen::MatrixXd::Zero(2 * num_frames, static_cast<int>(tracks.size()));
  for (int p = 0; p < static_cast<int>(tracks.size()); ++p) {
    for (const Observation& o : tracks[p].observations) {
      SEMVIS_CHECK(o.frame >= 0 && o.frame < num_frames && o.keypoint >= 0 &&
                       o.keypoint < frames[o.frame].size(),
                   "BuildMeasurementMatrix: track " << p << " names frame " << o.frame
                                                    << " keypoint " << o.keypoint
                                                    << " out of range");
      const Eigen::Vector2d& xy = frames[o.frame].keypoints[o.keypoint].xy;
      data.m(2 * o.frame, p) = xy.x();
      data.m(2 * o.frame + 1, p) = xy.y();
      data.w(2 * o.frame, p) = 1;
      data.w(2 * o.frame + 1, p) = 1;
    }
  }
  return data;
}

}  // namespace semvis
