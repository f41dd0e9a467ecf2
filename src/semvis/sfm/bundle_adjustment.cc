#include "semvis/sfm/bundle_adjustment.h"

#include <ceres/ceres.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <memory>

#include "semvis/core/check.h"

namespace semvis {

bool BundleAdjustmentOptions::Check() const {
  return std::isfinite(loss_scale_px) && loss_scale_px > 0 && max_initial_error_px > 0 &&
         max_iterations >= 1 && std::isfinite(function_tolerance) && function_tolerance >= 0 &&
         threads >= 1 && (!compute_covariance || fix_first_camera);
}

namespace {

using Model = BundleAdjustmentOptions::Model;

// Parallel model, blocks: quaternion (x, y, z, w), ts = (t_x, t_y, s), X (3). Translation and
// scale share a block: one camera block fewer per observation in the Schur complement, and all
// camera blocks have 3 degrees of freedom.
struct OrthographicResidual {
  explicit OrthographicResidual(const Eigen::Vector2d& pixel) : pixel_(pixel) {}

  template <typename T>
  bool operator()(const T* q, const T* ts, const T* x, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> camera_from_world(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p_in_world(x);
    const Eigen::Matrix<T, 3, 1> p_in_camera = camera_from_world * p_in_world;
    residual[0] = ts[2] * p_in_camera[0] + ts[0] - T(pixel_[0]);
    residual[1] = ts[2] * p_in_camera[1] + ts[1] - T(pixel_[1]);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& pixel) {
    return new ceres::AutoDiffCostFunction<OrthographicResidual, 2, 4, 3, 3>(
        new OrthographicResidual(pixel));
  }

  Eigen::Vector2d pixel_;
};

// Perspective model (eq. 3.5-3.8), blocks: quaternion, t (3), intrinsics (fu, fv, u0, v0),
// X (3); the skew s is a constant of the observation's camera.
struct PerspectiveResidual {
  PerspectiveResidual(const Eigen::Vector2d& pixel, double skew) : pixel_(pixel), skew_(skew) {}

  template <typename T>
  bool operator()(const T* q, const T* t, const T* k, const T* x, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> camera_from_world(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p_in_world(x);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> translation(t);
    const Eigen::Matrix<T, 3, 1> p_in_camera = camera_from_world * p_in_world + translation;
    if (!(p_in_camera[2] > T(0))) return false;  // behind the camera: reject the step
    const T x_n = p_in_camera[0] / p_in_camera[2];
    const T y_n = p_in_camera[1] / p_in_camera[2];
    residual[0] = k[0] * x_n + T(skew_) * y_n + k[2] - T(pixel_[0]);
    residual[1] = k[1] * y_n + k[3] - T(pixel_[1]);
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& pixel, double skew) {
    return new ceres::AutoDiffCostFunction<PerspectiveResidual, 2, 4, 3, 4, 3>(
        new PerspectiveResidual(pixel, skew));
  }

  Eigen::Vector2d pixel_;
  double skew_;
};

// Parameter blocks of one camera, in normalised world units (see Normalisation).
struct CameraBlocks {
  double q[4];
  double t[3];   // perspective
  double ts[3];  // parallel: t_x, t_y, s
  double k[4];
  double skew;
};

bool IsRotation(const Eigen::Matrix3d& r) {
  return r.allFinite() && (r.transpose() * r - Eigen::Matrix3d::Identity()).norm() < 1e-6 &&
         r.determinant() > 0;
}

void CheckInputs(const std::vector<BaObservation>& observations,
                 const BundleAdjustmentOptions& options, const std::vector<BaCamera>& cameras,
                 const std::vector<Eigen::Vector3d>& points) {
  SEMVIS_CHECK(options.Check(), "BundleAdjust: invalid BundleAdjustmentOptions (loss_scale_px "
                                    << options.loss_scale_px << ", max_iterations "
                                    << options.max_iterations << ", threads " << options.threads
                                    << ", max_initial_error_px " << options.max_initial_error_px
                                    << ")");
  SEMVIS_CHECK(!observations.empty(), "BundleAdjust: no observations");
  const int num_cameras = static_cast<int>(cameras.size());
  const int num_points = static_cast<int>(points.size());
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const BaObservation& o = observations[i];
    SEMVIS_CHECK(o.camera >= 0 && o.camera < num_cameras,
                 "BundleAdjust: observation " << i << ": camera index " << o.camera
                                              << " out of range [0, " << num_cameras << ")");
    SEMVIS_CHECK(o.point >= 0 && o.point < num_points,
                 "BundleAdjust: observation " << i << ": point index " << o.point
                                              << " out of range [0, " << num_points << ")");
    SEMVIS_CHECK(o.pixel.allFinite(), "BundleAdjust: observation "
                                          << i << ": pixel (" << o.pixel.x() << ", " << o.pixel.y()
                                          << ") is not finite");
  }
  const bool perspective = options.model == Model::kPerspective;
  for (int c = 0; c < num_cameras; ++c) {
    const BaCamera& cam = cameras[c];
    SEMVIS_CHECK(IsRotation(cam.camera_from_world),
                 "BundleAdjust: camera " << c << ": camera_from_world is not a rotation");
    SEMVIS_CHECK(cam.translation.allFinite(),
                 "BundleAdjust: camera " << c << ": translation is not finite");
    if (perspective) {
      SEMVIS_CHECK(std::isfinite(cam.fu) && std::isfinite(cam.fv) && cam.fu > 0 && cam.fv > 0 &&
                       std::isfinite(cam.s) && std::isfinite(cam.u0) && std::isfinite(cam.v0),
                   "BundleAdjust: camera " << c << ": intrinsics (fu " << cam.fu << ", fv "
                                           << cam.fv << ", s " << cam.s << ", u0 " << cam.u0
                                           << ", v0 " << cam.v0
                                           << ") need finite values and fu, fv > 0");
    } else {
      SEMVIS_CHECK(std::isfinite(cam.scale) && cam.scale > 0,
                   "BundleAdjust: camera " << c << ": scale " << cam.scale << " must be > 0");
    }
  }
  for (int p = 0; p < num_points; ++p) {
    SEMVIS_CHECK(points[p].allFinite(), "BundleAdjust: point " << p << " is not finite");
  }
}

// World units are rescaled by `factor` inside (X' = factor X; parallel s' = s / factor,
// perspective t' = factor t), an exact gauge change that brings the parameters to order one
// (metres with thousands of pixels per unit would otherwise defeat the relative tolerances).
double NormalisationFactor(const std::vector<BaObservation>& observations, Model model,
                           const std::vector<BaCamera>& cameras,
                           const std::vector<Eigen::Vector3d>& points) {
  if (model == Model::kScaledOrthographic) {
    double sum = 0;
    for (const BaObservation& o : observations) sum += cameras[o.camera].scale;
    return sum / static_cast<double>(observations.size());
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const BaObservation& o : observations) mean += points[o.point];
  mean /= static_cast<double>(observations.size());
  double sq = 0;
  for (const BaObservation& o : observations) sq += (points[o.point] - mean).squaredNorm();
  const double rms = std::sqrt(sq / static_cast<double>(observations.size()));
  return rms > 0 ? 1.0 / rms : 1.0;
}

CameraBlocks ToBlocks(const BaCamera& cam, double factor) {
  CameraBlocks b;
  const Eigen::Quaterniond q(cam.camera_from_world);
  Eigen::Map<Eigen::Vector4d>(b.q) = q.normalized().coeffs();
  b.t[0] = cam.translation.x();
  b.t[1] = cam.translation.y();
  b.t[2] = cam.translation.z();
  b.ts[0] = cam.translation.x();
  b.ts[1] = cam.translation.y();
  b.ts[2] = cam.scale / factor;
  b.k[0] = cam.fu;
  b.k[1] = cam.fv;
  b.k[2] = cam.u0;
  b.k[3] = cam.v0;
  b.skew = cam.s;
  return b;
}

double ObservationError(Model model, const CameraBlocks& cam, const double* k,
                        const Eigen::Vector3d& x, const Eigen::Vector2d& pixel) {
  Eigen::Vector2d r;
  bool ok = true;
  if (model == Model::kScaledOrthographic) {
    ok = OrthographicResidual(pixel)(cam.q, cam.ts, x.data(), r.data());
  } else {
    ok = PerspectiveResidual(pixel, cam.skew)(cam.q, cam.t, k, x.data(), r.data());
  }
  return ok ? r.norm() : std::numeric_limits<double>::infinity();
}

std::unique_ptr<ceres::LossFunction> MakeLoss(const BundleAdjustmentOptions& options) {
  using Loss = BundleAdjustmentOptions::Loss;
  switch (options.loss) {
    case Loss::kHuber:
      return std::make_unique<ceres::HuberLoss>(options.loss_scale_px);
    case Loss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(options.loss_scale_px);
    case Loss::kTrivial:
      break;
  }
  return nullptr;
}

// Errors of all observations; the used ones also fill the per-camera / per-point statistics.
double ReprojectionRms(const std::vector<BaObservation>& observations, Model model,
                       const std::vector<CameraBlocks>& cams,
                       const std::vector<double*>& intrinsics,
                       const std::vector<Eigen::Vector3d>& pts, const std::vector<char>& used,
                       BundleAdjustmentResult* stats) {
  double total_sq = 0;
  long total = 0;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!used[i]) continue;
    const BaObservation& o = observations[i];
    const double e =
        ObservationError(model, cams[o.camera], intrinsics[o.camera], pts[o.point], o.pixel);
    total_sq += e * e;
    ++total;
    if (stats != nullptr) {
      stats->camera_rms_px[o.camera] += e * e;
      stats->point_rms_px[o.point] += e * e;
      ++stats->camera_observations[o.camera];
      ++stats->point_observations[o.point];
    }
  }
  if (stats != nullptr) {
    for (std::size_t c = 0; c < cams.size(); ++c) {
      stats->camera_rms_px[c] =
          std::sqrt(stats->camera_rms_px[c] / std::max(1, stats->camera_observations[c]));
    }
    for (std::size_t p = 0; p < pts.size(); ++p) {
      stats->point_rms_px[p] =
          std::sqrt(stats->point_rms_px[p] / std::max(1, stats->point_observations[p]));
    }
  }
  return std::sqrt(total_sq / static_cast<double>(std::max<long>(1, total)));
}

void CheckSharedIntrinsics(const std::vector<BaCamera>& cameras, const std::vector<int>& count,
                           int reference) {
  const BaCamera& r = cameras[reference];
  const double tolerance = 1e-9 * std::max(r.fu, r.fv);
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    if (count[c] == 0) continue;
    const BaCamera& o = cameras[c];
    const bool same = std::abs(o.fu - r.fu) <= tolerance && std::abs(o.fv - r.fv) <= tolerance &&
                      std::abs(o.u0 - r.u0) <= tolerance && std::abs(o.v0 - r.v0) <= tolerance;
    SEMVIS_CHECK(same, "BundleAdjust: shared_intrinsics: camera "
                           << c << " (fu " << o.fu << ", fv " << o.fv << ", u0 " << o.u0 << ", v0 "
                           << o.v0 << ") differs from camera " << reference);
  }
}

// The gauge point coordinate (see the header): parallel, the world axis closest to the gauge
// camera's optical axis; perspective, the largest offset from the gauge camera's centre.
int GaugeCoordinate(Model model, const CameraBlocks& gauge, const Eigen::Vector3d& point) {
  const Eigen::Matrix3d r = Eigen::Quaterniond(gauge.q).toRotationMatrix();
  Eigen::Vector3d weight;
  if (model == Model::kScaledOrthographic) {
    weight = r.row(2).transpose().cwiseAbs();
  } else {
    const Eigen::Vector3d centre = -r.transpose() * Eigen::Map<const Eigen::Vector3d>(gauge.t);
    weight = (point - centre).cwiseAbs();
  }
  int k = 0;
  weight.maxCoeff(&k);
  return k;
}

// Fills result->rotation_covariance (see the header); on failure leaves it empty and says so.
void RotationCovariance(ceres::Problem& problem, const ceres::Solver::Summary& summary,
                        const std::vector<CameraBlocks>& cams, const std::vector<int>& camera_count,
                        int threads, BundleAdjustmentResult* result) {
  std::vector<std::pair<const double*, const double*>> blocks;
  std::vector<std::size_t> block_camera;
  for (std::size_t c = 0; c < cams.size(); ++c) {
    if (camera_count[c] > 0 && !problem.IsParameterBlockConstant(cams[c].q)) {
      blocks.emplace_back(cams[c].q, cams[c].q);
      block_camera.push_back(c);
    }
  }
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::SPARSE_QR;
  covariance_options.num_threads = threads;
  ceres::Covariance covariance(covariance_options);
  if (!covariance.Compute(blocks, &problem)) {
    result->message += "; covariance: rank-deficient Jacobian";
    return;
  }
  long scalars = 0;
  double sq = 0;
  for (std::size_t c = 0; c < cams.size(); ++c) {
    scalars += 2L * result->camera_observations[c];
    sq += result->camera_observations[c] * result->camera_rms_px[c] * result->camera_rms_px[c];
  }
  const long dof = scalars - summary.num_effective_parameters_reduced;
  result->sigma_px = dof > 0 ? std::sqrt(sq / static_cast<double>(dof)) : 0.0;
  result->rotation_covariance.assign(cams.size(), Eigen::Matrix3d::Zero());
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> m;
    covariance.GetCovarianceBlockInTangentSpace(blocks[i].first, blocks[i].first, m.data());
    // Ceres' quaternion tangent delta is half the rotation vector (Plus multiplies by
    // [cos|delta|, sin|delta| delta/|delta|]): d = 2 delta.
    result->rotation_covariance[block_camera[i]] = 4 * result->sigma_px * result->sigma_px * m;
  }
}

}  // namespace

BundleAdjustmentResult BundleAdjust(const std::vector<BaObservation>& observations,
                                    const BundleAdjustmentOptions& options,
                                    std::vector<BaCamera>& cameras,
                                    std::vector<Eigen::Vector3d>& points) {
  CheckInputs(observations, options, cameras, points);
  const Model model = options.model;
  const bool perspective = model == Model::kPerspective;
  const int num_cameras = static_cast<int>(cameras.size());
  const int num_points = static_cast<int>(points.size());
  const double factor = NormalisationFactor(observations, model, cameras, points);

  std::vector<CameraBlocks> cams(num_cameras);
  for (int c = 0; c < num_cameras; ++c) cams[c] = ToBlocks(cameras[c], factor);
  if (perspective) {
    for (CameraBlocks& b : cams) {
      for (double& t : b.t) t *= factor;
    }
  }
  std::vector<Eigen::Vector3d> pts(num_points);
  for (int p = 0; p < num_points; ++p) pts[p] = factor * points[p];

  // Which observations take part, and which intrinsics block each camera uses.
  BundleAdjustmentResult result;
  result.observation_used.assign(observations.size(), 1);
  std::vector<double*> intrinsics(num_cameras);
  for (int c = 0; c < num_cameras; ++c) intrinsics[c] = cams[c].k;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const BaObservation& o = observations[i];
    const double e =
        ObservationError(model, cams[o.camera], cams[o.camera].k, pts[o.point], o.pixel);
    SEMVIS_CHECK(!perspective || std::isfinite(e), "BundleAdjust: observation "
                                                       << i << ": point " << o.point
                                                       << " is behind camera " << o.camera);
    if (!(e <= options.max_initial_error_px)) {
      result.observation_used[i] = 0;
      ++result.observations_left_out;
    }
  }
  result.observations_used = static_cast<int>(observations.size()) - result.observations_left_out;
  SEMVIS_CHECK(result.observations_used > 0, "BundleAdjust: all "
                                                 << observations.size()
                                                 << " observations exceed max_initial_error_px "
                                                 << options.max_initial_error_px);
  std::vector<int> camera_count(num_cameras, 0), point_count(num_points, 0);
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!result.observation_used[i]) continue;
    ++camera_count[observations[i].camera];
    ++point_count[observations[i].point];
  }
  const int gauge_camera = static_cast<int>(
      std::find_if(camera_count.begin(), camera_count.end(), [](int n) { return n > 0; }) -
      camera_count.begin());
  const bool shared = perspective && options.refine_intrinsics && options.shared_intrinsics;
  if (shared) {
    CheckSharedIntrinsics(cameras, camera_count, gauge_camera);
    for (int c = 0; c < num_cameras; ++c) intrinsics[c] = cams[gauge_camera].k;
  }
  result.initial_rms_px =
      ReprojectionRms(observations, model, cams, intrinsics, pts, result.observation_used, nullptr);

  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options);
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!result.observation_used[i]) continue;
    const BaObservation& o = observations[i];
    CameraBlocks& cam = cams[o.camera];
    if (perspective) {
      problem.AddResidualBlock(PerspectiveResidual::Create(o.pixel, cam.skew), loss.get(), cam.q,
                               cam.t, intrinsics[o.camera], pts[o.point].data());
    } else {
      problem.AddResidualBlock(OrthographicResidual::Create(o.pixel), loss.get(), cam.q, cam.ts,
                               pts[o.point].data());
    }
  }

  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (int p = 0; p < num_points; ++p) {
    if (point_count[p] > 0) ordering->AddElementToGroup(pts[p].data(), 0);
  }
  for (int c = 0; c < num_cameras; ++c) {
    if (camera_count[c] == 0) continue;
    CameraBlocks& cam = cams[c];
    problem.SetManifold(cam.q, new ceres::EigenQuaternionManifold);
    ordering->AddElementToGroup(cam.q, 1);
    ordering->AddElementToGroup(perspective ? cam.t : cam.ts, 1);
    if (perspective) {
      double* k = intrinsics[c];
      if (ordering->IsMember(k)) continue;  // the shared block, already set up
      ordering->AddElementToGroup(k, 1);
      if (!options.refine_intrinsics) {
        problem.SetParameterBlockConstant(k);
      } else if (!options.refine_principal_point) {
        problem.SetManifold(k, new ceres::SubsetManifold(4, {2, 3}));
      }
    }
  }
  if (options.fix_first_camera) {
    CameraBlocks& gauge = cams[gauge_camera];
    problem.SetParameterBlockConstant(gauge.q);
    problem.SetParameterBlockConstant(perspective ? gauge.t : gauge.ts);
    const int point = static_cast<int>(std::max_element(point_count.begin(), point_count.end()) -
                                       point_count.begin());
    const int coordinate = GaugeCoordinate(model, gauge, pts[point]);
    problem.SetManifold(pts[point].data(), new ceres::SubsetManifold(3, {coordinate}));
    // Eliminated with the cameras, not with the points: one point block of another tangent
    // size makes Ceres' Schur eliminator fall back from its fixed-size point kernels (<2, 3, d>)
    // to dynamic ones (100-frame bench series: linear solver 14.4 s -> 8.8 s for 7 iterations).
    ordering->AddElementToGroup(pts[point].data(), 1);
  }

  ceres::Solver::Options solver_options;
  solver_options.minimizer_type = ceres::TRUST_REGION;
  solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
  solver_options.linear_solver_ordering = ordering;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.num_threads = options.threads;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);

  result.converged = summary.termination_type == ceres::CONVERGENCE;
  result.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.message = summary.BriefReport();
  result.camera_rms_px.assign(num_cameras, 0.0);
  result.camera_observations.assign(num_cameras, 0);
  result.point_rms_px.assign(num_points, 0.0);
  result.point_observations.assign(num_points, 0);
  result.final_rms_px =
      ReprojectionRms(observations, model, cams, intrinsics, pts, result.observation_used, &result);

  if (options.compute_covariance) {
    RotationCovariance(problem, summary, cams, camera_count, options.threads, &result);
  }

  for (int c = 0; c < num_cameras; ++c) {
    if (camera_count[c] == 0) continue;
    const CameraBlocks& b = cams[c];
    BaCamera& cam = cameras[c];
    cam.camera_from_world = Eigen::Quaterniond(b.q).normalized().toRotationMatrix();
    if (perspective) {
      cam.translation = Eigen::Map<const Eigen::Vector3d>(b.t) / factor;
      const double* k = intrinsics[c];
      cam.fu = k[0];
      cam.fv = k[1];
      cam.u0 = k[2];
      cam.v0 = k[3];
    } else {
      cam.translation.head<2>() = Eigen::Vector2d(b.ts[0], b.ts[1]);
      cam.scale = b.ts[2] * factor;
    }
  }
  for (int p = 0; p < num_points; ++p) {
    if (point_count[p] > 0) points[p] = pts[p] / factor;
  }
  return result;
}

BundleAdjustmentResult BundleAdjustReconstruction(const MeasurementMatrix& data,
                                                  const BundleAdjustmentOptions& options,
                                                  Reconstruction& rec) {
  SEMVIS_CHECK(options.model == Model::kScaledOrthographic,
               "BundleAdjustReconstruction: a Reconstruction holds scaled-orthographic cameras; "
               "the model must be kScaledOrthographic");
  CheckMeasurementMatrix(data, true);
  const int frames = static_cast<int>(rec.frames.size());
  const int num_points = static_cast<int>(rec.points.size());
  SEMVIS_CHECK(frames == data.Frames(),
               "BundleAdjustReconstruction: " << frames << " frames but the measurement matrix has "
                                              << data.Frames());
  SEMVIS_CHECK(rec.point_columns.size() == rec.points.size(),
               "BundleAdjustReconstruction: " << num_points << " points but "
                                              << rec.point_columns.size() << " point_columns");
  std::vector<BaObservation> observations;
  for (int k = 0; k < num_points; ++k) {
    const int column = rec.point_columns[k];
    SEMVIS_CHECK(column >= 0 && column < data.Cols(),
                 "BundleAdjustReconstruction: point "
                     << k << ": column " << column << " out of range [0, " << data.Cols() << ")");
    for (int f = 0; f < frames; ++f) {
      if (data.w(2 * f, column) == 0) continue;
      observations.push_back(
          {f, k, Eigen::Vector2d(data.m(2 * f, column), data.m(2 * f + 1, column))});
    }
  }
  std::vector<BaCamera> cameras(frames);
  double mean_scale_before = 0;
  for (int f = 0; f < frames; ++f) {
    cameras[f].camera_from_world = rec.frames[f].camera_from_world;
    cameras[f].translation.head<2>() = rec.frames[f].translation_px;
    cameras[f].scale = rec.frames[f].scale;
    mean_scale_before += rec.frames[f].scale / frames;
  }
  std::vector<Eigen::Vector3d> points(num_points);
  for (int k = 0; k < num_points; ++k) points[k] = rec.points[k].position;

  BundleAdjustmentResult result = BundleAdjust(observations, options, cameras, points);

  // Restore the mean scale (the units convention): X -> c X, s -> s / c leaves every pixel.
  double mean_scale_after = 0;
  for (const BaCamera& cam : cameras) mean_scale_after += cam.scale / frames;
  const double c = mean_scale_after / mean_scale_before;
  for (int f = 0; f < frames; ++f) {
    ReconstructedFrame& frame = rec.frames[f];
    frame.camera_from_world = cameras[f].camera_from_world;
    frame.translation_px = cameras[f].translation.head<2>();
    frame.scale = cameras[f].scale / c;
    frame.observations = result.camera_observations[f];
    frame.rms_px = result.camera_rms_px[f];
  }
  for (int k = 0; k < num_points; ++k) {
    ReconstructedPoint& point = rec.points[k];
    point.position = c * points[k];
    point.track_length = result.point_observations[k];
    point.reprojection_error_px = result.point_rms_px[k];
  }
  rec.rms_px = result.final_rms_px;
  FitRotationAxis(rec);
  return result;
}

}  // namespace semvis
