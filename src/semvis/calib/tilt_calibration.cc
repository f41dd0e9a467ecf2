#include "semvis/calib/tilt_calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <Eigen/QR>
#include <Eigen/LU>

#include "semvis/core/check.h"
#include "semvis/core/log.h"
#include "semvis/lie/so3.h"

#ifndef SEMVIS_VERSION_STRING
#define SEMVIS_VERSION_STRING "unknown"
#endif

namespace semvis {
namespace {

constexpr double kRadPerDeg = M_PI / 180.0;
constexpr double kDegPerRad = 180.0 / M_PI;
// Relative cost margin by which the mirrored (tilt-negated) perspective fit must win.
constexpr double kMirrorMargin = 1e-6;

struct Obs {
  int point = 0;
  int frame = 0;
  Eigen::Vector2d px;
};

// Parameters of the model in tilt_calibration.h.
struct State {
  std::array<double, 3> intr{0, 0, 0};  // kappa, u0, v0
  std::array<double, 4> dist{0, 0, 0, 0};
  std::vector<std::array<double, 3>> rot, trans;  // angle-axis, camera_j_from_world
  std::vector<std::array<double, 3>> points;
};

enum class Mode { kParallel, kPerspective };

struct FitSetup {
  Mode mode = Mode::kPerspective;
  bool distortion = false;
  bool robust = true;
  int max_iterations = 200;
};

template <typename T>
void ProjectPoint(const T* intr, const T* dist, const T* rot, const T* trans, const T* point,
                  double half_diagonal, T* pixel) {
  T p[3];
  ceres::AngleAxisRotatePoint(rot, point, p);
  for (int i = 0; i < 3; ++i) p[i] += trans[i];
  const T s = T(1) + intr[0] * p[2];
  const T x = p[0] / (s * half_diagonal), y = p[1] / (s * half_diagonal);
  const T r2 = x * x + y * y;
  const T radial = T(1) + dist[0] * r2 + dist[1] * r2 * r2;
  const T xd = x * radial + T(2) * dist[2] * x * y + dist[3] * (r2 + T(2) * x * x);
  const T yd = y * radial + dist[2] * (r2 + T(2) * y * y) + T(2) * dist[3] * x * y;
  pixel[0] = intr[1] + half_diagonal * xd;
  pixel[1] = intr[2] + half_diagonal * yd;
}

struct ReprojectionCost {
  Eigen::Vector2d observed;
  double half_diagonal;
  template <typename T>
  bool operator()(const T* intr, const T* dist, const T* rot, const T* trans, const T* point,
                  T* residual) const {
    T pixel[2];
    ProjectPoint(intr, dist, rot, trans, point, half_diagonal, pixel);
    residual[0] = pixel[0] - T(observed.x());
    residual[1] = pixel[1] - T(observed.y());
    return true;
  }
};

// The principal point's prior at the image centre.
struct PrincipalPointPriorCost {
  Eigen::Vector2d centre;
  double sigma_px;
  template <typename T>
  bool operator()(const T* intr, T* residual) const {
    residual[0] = (intr[1] - T(centre.x())) / T(sigma_px);
    residual[1] = (intr[2] - T(centre.y())) / T(sigma_px);
    return true;
  }
};

// Holds t_1 along d: in the parallel model a shift of every point's depth by delta, with
// t_j += -delta (R_j e_z)_xy, changes no image (frame 0 has R_0 = I), so the fit fixes that
// gauge on frame 1 (d = (R_1 e_z)_xy at the start), where the shift moves t_1 along d.
struct DepthGaugeCost {
  Eigen::Vector2d d;
  Eigen::Vector2d t0;
  template <typename T>
  bool operator()(const T* trans, T* residual) const {
    residual[0] = T(d.x()) * (trans[0] - T(t0.x())) + T(d.y()) * (trans[1] - T(t0.y()));
    return true;
  }
};

// The stage tilt as a prior on the rotation about the axis.
struct TiltPriorCost {
  Eigen::Vector3d axis;
  double tilt_rad;
  double sigma_rad;
  template <typename T>
  bool operator()(const T* rot, T* residual) const {
    residual[0] = (rot[0] * axis.x() + rot[1] * axis.y() + rot[2] * axis.z() - T(tilt_rad)) /
                  T(sigma_rad);
    return true;
  }
};

struct FitOutcome {
  double cost = 0;  // 0.5 sum r^2 of the reprojection terms (no loss, no prior)
  bool usable = false;
  int residuals = 0;
  int parameters = 0;  // effective (free) parameters
};

class Fitter {
 public:
  Fitter(const std::vector<Obs>& obs, int frames, double half_diagonal, Eigen::Vector3d axis,
         std::vector<double> prior_tilts_rad, double prior_sigma_rad, Eigen::Vector2d centre,
         double pp_sigma_px, int threads)
      : obs_(obs), frames_(frames), half_diagonal_(half_diagonal), axis_(axis),
        prior_(std::move(prior_tilts_rad)), prior_sigma_(prior_sigma_rad), centre_(centre),
        pp_sigma_(pp_sigma_px), threads_(threads) {}

  // Builds the problem on `state` (modified in place) and solves it.
  // kappa_cov: intr's 3x3 covariance; dist_cov: the distortion's 4x4 (when it is fitted).
  FitOutcome Fit(State& state, const FitSetup& setup, std::vector<double>* kappa_cov = nullptr,
                 std::vector<double>* tilt_sigma_rad = nullptr,
                 std::vector<double>* dist_cov = nullptr) const {
    ceres::Problem::Options po;
    ceres::Problem problem(po);
    ceres::LossFunction* loss = setup.robust ? new ceres::HuberLoss(huber_px_) : nullptr;
    for (const Obs& o : obs_) {
      auto* cost = new ceres::AutoDiffCostFunction<ReprojectionCost, 2, 3, 4, 3, 3, 3>(
          new ReprojectionCost{o.px, half_diagonal_});
      problem.AddResidualBlock(cost, loss, state.intr.data(), state.dist.data(),
                               state.rot[o.frame].data(), state.trans[o.frame].data(),
                               state.points[o.point].data());
    }
    if (!prior_.empty()) {
      for (int j = 1; j < frames_; ++j) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TiltPriorCost, 1, 3>(
                                     new TiltPriorCost{axis_, prior_[j], prior_sigma_}),
                                 nullptr, state.rot[j].data());
      }
    }
    if (setup.mode == Mode::kPerspective) {
      // kappa >= 0: (kappa, z) and (-kappa, -z) with mirrored tilts give the same images
      // exactly, so the bound is what lets the perspective fit tell the tilt's sign.
      state.intr[0] = std::max(state.intr[0], 0.0);
      problem.SetParameterLowerBound(state.intr.data(), 0, 0.0);
    }
    if (setup.mode == Mode::kPerspective) {
      // pp_sigma 0 holds the centre by a stiff prior (Ceres takes no bounds on a block with a
      // manifold, and kappa's bound is needed).
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PrincipalPointPriorCost, 2, 3>(
                                   new PrincipalPointPriorCost{centre_, pp_sigma_ > 0 ? pp_sigma_ : 1e-4}),
                               nullptr, state.intr.data());
    }
    if (setup.mode == Mode::kParallel) {
      state.intr[0] = 0;
      problem.SetParameterBlockConstant(state.intr.data());
      const Eigen::Vector3d r1(state.rot[1][0], state.rot[1][1], state.rot[1][2]);
      const Eigen::Vector2d d = (SO3::Exp(r1).matrix() * Eigen::Vector3d::UnitZ()).head<2>();
      if (d.norm() > 1e-9) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<DepthGaugeCost, 1, 3>(
                                     new DepthGaugeCost{d.normalized(),
                                                        {state.trans[1][0], state.trans[1][1]}}),
                                 nullptr, state.trans[1].data());
      }
      for (int j = 1; j < frames_; ++j) {
        state.trans[j][2] = 0;
        problem.SetManifold(state.trans[j].data(), new ceres::SubsetManifold(3, {2}));
      }
    }
    if (!setup.distortion) problem.SetParameterBlockConstant(state.dist.data());
    problem.SetParameterBlockConstant(state.rot[0].data());
    problem.SetParameterBlockConstant(state.trans[0].data());
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_SCHUR;
    so.max_num_iterations = setup.max_iterations;
    so.num_threads = threads_;
    so.function_tolerance = 1e-10;
    so.parameter_tolerance = 1e-10;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    FitOutcome out;
    out.usable = summary.IsSolutionUsable();
    out.residuals = 2 * static_cast<int>(obs_.size());
    out.parameters = summary.num_effective_parameters_reduced > 0
                         ? summary.num_effective_parameters_reduced
                         : summary.num_effective_parameters;
    out.cost = ReprojectionCostOf(state);
    if (kappa_cov || tilt_sigma_rad || dist_cov) {
      Covariances(problem, state, out, setup.distortion, kappa_cov, tilt_sigma_rad, dist_cov);
    }
    return out;
  }

  double ReprojectionCostOf(const State& s) const {
    double sum = 0;
    for (const Obs& o : obs_) sum += 0.5 * Residual(s, o).squaredNorm();
    return sum;
  }

  Eigen::Vector2d Residual(const State& s, const Obs& o) const {
    double pixel[2];
    ProjectPoint(s.intr.data(), s.dist.data(), s.rot[o.frame].data(), s.trans[o.frame].data(),
                 s.points[o.point].data(), half_diagonal_, pixel);
    return o.px - Eigen::Vector2d(pixel[0], pixel[1]);
  }

  void set_huber(double h) { huber_px_ = h; }

 private:
  // intr's 3x3 covariance (row-major) and each rotation's sigma about the axis, scaled by the
  // residual variance: (J^T J)^-1 of the free camera parameters with the points eliminated by
  // their 3x3 blocks (the Schur complement; ceres::Covariance's sparse QR had declared the
  // principal point's weak directions, 3 of 3,516 columns, rank deficient on the 500 px test
  // series). Directions the data leave free get no variance from the pseudo-inverse.
  void Covariances(ceres::Problem& problem, State& state, const FitOutcome& fit,
                   bool distortion, std::vector<double>* kappa_cov,
                   std::vector<double>* tilt_sigma_rad, std::vector<double>* dist_cov) const {
    const double dof = std::max(1, fit.residuals - fit.parameters);
    const double variance = 2.0 * fit.cost / dof;
    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks.push_back(state.intr.data());
    const int d = distortion ? 4 : 0;
    if (distortion) eo.parameter_blocks.push_back(state.dist.data());
    for (int j = 1; j < frames_; ++j) {
      eo.parameter_blocks.push_back(state.rot[j].data());
      eo.parameter_blocks.push_back(state.trans[j].data());
    }
    const int m = 3 + d + 6 * (frames_ - 1);
    std::vector<char> observed(state.points.size(), 0);
    for (const Obs& o : obs_) observed[o.point] = 1;
    for (std::size_t i = 0; i < state.points.size(); ++i) {
      if (observed[i]) eo.parameter_blocks.push_back(state.points[i].data());
    }
    eo.apply_loss_function = true;
    eo.num_threads = threads_;
    // Only this fit's reprojection terms and the tilt prior: the residual blocks of the problem.
    ceres::CRSMatrix crs;
    double cost = 0;
    problem.Evaluate(eo, &cost, nullptr, nullptr, &crs);
    const int cols = crs.num_cols;
    Eigen::MatrixXd h_cc = Eigen::MatrixXd::Zero(m, m);
    Eigen::MatrixXd h_cp = Eigen::MatrixXd::Zero(m, cols - m);
    std::vector<Eigen::Matrix3d> h_pp((cols - m) / 3, Eigen::Matrix3d::Zero());
    for (int r = 0; r < crs.num_rows; ++r) {
      for (int a = crs.rows[r]; a < crs.rows[r + 1]; ++a) {
        const int ca = crs.cols[a];
        const double va = crs.values[a];
        for (int b = crs.rows[r]; b < crs.rows[r + 1]; ++b) {
          const int cb = crs.cols[b];
          const double v = va * crs.values[b];
          if (ca < m && cb < m) {
            h_cc(ca, cb) += v;
          } else if (ca < m && cb >= m) {
            h_cp(ca, cb - m) += v;
          } else if (ca >= m && cb >= m && (ca - m) / 3 == (cb - m) / 3) {
            h_pp[(ca - m) / 3]((ca - m) % 3, (cb - m) % 3) += v;
          }
        }
      }
    }
    Eigen::MatrixXd s = h_cc;
    for (std::size_t i = 0; i < h_pp.size(); ++i) {
      const Eigen::Matrix<double, Eigen::Dynamic, 3> b = h_cp.middleCols<3>(3 * i);
      s -= b * h_pp[i].inverse() * b.transpose();
    }
    const Eigen::MatrixXd cov = variance * s.completeOrthogonalDecomposition().pseudoInverse();
    if (!cov.allFinite()) return;
    if (kappa_cov) {
      kappa_cov->resize(9);
      for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b) (*kappa_cov)[3 * a + b] = cov(a, b);
      }
    }
    if (dist_cov && distortion) {
      dist_cov->resize(16);
      for (int a = 0; a < 4; ++a) {
        for (int b = 0; b < 4; ++b) (*dist_cov)[4 * a + b] = cov(3 + a, 3 + b);
      }
    }
    if (tilt_sigma_rad) {
      tilt_sigma_rad->assign(frames_, 0.0);
      for (int j = 1; j < frames_; ++j) {
        const int at = 3 + d + 6 * (j - 1);
        const Eigen::Matrix3d c = cov.block<3, 3>(at, at);
        (*tilt_sigma_rad)[j] = std::sqrt(std::max(0.0, axis_.dot(c * axis_)));
      }
    }
  }

  const std::vector<Obs>& obs_;
  int frames_;
  double half_diagonal_;
  Eigen::Vector3d axis_;
  std::vector<double> prior_;
  double prior_sigma_;
  Eigen::Vector2d centre_;
  double pp_sigma_;
  int threads_;
  double huber_px_ = 0.5;
};

// Rotations from the tilts, points lifted from their first view at zero depth, translations
// from the mean misfit of each frame: a start the parallel fit converges from.
State InitialState(const std::vector<PointTrack>& tracks, const std::vector<Obs>& obs,
                   int frames, const Eigen::Vector2d& centre, const Eigen::Vector3d& axis,
                   const std::vector<double>& tilts_rad) {
  State s;
  s.intr = {0, centre.x(), centre.y()};
  s.rot.resize(frames);
  s.trans.assign(frames, {0, 0, 0});
  for (int j = 0; j < frames; ++j) {
    const Eigen::Vector3d r = axis * tilts_rad[j];
    s.rot[j] = {r.x(), r.y(), r.z()};
  }
  const auto rotation = [&](int j) {
    return Eigen::AngleAxisd(tilts_rad[j], axis).toRotationMatrix();
  };
  const auto lift = [&](const PointTrack& t) {
    const Eigen::Vector3d p(t.pixels[0].x() - centre.x() - s.trans[t.first_frame][0],
                            t.pixels[0].y() - centre.y() - s.trans[t.first_frame][1], 0.0);
    const Eigen::Vector3d x = rotation(t.first_frame).transpose() * p;
    return std::array<double, 3>{x.x(), x.y(), x.z()};
  };
  s.points.resize(tracks.size());
  for (std::size_t i = 0; i < tracks.size(); ++i) s.points[i] = lift(tracks[i]);
  // Frames in order, so a frame's new points are lifted with its own translation.
  for (int j = 1; j < frames; ++j) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int count = 0;
    for (const Obs& o : obs) {
      if (o.frame != j || tracks[o.point].first_frame >= j) continue;
      const auto& x = s.points[o.point];
      const Eigen::Vector3d p = rotation(j) * Eigen::Vector3d(x[0], x[1], x[2]);
      sum += o.px - centre - p.head<2>();
      ++count;
    }
    if (count > 0) s.trans[j] = {sum.x() / count, sum.y() / count, 0};
    for (std::size_t i = 0; i < tracks.size(); ++i) {
      if (tracks[i].first_frame == j) s.points[i] = lift(tracks[i]);
    }
  }
  return s;
}

// The parallel model's depth reversal, the reflection S = diag(1, 1, -1) of the world and the
// cameras: X -> S X, R -> S R S (rotation vector (w_x, w_y, w_z) -> (-w_x, -w_y, w_z)),
// t -> S t; every parallel projection stays the same, the tilts change sign.
State Mirrored(State s) {
  for (auto& r : s.rot) r = {-r[0], -r[1], r[2]};
  for (auto& t : s.trans) t[2] = -t[2];
  for (auto& p : s.points) p[2] = -p[2];
  return s;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

}  // namespace

bool TiltCalibrationOptions::Check() const {
  matching.Check();
  SEMVIS_CHECK(min_track_length >= 2, "min_track_length must be >= 2, got " << min_track_length);
  SEMVIS_CHECK(min_tracks >= 8, "min_tracks must be >= 8, got " << min_tracks);
  SEMVIS_CHECK(tilt_prior_sigma_deg > 0,
               "tilt_prior_sigma_deg must be positive, got " << tilt_prior_sigma_deg);
  SEMVIS_CHECK(!initial_f_px || (std::isfinite(*initial_f_px) && *initial_f_px > 0),
               "initial_f_px must be positive");
  SEMVIS_CHECK(principal_point_sigma_fraction >= 0 && principal_point_sigma_fraction <= 1,
               "principal_point_sigma_fraction must be in [0, 1], got "
                   << principal_point_sigma_fraction);
  SEMVIS_CHECK(huber_px > 0, "huber_px must be positive, got " << huber_px);
  SEMVIS_CHECK(outlier_sigmas >= 2, "outlier_sigmas must be >= 2, got " << outlier_sigmas);
  SEMVIS_CHECK(max_iterations > 0, "max_iterations must be positive, got " << max_iterations);
  SEMVIS_CHECK(threads > 0, "threads must be positive, got " << threads);
  SEMVIS_CHECK(regime_min_f_over_sigma > 0 && regime_min_chi2_gain >= 0 && regime_tolerance_px > 0,
               "regime thresholds must be positive");
  SEMVIS_CHECK(aperture_half_angle_rad > 0 && aperture_half_angle_rad < 0.5,
               "aperture_half_angle_rad must be in (0, 0.5), got " << aperture_half_angle_rad);
  SEMVIS_CHECK(distortion_min_chi2_gain >= 0 && distortion_min_corner_px >= 0 &&
                   distortion_min_corner_sigmas >= 0 && distortion_min_rms_drop >= 0 &&
                   distortion_min_rms_drop < 1,
               "distortion thresholds must be non-negative (rms drop below 1)");
  SEMVIS_CHECK(grid_cols > 0 && grid_rows > 0,
               "grid_cols and grid_rows must be positive, got " << grid_cols << "x" << grid_rows);
  SEMVIS_CHECK(!estimate_tilt_steps_deg.empty(), "estimate_tilt_steps_deg must not be empty");
  for (double d : estimate_tilt_steps_deg) {
    SEMVIS_CHECK(d > 0 && d < 45, "estimate_tilt_steps_deg must be in (0, 45), got " << d);
  }
  return true;
}

TiltCalibrationResult CalibrateTiltSeries(const std::vector<ImageU8>& images,
                                          const std::vector<double>& tilts_deg,
                                          const TiltCalibrationOptions& options,
                                          const std::vector<std::string>& names) {
  options.Check();
  const int n = static_cast<int>(images.size());
  const auto name = [&](int k) {
    return k < static_cast<int>(names.size()) ? names[k] : "image " + std::to_string(k);
  };
  SEMVIS_CHECK(n >= 3, "a tilt series needs at least 3 images, got " << n);
  SEMVIS_CHECK(tilts_deg.empty() || static_cast<int>(tilts_deg.size()) == n,
               tilts_deg.size() << " tilts for " << n << " images");
  for (double t : tilts_deg) SEMVIS_CHECK(std::isfinite(t) && std::abs(t) < 89, "tilt " << t << " deg");
  const int width = images[0].width(), height = images[0].height();
  for (int k = 0; k < n; ++k) {
    SEMVIS_CHECK(!images[k].empty(), name(k) << ": empty image");
    SEMVIS_CHECK(images[k].width() == width && images[k].height() == height,
                 name(k) << ": " << images[k].width() << "x" << images[k].height()
                         << " differs from " << name(0) << " (" << width << "x" << height << ")");
    const double grey_std = GreyStd(images[k]);
    SEMVIS_CHECK(grey_std >= 0.5, name(k) << ": flat field, no texture to calibrate on (grey std "
                                          << grey_std << ")");
  }
  const TiltTracks tt = TrackTiltSeries(images, tilts_deg, options.matching);
  TiltCalibrationResult result = CalibrateFromTracks(tt.tracks, width, height, tilts_deg, options,
                                                     names, tt.epipolar_normal.front());
  result.corners_per_frame = tt.corners_per_frame;
  result.links_per_pair = tt.links_per_pair;
  return result;
}

TiltCalibrationResult CalibrateFromTracks(const std::vector<PointTrack>& all_tracks, int width,
                                          int height, const std::vector<double>& tilts_deg,
                                          const TiltCalibrationOptions& options,
                                          const std::vector<std::string>& names,
                                          const Eigen::Vector2d& epipolar_normal) {
  options.Check();
  int n = 0;
  for (const PointTrack& t : all_tracks) n = std::max(n, t.last_frame() + 1);
  if (!tilts_deg.empty()) n = std::max(n, static_cast<int>(tilts_deg.size()));
  SEMVIS_CHECK(n >= 3, "a tilt series needs at least 3 frames, got " << n);
  SEMVIS_CHECK(width > 0 && height > 0, "image size " << width << "x" << height);
  const auto name = [&](int k) {
    return k < static_cast<int>(names.size()) ? names[k] : "image " + std::to_string(k);
  };
  TiltCalibrationResult result;
  std::vector<PointTrack> tracks;
  for (const PointTrack& t : all_tracks) {
    if (static_cast<int>(t.pixels.size()) >= options.min_track_length) tracks.push_back(t);
  }
  if (static_cast<int>(tracks.size()) < options.min_tracks) {
    result.reason = "too few point tracks over " + std::to_string(options.min_track_length) +
                    " frames (" + std::to_string(tracks.size()) + ", need " +
                    std::to_string(options.min_tracks) +
                    "): the images show too little texture that NCC can follow";
    return result;
  }
  std::vector<Obs> obs;
  for (int i = 0; i < static_cast<int>(tracks.size()); ++i) {
    for (int k = 0; k < static_cast<int>(tracks[i].pixels.size()); ++k) {
      obs.push_back({i, tracks[i].first_frame + k, tracks[i].pixels[k]});
    }
  }
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));
  const double half_diagonal = 0.5 * std::hypot(width, height);
  const bool tilts_known = !tilts_deg.empty();
  Eigen::Vector3d axis;
  if (tilts_known) {
    const double a = options.matching.tilt_axis_deg * kRadPerDeg;
    axis = Eigen::Vector3d(std::cos(a), std::sin(a), 0);
  } else {
    const Eigen::Vector2d e = epipolar_normal;
    axis = Eigen::Vector3d(e.x(), e.y(), 0).normalized();
    if (axis.x() < 0 || (axis.x() == 0 && axis.y() < 0)) axis = -axis;
  }
  std::vector<double> prior;
  if (tilts_known) {
    for (int j = 0; j < n; ++j) prior.push_back((tilts_deg[j] - tilts_deg[0]) * kRadPerDeg);
  }
  const double pp_sigma = options.principal_point_sigma_fraction * std::max(width, height);
  Fitter fitter(obs, n, half_diagonal, axis, prior, options.tilt_prior_sigma_deg * kRadPerDeg,
                centre, pp_sigma, options.threads);
  fitter.set_huber(options.huber_px);

  // 1. Parallel start (with the tilt search when the tilts are unknown).
  State state;
  if (tilts_known) {
    state = InitialState(tracks, obs, n, centre, axis, prior);
    fitter.Fit(state, {Mode::kParallel, false, true, options.max_iterations});
  } else {
    double best = std::numeric_limits<double>::infinity();
    for (double step : options.estimate_tilt_steps_deg) {
      std::vector<double> start(n);
      for (int j = 0; j < n; ++j) start[j] = j * step * kRadPerDeg;
      State s = InitialState(tracks, obs, n, centre, axis, start);
      const FitOutcome f = fitter.Fit(s, {Mode::kParallel, false, true, 50});
      if (f.usable && f.cost < best) {
        best = f.cost;
        state = s;
      }
    }
    SEMVIS_CHECK_RUNTIME(!state.rot.empty(), "no parallel start converged");
  }
  // 2. Perspective fit, robust; both depth-reversal starts when the tilt sign is unknown.
  const auto perspective_start = [&](State s) {
    s.intr[0] = options.initial_f_px ? 1.0 / *options.initial_f_px : 0.0;
    fitter.Fit(s, {Mode::kPerspective, options.distortion, true, options.max_iterations});
    return s;
  };
  State persp = perspective_start(state);
  if (!tilts_known) {
    State mirrored = perspective_start(Mirrored(state));
    // The mirrored start must be better by more than the solver's own run-to-run noise (its
    // threaded sums): on brassica the two fits come within 1e-12 of each other and a plain `<`
    // picked f = 54,741 px in some runs and 2.1e6 px with negated tilts in others.
    const double cost = fitter.ReprojectionCostOf(persp);
    if (fitter.ReprojectionCostOf(mirrored) < cost * (1.0 - kMirrorMargin)) persp = mirrored;
  }
  // 3. Outliers: beyond outlier_sigmas robust sigmas (1.4826 MAD of the residual norm / 1.177,
  // the Rayleigh median), then the final fits without a robust loss.
  std::vector<double> norms;
  for (const Obs& o : obs) norms.push_back(fitter.Residual(persp, o).norm());
  const double sigma = std::max(0.01, Median(norms) / 1.1774);
  std::vector<Obs> kept;
  std::vector<int> count(tracks.size(), 0);
  for (std::size_t i = 0; i < obs.size(); ++i) {
    if (norms[i] <= options.outlier_sigmas * sigma) ++count[obs[i].point];
  }
  for (std::size_t i = 0; i < obs.size(); ++i) {
    if (norms[i] <= options.outlier_sigmas * sigma && count[obs[i].point] >= 2) kept.push_back(obs[i]);
  }
  result.outliers_removed = static_cast<int>(obs.size() - kept.size());
  obs = kept;
  Fitter final_fitter(obs, n, half_diagonal, axis, prior, options.tilt_prior_sigma_deg * kRadPerDeg,
                      centre, pp_sigma, options.threads);
  std::vector<double> intr_cov, tilt_sigma, dist_cov;
  State best = persp;
  FitOutcome best_fit = final_fitter.Fit(
      best, {Mode::kPerspective, options.distortion, false, options.max_iterations}, &intr_cov,
      &tilt_sigma, &dist_cov);
  Distortion distortion;
  if (options.distortion) {
    State plain = persp;
    plain.dist = {0, 0, 0, 0};
    std::vector<double> plain_cov, plain_tilt;
    const FitOutcome plain_fit = final_fitter.Fit(
        plain, {Mode::kPerspective, false, false, options.max_iterations}, &plain_cov, &plain_tilt);
    distortion.model = DistortionModel::kRadialTangential;
    distortion.k1 = best.dist[0];
    distortion.k2 = best.dist[1];
    distortion.p1 = best.dist[2];
    distortion.p2 = best.dist[3];
    distortion.max_corner_px =
        MaxCornerDisplacementPx(distortion, Eigen::Vector2d(best.intr[1], best.intr[2]), width, height);
    const double variance = 2.0 * best_fit.cost / std::max(1, best_fit.residuals - best_fit.parameters);
    const double gain = 2.0 * (plain_fit.cost - best_fit.cost) / variance;
    // The corner displacement's sigma from the distortion covariance (numerical gradient): a
    // tilt series barely sees a warp common to all frames, so k may wander where it is not
    // determined; such a corner value is not reported.
    double sigma_corner = std::numeric_limits<double>::infinity();
    if (dist_cov.size() == 16) {
      Eigen::Vector4d g;
      for (int i = 0; i < 4; ++i) {
        Distortion moved = distortion;
        double* k[4] = {&moved.k1, &moved.k2, &moved.p1, &moved.p2};
        *k[i] += 1e-6;
        g[i] = (MaxCornerDisplacementPx(moved, Eigen::Vector2d(best.intr[1], best.intr[2]), width,
                                        height) -
                distortion.max_corner_px) / 1e-6;
      }
      const Eigen::Matrix4d c = Eigen::Map<const Eigen::Matrix4d>(dist_cov.data());
      sigma_corner = std::sqrt(std::max(0.0, g.dot(c * g)));
    }
    const double rms_drop = 1.0 - std::sqrt(best_fit.cost / std::max(plain_fit.cost, 1e-300));
    if (gain < options.distortion_min_chi2_gain || rms_drop < options.distortion_min_rms_drop ||
        distortion.max_corner_px < options.distortion_min_corner_px ||
        distortion.max_corner_px < options.distortion_min_corner_sigmas * sigma_corner) {
      distortion = Distortion{};
      best = plain;
      best_fit = plain_fit;
      intr_cov = plain_cov;
      tilt_sigma = plain_tilt;
    }
  }
  State parallel = best;
  const FitOutcome parallel_fit = final_fitter.Fit(
      parallel, {Mode::kParallel, distortion.model != DistortionModel::kNone, false,
                 options.max_iterations});
  SEMVIS_CHECK_RUNTIME(best_fit.usable, "the bundle adjustment failed");

  // 4. f, its sigma and the regime.
  Calibration& c = result.calibration;
  RegimeEvidence& e = c.evidence;
  const double kappa = best.intr[0];
  const double sigma_kappa = intr_cov.empty() ? std::numeric_limits<double>::infinity()
                                              : std::sqrt(std::max(0.0, intr_cov[0]));
  const double variance = 2.0 * best_fit.cost / std::max(1, best_fit.residuals - best_fit.parameters);
  e.perspective_rms_px = std::sqrt(2.0 * best_fit.cost / obs.size());
  e.parallel_rms_px = std::sqrt(2.0 * parallel_fit.cost / obs.size());
  e.chi2_gain = 2.0 * (parallel_fit.cost - best_fit.cost) / variance;
  const Eigen::Vector2d pp(best.intr[1], best.intr[2]);
  double r_max = 0;
  for (int cu : {0, width - 1}) {
    for (int cv : {0, height - 1}) r_max = std::max(r_max, (Eigen::Vector2d(cu, cv) - pp).norm());
  }
  const double half_dof_px = 0.5 / options.aperture_half_angle_rad;
  if (kappa > 0 && std::isfinite(sigma_kappa)) {
    c.f_px = 1.0 / kappa;
    c.f_sigma_px = sigma_kappa / (kappa * kappa);
    e.f_relative_sigma = c.f_sigma_px / c.f_px;
    const double f_hi = c.f_px + 2 * c.f_sigma_px;
    e.dof_error_px = f_hi > half_dof_px ? r_max * half_dof_px / (f_hi - half_dof_px) : 1e9;
  } else {
    // f not resolved: report the 2-sigma lower bound 1 / (kappa + 2 sigma_kappa).
    const double upper_kappa = std::max(kappa, 0.0) + 2 * sigma_kappa;
    c.f_px = std::isfinite(upper_kappa) && upper_kappa > 0 ? 1.0 / upper_kappa : 1e12;
    c.f_sigma_px = c.f_px;
    e.f_relative_sigma = 1;
    e.dof_error_px = 0;
  }
  const bool resolved = kappa > 0 && 1.0 / e.f_relative_sigma >= options.regime_min_f_over_sigma;
  const bool gain = e.chi2_gain >= options.regime_min_chi2_gain;
  const bool visible = e.dof_error_px >= options.regime_tolerance_px;
  c.regime = resolved && gain && visible ? Regime::kPerspective : Regime::kParallel;
  char buffer[256];
  std::snprintf(buffer, sizeof buffer,
                "%s: f/sigma_f %.1f (>= %.0f: %s), chi2 gain %.1f (>= %.0f: %s), perspective over "
                "the depth of field %.2f px (>= %.2f: %s)",
                RegimeName(c.regime), e.f_relative_sigma > 0 ? 1.0 / e.f_relative_sigma : 0.0,
                options.regime_min_f_over_sigma, resolved ? "yes" : "no", e.chi2_gain,
                options.regime_min_chi2_gain, gain ? "yes" : "no", e.dof_error_px,
                options.regime_tolerance_px, visible ? "yes" : "no");
  e.reason = buffer;

  // 5. Residuals of the chosen regime, frames, the rest.
  const State& chosen = c.regime == Regime::kPerspective ? best : parallel;
  std::vector<Eigen::Vector2d> pixels, residuals;
  for (const Obs& o : obs) {
    pixels.push_back(o.px);
    residuals.push_back(final_fitter.Residual(chosen, o));
  }
  c.residual_stats = ComputeResidualStats(residuals);
  c.residual_grid =
      ComputeResidualGrid(pixels, residuals, width, height, options.grid_cols, options.grid_rows);
  c.reprojection_rms_px = c.residual_stats.rms_px;
  c.principal_point_px = c.regime == Regime::kPerspective ? pp : centre;
  c.width = width;
  c.height = height;
  c.distortion = distortion;
  c.tilt_source = tilts_known ? TiltSource::kGiven : TiltSource::kEstimated;
  const double z0 = c.f_px;
  for (int j = 0; j < n; ++j) {
    CalibrationFrame f;
    f.file = name(j);
    const Eigen::Vector3d r(best.rot[j][0], best.rot[j][1], best.rot[j][2]);
    f.tilt_deg = r.dot(axis) * kDegPerRad;
    f.tilt_sigma_deg = j < static_cast<int>(tilt_sigma.size()) ? tilt_sigma[j] * kDegPerRad : 0.0;
    const Eigen::Vector3d t(best.trans[j][0], best.trans[j][1], best.trans[j][2] + z0);
    f.camera_from_world = SE3(SO3::Exp(r), t);
    c.frames.push_back(f);
  }
  std::vector<char> used(tracks.size(), 0);
  for (const Obs& o : obs) used[o.point] = 1;
  c.points = static_cast<int>(std::count(used.begin(), used.end(), 1));
  c.tool_version = SEMVIS_VERSION_STRING;
  result.tracks = c.points;
  result.observations = static_cast<int>(obs.size());
  result.status = CalibrationStatus::kOk;
  return result;
}

}  // namespace semvis
