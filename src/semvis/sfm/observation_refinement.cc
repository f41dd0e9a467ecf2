#include "semvis/sfm/observation_refinement.h"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <thread>

#include "semvis/core/check.h"
#include "semvis/sfm/surface_mesh.h"

namespace semvis {

bool ObservationRefinementOptions::Check() const {
  return rounds >= 0 && half_width_px >= 1 && half_width_px <= 32 && normal_neighbours >= 3 &&
         max_iterations >= 1 && max_shift_px > 0 && std::isfinite(max_shift_px) &&
         min_ncc >= -1 && min_ncc <= 1 && max_foreshortening >= 1 &&
         std::isfinite(max_foreshortening) && threads >= 1 && extend_max_angle_deg >= 0 &&
         extend_max_angle_deg < 90 && extend_min_ncc >= -1 && extend_min_ncc <= 1 &&
         surface_outlier_factor >= 0 && std::isfinite(surface_outlier_factor) &&
         extend_min_step_deg >= 0 && extend_min_step_deg < 90 &&
         surface_neighbours >= 3 && point_sigma_factor >= 0 && std::isfinite(point_sigma_factor) &&
         reference_margin_deg >= 0 && reference_margin_deg <= 180;
}

namespace {

// Bilinear grey value and its gradient (that of the bilinear interpolant); false when the
// 2 x 2 neighbourhood leaves the image. Hand-written: it is the inner loop (tens of millions
// of samples on a 100-frame series), and cv::remap would need a patch copy per step.
bool Sample(const ImageU8& image, double x, double y, double& value, double& gx, double& gy) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int u = static_cast<int>(fx), v = static_cast<int>(fy);
  if (u < 0 || v < 0 || u + 1 >= image.width() || v + 1 >= image.height()) return false;
  const double ax = x - fx, ay = y - fy;
  const std::uint8_t* r0 = image.row(v) + u;
  const std::uint8_t* r1 = image.row(v + 1) + u;
  const double i00 = r0[0], i10 = r0[1], i01 = r1[0], i11 = r1[1];
  const double top = i00 + ax * (i10 - i00), bottom = i01 + ax * (i11 - i01);
  value = top + ay * (bottom - top);
  gx = (1 - ay) * (i10 - i00) + ay * (i11 - i01);
  gy = bottom - top;
  return true;
}

// The patch of one track: reference samples, window weights, offsets.
struct Patch {
  std::vector<Eigen::Vector2d> offsets;
  std::vector<double> weights;
  std::vector<double> reference;
  // Set by SetReference: w_k R_k, sum w, sum w R, and sum w * sum w R^2 - (sum w R)^2.
  std::vector<double> weighted_reference;
  double sum_w = 0, sum_r = 0, variance_r = 0;
};

// Fills the reference sums; false for a flat (textureless) reference patch.
bool SetReference(Patch& patch) {
  patch.sum_w = patch.sum_r = 0;
  double sum_rr = 0;
  for (std::size_t k = 0; k < patch.offsets.size(); ++k) {
    patch.weighted_reference[k] = patch.weights[k] * patch.reference[k];
    patch.sum_w += patch.weights[k];
    patch.sum_r += patch.weighted_reference[k];
    sum_rr += patch.weighted_reference[k] * patch.reference[k];
  }
  patch.variance_r = sum_rr * patch.sum_w - patch.sum_r * patch.sum_r;
  return patch.variance_r > 1e-9 * patch.sum_w * patch.sum_w;
}

Patch MakePatch(int half_width) {
  Patch patch;
  const double sigma = half_width / 2.0;
  for (int dy = -half_width; dy <= half_width; ++dy) {
    for (int dx = -half_width; dx <= half_width; ++dx) {
      patch.offsets.emplace_back(dx, dy);
      patch.weights.push_back(std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma)));
    }
  }
  patch.reference.resize(patch.offsets.size());
  patch.weighted_reference.resize(patch.offsets.size());
  return patch;
}

enum class Outcome { kRefined, kNcc, kShift, kGeometry };

// Weighted sums over the patch at one position, from which the Gauss-Newton system for any
// gain and offset follows: with J_k = [a gx, a gy, T, 1] and r_k = a T + b - R,
//   J^T W J = [a^2 Sxx, a^2 Sxy, a SxT, a Sx; . a^2 Syy, a SyT, a Sy; . . STT, ST; . . . S1]
//   J^T W r = [a (a SxT + b Sx - SxR), a (a SyT + b Sy - SyR), a STT + b ST - STR, a ST + b S1 - SR].
// So one pass of sampling serves both the radiometric start and the step.
struct PatchSums {
  double xx = 0, xy = 0, yy = 0, xt = 0, yt = 0, x = 0, y = 0, tt = 0, t = 0;
  double xr = 0, yr = 0, tr = 0;
};

// False when a sample leaves the image.
bool SumPatch(const ImageU8& image, const Patch& patch, const Eigen::Matrix2d& h,
              const Eigen::Vector2d& p, PatchSums& s) {
  s = PatchSums();
  for (std::size_t k = 0; k < patch.offsets.size(); ++k) {
    const Eigen::Vector2d x = p + h * patch.offsets[k];
    double value, gx, gy;
    if (!Sample(image, x.x(), x.y(), value, gx, gy)) return false;
    const double w = patch.weights[k], wr = patch.weighted_reference[k];
    const double wgx = w * gx, wgy = w * gy, wt = w * value;
    s.xx += wgx * gx;
    s.xy += wgx * gy;
    s.yy += wgy * gy;
    s.xt += wgx * value;
    s.yt += wgy * value;
    s.x += wgx;
    s.y += wgy;
    s.tt += wt * value;
    s.t += wt;
    s.xr += gx * wr;
    s.yr += gy * wr;
    s.tr += value * wr;
  }
  return true;
}

// Gauss-Newton over (p, gain, offset); see the header. The correlation is that of the last
// sampled position, one step (under 0.01 px at convergence) before the returned p.
Outcome MatchPatchFlat(const ImageU8& image, const Patch& patch, const Eigen::Matrix2d& h,
                       const ObservationRefinementOptions& options, Eigen::Vector2d& p,
                       double& ncc) {
  const Eigen::Vector2d start = p;
  double gain = 1, offset = 0;
  PatchSums s;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    if (!SumPatch(image, patch, h, p, s)) return Outcome::kGeometry;
    const double vt = s.tt * patch.sum_w - s.t * s.t;
    const double cov = s.tr * patch.sum_w - s.t * patch.sum_r;
    if (!(vt > 0)) return Outcome::kNcc;
    ncc = cov / std::sqrt(vt * patch.variance_r);
    if (iteration == 0) {
      // Radiometry from the moments, so the first step is about geometry.
      gain = std::sqrt(patch.variance_r / vt);
      offset = (patch.sum_r - gain * s.t) / patch.sum_w;
    }
    Eigen::Matrix4d jtj;
    const double a = gain, b = offset;
    jtj << a * a * s.xx, a * a * s.xy, a * s.xt, a * s.x,  //
        a * a * s.xy, a * a * s.yy, a * s.yt, a * s.y,     //
        a * s.xt, a * s.yt, s.tt, s.t,                     //
        a * s.x, a * s.y, s.t, patch.sum_w;
    const Eigen::Vector4d jtr(a * (a * s.xt + b * s.x - s.xr), a * (a * s.yt + b * s.y - s.yr),
                              a * s.tt + b * s.t - s.tr, a * s.t + b * patch.sum_w - patch.sum_r);
    const Eigen::Vector4d step = jtj.ldlt().solve(-jtr);
    if (!step.allFinite()) return Outcome::kShift;
    p += step.head<2>();
    gain += step[2];
    offset += step[3];
    if ((p - start).norm() > options.max_shift_px) return Outcome::kShift;
    if (step.head<2>().norm() < 0.01) break;
  }
  return ncc >= options.min_ncc ? Outcome::kRefined : Outcome::kNcc;
}

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Normal equations of the ramp model at one position and radiometry q = (a, cx, cy, b):
// sample k predicts R_k by (a + cx dx_k + cy dy_k) T_k + b, so
//   J_k = [g_k gx, g_k gy, T_k, dx_k T_k, dy_k T_k, 1],  g_k = a + cx dx_k + cy dy_k.
// Also the plain moments sum w T, sum w T^2, sum w T R of the correlation. False when a
// sample leaves the image.
bool SumRampPatch(const ImageU8& image, const Patch& patch, const Eigen::Matrix2d& h,
                  const Eigen::Vector2d& p, const Eigen::Vector4d& q, Matrix6d& jtj,
                  Vector6d& jtr, double& sum_t, double& sum_tt, double& sum_tr) {
  jtj.setZero();
  jtr.setZero();
  sum_t = sum_tt = sum_tr = 0;
  for (std::size_t k = 0; k < patch.offsets.size(); ++k) {
    const Eigen::Vector2d& d = patch.offsets[k];
    const Eigen::Vector2d x = p + h * d;
    double value, gx, gy;
    if (!Sample(image, x.x(), x.y(), value, gx, gy)) return false;
    const double w = patch.weights[k];
    const double g = q[0] + q[1] * d.x() + q[2] * d.y();
    Vector6d j;
    j << g * gx, g * gy, value, d.x() * value, d.y() * value, 1.0;
    const double residual = g * value + q[3] - patch.reference[k];
    jtj.selfadjointView<Eigen::Upper>().rankUpdate(j, w);
    jtr += (w * residual) * j;
    sum_t += w * value;
    sum_tt += w * value * value;
    sum_tr += value * patch.weighted_reference[k];
  }
  jtj.triangularView<Eigen::StrictlyLower>() = jtj.transpose();
  return true;
}

// Gauss-Newton over (p, gain, gain ramp, offset): the tilt yield of the other view changes
// the brightness across the patch, and with a uniform gain that ramp pulls the match towards
// the brighter side (docs/reconstruction_results.md, the tilt series).
Outcome MatchPatchRamp(const ImageU8& image, const Patch& patch, const Eigen::Matrix2d& h,
                       const ObservationRefinementOptions& options, Eigen::Vector2d& p,
                       double& ncc) {
  const Eigen::Vector2d start = p;
  Eigen::Vector4d q(1, 0, 0, 0);
  Matrix6d jtj;
  Vector6d jtr;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    double t, tt, tr;
    if (!SumRampPatch(image, patch, h, p, q, jtj, jtr, t, tt, tr)) return Outcome::kGeometry;
    const double vt = tt * patch.sum_w - t * t;
    const double cov = tr * patch.sum_w - t * patch.sum_r;
    if (!(vt > 0)) return Outcome::kNcc;
    ncc = cov / std::sqrt(vt * patch.variance_r);
    if (iteration == 0) {
      // Gain and offset from the moments, so the first step is about geometry. The sums were
      // taken at q = (1, 0, 0, 0): J scales by a in its position columns, and the residual
      // a T + b - R = (T - R) + (a - 1) T + b, T and 1 being J's columns 2 and 5.
      const double a = std::sqrt(patch.variance_r / vt);
      const double b = (patch.sum_r - a * t) / patch.sum_w;
      jtr += (a - 1) * jtj.col(2) + b * jtj.col(5);
      const Vector6d scale = (Vector6d() << a, a, 1, 1, 1, 1).finished();
      jtr = jtr.cwiseProduct(scale);
      jtj = scale.asDiagonal() * jtj * scale.asDiagonal();
      q = Eigen::Vector4d(a, 0, 0, b);
    }
    const Vector6d step = jtj.ldlt().solve(-jtr);
    if (!step.allFinite()) return Outcome::kShift;
    p += step.head<2>();
    q += step.tail<4>();
    if ((p - start).norm() > options.max_shift_px) return Outcome::kShift;
    if (step.head<2>().norm() < 0.01) break;
  }
  return ncc >= options.min_ncc ? Outcome::kRefined : Outcome::kNcc;
}

Outcome MatchPatch(const ImageU8& image, const Patch& patch, const Eigen::Matrix2d& h,
                   const ObservationRefinementOptions& options, Eigen::Vector2d& p,
                   double& ncc) {
  return options.gain_ramp ? MatchPatchRamp(image, patch, h, options, p, ncc)
                           : MatchPatchFlat(image, patch, h, options, p, ncc);
}

// A_f U: the image of the tangent basis in frame f.
Eigen::Matrix2d ProjectedBasis(const ReconstructedFrame& frame, const Eigen::Matrix<double, 3, 2>& u) {
  return frame.Linear() * u;
}

}  // namespace

int ReferenceFrame(const Reconstruction& rec, const std::vector<int>& frames,
                   const Eigen::Vector3d& normal, double margin_deg) {
  SEMVIS_CHECK(!frames.empty(), "ReferenceFrame: no frames");
  for (int f : frames) {
    SEMVIS_CHECK(f >= 0 && f < static_cast<int>(rec.frames.size()),
                 "ReferenceFrame: frame " << f << " of " << rec.frames.size());
  }
  const auto view = [&](int f) -> Eigen::Vector3d {
    return rec.frames[f].camera_from_world.row(2).transpose();
  };
  // A frame's largest angle to the track's others (computed twice rather than stored: this
  // runs once per point and track, and a track has tens of frames at most).
  const auto spread_rad = [&](int f) {
    double worst = 2;
    for (int g : frames) worst = std::min(worst, view(f).dot(view(g)));
    return std::acos(std::clamp(worst, -1.0, 1.0));
  };
  double smallest = 4;
  for (int f : frames) smallest = std::min(smallest, spread_rad(f));
  const double limit_rad = smallest + margin_deg * std::numbers::pi / 180 + 1e-12;
  int best = frames.front();
  double best_frontal = -1;
  for (int f : frames) {
    if (spread_rad(f) > limit_rad) continue;
    const double frontal = std::abs(normal.dot(view(f)));
    if (frontal > best_frontal) {
      best_frontal = frontal;
      best = f;
    }
  }
  return best;
}

namespace {

// Per-worker buffers, reused from point to point.
struct Scratch {
  Patch patch;
  std::vector<int> frames;
  std::vector<std::pair<double, int>> order;  // (cos to the reference view, frame)
  std::vector<int> unmatched;                  // observed frames whose match failed
};

struct Counts {
  int refined = 0, ncc = 0, shift = 0, geometry = 0, added = 0, dropped = 0;
  int tried = 0;  // tracks that reached the matching
  double shift_sum = 0;
};

void RefinePoint(const Reconstruction& rec, const std::vector<const ImageU8*>& images,
                 const Eigen::Vector3d& normal, int k, const ObservationRefinementOptions& options,
                 Scratch& scratch, MeasurementMatrix& out, std::vector<std::uint8_t>& unconfirmed,
                 Counts& counts) {
  const MeasurementMatrix& obs = rec.observations;
  Patch& patch = scratch.patch;
  std::vector<int>& frames = scratch.frames;  // the track's frames, extended as it grows
  frames.clear();
  scratch.unmatched.clear();
  int confirmed = 0;  // observations refined or added
  for (int f = 0; f < obs.Frames(); ++f) {
    if (obs.w(2 * f, k) != 0) frames.push_back(f);
  }
  if (frames.size() < 2) return;
  Eigen::Matrix<double, 3, 2> u;
  const Eigen::Vector3d t0 = normal.unitOrthogonal();
  u.col(0) = t0;
  u.col(1) = normal.cross(t0);
  const int r = ReferenceFrame(rec, frames, normal, options.reference_margin_deg);
  const Eigen::Matrix2d basis_r = ProjectedBasis(rec.frames[r], u);
  const double det_r = basis_r.determinant();
  const Eigen::Vector2d xr(obs.m(2 * r, k), obs.m(2 * r + 1, k));
  // Edge-on in the reference: no patch. Its scale is ~ s_r^2 for a frontal plane.
  if (std::abs(det_r) < 1e-3 * rec.frames[r].scale * rec.frames[r].scale) {
    counts.geometry += static_cast<int>(frames.size()) - 1;
    return;
  }
  for (std::size_t s = 0; s < patch.offsets.size(); ++s) {
    double gx, gy;
    if (!Sample(*images[r], xr.x() + patch.offsets[s].x(), xr.y() + patch.offsets[s].y(),
                patch.reference[s], gx, gy)) {
      counts.geometry += static_cast<int>(frames.size()) - 1;
      return;
    }
  }
  if (!SetReference(patch)) {
    counts.ncc += static_cast<int>(frames.size()) - 1;
    return;
  }
  const Eigen::Matrix2d basis_r_inverse = basis_r.inverse();
  // Observed frames first, then the frames that missed the point, nearest to the reference
  // view first, each at least extend_min_step_deg from every frame the track has by then.
  scratch.order.clear();
  for (int f : frames) {
    if (f != r) scratch.order.push_back({2.0, f});
  }
  const std::size_t observed_count = scratch.order.size();
  if (options.extend_max_angle_deg > 0) {
    const Eigen::Vector3d view_r = rec.frames[r].camera_from_world.row(2).transpose();
    const double min_cos = std::cos(options.extend_max_angle_deg * std::numbers::pi / 180);
    for (int f = 0; f < obs.Frames(); ++f) {
      const double c = rec.frames[f].camera_from_world.row(2).dot(view_r);
      if (obs.w(2 * f, k) == 0 && c >= min_cos) scratch.order.push_back({c, f});
    }
    std::sort(scratch.order.begin() + observed_count, scratch.order.end(),
              [](const auto& x, const auto& y) { return x.first > y.first; });
  }
  const double step_cos = std::cos(options.extend_min_step_deg * std::numbers::pi / 180);
  const Eigen::Vector3d& x_world = rec.points[k].position;
  for (std::size_t i = 0; i < scratch.order.size(); ++i) {
    const int f = scratch.order[i].second;
    const bool observed = i < observed_count;
    const ReconstructedFrame& frame = rec.frames[f];
    Eigen::Vector2d p;
    if (observed) {
      p = Eigen::Vector2d(obs.m(2 * f, k), obs.m(2 * f + 1, k));
    } else {
      const Eigen::Vector3d view_f = frame.camera_from_world.row(2).transpose();
      const bool crowded = std::any_of(frames.begin(), frames.end(), [&](int g) {
        return rec.frames[g].camera_from_world.row(2).dot(view_f) > step_cos;
      });
      if (crowded) continue;
      p = frame.Project(x_world);
    }
    const Eigen::Matrix2d h = ProjectedBasis(frame, u) * basis_r_inverse;
    const Eigen::Vector2d sv = Eigen::JacobiSVD<Eigen::Matrix2d>(h).singularValues();
    // det(H) < 0: the plane faces away from frame f (seen from behind).
    if (h.determinant() <= 0 || !(sv[0] <= options.max_foreshortening &&
                                  sv[1] * options.max_foreshortening >= 1)) {
      if (observed) {
        ++counts.geometry;
        scratch.unmatched.push_back(f);
      }
      continue;
    }
    const Eigen::Vector2d start = p;
    const double min_ncc = observed ? options.min_ncc : options.extend_min_ncc;
    double ncc = 0;
    const Outcome outcome = MatchPatch(*images[f], scratch.patch, h, options, p, ncc);
    if (outcome == Outcome::kRefined && ncc >= min_ncc) {
      ++confirmed;
      out.m(2 * f, k) = p.x();
      out.m(2 * f + 1, k) = p.y();
      if (observed) {
        ++counts.refined;
        counts.shift_sum += (p - start).norm();
      } else {
        out.w(2 * f, k) = out.w(2 * f + 1, k) = 1;
        frames.push_back(f);
        ++counts.added;
      }
    } else if (observed) {
      scratch.unmatched.push_back(f);
      switch (outcome) {
        case Outcome::kRefined:  // correlation below min_ncc
        case Outcome::kNcc: ++counts.ncc; break;
        case Outcome::kShift: ++counts.shift; break;
        case Outcome::kGeometry: ++counts.geometry; break;
      }
    }
  }
  // A track none of whose matches succeeded is decided for the whole series (see
  // RefineObservations); the others lose their unconfirmed observations here.
  ++counts.tried;
  if (confirmed == 0) {
    unconfirmed[k] = 1;
  } else if (options.drop_unmatched) {
    for (int f : scratch.unmatched) out.w(2 * f, k) = out.w(2 * f + 1, k) = 0;
    counts.dropped += static_cast<int>(scratch.unmatched.size());
  }
}

}  // namespace

ObservationRefinementResult RefineObservations(const Reconstruction& rec,
                                               const std::vector<const ImageU8*>& images,
                                               const ObservationRefinementOptions& options) {
  SEMVIS_CHECK(options.Check(), "RefineObservations: invalid ObservationRefinementOptions");
  const MeasurementMatrix& obs = rec.observations;
  SEMVIS_CHECK(obs.Frames() == static_cast<int>(rec.frames.size()) &&
                   obs.Cols() == static_cast<int>(rec.points.size()),
               "RefineObservations: observations are " << obs.Rows() << " x " << obs.Cols()
                                                       << " for " << rec.frames.size()
                                                       << " frames and " << rec.points.size()
                                                       << " points");
  SEMVIS_CHECK(images.size() == rec.frames.size(),
               "RefineObservations: " << images.size() << " images for " << rec.frames.size()
                                      << " frames");
  for (std::size_t f = 0; f < images.size(); ++f) {
    SEMVIS_CHECK(images[f] != nullptr && !images[f]->empty(),
                 "RefineObservations: image of frame " << f << " is missing");
  }
  ObservationRefinementResult result;
  result.observations = obs;
  const int points = obs.Cols();
  if (points <= options.normal_neighbours) return result;
  std::vector<Eigen::Vector3d> positions(points);
  for (int k = 0; k < points; ++k) positions[k] = rec.points[k].position;
  const std::vector<Eigen::Vector3d> normals = EstimateNormals(positions, options.normal_neighbours);

  // Each worker writes only the columns of its own points, so the output needs no lock. The
  // counts and the shift sum are kept per chunk of points and summed in chunk order, so they
  // do not depend on which worker took which chunk (a per-worker floating sum did).
  const int workers = std::min(options.threads, std::max(1, points / 256));
  constexpr int kChunk = 64;
  std::vector<Counts> counts((points + kChunk - 1) / kChunk);
  std::vector<std::uint8_t> unconfirmed(points, 0);  // per point; each worker writes its own
  std::atomic<int> next{0};
  const auto work = [&](int) {
    Scratch scratch;
    scratch.patch = MakePatch(options.half_width_px);
    for (int begin = next.fetch_add(kChunk); begin < points; begin = next.fetch_add(kChunk)) {
      for (int k = begin; k < std::min(points, begin + kChunk); ++k) {
        RefinePoint(rec, images, normals[k], k, options, scratch, result.observations,
                    unconfirmed, counts[begin / kChunk]);
      }
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < workers; ++t) threads.emplace_back(work, t);
  work(0);
  for (std::thread& t : threads) t.join();
  double shift_sum = 0;
  int tried = 0;
  for (const Counts& c : counts) {
    tried += c.tried;
    result.refined += c.refined;
    result.rejected_ncc += c.ncc;
    result.rejected_shift += c.shift;
    result.rejected_geometry += c.geometry;
    result.added += c.added;
    result.dropped += c.dropped;
    shift_sum += c.shift_sum;
  }
  result.mean_shift_px = result.refined > 0 ? shift_sum / result.refined : 0.0;
  // Tracks whose every match failed: where the matching confirms most tracks of the series,
  // such a track is one whose views all disagree with its reference (slid keypoints, a wrong
  // match) and goes; where it confirms few, the planes (normals) or the texture are at fault,
  // not the tracks, and they are kept as measured (the 100x specimen series: jet normals of
  // its sparse, shallow cloud tens of degrees off; dropping there left 5 of 625 points).
  const int unconfirmed_tracks =
      static_cast<int>(std::count(unconfirmed.begin(), unconfirmed.end(), 1));
  result.unconfirmed_tracks = unconfirmed_tracks;
  if (options.drop_unmatched && 2 * unconfirmed_tracks <= tried) {
    for (int k = 0; k < points; ++k) {
      if (!unconfirmed[k]) continue;
      result.dropped += static_cast<int>(result.observations.w.col(k).sum() / 2);
      result.observations.w.col(k).setZero();
    }
    result.unconfirmed_dropped = true;
  }
  return result;
}

}  // namespace semvis
