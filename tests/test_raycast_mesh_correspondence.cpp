// The Embree mesh adapter of icp::CorrespondenceSearch: matches against hand-computed closest
// points and normals, and against brute force over every triangle.
#include <random>

#include <gtest/gtest.h>

#include "raycast/mesh_correspondence.hpp"

namespace vscan::raycast {
namespace {

TriMesh unit_triangle() {
    TriMesh m;
    const auto a = m.add_vertex({0, 0, 0}), b = m.add_vertex({1, 0, 0}),
               c = m.add_vertex({0, 1, 0});
    m.add_face(a, b, c);
    return m;
}

/// A closed box [0, 2] x [0, 1] x [0, 0.5], 12 triangles, outward winding.
TriMesh box() {
    TriMesh m;
    TriMesh::VertexHandle v[8];
    for (int i = 0; i < 8; ++i)
        v[i] = m.add_vertex({i & 1 ? 2.0f : 0.0f, i & 2 ? 1.0f : 0.0f, i & 4 ? 0.5f : 0.0f});
    const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                             {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& q : quads) {
        m.add_face(v[q[0]], v[q[1]], v[q[2]]);
        m.add_face(v[q[0]], v[q[2]], v[q[3]]);
    }
    return m;
}

TEST(MeshCorrespondence, HandComputedMatches) {
    const TriMesh mesh = unit_triangle();
    const MeshScene scene(mesh);
    const MeshCorrespondence search(scene);
    EXPECT_TRUE(search.has_normals());
    icp::Match m;
    // Above the interior: the foot of the perpendicular, normal +z, distance^2 0.25.
    ASSERT_TRUE(search.find({0.2f, 0.3f, 0.5f}, 1.0f, m));
    EXPECT_NEAR((m.point - Eigen::Vector3f(0.2f, 0.3f, 0)).norm(), 0.0f, 1e-6f);
    EXPECT_NEAR(std::fabs(m.normal.z()), 1.0f, 1e-6f);
    EXPECT_NEAR(m.distance_sq, 0.25f, 1e-6f);
    // Beyond the hypotenuse: the closest point is on the edge x + y = 1.
    ASSERT_TRUE(search.find({1.0f, 1.0f, 0.0f}, 1.0f, m));
    EXPECT_NEAR((m.point - Eigen::Vector3f(0.5f, 0.5f, 0)).norm(), 0.0f, 1e-6f);
    EXPECT_NEAR(m.distance_sq, 0.5f, 1e-6f);
    // The gate: 0.5 away is rejected with a 0.49^2 gate.
    EXPECT_FALSE(search.find({0.2f, 0.3f, 0.5f}, 0.49f * 0.49f, m));
}

TEST(MeshCorrespondence, AgreesWithBruteForceOnABox) {
    const TriMesh mesh = box();
    const MeshScene scene(mesh);
    const MeshCorrespondence search(scene);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-0.5f, 2.5f);
    for (int k = 0; k < 500; ++k) {
        const float qz = u(rng), qy = u(rng), qx = u(rng);  // in GCC's order, see random_draws.hpp
        const Eigen::Vector3f q(qx, qy * 0.5f, qz * 0.3f);
        float best = INFINITY;
        for (auto f : mesh.faces()) {
            Eigen::Vector3f p[3];
            int i = 0;
            for (auto v : mesh.fv_range(f)) {
                const auto& x = mesh.point(v);
                p[i++] = {x[0], x[1], x[2]};
            }
            best =
                std::min(best, (closest_point_on_triangle(q, p[0], p[1], p[2]) - q).squaredNorm());
        }
        icp::Match m;
        ASSERT_TRUE(search.find(q, 100.0f, m));
        EXPECT_NEAR(m.distance_sq, best, 1e-5f);
        EXPECT_NEAR((m.point - q).squaredNorm(), best, 1e-5f);
        // The normal is an axis of the box.
        EXPECT_NEAR(m.normal.cwiseAbs().maxCoeff(), 1.0f, 1e-5f);
    }
}

}  // namespace
}  // namespace vscan::raycast
