// Small hand-built meshes and cameras for render tests and benchmarks (header only, no
// dependency on the mesh generators): boxes, subdivided boxes, latitude-longitude spheres,
// quads. Metres, model frame centred at the origin, outward (counter-clockwise) winding.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "semvis/mesh/mesh.h"

namespace semvis::testing {

// Quad a-b-c-d (in order around it) as triangles (a, b, c) and (a, c, d).
inline TriangleMesh MakeQuad(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c, const Eigen::Vector3d& d) {
  TriangleMesh mesh;
  mesh.vertices = {a, b, c, d};
  mesh.triangles = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 2, 3)};
  return mesh;
}

// Axis-aligned box of the given half extents, each face an n x n grid of quads
// (12 n^2 triangles), vertices welded.
inline TriangleMesh MakeBox(const Eigen::Vector3d& half, int n = 1) {
  TriangleMesh mesh;
  // Face: fixed axis `a` at sign `s`, spanned by axes (b, c) chosen so that b x c = s e_a.
  auto vertex_index = [&](const Eigen::Vector3d& p) {
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      if ((mesh.vertices[i] - p).cwiseAbs().maxCoeff() < 1e-12 * half.maxCoeff()) {
        return static_cast<int>(i);
      }
    }
    mesh.vertices.push_back(p);
    return static_cast<int>(mesh.vertices.size() - 1);
  };
  for (int a = 0; a < 3; ++a) {
    for (int s = -1; s <= 1; s += 2) {
      int b = (a + 1) % 3, c = (a + 2) % 3;
      if (s < 0) std::swap(b, c);
      std::vector<int> idx((n + 1) * (n + 1));
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          Eigen::Vector3d p;
          p[a] = s * half[a];
          p[b] = half[b] * (-1.0 + 2.0 * i / n);
          p[c] = half[c] * (-1.0 + 2.0 * j / n);
          idx[i * (n + 1) + j] = vertex_index(p);
        }
      }
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          const int v00 = idx[i * (n + 1) + j], v10 = idx[(i + 1) * (n + 1) + j];
          const int v11 = idx[(i + 1) * (n + 1) + j + 1], v01 = idx[i * (n + 1) + j + 1];
          mesh.triangles.emplace_back(v00, v10, v11);
          mesh.triangles.emplace_back(v00, v11, v01);
        }
      }
    }
  }
  return mesh;
}

// Latitude-longitude sphere: `rings` latitude bands, `segments` around the z axis;
// 2 segments (rings - 1) triangles, closed.
inline TriangleMesh MakeLatLongSphere(double radius_m, int rings, int segments) {
  TriangleMesh mesh;
  const double pi = 3.14159265358979323846;
  mesh.vertices.emplace_back(0, 0, radius_m);
  for (int r = 1; r < rings; ++r) {
    const double theta = pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * pi * s / segments;
      mesh.vertices.emplace_back(radius_m * std::sin(theta) * std::cos(phi),
                                 radius_m * std::sin(theta) * std::sin(phi),
                                 radius_m * std::cos(theta));
    }
  }
  mesh.vertices.emplace_back(0, 0, -radius_m);
  const int south = static_cast<int>(mesh.vertices.size()) - 1;
  auto ring_vertex = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) {
    mesh.triangles.emplace_back(0, ring_vertex(1, s), ring_vertex(1, s + 1));
    mesh.triangles.emplace_back(south, ring_vertex(rings - 1, s + 1), ring_vertex(rings - 1, s));
  }
  for (int r = 1; r + 1 < rings; ++r) {
    for (int s = 0; s < segments; ++s) {
      const int a = ring_vertex(r, s), b = ring_vertex(r + 1, s);
      const int c = ring_vertex(r + 1, s + 1), d = ring_vertex(r, s + 1);
      mesh.triangles.emplace_back(a, b, c);
      mesh.triangles.emplace_back(a, c, d);
    }
  }
  return mesh;
}

}  // namespace semvis::testing
