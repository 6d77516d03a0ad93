#pragma once
// Shapes with a known deformation for the non-rigid tests: vertex i of every call is the same
// material point, so the per-vertex ground truth is exact.
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "io/mesh.hpp"

namespace vscan::test_util {

/// An open tube along x (length 2, radius 0.2), bent by `angle` (rad) about z into an arc of
/// the same length: vertex i of every call is the same material point.
inline TriMesh tube(double angle, int rings = 60, int segments = 24) {
    TriMesh m;
    std::vector<TriMesh::VertexHandle> v;
    const double L = 2.0, r = 0.2;
    for (int i = 0; i <= rings; ++i) {
        const double s = L * i / rings;
        Eigen::Vector3d c(s - 1.0, 0, 0), n(0, 1, 0);
        if (angle != 0) {
            const double R = L / angle, phi = angle * s / L;
            c = Eigen::Vector3d(R * std::sin(phi) - 1.0, R * (1 - std::cos(phi)), 0);
            n = Eigen::Vector3d(-std::sin(phi), std::cos(phi), 0);
        }
        for (int j = 0; j < segments; ++j) {
            const double a = 2 * M_PI * j / segments;
            // A slightly elliptic cross-section, so the tube has no rotational symmetry.
            const Eigen::Vector3d p =
                c + r * std::cos(a) * n + 1.3 * r * std::sin(a) * Eigen::Vector3d::UnitZ();
            v.push_back(m.add_vertex({float(p.x()), float(p.y()), float(p.z())}));
        }
    }
    for (int i = 0; i < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            const int j1 = (j + 1) % segments;
            const auto a = v[size_t(i * segments + j)], b = v[size_t(i * segments + j1)];
            const auto c = v[size_t((i + 1) * segments + j)],
                       d = v[size_t((i + 1) * segments + j1)];
            m.add_face(a, b, c);
            m.add_face(b, d, c);
        }
    return m;
}

}  // namespace vscan::test_util
