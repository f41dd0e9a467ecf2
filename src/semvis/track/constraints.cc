#include "semvis/track/constraints.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "semvis/core/check.h"

namespace semvis {
namespace {

using SmallMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;

// Orthonormal basis (columns) of the complement of span(vectors) in R^d; fixed capacity.
SmallMatrix Complement(const SmallMatrix& vectors, int d) {
  if (vectors.cols() == 0) return SmallMatrix::Identity(d, d);
  Eigen::JacobiSVD<SmallMatrix> svd(vectors, Eigen::ComputeFullU);
  const auto& s = svd.singularValues();
  int rank = 0;
  for (int i = 0; i < s.size(); ++i) rank += s(i) > 1e-12 * s(0);
  return svd.matrixU().rightCols(d - rank);
}

using Row = Eigen::Matrix<double, 1, Eigen::Dynamic, Eigen::RowMajor, 1, kMaxCoupledUnknowns>;

void AppendRow(ConstraintMatrix* m, const Row& row, int columns) {
  SEMVIS_CHECK(m->rows() < kMaxConstraintRows,
               "more than " << kMaxConstraintRows << " constraint rows on one group of bodies");
  m->conservativeResize(m->rows() + 1, columns);
  m->row(m->rows() - 1) = row;
}

int Dof(bool se2) { return se2 ? 3 : 6; }

bool Finite(const Eigen::VectorXd& v) { return v.allFinite(); }

// Eq. 4.28: xi_i^+ = Ad^-1(e^{xi_i theta_i} ... e^{xi_n theta_n} H) xi_i, from the tip down.
SmallMatrix JacobianSpan(std::span<const Joint> joints, const SE3& station_from_model) {
  SmallMatrix span(6, static_cast<int>(joints.size()));
  SE3 tail = station_from_model;
  for (int i = static_cast<int>(joints.size()) - 1; i >= 0; --i) {
    tail = SE3::Exp(joints[i].twist * joints[i].position) * tail;
    span.col(i) = tail.AdjointInverse() * joints[i].twist;
  }
  return span;
}

}  // namespace

const char* ConstraintTypeName(ConstraintType type) {
  switch (type) {
    case ConstraintType::kPlanar: return "planar";
    case ConstraintType::kOpticalAxis: return "optical_axis";
    case ConstraintType::kLinked: return "linked";
    case ConstraintType::kKinematics: return "kinematics";
    case ConstraintType::kDirection: return "direction";
    case ConstraintType::kInequality: return "inequality";
  }
  return "?";
}

void ConstraintSet::Check(int bodies, bool se2) const {
  const int dof = Dof(se2);
  for (std::size_t i = 0; i < constraints.size(); ++i) {
    const TrackConstraint& c = constraints[i];
    const std::string where = "constraint " + std::to_string(i) + " (" + ConstraintTypeName(c.type) + ")";
    SEMVIS_CHECK(c.body >= 0 && c.body < bodies, where << ": no body " << c.body << " (" << bodies << " bodies)");
    const bool se3_only = c.type == ConstraintType::kPlanar || c.type == ConstraintType::kOpticalAxis ||
                          c.type == ConstraintType::kKinematics;
    SEMVIS_CHECK(!(se2 && se3_only), where << ": not available in SE(2) (the motion is planar already)");
    switch (c.type) {
      case ConstraintType::kPlanar:
        SEMVIS_CHECK(c.normal_in_model.allFinite() && c.normal_in_model.norm() > 1e-12,
                     where << ": the normal must be finite and non-zero");
        break;
      case ConstraintType::kOpticalAxis:
        break;
      case ConstraintType::kLinked:
        SEMVIS_CHECK(c.other_body >= 0 && c.other_body < bodies && c.other_body != c.body,
                     where << ": the linked body must be another body, not " << c.other_body);
        SEMVIS_CHECK(static_cast<int>(c.free.size()) < dof, where << ": " << c.free.size()
                                                                  << " free directions leave nothing linked");
        for (const Eigen::VectorXd& f : c.free) {
          SEMVIS_CHECK(f.size() == dof && Finite(f) && f.norm() > 0,
                       where << ": a free direction must be a finite, non-zero " << dof << "-vector");
        }
        break;
      case ConstraintType::kKinematics:
        SEMVIS_CHECK(!c.joints.empty() && c.joints.size() <= 6, where << ": needs 1 to 6 joints");
        for (const Joint& j : c.joints) {
          SEMVIS_CHECK(j.twist.allFinite() && j.twist.norm() > 0 && std::isfinite(j.position),
                       where << ": a joint twist must be finite and non-zero, its position finite");
        }
        SEMVIS_CHECK(c.station_from_model.matrix().allFinite(), where << ": station_from_model is not finite");
        break;
      case ConstraintType::kDirection:
      case ConstraintType::kInequality:
        SEMVIS_CHECK(c.twist.size() == dof && Finite(c.twist) && c.twist.norm() > 0,
                     where << ": the twist must be a finite, non-zero " << dof << "-vector");
        SEMVIS_CHECK(std::isfinite(c.max), where << ": max must be finite");
        break;
    }
  }
  for (const std::vector<int>& group : CoupledGroups(*this, bodies)) {
    SEMVIS_CHECK(static_cast<int>(group.size()) * dof <= kMaxCoupledUnknowns,
                 group.size() << " linked bodies: at most " << kMaxCoupledUnknowns / dof
                              << " can be linked into one group");
  }
}

std::vector<std::vector<int>> CoupledGroups(const ConstraintSet& set, int bodies) {
  std::vector<int> parent(bodies);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int b) {
    while (parent[b] != b) b = parent[b] = parent[parent[b]];
    return b;
  };
  for (const TrackConstraint& c : set.constraints) {
    if (c.type != ConstraintType::kLinked) continue;
    if (c.body < 0 || c.body >= bodies || c.other_body < 0 || c.other_body >= bodies) continue;
    parent[find(c.body)] = find(c.other_body);
  }
  std::vector<std::vector<int>> groups;
  std::vector<int> index(bodies, -1);
  for (int b = 0; b < bodies; ++b) {
    const int root = find(b);
    if (index[root] < 0) {
      index[root] = static_cast<int>(groups.size());
      groups.emplace_back();
    }
    groups[index[root]].push_back(b);
  }
  return groups;
}

std::vector<Eigen::Matrix<double, 6, 1>> BodyJacobianColumns(std::span<const Joint> joints,
                                                             const SE3& station_from_model) {
  const SmallMatrix span = JacobianSpan(joints, station_from_model);
  std::vector<Eigen::Matrix<double, 6, 1>> columns(joints.size());
  for (std::size_t i = 0; i < joints.size(); ++i) columns[i] = span.col(static_cast<int>(i));
  return columns;
}

void BuildConstraintRows(const ConstraintSet& set, std::span<const int> group, bool se2,
                         bool optical_axis, std::span<const SE3> camera_from_model,
                         std::span<const SE2> planar, ConstraintRows* rows) {
  const int dof = Dof(se2);
  const int columns = dof * static_cast<int>(group.size());
  rows->equality.resize(0, columns);
  rows->inequality.resize(0, columns);
  rows->bound.resize(0);
  auto column_of = [&](int body) {
    const auto it = std::find(group.begin(), group.end(), body);
    return it == group.end() ? -1 : dof * static_cast<int>(it - group.begin());
  };
  Row row(columns);
  auto equality = [&](int body, const Eigen::Matrix<double, 1, Eigen::Dynamic, Eigen::RowMajor, 1, 6>& c) {
    row.setZero();
    row.segment(column_of(body), dof) = c;
    AppendRow(&rows->equality, row, columns);
  };

  // Eq. 4.22 once per group: for linked bodies the link carries it to the others up to their
  // free directions. A second row would differ from the first only by (free motion) x (the
  // body's tilt out of the image plane), and the rank test would then lock the free direction
  // (the gripper's opening) whenever the tilt passes ~1e-6 rad.
  bool axis_done = false;
  if (optical_axis && !se2) {
    equality(group.front(), camera_from_model[group.front()].Adjoint().row(2));
    axis_done = true;
  }
  for (const TrackConstraint& c : set.constraints) {
    const int col = column_of(c.body);
    if (col < 0) continue;
    switch (c.type) {
      case ConstraintType::kOpticalAxis:
        if (!axis_done) equality(c.body, camera_from_model[c.body].Adjoint().row(2));
        axis_done = true;
        break;
      case ConstraintType::kPlanar: {  // eq. 4.16-4.17 about the plane normal n
        const Eigen::Vector3d n = c.normal_in_model.normalized();
        SmallMatrix nm(3, 1);
        nm.col(0) = n;
        const SmallMatrix in_plane = Complement(nm, 3);
        Eigen::Matrix<double, 1, 6> r = Eigen::Matrix<double, 1, 6>::Zero();
        r.head<3>() = n.transpose();
        equality(c.body, r);
        for (int k = 0; k < in_plane.cols(); ++k) {
          r.setZero();
          r.tail<3>() = in_plane.col(k).transpose();
          equality(c.body, r);
        }
        break;
      }
      case ConstraintType::kLinked: {  // eq. 4.24-4.26 in body's frame
        const int other = column_of(c.other_body);
        SmallMatrix free(dof, static_cast<int>(c.free.size()));
        for (std::size_t k = 0; k < c.free.size(); ++k) free.col(static_cast<int>(k)) = c.free[k];
        const SmallMatrix locked = Complement(free, dof);
        SmallMatrix ad(dof, dof);
        if (se2) {
          ad = (planar[c.body].Inverse() * planar[c.other_body]).Adjoint();
        } else {
          ad = (camera_from_model[c.body].Inverse() * camera_from_model[c.other_body]).Adjoint();
        }
        for (int k = 0; k < locked.cols(); ++k) {
          row.setZero();
          row.segment(col, dof) = locked.col(k).transpose();
          row.segment(other, dof) = -locked.col(k).transpose() * ad;
          AppendRow(&rows->equality, row, columns);
        }
        break;
      }
      case ConstraintType::kKinematics: {  // the update lies in the body Jacobian's span
        const SmallMatrix locked = Complement(JacobianSpan(c.joints, c.station_from_model), 6);
        for (int k = 0; k < locked.cols(); ++k) equality(c.body, locked.col(k).transpose());
        break;
      }
      case ConstraintType::kDirection:  // eq. 4.30: diag(c) alpha <= 0
        for (int i = 0; i < dof; ++i) {
          if (std::abs(c.twist(i)) <= 1e-12 * c.twist.cwiseAbs().maxCoeff()) continue;
          row.setZero();
          row(col + i) = c.twist(i) >= 0 ? -1.0 : 1.0;
          AppendRow(&rows->inequality, row, columns);
          rows->bound.conservativeResize(rows->bound.size() + 1);
          rows->bound(rows->bound.size() - 1) = 0.0;
        }
        break;
      case ConstraintType::kInequality:
        row.setZero();
        row.segment(col, dof) = c.twist.transpose();
        AppendRow(&rows->inequality, row, columns);
        rows->bound.conservativeResize(rows->bound.size() + 1);
        rows->bound(rows->bound.size() - 1) = c.max;
        break;
    }
  }
}

}  // namespace semvis
