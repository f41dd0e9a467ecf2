#include "semvis/sfm/report.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

using ::testing::HasSubstr;

bool IsBar(const Rgb8& c) { return c.r == 40 && c.g == 110 && c.b == 180; }
bool IsSeen(const Rgb8& c) { return c.b > c.r + 40 && c.b < 250; }  // blue blends, not white

// Contiguous x runs of bar pixels along row v: (first, last) column.
std::vector<std::pair<int, int>> BarRuns(const ImageRgb8& image, int v) {
  std::vector<std::pair<int, int>> runs;
  for (int u = 0; u < image.width(); ++u) {
    if (!IsBar(image(u, v))) continue;
    if (!runs.empty() && runs.back().second == u - 1) {
      runs.back().second = u;
    } else {
      runs.emplace_back(u, u);
    }
  }
  return runs;
}

// Height in pixels of the bar column at u (bar pixels counted within rows [v0, v1)).
int BarHeight(const ImageRgb8& image, int u, int v0, int v1) {
  int n = 0;
  for (int v = v0; v < v1; ++v) n += IsBar(image(u, v));
  return n;
}

TEST(Report, HistogramPeaksWhereTheErrorsArePlanted) {
  std::mt19937 rng(3);
  std::normal_distribution<double> planted(0.32, 0.01);
  std::uniform_real_distribution<double> uniform(0.0, 2.0);
  std::vector<double> errors;
  for (int i = 0; i < 2000; ++i) errors.push_back(planted(rng));
  for (int i = 0; i < 400; ++i) errors.push_back(uniform(rng));
  errors.push_back(7.0);  // beyond the range: lands in the last bar
  ReportOptions options;
  options.histogram_max_px = 2.0;
  const ImageRgb8 image = DrawErrorHistogram(errors, "test", options);
  ASSERT_EQ(image.width(), options.plot_width);
  ASSERT_EQ(image.height(), options.plot_height);
  // The bars' baseline: the lowest row holding bar pixels; every bin is non-empty there.
  int base = -1;
  for (int v = 0; v < image.height(); ++v) {
    if (!BarRuns(image, v).empty()) base = v;
  }
  ASSERT_GT(base, 0);
  const std::vector<std::pair<int, int>> runs = BarRuns(image, base);
  ASSERT_EQ(runs.size(), 40u);  // uniform errors fill every bin
  const double x0 = runs.front().first, x1 = runs.back().second;
  int tallest = 0, tallest_u = 0;
  for (int u = static_cast<int>(x0); u <= x1; ++u) {
    const int h = BarHeight(image, u, 0, image.height());
    if (h > tallest) {
      tallest = h;
      tallest_u = u;
    }
  }
  const double peak_px = (tallest_u - x0) / (x1 - x0) * 2.0;
  EXPECT_NEAR(peak_px, 0.325, 0.05);  // bin [0.30, 0.35)
  // The tallest bar holds ~2000 * P(0.30 <= e < 0.35) + ~10 uniform ~ 1960, the plot top 1.08x.
  const int floor_h = BarHeight(image, (runs[10].first + runs[10].second) / 2, 0, image.height());
  EXPECT_GT(tallest, 20 * floor_h);
}

Eigen::MatrixXd BandMask(int frames, int points, int band, unsigned seed) {
  std::vector<int> start(points);
  for (int p = 0; p < points; ++p) start[p] = p * (frames - band + 1) / points;
  std::shuffle(start.begin(), start.end(), std::mt19937(seed));
  Eigen::MatrixXd w = Eigen::MatrixXd::Zero(2 * frames, points);
  for (int p = 0; p < points; ++p) {
    for (int f = start[p]; f < start[p] + band; ++f) w(2 * f, p) = w(2 * f + 1, p) = 1;
  }
  return w;
}

TEST(Report, VisibilityShowsTheBandSortedByFirstFrame) {
  const int frames = 20, points = 500, band = 4;
  const Eigen::MatrixXd w = BandMask(frames, points, band, 9);
  const ImageRgb8 image = DrawVisibility(w, ReportOptions{});
  // Rows holding observed cells, and each row's observed x range.
  std::vector<double> mean_x;
  std::vector<int> first_x, last_x;
  int seen_pixels = 0, u_min = image.width(), u_max = 0;
  for (int v = 0; v < image.height(); ++v) {
    double sum = 0;
    int n = 0, lo = image.width(), hi = -1;
    for (int u = 0; u < image.width(); ++u) {
      if (!IsSeen(image(u, v))) continue;
      sum += u;
      ++n;
      lo = std::min(lo, u);
      hi = std::max(hi, u);
    }
    if (n == 0) continue;
    mean_x.push_back(sum / n);
    first_x.push_back(lo);
    last_x.push_back(hi);
    seen_pixels += n;
    u_min = std::min(u_min, lo);
    u_max = std::max(u_max, hi);
  }
  ASSERT_GE(mean_x.size(), static_cast<std::size_t>(frames) * 2);  // >= 2 px per frame row
  // A diagonal band: every later row's observed cells sit further right (Fig. 5.1).
  for (std::size_t i = 1; i < mean_x.size(); ++i) EXPECT_GE(mean_x[i], mean_x[i - 1] - 1e-9);
  const double width = u_max - u_min + 1;
  EXPECT_LT(last_x.front() - u_min, 0.3 * width);   // the first frame: left part only
  EXPECT_GT(first_x.back() - u_min, 0.7 * width);   // the last frame: right part only
  // Observed fraction of the plot: band / frames of the cells.
  const double rows_px = static_cast<double>(mean_x.size());
  EXPECT_NEAR(seen_pixels / (rows_px * width), static_cast<double>(band) / frames, 0.02);
  EXPECT_THROW(DrawVisibility(Eigen::MatrixXd::Ones(3, 4), ReportOptions{}), InvalidArgument);
}

TEST(Report, MatchCountsAreBarsOfTheRightHeight) {
  ReportOptions options;
  const ImageRgb8 image = DrawMatchCounts({10, 40, 20}, {30, 15}, options);
  ASSERT_EQ(image.height(), 2 * options.plot_height);
  for (int panel = 0; panel < 2; ++panel) {
    const int v0 = panel * options.plot_height, v1 = v0 + options.plot_height;
    int base = -1;
    for (int v = v0; v < v1; ++v) {
      if (!BarRuns(image, v).empty()) base = v;
    }
    const std::vector<std::pair<int, int>> runs = BarRuns(image, base);
    ASSERT_EQ(runs.size(), panel == 0 ? 3u : 2u);
    std::vector<double> h;
    for (const auto& [a, b] : runs) h.push_back(BarHeight(image, (a + b) / 2, v0, v1));
    if (panel == 0) {
      EXPECT_NEAR(h[1] / h[0], 4.0, 0.15);
      EXPECT_NEAR(h[2] / h[0], 2.0, 0.1);
    } else {
      EXPECT_NEAR(h[0] / h[1], 2.0, 0.1);
    }
  }
}

TEST(Report, SphereRendersAsAFilledShadedDisc) {
  std::mt19937 rng(1);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double radius = 10.0;
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 20000; ++i) {
    points.push_back(Eigen::Vector3d(5, -3, 2) +
                     radius * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized());
  }
  const std::vector<std::uint8_t> grey(points.size(), 150);
  const Eigen::Matrix3d view = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const PointCloudView render = RenderPointCloud(points, grey, view, 400);
  const double disc_px = radius * render.pixels_per_unit;
  EXPECT_NEAR(disc_px, 0.45 * 400, 2.0);
  long inside = 0, inside_filled = 0, outside_filled = 0, filled = 0;
  for (int v = 0; v < 400; ++v) {
    for (int u = 0; u < 400; ++u) {
      const Rgb8 c = render.image(u, v);
      const bool point = c.r == c.g && c.g == c.b;
      const double d = (Eigen::Vector2d(u, v) - render.centre_px).norm();
      filled += point;
      if (d < disc_px - 3) {
        ++inside;
        inside_filled += point;
      }
      // Splats reach r; pixel rounding 0.7 px; the centroid is ~0.7 px off the true centre.
      if (d > disc_px + render.splat_radius_px + 2) outside_filled += point;
    }
  }
  EXPECT_GT(inside_filled, 0.99 * inside);  // closed: front and back splats cover the disc
  EXPECT_EQ(outside_filled, 0);
  // The rim's splats reach r px beyond the outermost points.
  const double reach = disc_px + render.splat_radius_px;
  EXPECT_NEAR(filled, std::numbers::pi * reach * reach, 0.02 * std::numbers::pi * reach * reach);
  // Depth shading: the disc's centre is the nearest part of the sphere, the rim the farthest
  // visible.
  const Eigen::Vector2i c = render.centre_px.array().round().cast<int>();
  const int centre = render.image(c.x(), c.y()).r;
  const int rim = render.image(c.x() + static_cast<int>(disc_px) - 4, c.y()).r;
  EXPECT_GT(centre, rim + 30);
}

TEST(Report, MeshViewLinesUpWithThePointCloudView) {
  SphereOptions sphere;
  sphere.diameter_m = 20.0;
  sphere.frequency = 16;
  const TriangleMesh mesh = MakeSphere(sphere);
  std::vector<Eigen::Vector3d> points = mesh.vertices;
  const Eigen::Matrix3d view = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const PointCloudView cloud = RenderPointCloud(points, {}, view, 300);
  const ImageRgb8 image = RenderMeshView(mesh, view, cloud);
  const double disc_px = 10.0 * cloud.pixels_per_unit;
  long inside = 0, inside_filled = 0, outside_filled = 0;
  for (int v = 0; v < 300; ++v) {
    for (int u = 0; u < 300; ++u) {
      const Rgb8 c = image(u, v);
      const bool surface = c.r == c.g && c.g == c.b;
      const double d = (Eigen::Vector2d(u, v) - cloud.centre_px).norm();
      if (d < disc_px - 2) {
        ++inside;
        inside_filled += surface;
      }
      if (d > disc_px + 1) outside_filled += surface;
    }
  }
  EXPECT_EQ(inside_filled, inside);  // a closed mesh leaves no gaps
  EXPECT_EQ(outside_filled, 0);
  // Lambert: facing the viewer at the centre (30 + 210), grazing at the rim.
  const Eigen::Vector2i c = cloud.centre_px.array().round().cast<int>();
  EXPECT_GE(image(c.x(), c.y()).r, 235);
  EXPECT_LT(image(c.x() + static_cast<int>(disc_px) - 3, c.y()).r, 140);
}

Reconstruction SmallReconstruction(MeasurementMatrix* observations) {
  Reconstruction rec;
  rec.ok = true;
  rec.units = "px";
  rec.rms_px = 0.3;
  rec.axis = Eigen::Vector3d::UnitY();
  const int frames = 5, points = 200;
  std::mt19937 rng(2);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int f = 0; f < frames; ++f) {
    ReconstructedFrame frame;
    frame.image_index = f;
    frame.angle_rad = 0.2 * f;
    frame.camera_from_world = Eigen::AngleAxisd(0.2 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    frame.translation_px = Eigen::Vector2d(100, 80);
    frame.observations = points;
    rec.frames.push_back(frame);
  }
  for (int p = 0; p < points; ++p) {
    ReconstructedPoint point;
    point.position = 30 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    point.colour = Rgb8{120, 120, 120};
    rec.points.push_back(point);
  }
  observations->m = Eigen::MatrixXd::Zero(2 * frames, points);
  observations->w = Eigen::MatrixXd::Ones(2 * frames, points);
  for (int f = 0; f < frames; ++f) {
    for (int p = 0; p < points; ++p) {
      observations->m.block<2, 1>(2 * f, p) =
          rec.frames[f].camera_from_world.topRows<2>() * rec.points[p].position +
          rec.frames[f].translation_px;
    }
  }
  return rec;
}

TEST(Report, ReprojectionErrorsPerObservation) {
  MeasurementMatrix observations;
  const Reconstruction rec = SmallReconstruction(&observations);
  observations.m(4, 7) += 3.0;
  observations.m(5, 7) += 4.0;
  observations.w.block(6, 9, 2, 1).setZero();
  const std::vector<double> errors = ReprojectionErrors(rec, observations);
  ASSERT_EQ(errors.size(), 5u * 200 - 1);
  EXPECT_NEAR(errors[2 * 200 + 7], 5.0, 1e-9);  // frame 2, point 7
  EXPECT_NEAR(*std::max_element(errors.begin(), errors.end()), 5.0, 1e-9);
  EXPECT_LT(errors[0], 1e-9);
  MeasurementMatrix wrong;
  wrong.m = wrong.w = Eigen::MatrixXd::Zero(10, 3);
  EXPECT_THROW(ReprojectionErrors(rec, wrong), InvalidArgument);
}

TEST(Report, WritesEveryFigureAndTheSummary) {
  MeasurementMatrix observations;
  const Reconstruction rec = SmallReconstruction(&observations);
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_report_test";
  std::filesystem::remove_all(dir);
  ReportExtras extras;
  extras.observations = &observations;
  extras.image_names = {"x/a.tif", "x/b.tif", "x/c.tif", "x/d.tif", "x/e.tif"};
  const ReportResult result = WriteReport(dir, rec, ReportOptions{}, extras);
  EXPECT_TRUE(result.per_observation);
  EXPECT_EQ(result.errors_px.size(), 1000u);
  std::vector<std::string> names;
  for (const std::filesystem::path& f : result.files) {
    EXPECT_TRUE(std::filesystem::exists(f)) << f;
    names.push_back(f.filename().string());
  }
  EXPECT_THAT(names, ::testing::ElementsAre("reprojection_errors.json", "reprojection_errors.png",
                                            "visibility.png", "matches.json", "matches.png",
                                            "view_0.png", "view_90.png", "report.md"));
  const GrayImage view = ReadGrayImage(dir / "view_90.png");
  EXPECT_EQ(view.pixels.width(), ReportOptions{}.render_size);
  const std::string md = ReadFile(dir / "report.md");
  EXPECT_THAT(md, HasSubstr("| frames | 5 |"));
  EXPECT_THAT(md, HasSubstr("| points | 200 |"));
  EXPECT_THAT(md, HasSubstr("| 3 | d.tif | 34.377 |"));      // 0.6 rad
  EXPECT_THAT(md, HasSubstr("| 0 | 1 | 11.459 | 11.459 | 0.00 |"));  // 0.2 rad about y
  EXPECT_THAT(md, HasSubstr("![matches.png](matches.png)"));
  std::filesystem::remove_all(dir);
}

// The plots go to extras.draw_figure with their data files; where it declines, the raster.
TEST(Report, DrawFigureGetsThePlotsDataAndCanDecline) {
  MeasurementMatrix observations;
  const Reconstruction rec = SmallReconstruction(&observations);
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_report_test3";
  std::filesystem::remove_all(dir);
  ReportExtras extras;
  extras.observations = &observations;
  std::vector<std::string> kinds;
  extras.draw_figure = [&](const std::string& kind, const std::filesystem::path& data,
                           const std::filesystem::path& png) {
    kinds.push_back(kind);
    if (kind == "matches") return false;  // declined: the raster figure is drawn
    WriteFileAtomic(png, "drawn from " + data.filename().string());
    return true;
  };
  const ReportResult result = WriteReport(dir, rec, ReportOptions{}, extras);
  EXPECT_THAT(kinds, ::testing::ElementsAre("reprojection", "matches"));
  EXPECT_EQ(ReadFile(dir / "reprojection_errors.png"), "drawn from reprojection_errors.json");
  EXPECT_EQ(ReadGrayImage(dir / "matches.png").pixels.width(), ReportOptions{}.plot_width);
  const nlohmann::json errors = nlohmann::json::parse(ReadFile(dir / "reprojection_errors.json"));
  ASSERT_EQ(errors["errors_px"].size(), result.errors_px.size());
  EXPECT_DOUBLE_EQ(errors["errors_px"][7].get<double>(), result.errors_px[7]);
  EXPECT_TRUE(errors["per_observation"].get<bool>());
  const nlohmann::json matches = nlohmann::json::parse(ReadFile(dir / "matches.json"));
  ASSERT_EQ(matches["per_frame"].size(), rec.frames.size());
  EXPECT_EQ(matches["per_frame"][0].get<int>(), rec.frames[0].observations);
  EXPECT_EQ(matches["per_pair"].size(), rec.frames.size() - 1);
  std::filesystem::remove_all(dir);
}

TEST(Report, WithoutObservationsFallsBackToPerPointErrors) {
  MeasurementMatrix unused;
  Reconstruction rec = SmallReconstruction(&unused);
  for (std::size_t p = 0; p < rec.points.size(); ++p) rec.points[p].reprojection_error_px = 0.01 * p;
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "semvis_report_test2";
  std::filesystem::remove_all(dir);
  ReportOptions options;
  options.view_angles_deg = {45};
  const ReportResult result = WriteReport(dir, rec, options);
  EXPECT_FALSE(result.per_observation);
  EXPECT_EQ(result.errors_px.size(), 200u);
  EXPECT_FALSE(std::filesystem::exists(dir / "visibility.png"));
  EXPECT_TRUE(std::filesystem::exists(dir / "view_45.png"));
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("per-point RMS error median"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace semvis
