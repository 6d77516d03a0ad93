// The non-rigid registration's target search and normals (trackers/deform/robust_terms.hpp):
// the local mesh search against the exact one, the smoothed normals on noisy and spiky
// surfaces, and the registration of a horse pair whose target has half its vertices displaced.
#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "deform_shapes.hpp"
#include "io/mesh_io.hpp"
#include "raycast/mesh_correspondence.hpp"
#include "raycast/mesh_raycast.hpp"
#include "trackers/deform/nonrigid.hpp"
#include "trackers/deform/perturb.hpp"
#include "trackers/deform/robust_terms.hpp"

namespace vscan::deform {
namespace {

using test_util::tube;

/// A flat n x n grid in the z = 0 plane, spacing 1 / n.
TriMesh grid(int n) {
    TriMesh m;
    std::vector<TriMesh::VertexHandle> v;
    for (int i = 0; i <= n; ++i)
        for (int j = 0; j <= n; ++j) v.push_back(m.add_vertex({float(i) / n, float(j) / n, 0.f}));
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            const auto a = v[size_t(i * (n + 1) + j)], b = v[size_t((i + 1) * (n + 1) + j)];
            const auto c = v[size_t(i * (n + 1) + j + 1)], d = v[size_t((i + 1) * (n + 1) + j + 1)];
            m.add_face(a, b, c);
            m.add_face(b, d, c);
        }
    return m;
}

/// Mean angle (degrees) of the normals to +z over the grid's inner vertices (two rings in).
double mean_angle_to_z(const std::vector<Eigen::Vector3f>& normals, int n) {
    double sum = 0;
    int count = 0;
    for (int i = 2; i <= n - 2; ++i)
        for (int j = 2; j <= n - 2; ++j) {
            const Eigen::Vector3f& m = normals[size_t(i * (n + 1) + j)];
            sum += std::acos(std::clamp(double(std::fabs(m.z())), 0.0, 1.0)) * 180.0 / M_PI;
            ++count;
        }
    return sum / count;
}

TEST(DeformSearch, LocalMeshSearchFindsTheExactClosestPointNearTheSurface) {
    const TriMesh mesh = tube(0.5);
    raycast::MeshScene scene(mesh);
    const raycast::MeshCorrespondence exact(scene);
    const LocalMeshSearch local(mesh, 1);
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> vertex(0, int(mesh.n_vertices()) - 1);
    std::normal_distribution<float> offset(0.f, 0.02f);  // a tenth of the tube's radius
    int same = 0;
    const int queries = 2000;
    for (int k = 0; k < queries; ++k) {
        const auto& p = mesh.point(TriMesh::VertexHandle(vertex(rng)));
        const Eigen::Vector3f q = Eigen::Vector3f(p[0], p[1], p[2]) +
                                  Eigen::Vector3f(offset(rng), offset(rng), offset(rng));
        icp::Match a, b;
        ASSERT_TRUE(exact.find(q, 1.0f, a));
        ASSERT_TRUE(local.find(q, 1.0f, b));
        // Never nearer than the exact closest point; the match is consistent in itself.
        EXPECT_GE(b.distance_sq, a.distance_sq * (1 - 1e-4f) - 1e-12f);
        EXPECT_NEAR((b.point - q).squaredNorm(), b.distance_sq, 1e-6f);
        ASSERT_GE(b.face, 0);
        ASSERT_TRUE(b.barycentric.allFinite());
        EXPECT_NEAR(b.barycentric.sum(), 1.0f, 1e-4f);
        EXPECT_NEAR(b.normal.norm(), 1.0f, 1e-4f);
        if (std::sqrt(b.distance_sq) <= std::sqrt(a.distance_sq) + 1e-5f) ++same;
    }
    EXPECT_GE(same, queries * 99 / 100) << "the local search missed the closest point";
    icp::Match m;
    EXPECT_FALSE(local.find(Eigen::Vector3f(10, 0, 0), 1.0f, m));  // beyond the gate
}

TEST(DeformSearch, SmoothedNormalsResistNoiseAndSpikes) {
    const int n = 30;
    const TriMesh flat = grid(n);
    const double edge = mean_edge_length(flat);
    // Noise of 0.7 mean edge lengths per axis, and half the vertices displaced 2-10 % of the
    // diagonal: single faces point anywhere, the smoothed normals stay near the plane's.
    for (const TriMesh& bad :
         {add_noise(flat, 0.7 * edge, 3), add_outliers(flat, 0.5, 0.03, 0.14, 5)}) {
        const double raw = mean_angle_to_z(smoothed_normals(bad, 0), n);
        const double two = mean_angle_to_z(smoothed_normals(bad, 2), n);
        EXPECT_LT(two, 0.5 * raw) << "raw " << raw << " deg, smoothed " << two << " deg";
    }
    // On a clean curved surface the smoothing leaves the normals nearly as they are.
    const TriMesh t = tube(0.5);
    const std::vector<Eigen::Vector3f> a = smoothed_normals(t, 0), b = smoothed_normals(t, 2);
    double worst = 0;
    for (size_t i = 0; i < a.size(); ++i)
        if (a[i].allFinite() && b[i].allFinite())
            worst = std::max(worst, std::acos(std::clamp(double(a[i].dot(b[i])), -1.0, 1.0)));
    EXPECT_LT(worst * 180.0 / M_PI, 20.0);  // the tube's open ends turn the most
}

TEST(DeformSearch, NormalOverrideInterpolatesTheGivenNormals) {
    const TriMesh flat = grid(4);
    const LocalMeshSearch base(flat, 1);
    std::vector<Eigen::Vector3f> normals(flat.n_vertices(), Eigen::Vector3f::UnitX());
    const NormalOverrideSearch search(base, face_vertices(flat), normals);
    icp::Match m;
    ASSERT_TRUE(search.find(Eigen::Vector3f(0.4f, 0.6f, 0.1f), 1.0f, m));
    EXPECT_NEAR(m.point.z(), 0.0f, 1e-6f);
    EXPECT_NEAR((m.normal - Eigen::Vector3f::UnitX()).norm(), 0.0f, 1e-5f);
}

TEST(NonRigid, HorseGallopWithHalfTheTargetDisplaced) {
    const std::filesystem::path dir = std::filesystem::path(VSCAN_SHARED_DATA) / "horse_gallop";
    if (!std::filesystem::exists(dir / "0001.obj")) GTEST_SKIP() << dir << " not present";
    const TriMesh source = read_mesh((dir / "0001.obj").string()),
                  truth = read_mesh((dir / "0010.obj").string());
    icp::PointCloud pts;
    for (auto v : truth.vertices())
        pts.points.emplace_back(truth.point(v)[0], truth.point(v)[1], truth.point(v)[2]);
    const double D = icp::bounding_diagonal(pts);
    std::vector<Landmark> landmarks;
    for (int v : farthest_points(source, 20)) {
        const auto& q = truth.point(TriMesh::VertexHandle(v));
        landmarks.push_back({v, Eigen::Vector3d(q[0], q[1], q[2])});
    }
    // 50 % of the target's vertices displaced 2-10 % of the diagonal, as deform-bench's
    // outliers50 (its seed: FNV-1a of the name): spikes on nearly every triangle. Measured
    // 0.93 % (1.31 % with the exact search on all triangles and the faces' own normals).
    uint64_t seed = 1469598103934665603ull;
    for (unsigned char c : std::string("outliers50")) seed = (seed ^ c) * 1099511628211ull;
    const Target target = make_target(add_outliers(truth, 0.5, 0.02 * D, 0.1 * D, seed % 100000));
    NonRigidRegistration reg(source, NonRigidConfig{});
    const VertexError e = vertex_error(reg.register_to(target, landmarks).vertices, truth);
    EXPECT_LT(e.rmse, 1.0) << "per-vertex RMSE, % of the diagonal";
    EXPECT_LT(e.median, 0.5);
}

}  // namespace
}  // namespace vscan::deform
