#include "semvis/sfm/measurement_matrix.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "semvis/core/check.h"

namespace semvis {
namespace {

std::filesystem::path TempFile(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / "semvis_sfm_mm_test";
  std::filesystem::create_directories(dir);
  return dir / name;
}

void WriteText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

std::string ErrorOf(const std::function<void()>& call) {
  try {
    call();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(SyntheticSeries, BandPatternShapesAndMissingFraction) {
  for (double missing : {0.6, 0.75, 0.9}) {
    SyntheticSeriesOptions options;
    options.frames = 40;
    options.points = 400;
    options.missing_fraction = missing;
    options.seed = 7;
    const SyntheticSeries s = MakeSyntheticRotationSeries(options);
    ASSERT_EQ(s.data.Rows(), 80);
    ASSERT_EQ(s.data.Cols(), 400);
    EXPECT_NEAR(s.data.MissingFraction(), missing, 0.03) << missing;
    EXPECT_NO_THROW(CheckMeasurementMatrix(s.data));
    for (int p = 0; p < options.points; ++p) {
      // One contiguous run of frames per point.
      int transitions = 0;
      for (int f = 1; f < options.frames; ++f) {
        transitions += s.data.w(2 * f, p) != s.data.w(2 * f - 2, p);
      }
      const int seen = static_cast<int>(s.data.w.col(p).sum() / 2);
      EXPECT_GE(seen, options.min_track_frames);
      EXPECT_LE(transitions, 2) << "point " << p;
    }
  }
}

TEST(SyntheticSeries, NoiseFreeEntriesMatchTheAffineModel) {
  SyntheticSeriesOptions options;
  options.frames = 10;
  options.points = 50;
  const SyntheticSeries s = MakeSyntheticRotationSeries(options);
  EXPECT_NEAR((s.a_true * s.b_true.transpose() - s.m_true).norm(), 0.0, 1e-9);
  EXPECT_NEAR((s.data.w.cwiseProduct(s.data.m - s.m_true)).norm(), 0.0, 1e-12);
  for (int f = 0; f < options.frames; ++f) {
    const Eigen::Matrix<double, 2, 3> rows = s.a_true.block<2, 3>(2 * f, 0) / s.scales[f];
    EXPECT_NEAR((rows * rows.transpose() - Eigen::Matrix2d::Identity()).norm(), 0.0, 1e-12);
  }
  EXPECT_NEAR(s.b_true.leftCols<3>().rowwise().norm().mean(), options.extent_px, 1e-9);
}

TEST(SyntheticSeries, NoiseHasTheRequestedSpreadAndSeedsRepeat) {
  SyntheticSeriesOptions options;
  options.frames = 20;
  options.points = 2000;
  options.noise_px = 0.5;
  options.seed = 3;
  const SyntheticSeries a = MakeSyntheticRotationSeries(options);
  const SyntheticSeries b = MakeSyntheticRotationSeries(options);
  EXPECT_EQ((a.data.m - b.data.m).norm(), 0.0);
  const double rms =
      std::sqrt(a.data.w.cwiseProduct(a.data.m - a.m_true).squaredNorm() / a.data.Observed());
  EXPECT_NEAR(rms, 0.5, 0.02);
  options.seed = 4;
  EXPECT_GT((MakeSyntheticRotationSeries(options).data.m - a.data.m).norm(), 1.0);
}

TEST(MeasurementMatrix, ChecksNameTheProblem) {
  MeasurementMatrix data;
  data.m = Eigen::MatrixXd::Ones(4, 3);
  data.w = Eigen::MatrixXd::Ones(4, 3);
  EXPECT_NO_THROW(CheckMeasurementMatrix(data));
  data.w(1, 2) = 0.5;
  EXPECT_NE(ErrorOf([&] { CheckMeasurementMatrix(data); }).find("row 2, column 3) is 0.5"),
            std::string::npos);
  data.w(1, 2) = 0.0;
  EXPECT_NE(ErrorOf([&] { CheckMeasurementMatrix(data); })
                .find("mask rows 1 and 2 (frame 1) disagree in column 3"),
            std::string::npos);
  EXPECT_NO_THROW(CheckMeasurementMatrix(data, /*require_frame_pairs=*/false));
  data.w(0, 2) = 0.0;
  data.m(0, 2) = std::numeric_limits<double>::quiet_NaN();  // ignored under a 0
  EXPECT_NO_THROW(CheckMeasurementMatrix(data));
  data.m(3, 0) = std::numeric_limits<double>::infinity();
  EXPECT_NE(ErrorOf([&] { CheckMeasurementMatrix(data); }).find("is not finite"),
            std::string::npos);
  data.m(3, 0) = 1.0;
  data.w = Eigen::MatrixXd::Ones(4, 2);
  EXPECT_THROW(CheckMeasurementMatrix(data), InvalidArgument);
  data.m = Eigen::MatrixXd::Ones(3, 2);
  data.w = Eigen::MatrixXd::Ones(3, 2);
  EXPECT_THROW(CheckMeasurementMatrix(data), InvalidArgument);
  EXPECT_NO_THROW(CheckMeasurementMatrix(data, false));
  EXPECT_DOUBLE_EQ(data.MissingFraction(), 0.0);
  EXPECT_TRUE(data.Complete());
}

TEST(MatrixText, RoundTripIsExact) {
  Eigen::MatrixXd m = Eigen::MatrixXd::Random(6, 5) * 1e3;
  m(2, 3) = 1.0 / 3.0;
  m(0, 0) = -1e-300;
  const auto path = TempFile("round.txt");
  WriteMatrixText(path, m);
  const Eigen::MatrixXd back = ReadMatrixText(path);
  ASSERT_EQ(back.rows(), 6);
  ASSERT_EQ(back.cols(), 5);
  EXPECT_EQ((back - m).cwiseAbs().maxCoeff(), 0.0);
}

TEST(MatrixText, SkipsCommentsAndBlankLinesAndAcceptsNan) {
  const auto path = TempFile("comments.txt");
  WriteText(path, "# header\n1 2\t3\r\n\n  4 nan 6\n");
  const Eigen::MatrixXd m = ReadMatrixText(path);
  ASSERT_EQ(m.rows(), 2);
  ASSERT_EQ(m.cols(), 3);
  EXPECT_EQ(m(1, 2), 6.0);
  EXPECT_TRUE(std::isnan(m(1, 1)));
}

TEST(MatrixText, ErrorsNameFileAndLine) {
  const auto path = TempFile("bad.txt");
  WriteText(path, "1 2 3\n4 five 6\n");
  const std::string bad_token = ErrorOf([&] { ReadMatrixText(path); });
  EXPECT_NE(bad_token.find(path.string() + ":2: not a number: 'five'"), std::string::npos)
      << bad_token;
  WriteText(path, "1 2 3\n\n4 5\n");
  const std::string ragged = ErrorOf([&] { ReadMatrixText(path); });
  EXPECT_NE(ragged.find(path.string() + ":3: 2 values, expected 3"), std::string::npos) << ragged;
  WriteText(path, "1 2 3x\n");
  EXPECT_THROW(ReadMatrixText(path), InvalidArgument);
  WriteText(path, "# nothing\n");
  EXPECT_THROW(ReadMatrixText(path), InvalidArgument);
  EXPECT_THROW(ReadMatrixText(TempFile("missing.txt")), IoError);
}

// Issue 16's bad text inputs: a NUL byte cut the line short without a word, binary bytes were
// echoed into the message, and a row of commas made a matrix of 0 columns.
TEST(MatrixText, BinaryInputIsNamedWithoutEchoingIt) {
  const std::string binary = ErrorOf([] { ParseMatrixText("1 2\n3 \x01\xff\x1b[2J\n", "m.txt"); });
  EXPECT_NE(binary.find("m.txt:2: not a number: '\\x01\\xff\\x1b[2J'"), std::string::npos) << binary;
  const std::string nul = ErrorOf([] { ParseMatrixText(std::string("1 2\n3 4\0 5\n", 11), "m.txt"); });
  EXPECT_NE(nul.find("m.txt:2: not a text file (NUL byte)"), std::string::npos) << nul;
  const std::string commas = ErrorOf([] { ParseMatrixText(",,\n", "m.txt"); });
  EXPECT_NE(commas.find("m.txt:1: a row without values"), std::string::npos) << commas;
  const std::string long_token = ErrorOf([] { ParseMatrixText(std::string(100, 'x'), "m.txt"); });
  EXPECT_NE(long_token.find("'" + std::string(24, 'x') + "...'"), std::string::npos) << long_token;
  const Eigen::MatrixXd m = ParseMatrixText("1,2\r\n3\t4\n", "m.txt");
  ASSERT_EQ(m.rows(), 2);
  EXPECT_EQ(m(1, 1), 4.0);
}

TEST(MatrixText, MeasurementFilesAreCheckedTogether) {
  const auto m_path = TempFile("m.txt");
  const auto w_path = TempFile("w.txt");
  WriteText(m_path, "1 2\n3 4\n");
  WriteText(w_path, "1 0\n1 2\n");
  const std::string error = ErrorOf([&] { ReadMeasurementMatrix(m_path, w_path); });
  EXPECT_NE(error.find(m_path.string()), std::string::npos) << error;
  EXPECT_NE(error.find(w_path.string()), std::string::npos) << error;
  EXPECT_NE(error.find("(row 2, column 2) is 2"), std::string::npos) << error;
  WriteText(w_path, "1 0\n1 0\n");
  const MeasurementMatrix data = ReadMeasurementMatrix(m_path, w_path);
  EXPECT_EQ(data.Observed(), 2);
  EXPECT_DOUBLE_EQ(data.MissingFraction(), 0.5);
}

TEST(MeasurementMatrix, BuiltFromTracksHoldsPositionsAndMask) {
  std::vector<FrameFeatures> frames(3);
  for (int f = 0; f < 3; ++f) {
    for (int k = 0; k < 2; ++k) {
      Keypoint p;
      p.xy = Eigen::Vector2d(10 * f + k, 100 + 10 * f + k);
      frames[f].keypoints.push_back(p);
    }
  }
  // (frame, keypoint) per observation, as BuildTracks orders them.
  const std::vector<Track> tracks = {{{{0, 0}, {1, 1}, {2, 0}}}, {{{0, 1}, {2, 1}}}};
  const MeasurementMatrix m = BuildMeasurementMatrix(tracks, frames);
  ASSERT_EQ(m.Rows(), 6);
  ASSERT_EQ(m.Cols(), 2);
  EXPECT_EQ(m.m(0, 0), 0.0);  // frame 0 keypoint 0
  EXPECT_EQ(m.m(1, 0), 100.0);
  EXPECT_EQ(m.m(2, 0), 11.0);   // frame 1 keypoint 1
  EXPECT_EQ(m.m(5, 0), 120.0);  // frame 2 keypoint 0, v
  EXPECT_EQ(m.w.col(0).sum(), 6.0);
  EXPECT_EQ(m.w(2, 1), 0.0);  // second track: frames 0 and 2 only
  EXPECT_EQ(m.m(4, 1), 21.0);
  EXPECT_EQ(m.Observed(), 10);
  EXPECT_NO_THROW(CheckMeasurementMatrix(m));
}

}  // namespace
}  // namespace semvis
