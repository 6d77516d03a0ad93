// Marching cubes: the generated case table, and meshes of analytic scenes fused into the TSDF.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <map>
#include <random>
#include <set>

#include "random_draws.hpp"
#include "test_tsdf_scenes.hpp"
#include "tsdf/marching_cubes_tables.hpp"
#include "tsdf/volume.hpp"

namespace vscan::tsdf {
namespace {

using test::look_at;
using test::make_intrinsics;
using test::render_depth;

Eigen::Vector3f point(const TriMesh& m, TriMesh::VertexHandle v) {
    const auto p = m.point(v);
    return {p[0], p[1], p[2]};
}

std::array<Eigen::Vector3f, 3> corners(const TriMesh& m, TriMesh::FaceHandle f) {
    std::array<Eigen::Vector3f, 3> p;
    int k = 0;
    for (auto v : m.fv_range(f)) p[size_t(k++)] = point(m, v);
    return p;
}

TEST(MarchingCubesTable, SingleCornerCase) {
    // Corner 0 inside: one triangle on the three edges at corner 0 (x, y, z: edges 0, 4, 8).
    EXPECT_EQ(mc::kCaseTable.edges[1], (1u << 0) | (1u << 4) | (1u << 8));
    EXPECT_EQ(mc::kCaseTable.triangles[1][3], -1);
    EXPECT_EQ(mc::kCaseTable.triangles[0][0], -1);
    EXPECT_EQ(mc::kCaseTable.triangles[255][0], -1);
}

TEST(MarchingCubesTable, EveryCaseIsAClosedOrientedSurfacePatch) {
    for (int config = 1; config < 255; ++config) {
        const auto& tris = mc::kCaseTable.triangles[size_t(config)];
        // Triangles use exactly the cut edges.
        uint16_t used = 0;
        std::map<std::pair<int, int>, int> directed;  // triangle sides, counted with direction
        for (int k = 0; tris[size_t(k)] >= 0; k += 3) {
            for (int m = 0; m < 3; ++m) {
                used |= uint16_t(1u << tris[size_t(k + m)]);
                ++directed[{tris[size_t(k + m)], tris[size_t(k + (m + 1) % 3)]}];
            }
        }
        EXPECT_EQ(used, mc::kCaseTable.edges[size_t(config)]) << config;
        // Interior sides (fan diagonals) appear once each way; the rest lie on cube faces, where
        // the neighbouring cube supplies the opposite side.
        for (const auto& [side, count] : directed) {
            EXPECT_EQ(count, 1) << "config " << config;
        }
    }
}

TEST(MarchingCubesTable, TrianglesFacePositiveValuesForLinearFields) {
    // A linear field f = n . (x - c): every case it produces must give triangles whose normals
    // point along +n (towards positive distance).
    std::mt19937 rng(11);
    std::normal_distribution<double> gauss;
    std::uniform_real_distribution<double> uni(0.1, 0.9);
    int checked = 0;
    for (int trial = 0; trial < 20000; ++trial) {
        const Eigen::Vector3d n =
            test_util::draw3<Eigen::Vector3d>([&] { return gauss(rng); }).normalized();
        const auto c = test_util::draw3<Eigen::Vector3d>([&] { return uni(rng); });
        double f[8];
        int config = 0;
        for (int k = 0; k < 8; ++k) {
            const Eigen::Vector3d p(mc::kCornerOffset[k][0], mc::kCornerOffset[k][1],
                                    mc::kCornerOffset[k][2]);
            f[k] = n.dot(p - c);
            if (f[k] < 0) config |= 1 << k;
        }
        const auto& tris = mc::kCaseTable.triangles[size_t(config)];
        for (int k = 0; tris[size_t(k)] >= 0; k += 3) {
            Eigen::Vector3d v[3];
            for (int m = 0; m < 3; ++m) {
                const int e = tris[size_t(k + m)];
                const int a = mc::kEdgeCorners[e][0], b = mc::kEdgeCorners[e][1];
                const Eigen::Vector3d pa(mc::kCornerOffset[a][0], mc::kCornerOffset[a][1],
                                         mc::kCornerOffset[a][2]);
                const Eigen::Vector3d pb(mc::kCornerOffset[b][0], mc::kCornerOffset[b][1],
                                         mc::kCornerOffset[b][2]);
                v[m] = pa + (pb - pa) * (f[a] / (f[a] - f[b]));
            }
            const Eigen::Vector3d normal = (v[1] - v[0]).cross(v[2] - v[0]);
            if (normal.norm() < 1e-9) continue;
            EXPECT_GT(normal.normalized().dot(n), 0.0) << "config " << config;
            ++checked;
        }
    }
    EXPECT_GT(checked, 10000);
}

/// A sphere of radius r fused from `views` viewpoints all around it.
Volume fused_sphere(double r, int views) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    Volume vol;
    for (const auto& eye : test::sphere_of_eyes(views, 1.0, Eigen::Vector3d::Zero())) {
        const auto T = look_at(eye, Eigen::Vector3d::Zero());
        vol.integrate(render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T), {}, K, T);
    }
    return vol;
}

TEST(MarchingCubesMesh, SphereIsClosedAndAccurate) {
    const double r = 0.3;
    const Volume vol = fused_sphere(r, 26);
    const TriMesh mesh = vol.extract_mesh();
    ASSERT_GT(mesh.n_faces(), 10000u);
    const MeshArrays arrays = vol.extract_mesh_arrays();
    EXPECT_EQ(arrays.positions.size(), mesh.n_vertices());  // no face needed copied vertices
    EXPECT_EQ(arrays.normals.size(), mesh.n_vertices());
    EXPECT_EQ(arrays.colors.size(), mesh.n_vertices());
    EXPECT_EQ(arrays.triangles.size(), mesh.n_faces());

    // Closed 2-manifold: no boundary, every edge between two faces, no duplicated vertex.
    for (auto h : mesh.halfedges()) ASSERT_FALSE(mesh.is_boundary(h));
    for (auto e : mesh.edges()) {
        ASSERT_TRUE(mesh.face_handle(mesh.halfedge_handle(e, 0)).is_valid());
        ASSERT_TRUE(mesh.face_handle(mesh.halfedge_handle(e, 1)).is_valid());
    }
    std::set<std::array<float, 3>> unique;
    for (auto v : mesh.vertices()) {
        const auto p = mesh.point(v);
        unique.insert({p[0], p[1], p[2]});
    }
    EXPECT_EQ(unique.size(), mesh.n_vertices());
    // Euler characteristic of a sphere.
    EXPECT_EQ(int(mesh.n_vertices()) - int(mesh.n_edges()) + int(mesh.n_faces()), 2);

    double area = 0, volume = 0;
    int inward = 0;
    for (auto f : mesh.faces()) {
        const auto p = corners(mesh, f);
        const Eigen::Vector3f cross = (p[1] - p[0]).cross(p[2] - p[0]);
        area += 0.5 * cross.norm();
        volume += double(p[0].dot(p[1].cross(p[2]))) / 6.0;  // divergence theorem
        if (cross.dot(p[0] + p[1] + p[2]) < 0) ++inward;
    }
    EXPECT_EQ(inward, 0) << "faces must point towards positive distance (outwards)";
    EXPECT_NEAR(area / (4 * M_PI * r * r), 1.0, 0.02);
    EXPECT_NEAR(volume / (4.0 / 3.0 * M_PI * r * r * r), 1.0, 0.02);

    // Views from all sides also see every point at grazing angles, whose projective distances
    // are too long: the surface wobbles by a millimetre or two (see test_tsdf_volume).
    std::vector<double> radius_error, normal_error;
    for (auto v : mesh.vertices()) {
        const Eigen::Vector3f p = point(mesh, v);
        radius_error.push_back(std::abs(double(p.norm()) - r));
        const auto n = mesh.normal(v);
        EXPECT_NEAR(Eigen::Vector3f(n[0], n[1], n[2]).norm(), 1.0f, 1e-4f);
        const double cosine = Eigen::Vector3f(n[0], n[1], n[2]).dot(p.normalized());
        normal_error.push_back(std::acos(std::min(1.0, cosine)) * 180 / M_PI);
    }
    std::sort(radius_error.begin(), radius_error.end());
    std::sort(normal_error.begin(), normal_error.end());
    auto quantile = [](const std::vector<double>& v, double q) {
        return v[size_t(q * double(v.size() - 1))];
    };
    EXPECT_LT(quantile(radius_error, 0.5), 1e-3);
    EXPECT_LT(quantile(radius_error, 0.95), 2.5e-3);
    EXPECT_LT(radius_error.back(), 5e-3);
    EXPECT_LT(quantile(normal_error, 0.5), 5.0);
    EXPECT_LT(quantile(normal_error, 0.95), 12.0);
}

TEST(MarchingCubesMesh, SingleViewCapIsAccurate) {
    // One frontal view: no grazing-angle mixing, so the cap is exact to a fraction of a voxel.
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    const double r = 0.3;
    Volume vol;
    const auto T = look_at({0, 0, -1}, Eigen::Vector3d::Zero());
    vol.integrate(render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T), {}, K, T);
    const TriMesh mesh = vol.extract_mesh();
    int checked = 0;
    for (auto v : mesh.vertices()) {
        const Eigen::Vector3f p = point(mesh, v);
        if (p.z() > -0.2f) continue;  // within ~48 degrees of the view direction
        EXPECT_NEAR(p.norm(), r, 0.5e-3);
        const auto n = mesh.normal(v);
        EXPECT_GT(Eigen::Vector3f(n[0], n[1], n[2]).dot(p.normalized()),
                  std::cos(1.5 * M_PI / 180));
        ++checked;
    }
    EXPECT_GT(checked, 1000);
}

TEST(MarchingCubesMesh, ColouredWallAndMinWeight) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    Volume vol;
    const auto T = Eigen::Isometry3d::Identity();
    const auto depth = render_depth(test::plane({0, 0, 1}, 1.2), K, T);
    // Left half red, right half blue (in world x).
    const auto color = test::render_color(depth, K, T, [](const Eigen::Vector3d& p) {
        return p.x() < 0 ? Rgb8(255, 0, 0) : Rgb8(0, 0, 255);
    });
    vol.integrate(depth, color, K, T);
    const TriMesh once = vol.extract_mesh();
    ASSERT_GT(once.n_faces(), 1000u);
    EXPECT_EQ(vol.extract_mesh(2.0f).n_faces(), 0u);
    vol.integrate(depth, color, K, T);
    const TriMesh mesh = vol.extract_mesh(2.0f);
    EXPECT_EQ(mesh.n_faces(), once.n_faces());

    int checked = 0;
    for (auto v : mesh.vertices()) {
        const Eigen::Vector3f p = point(mesh, v);
        EXPECT_NEAR(p.z(), 1.2f, 1e-3f);
        const auto n = mesh.normal(v);
        EXPECT_LT(n[2], -0.99f);                // towards the camera, i.e. positive distance
        if (std::abs(p.x()) < 0.03f) continue;  // the colour edge is blurred by a voxel or two
        const auto c = mesh.color(v);
        if (p.x() < 0) {
            EXPECT_EQ(c[0], 255);
            EXPECT_EQ(c[2], 0);
        } else {
            EXPECT_EQ(c[0], 0);
            EXPECT_EQ(c[2], 255);
        }
        ++checked;
    }
    EXPECT_GT(checked, 1000);
    for (auto f : mesh.faces()) {
        const auto p = corners(mesh, f);
        EXPECT_LT((p[1] - p[0]).cross(p[2] - p[0]).z(), 0.0f);
    }
}

TEST(MarchingCubesMesh, EmptyVolumeGivesEmptyMesh) {
    const Volume vol;
    const TriMesh mesh = vol.extract_mesh();
    EXPECT_EQ(mesh.n_vertices(), 0u);
    EXPECT_EQ(mesh.n_faces(), 0u);
}

}  // namespace
}  // namespace vscan::tsdf
