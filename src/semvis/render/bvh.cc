#include "semvis/render/bvh.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr int kMaxLeafSize = 4;
constexpr int kNumBins = 16;
// Past this depth the build splits at the median, which halves the count, so the depth
// stays below kForceMedianDepth + 32 and a fixed traversal stack suffices.
constexpr int kForceMedianDepth = 96;
constexpr int kMaxStack = 160;
// Relative cost of one node visit against one triangle test in the SAH.
constexpr double kTraversalCost = 1.0;

struct Box {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  void Grow(const Eigen::Vector3d& p) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  void Grow(const Box& b) {
    lo = lo.cwiseMin(b.lo);
    hi = hi.cwiseMax(b.hi);
  }
  double HalfArea() const {
    if (!(hi.x() >= lo.x())) return 0.0;
    const Eigen::Vector3d d = hi - lo;
    return d.x() * d.y() + d.y() * d.z() + d.z() * d.x();
  }
};

struct BuildItem {
  Box box;
  Eigen::Vector3d centroid;
  int triangle = 0;
};

}  // namespace

bool IntersectTriangle(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                       const Eigen::Vector3d& v0, const Eigen::Vector3d& v1,
                       const Eigen::Vector3d& v2, double t_min, double t_max, double* t,
                       double* b1, double* b2) {
  const Eigen::Vector3d e1 = v1 - v0;
  const Eigen::Vector3d e2 = v2 - v0;
  const Eigen::Vector3d pvec = dir.cross(e2);
  const double det = e1.dot(pvec);
  // No epsilon: models are in metres, so |det| ~ 1e-12 is a normal micrometre triangle.
  if (det == 0.0) return false;
  const double inv_det = 1.0 / det;
  const Eigen::Vector3d tvec = origin - v0;
  const double u = tvec.dot(pvec) * inv_det;
  if (!(u >= 0.0 && u <= 1.0)) return false;  // written so that NaN fails
  const Eigen::Vector3d qvec = tvec.cross(e1);
  const double v = dir.dot(qvec) * inv_det;
  if (!(v >= 0.0 && u + v <= 1.0)) return false;
  const double tt = e2.dot(qvec) * inv_det;
  if (!(tt > t_min && tt < t_max)) return false;
  *t = tt;
  *b1 = u;
  *b2 = v;
  return true;
}

Bvh::Bvh(const TriangleMesh& mesh) {
  const int n = static_cast<int>(mesh.triangles.size());
  const int num_vertices = static_cast<int>(mesh.vertices.size());
  std::vector<BuildItem> items(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3i& tri = mesh.triangles[i];
    for (int k = 0; k < 3; ++k) {
      SEMVIS_CHECK(tri[k] >= 0 && tri[k] < num_vertices,
                   "mesh triangle " << i << " indexes vertex " << tri[k] << ", mesh has "
                                    << num_vertices << " vertices");
      items[i].box.Grow(mesh.vertices[tri[k]]);
    }
    items[i].centroid = 0.5 * (items[i].box.lo + items[i].box.hi);
    items[i].triangle = i;
  }
  if (n == 0) return;
  nodes_.reserve(2 * n / kMaxLeafSize + 1);

  struct Task {
    int node, begin, end, depth;
  };
  std::vector<Task> tasks;
  nodes_.emplace_back();
  tasks.push_back({0, 0, n, 1});
  while (!tasks.empty()) {
    const Task task = tasks.back();
    tasks.pop_back();
    depth_ = std::max(depth_, task.depth);
    Box box, centroid_box;
    for (int i = task.begin; i < task.end; ++i) {
      box.Grow(items[i].box);
      centroid_box.Grow(items[i].centroid);
    }
    nodes_[task.node].lo = box.lo;
    nodes_[task.node].hi = box.hi;
    const int count = task.end - task.begin;
    auto make_leaf = [&] {
      nodes_[task.node].first = task.begin;
      nodes_[task.node].count = count;
    };
    if (count <= kMaxLeafSize) {
      make_leaf();
      continue;
    }
    const Eigen::Vector3d extent = centroid_box.hi - centroid_box.lo;
    int split_axis = 0;
    extent.maxCoeff(&split_axis);
    int mid = -1;
    if (extent[split_axis] > 0.0 && task.depth < kForceMedianDepth) {
      // Binned SAH over all three axes.
      double best_cost = std::numeric_limits<double>::infinity();
      int best_axis = -1, best_bin = -1;
      for (int axis = 0; axis < 3; ++axis) {
        if (!(extent[axis] > 0.0)) continue;
        std::array<Box, kNumBins> bins;
        std::array<int, kNumBins> counts{};
        const double scale = kNumBins / extent[axis];
        for (int i = task.begin; i < task.end; ++i) {
          const int b = std::min(
              kNumBins - 1,
              static_cast<int>((items[i].centroid[axis] - centroid_box.lo[axis]) * scale));
          bins[b].Grow(items[i].box);
          ++counts[b];
        }
        std::array<double, kNumBins> right_area{};
        std::array<int, kNumBins> right_count{};
        Box acc;
        int acc_count = 0;
        for (int b = kNumBins - 1; b > 0; --b) {
          acc.Grow(bins[b]);
          acc_count += counts[b];
          right_area[b] = acc.HalfArea();
          right_count[b] = acc_count;
        }
        acc = Box();
        acc_count = 0;
        for (int b = 0; b < kNumBins - 1; ++b) {  // split between bin b and b + 1
          acc.Grow(bins[b]);
          acc_count += counts[b];
          if (acc_count == 0 || right_count[b + 1] == 0) continue;
          const double cost =
              acc.HalfArea() * acc_count + right_area[b + 1] * right_count[b + 1];
          if (cost < best_cost) {
            best_cost = cost;
            best_axis = axis;
            best_bin = b;
          }
        }
      }
      const double parent_area = box.HalfArea();
      const double leaf_cost = count;
      if (best_axis >= 0) {
        const double split_cost =
            parent_area > 0.0 ? kTraversalCost + best_cost / parent_area : kTraversalCost;
        if (split_cost < leaf_cost || count > kMaxLeafSize) {
          const double scale = kNumBins / extent[best_axis];
          const double lo = centroid_box.lo[best_axis];
          auto it = std::partition(
              items.begin() + task.begin, items.begin() + task.end, [&](const BuildItem& item) {
                return std::min(kNumBins - 1,
                                static_cast<int>((item.centroid[best_axis] - lo) * scale)) <=
                       best_bin;
              });
          mid = static_cast<int>(it - items.begin());
          split_axis = best_axis;
        }
      }
    }
    if (mid <= task.begin || mid >= task.end) {
      // Median split (coincident centroids, or forced by depth).
      mid = task.begin + count / 2;
      std::nth_element(items.begin() + task.begin, items.begin() + mid,
                       items.begin() + task.end,
                       [&](const BuildItem& a, const BuildItem& b) {
                         return a.centroid[split_axis] < b.centroid[split_axis];
                       });
    }
    // Siblings are adjacent: the low child at `first`, the high child at first + 1.
    const int left = static_cast<int>(nodes_.size());
    nodes_.emplace_back();
    nodes_.emplace_back();
    nodes_[task.node].first = left;
    nodes_[task.node].count = 0;
    nodes_[task.node].axis = split_axis;
    tasks.push_back({left + 1, mid, task.end, task.depth + 1});
    tasks.push_back({left, task.begin, mid, task.depth + 1});
  }
  SEMVIS_CHECK_RUNTIME(depth_ < kMaxStack, "BVH depth " << depth_ << " exceeds the traversal stack");

  tris_.resize(n);
  tri_index_.resize(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3i& tri = mesh.triangles[items[i].triangle];
    tri_index_[i] = items[i].triangle;
    tris_[i].v0 = mesh.vertices[tri[0]];
    tris_[i].e1 = mesh.vertices[tri[1]] - mesh.vertices[tri[0]];
    tris_[i].e2 = mesh.vertices[tri[2]] - mesh.vertices[tri[0]];
  }
}

const Eigen::Vector3d& Bvh::bounds_min() const {
  SEMVIS_CHECK(!nodes_.empty(), "bounds of an empty BVH");
  return nodes_[0].lo;
}

const Eigen::Vector3d& Bvh::bounds_max() const {
  SEMVIS_CHECK(!nodes_.empty(), "bounds of an empty BVH");
  return nodes_[0].hi;
}

template <bool kAnyHit>
bool Bvh::Traverse(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                   double t_max, Hit* hit) const {
  if (nodes_.empty() || !(t_max > t_min)) return false;
  const Eigen::Vector3d inv_dir(1.0 / dir.x(), 1.0 / dir.y(), 1.0 / dir.z());
  const bool neg[3] = {inv_dir.x() < 0.0, inv_dir.y() < 0.0, inv_dir.z() < 0.0};
  // Slab test; a NaN from 0 * inf (origin on a slab plane, ray parallel to it) is ignored by
  // the comparisons, which keeps such a box (conservative).
  auto box_hit = [&](const Node& node, double t_far) {
    double t0 = t_min, t1 = t_far;
    for (int a = 0; a < 3; ++a) {
      double lo = (node.lo[a] - origin[a]) * inv_dir[a];
      double hi = (node.hi[a] - origin[a]) * inv_dir[a];
      if (neg[a]) std::swap(lo, hi);
      t0 = lo > t0 ? lo : t0;
      t1 = hi < t1 ? hi : t1;
    }
    return t0 <= t1;
  };

  double closest = t_max;
  bool found = false;
  int stack[kMaxStack];
  int top = 0;
  int node_index = 0;
  if (!box_hit(nodes_[0], closest)) return false;
  while (true) {
    const Node& node = nodes_[node_index];
    if (node.count > 0) {
      for (int i = node.first; i < node.first + node.count; ++i) {
        const Tri& tri = tris_[i];
        const Eigen::Vector3d pvec = dir.cross(tri.e2);
        const double det = tri.e1.dot(pvec);
        if (det == 0.0) continue;
        const double inv_det = 1.0 / det;
        const Eigen::Vector3d tvec = origin - tri.v0;
        const double u = tvec.dot(pvec) * inv_det;
        if (!(u >= 0.0 && u <= 1.0)) continue;
        const Eigen::Vector3d qvec = tvec.cross(tri.e1);
        const double v = dir.dot(qvec) * inv_det;
        if (!(v >= 0.0 && u + v <= 1.0)) continue;
        const double t = tri.e2.dot(qvec) * inv_det;
        if (!(t > t_min && t < closest)) continue;
        if constexpr (kAnyHit) {
          return true;
        } else {
          closest = t;
          found = true;
          hit->t = t;
          hit->triangle = tri_index_[i];
          hit->b1 = u;
          hit->b2 = v;
        }
      }
    } else {
      // Visit the child on the ray's near side first.
      int near_child = node.first;
      int far_child = node.first + 1;
      if (neg[node.axis]) std::swap(near_child, far_child);
      const bool hit_near = box_hit(nodes_[near_child], closest);
      const bool hit_far = box_hit(nodes_[far_child], closest);
      if (hit_near) {
        if (hit_far) stack[top++] = far_child;
        node_index = near_child;
        continue;
      }
      if (hit_far) {
        node_index = far_child;
        continue;
      }
    }
    if (top == 0) break;
    node_index = stack[--top];
  }
  return found;
}

bool Bvh::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                    double t_max, Hit* hit) const {
  SEMVIS_CHECK(hit != nullptr, "Bvh::Intersect needs a hit output");
  Hit local;
  if (!Traverse<false>(origin, dir, t_min, t_max, &local)) return false;
  *hit = local;
  return true;
}

bool Bvh::Occluded(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double t_min,
                   double t_max) const {
  return Traverse<true>(origin, dir, t_min, t_max, nullptr);
}

}  // namespace semvis
