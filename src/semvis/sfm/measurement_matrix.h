// Measurement matrix of a structure-from-motion series (thesis Fig. 5.1, eq. 5.6).
//
// M (2F x P) stacks the image coordinates of P tracked points over F frames, two rows per
// frame (row 2f: u, row 2f+1: v; pixels). W (same shape) is 1 where M is observed and 0 where
// it is missing; entries of M under a 0 are ignored whatever they hold (NaN included). The
// factorization problem is min ||W .* (M - A B^T)||_F^2 (eq. 5.6).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string_view>
#include <vector>

#include "semvis/features/features.h"
#include "semvis/features/tracks.h"

namespace semvis {

struct MeasurementMatrix {
  Eigen::MatrixXd m;  // 2F x P, pixels
  Eigen::MatrixXd w;  // 2F x P, 0 or 1

  int Rows() const { return static_cast<int>(m.rows()); }
  int Cols() const { return static_cast<int>(m.cols()); }
  int Frames() const { return Rows() / 2; }
  // Number of observed scalar entries, nnz(W).
  long Observed() const;
  // 1 - nnz(W) / (rows * cols).
  double MissingFraction() const;
  // True when every entry is observed (Tomasi-Kanade applies, eq. 5.3).
  bool Complete() const;
};

// Throws InvalidArgument naming the first problem: shapes differ, a mask entry other than 0/1,
// a non-finite observed entry, or (require_frame_pairs) an odd row count or a frame whose two
// rows disagree on whether a point is seen.
void CheckMeasurementMatrix(const MeasurementMatrix& data, bool require_frame_pairs = true);

// Whitespace-separated text, one matrix row per line; blank lines and lines starting with '#'
// are skipped. Tokens are parsed with strtod ("nan" and "inf" are accepted; the mask check
// rejects them where they matter). Throws IoError for an unreadable file and InvalidArgument
// "path:line: problem" for a bad token (shown with bytes outside printable ASCII as \xNN), a
// row without values, a ragged row, a NUL byte, or a text over kMaxMatrixTextBytes (checked
// before reading: at most 32 M values, 256 MB as doubles).
inline constexpr std::size_t kMaxMatrixTextBytes = std::size_t{64} << 20;
Eigen::MatrixXd ParseMatrixText(std::string_view text, std::string_view source);
Eigen::MatrixXd ReadMatrixText(const std::filesystem::path& path);

// Writes with 17 significant digits, atomically.
void WriteMatrixText(const std::filesystem::path& path, const Eigen::MatrixXd& matrix);

// Reads M and W and checks them (CheckMeasurementMatrix); errors name the file.
MeasurementMatrix ReadMeasurementMatrix(const std::filesystem::path& m_path,
                                        const std::filesystem::path& w_path,
                                        bool require_frame_pairs = true);

// M (2F x P, pixels; row 2f: u, 2f + 1: v) and W from the tracks' keypoint positions; M is 0
// under W = 0.
MeasurementMatrix BuildMeasurementMatrix(const std::vector<Track>& tracks,
                                         const std::vector<FrameFeatures>& frames);

// Synthetic rotation series for tests and benchmarks: scaled-orthographic (affine) cameras
// u = s_f * R_f.topRows<2>() * X + t_f with R_f = rotation by angle_f about a fixed axis,
// points on a sphere or in a box, each point seen over one contiguous range of frames (the
// band pattern of a rotation series), optional Gaussian pixel noise on observed entries.
struct SyntheticSeriesOptions {
  enum class Shape { kSphere, kBox };
  int frames = 36;
  int points = 500;
  Shape shape = Shape::kSphere;
  double extent_px = 100.0;        // sphere radius or box half-size, in pixels at scale 1
  double total_angle_rad = 3.14159265358979323846;  // angle spanned by the series
  double axis_tilt_rad = 0.1;      // rotation axis: image v axis tilted by this about u
  double scale_jitter = 0.005;     // relative std of the per-frame scale about 1
  double translation_px = 20.0;    // std of the per-frame image translation
  double missing_fraction = 0.8;   // target fraction of missing entries (band lengths)
  int min_track_frames = 2;        // shortest band
  double noise_px = 0.0;           // std of Gaussian noise on observed entries
  std::uint64_t seed = 1;
  bool Check() const;
};

struct SyntheticSeries {
  MeasurementMatrix data;                      // noisy M (0 under missing entries) and W
  Eigen::MatrixXd m_true;                      // noise-free A_true * B_true^T, complete
  Eigen::MatrixXd a_true;                      // 2F x 4: [s_f R_f rows 0-1 | t_f]
  Eigen::MatrixXd b_true;                      // P x 4: [X_p^T 1]
  std::vector<Eigen::Matrix3d> camera_from_world;  // R_f
  std::vector<double> scales;                  // s_f
};

SyntheticSeries MakeSyntheticRotationSeries(const SyntheticSeriesOptions& options);

}  // namespace semvis
