#include "cao_model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <sstream>
#include <map>
#include <numeric>
#include <set>
#include <utility>

#include "semvis/core/check.h"

namespace semvis::visp_bench {
namespace {

int Find(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

Eigen::Vector3d NewellNormal(const std::vector<Eigen::Vector3d>& p) {
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < p.size(); ++i) n += p[i].cross(p[(i + 1) % p.size()]);
  return n;
}

}  // namespace

CaoModel MeshToCao(const TriangleMesh& mesh, const EdgeClassOptions& options) {
  SEMVIS_CHECK(!mesh.empty(), "MeshToCao: empty mesh");
  const int nt = static_cast<int>(mesh.triangles.size());
  std::vector<int> parent(nt);
  std::iota(parent.begin(), parent.end(), 0);
  for (const MeshEdge& e : ClassifyEdges(mesh, options)) {
    if (e.edge_class == EdgeClass::kInvisible && e.t1 >= 0) parent[Find(parent, e.t0)] = Find(parent, e.t1);
  }
  std::map<int, std::vector<int>> groups;
  for (int t = 0; t < nt; ++t) {
    if (TriangleArea(mesh, t) > 0) groups[Find(parent, t)].push_back(t);
  }

  CaoModel cao;
  cao.points = mesh.vertices;
  for (const auto& [root, tris] : groups) {
    Eigen::Vector3d face_normal = Eigen::Vector3d::Zero();
    std::set<std::pair<int, int>> half_edges;
    for (int t : tris) {
      face_normal += TriangleArea(mesh, t) * TriangleNormal(mesh, t);
      const Eigen::Vector3i& v = mesh.triangles[t];
      for (int i = 0; i < 3; ++i) half_edges.insert({v[i], v[(i + 1) % 3]});
    }
    // Boundary half-edges keep the triangles' counter-clockwise turn.
    std::multimap<int, int> next;
    for (const auto& [a, b] : half_edges) {
      if (!half_edges.count({b, a})) next.insert({a, b});
    }
    while (!next.empty()) {
      std::vector<int> loop;
      auto it = next.begin();
      const int start = it->first;
      int at = start;
      while (true) {
        it = next.find(at);
        if (it == next.end()) break;
        loop.push_back(at);
        at = it->second;
        next.erase(it);
        if (at == start) break;
      }
      // Drop collinear points (T-junctions of the triangulation).
      std::vector<int> kept;
      for (std::size_t i = 0; i < loop.size(); ++i) {
        const Eigen::Vector3d& a = mesh.vertices[loop[(i + loop.size() - 1) % loop.size()]];
        const Eigen::Vector3d& b = mesh.vertices[loop[i]];
        const Eigen::Vector3d& c = mesh.vertices[loop[(i + 1) % loop.size()]];
        const Eigen::Vector3d d0 = b - a, d1 = c - b;
        if (d0.cross(d1).norm() > 1e-9 * d0.norm() * d1.norm()) kept.push_back(loop[i]);
      }
      if (kept.size() < 3) continue;
      std::vector<Eigen::Vector3d> p;
      for (int i : kept) p.push_back(mesh.vertices[i]);
      if (NewellNormal(p).dot(face_normal) < 0) {  // a hole: turn it like the outer loop
        std::reverse(kept.begin(), kept.end());
        std::reverse(p.begin(), p.end());
      }
      const Eigen::Vector3d n = NewellNormal(p);
      std::size_t first = 0;
      for (; first < p.size(); ++first) {
        const Eigen::Vector3d& p0 = p[first];
        const Eigen::Vector3d& p1 = p[(first + 1) % p.size()];
        const Eigen::Vector3d& p2 = p[(first + 2) % p.size()];
        if ((p1 - p0).cross(p2 - p1).dot(n) > 0) break;
      }
      if (first == p.size()) continue;
      std::rotate(kept.begin(), kept.begin() + static_cast<long>(first), kept.end());
      cao.faces.push_back(std::move(kept));
    }
  }
  return cao;
}

std::string CaoText(const CaoModel& model) {
  std::ostringstream s;
  s.precision(9);
  s << "V1\n# 3D points\n" << model.points.size() << "\n";
  for (const Eigen::Vector3d& p : model.points) s << p.x() << " " << p.y() << " " << p.z() << "\n";
  s << "# 3D lines\n0\n# Faces from 3D lines\n0\n# Faces from 3D points\n" << model.faces.size() << "\n";
  for (const std::vector<int>& f : model.faces) {
    s << f.size();
    for (int i : f) s << " " << i;
    s << "\n";
  }
  s << "# 3D cylinders\n0\n# 3D circles\n0\n";
  return s.str();
}

}  // namespace semvis::visp_bench
