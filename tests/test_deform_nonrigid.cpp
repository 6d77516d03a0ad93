// Non-rigid registration: the deformation graph's model and prior against finite differences,
// the graph's construction, and a bent tube recovered vertex by vertex; the horse gallop when
// ../shared/data is present.
#include <cmath>
#include <filesystem>

#include <gtest/gtest.h>

#include "deform_shapes.hpp"
#include "icp/terms.hpp"
#include "io/mesh_io.hpp"
#include "term_checks.hpp"
#include "trackers/deform/nonrigid.hpp"
#include "trackers/deform/perturb.hpp"

namespace vscan::deform {
namespace {

using test_util::tube;

DeformationModel make_model(const TriMesh& mesh, const GraphConfig& config) {
    std::vector<Eigen::Vector3d> v, n;
    mesh_vertices(mesh, v, n);
    return DeformationModel(build_graph(mesh, config), v, n);
}

TEST(DeformationGraph, CoversEveryVertexWithNormalisedWeights) {
    const TriMesh mesh = tube(0.0);
    GraphConfig config;
    config.node_spacing = 0.08;
    const DeformationGraph g = build_graph(mesh, config);
    ASSERT_GT(g.nodes.size(), 10u);
    EXPECT_LT(g.nodes.size(), 200u);
    ASSERT_EQ(g.vertex_nodes.size(), mesh.n_vertices());
    for (size_t i = 0; i < mesh.n_vertices(); ++i) {
        ASSERT_FALSE(g.vertex_nodes[i].empty()) << i;
        EXPECT_LE(g.vertex_nodes[i].size(), size_t(config.neighbours));
        double sum = 0;
        for (double w : g.vertex_weights[i]) sum += w;
        EXPECT_NEAR(sum, 1.0, 1e-12) << i;
        EXPECT_TRUE(std::is_sorted(g.vertex_nodes[i].begin(), g.vertex_nodes[i].end()));
        // Within the node spacing of some node (geodesic >= Euclidean distance).
        const auto& p = mesh.point(TriMesh::VertexHandle(int(i)));
        double nearest = INFINITY;
        for (const auto& q : g.nodes)
            nearest = std::min(nearest, (q - Eigen::Vector3d(p[0], p[1], p[2])).norm());
        EXPECT_LE(nearest, g.spacing * (1 + 1e-9)) << i;
    }
    for (const auto& [a, b] : g.edges) EXPECT_LT(a, b);
}

TEST(DeformationGraph, GeodesicWeightsKeepNearbyArmsApart) {
    // A U: two arms 0.1 apart (less than the node spacing) joined 2 units away. Along the
    // surface the arms' tips are far apart, so no vertex of one tip is carried by the other's
    // nodes; Euclidean weights mix them.
    TriMesh m;
    std::vector<TriMesh::VertexHandle> v;
    const int n = 80;
    for (int i = 0; i <= n; ++i) {
        // The path runs along one arm, round the bend, back along the other.
        const double s = 4.2 * i / n;
        Eigen::Vector2d p = s < 2.0   ? Eigen::Vector2d(s, 0.0)
                            : s < 2.2 ? Eigen::Vector2d(2.0, (s - 2.0) * 0.5)
                                      : Eigen::Vector2d(2.0 - (s - 2.2), 0.1);
        for (double w : {-0.05, 0.05})
            v.push_back(m.add_vertex({float(p.x()), float(p.y()), float(w)}));
    }
    for (int i = 0; i < n; ++i) {
        m.add_face(v[size_t(2 * i)], v[size_t(2 * i + 2)], v[size_t(2 * i + 1)]);
        m.add_face(v[size_t(2 * i + 1)], v[size_t(2 * i + 2)], v[size_t(2 * i + 3)]);
    }
    GraphConfig config;
    config.node_spacing = 0.06;  // of a diagonal of ~2: 0.12 > the 0.1 gap
    for (bool geodesic : {true, false}) {
        config.geodesic = geodesic;
        const DeformationGraph g = build_graph(m, config);
        // Vertex 0 is the tip of the first arm; its nodes must lie on that arm (y = 0).
        bool mixed = false;
        for (int j : g.vertex_nodes[0]) mixed = mixed || g.nodes[size_t(j)].y() > 0.05;
        EXPECT_EQ(mixed, !geodesic) << (geodesic ? "geodesic" : "euclidean");
    }
}

TEST(DeformationModel, JacobianAndSmoothnessGradientMatchFiniteDifferences) {
    const TriMesh mesh = tube(0.0, 20, 10);
    GraphConfig config;
    config.node_spacing = 0.15;
    DeformationModel model = make_model(mesh, config);
    // Away from the identity: a random-ish state.
    Eigen::VectorXd dx(model.dim());
    for (int j = 0; j < model.dim(); ++j) dx(j) = 0.1 * std::sin(1.7 * j + 0.3);
    model.retract(dx);
    test_util::expect_jacobian_matches(model, {0, 17, 100, 200}, 1e-6, 1e-7);
    GraphSmoothnessTerm smooth(model, 0.8);
    test_util::expect_gradient_matches(model, smooth, 1e-6, 1e-6);
    icp::LandmarkTerm landmarks(
        {{3, Eigen::Vector3d(0.5, 0.1, 0.0)}, {150, Eigen::Vector3d(-0.2, 0.3, 0.1)}});
    test_util::expect_gradient_matches(model, landmarks, 1e-6, 1e-6);
}

TEST(DeformationModel, ARigidMotionOfEveryNodeMovesTheMeshRigidly) {
    const TriMesh mesh = tube(0.0, 20, 10);
    DeformationModel model = make_model(mesh, GraphConfig{});
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.3, -0.2, 1.0);
    model.apply_rigid(T);
    for (auto v : mesh.vertices()) {
        const auto& p = mesh.point(v);
        EXPECT_LT((model.point(size_t(v.idx())) - T * Eigen::Vector3d(p[0], p[1], p[2])).norm(),
                  1e-12);
    }
    GraphSmoothnessTerm smooth(model);
    EXPECT_LT(smooth.cost(model, Eigen::VectorXd::Zero(model.dim())), 1e-20);  // no bending
}

TEST(NonRigid, RecoversABentTubeVertexByVertex) {
    const TriMesh source = tube(0.0), truth = tube(0.5);  // 29 degrees of bend
    NonRigidRegistration reg(source, NonRigidConfig{});
    // Two landmarks at each end (the bend moves the free end by ~1/5 of the diagonal).
    std::vector<Landmark> landmarks;
    for (int v : {0, 12, int(source.n_vertices()) - 1, int(source.n_vertices()) - 13}) {
        const auto& q = truth.point(TriMesh::VertexHandle(v));
        landmarks.push_back({v, Eigen::Vector3d(q[0], q[1], q[2])});
    }
    const NonRigidResult r = reg.register_to(make_target(truth), landmarks);
    const VertexError e = vertex_error(r.vertices, truth);
    EXPECT_LT(e.rmse, 1.0) << "per-vertex RMSE, % of the diagonal";
    EXPECT_LT(e.median, 0.5);
    ASSERT_FALSE(r.stages.empty());
    EXPECT_GT(r.stages.back().inlier_ratio, 0.95);
    // Without landmarks the unbent start is too far at the free end; a gentler bend is not.
    const TriMesh gentle = tube(0.2);
    NonRigidRegistration reg2(source, NonRigidConfig{});
    const NonRigidResult r2 = reg2.register_to(make_target(gentle), {});
    EXPECT_LT(vertex_error(r2.vertices, gentle).rmse, 1.0);
}

TEST(NonRigid, RejectsBadLandmarksAndTargetsFarAway) {
    const TriMesh source = tube(0.0, 10, 8);
    NonRigidRegistration reg(source, NonRigidConfig{});
    const Target target = make_target(tube(0.1, 10, 8));
    EXPECT_THROW(
        (void)reg.register_to(target, {{int(source.n_vertices()), Eigen::Vector3d::Zero()}}),
        std::out_of_range);
    TriMesh far = tube(0.0, 10, 8);
    for (auto v : far.vertices()) far.set_point(v, far.point(v) + TriMesh::Point(50, 0, 0));
    EXPECT_THROW((void)reg.register_to(make_target(far), {}), std::runtime_error);
    EXPECT_THROW(NonRigidRegistration(TriMesh(), NonRigidConfig{}), std::invalid_argument);
}

TEST(NonRigid, HorseGallopWithLandmarks) {
    const std::filesystem::path dir = std::filesystem::path(VSCAN_SHARED_DATA) / "horse_gallop";
    if (!std::filesystem::exists(dir / "0001.obj")) GTEST_SKIP() << dir << " not present";
    const TriMesh source = read_mesh((dir / "0001.obj").string()),
                  truth = read_mesh((dir / "0010.obj").string());
    ASSERT_EQ(source.n_vertices(), truth.n_vertices());
    std::vector<Landmark> landmarks;
    for (int v : farthest_points(source, 20)) {
        const auto& q = truth.point(TriMesh::VertexHandle(v));
        landmarks.push_back({v, Eigen::Vector3d(q[0], q[1], q[2])});
    }
    NonRigidRegistration reg(source, NonRigidConfig{});
    const NonRigidResult r = reg.register_to(make_target(truth), landmarks);
    const VertexError e = vertex_error(r.vertices, truth);
    EXPECT_LT(e.rmse, 1.0) << "per-vertex RMSE, % of the diagonal";
    EXPECT_LT(e.median, 0.3);
}

}  // namespace
}  // namespace vscan::deform
