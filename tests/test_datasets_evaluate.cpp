// Evaluation against hand-computed answers: ATE (TUM's evaluate_ate.py), RPE, mesh error.
#include <gtest/gtest.h>

#include <cmath>

#include "datasets/evaluate.hpp"

using namespace vscan;

namespace {

Eigen::Isometry3d pose(double x, double y, double z, double yaw_deg = 0) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(x, y, z);
    return T;
}

// A wavy 3D trajectory, so that position-only alignment is well determined.
Trajectory wavy(int n, double dt = 0.1) {
    Trajectory t;
    for (int i = 0; i < n; ++i) {
        const double s = i * dt;
        t.push_back({s, pose(std::sin(s), std::cos(0.7 * s), 0.3 * s, 20 * s)});
    }
    return t;
}

TriMesh grid_plane(float size, int cells, float z) {
    TriMesh m;
    std::vector<TriMesh::VertexHandle> v;
    for (int j = 0; j <= cells; ++j)
        for (int i = 0; i <= cells; ++i)
            v.push_back(m.add_vertex({size * i / cells, size * j / cells, z}));
    for (int j = 0; j < cells; ++j)
        for (int i = 0; i < cells; ++i) {
            const int a = j * (cells + 1) + i, b = a + 1, c = a + cells + 1, d = c + 1;
            m.add_face(v[a], v[b], v[d]);
            m.add_face(v[a], v[d], v[c]);
        }
    return m;
}

}  // namespace

TEST(ErrorStats, MatchesHandComputedValues) {
    const auto s = eval::error_stats({3, 1, 2, 4});
    EXPECT_DOUBLE_EQ(s.mean, 2.5);
    EXPECT_DOUBLE_EQ(s.median, 2.5);
    EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(30.0 / 4));
    EXPECT_DOUBLE_EQ(s.std, std::sqrt(1.25));  // population std, as numpy
    EXPECT_DOUBLE_EQ(s.min, 1);
    EXPECT_DOUBLE_EQ(s.max, 4);
}

TEST(Ate, RigidlyMovedTrajectoryHasZeroError) {
    const Trajectory gt = wavy(50);
    Trajectory est = gt;
    const Eigen::Isometry3d M = pose(2, -1, 0.5, 73);
    for (auto& p : est) p.T_world_camera = M * p.T_world_camera;
    const auto r = eval::compute_ate(gt, est);
    EXPECT_EQ(r.error.count, 50u);
    EXPECT_NEAR(r.error.rmse, 0, 1e-9);
    EXPECT_TRUE(r.rotation.isApprox(M.rotation().inverse(), 1e-9));
}

TEST(Ate, HandComputedTwoPoseCase) {
    // GT moves 2 m, the estimate 1 m: the rigid fit puts both centroids together, leaving
    // 0.5 m at each end. With scale (Umeyama) the error vanishes at s = 2.
    const Trajectory gt = {{0.0, pose(0, 0, 0)}, {1.0, pose(2, 0, 0)}};
    const Trajectory est = {{0.0, pose(0, 0, 0)}, {1.0, pose(1, 0, 0)}};
    const auto r = eval::compute_ate(gt, est);
    EXPECT_NEAR(r.error.rmse, 0.5, 1e-12);
    EXPECT_NEAR(r.error.max, 0.5, 1e-12);
    const auto s = eval::compute_ate(gt, est, 0.02, true);
    EXPECT_NEAR(s.scale, 2.0, 1e-12);
    EXPECT_NEAR(s.error.rmse, 0.0, 1e-12);
}

TEST(Ate, KnownOffsetGivesItsRmse) {
    // A constant offset is absorbed by the alignment; an alternating ±1 cm in z is not.
    const Trajectory gt = wavy(40);
    Trajectory est = gt;
    for (size_t i = 0; i < est.size(); ++i)
        est[i].T_world_camera.translation() += Eigen::Vector3d(5, 5, (i % 2 ? 0.01 : -0.01));
    const auto r = eval::compute_ate(gt, est);
    EXPECT_NEAR(r.error.rmse, 0.01, 5e-4);
}

TEST(Ate, TimeOffsetMissingStampsAndUnsortedInput) {
    const Trajectory gt = wavy(30);
    Trajectory est;
    for (size_t i = 0; i < gt.size(); ++i)
        if (i % 3 != 1) est.push_back({gt[i].timestamp + 0.015, gt[i].T_world_camera});
    std::reverse(est.begin(), est.end());
    const auto r = eval::compute_ate(gt, est);
    EXPECT_EQ(r.error.count, 20u);  // 10 of 30 stamps are missing
    EXPECT_NEAR(r.error.rmse, 0, 1e-9);
    // Beyond the maximum difference nothing matches: a clear error, not a silent zero.
    for (auto& p : est) p.timestamp += 0.05;  // 0.035 s or more from every GT stamp
    EXPECT_THROW(eval::compute_ate(gt, est), std::invalid_argument);
}

TEST(Rpe, RotationOnlyDrift) {
    // The camera spins in place at 10 deg/s; the estimate at 11 deg/s: over 1 s the relative
    // rotation error is 1 deg, and the translation error is 0.
    Trajectory gt, est;
    for (int i = 0; i <= 30; ++i) {
        const double t = i * 0.1;
        gt.push_back({t, pose(0, 0, 0, 10 * t)});
        est.push_back({t, pose(0, 0, 0, 11 * t)});
    }
    const auto r = eval::compute_rpe(gt, est, 1.0, eval::DeltaUnit::kSeconds);
    EXPECT_EQ(r.pairs, 20u);  // as evaluate_rpe.py: the pair ending on the last pose is dropped
    EXPECT_NEAR(r.rotation.rmse, 1.0, 1e-6);
    EXPECT_NEAR(r.translation.rmse, 0.0, 1e-9);
    const auto f = eval::compute_rpe(gt, est, 5, eval::DeltaUnit::kFrames);
    EXPECT_NEAR(f.rotation.mean, 0.5, 1e-6);
}

TEST(Rpe, TranslationDriftPerMetre) {
    // Straight line at 1 m/s; the estimate travels 1.1 m/s: 0.1 m error per metre travelled.
    Trajectory gt, est;
    for (int i = 0; i <= 40; ++i) {
        const double t = i * 0.1;
        gt.push_back({t, pose(t, 0, 0)});
        est.push_back({t, pose(1.1 * t, 0, 0)});
    }
    const auto r = eval::compute_rpe(gt, est, 1.0, eval::DeltaUnit::kMetres);
    EXPECT_NEAR(r.translation.median, 0.1, 1e-6);
    EXPECT_NEAR(r.rotation.max, 0.0, 1e-9);
}

TEST(AlignPoses, RecoversTheMapFrameOfAStraightTrajectory) {
    // A nearly straight trajectory: a positions-only fit cannot fix the roll about the line,
    // the whole-pose alignment can.
    Trajectory gt, est;
    const Eigen::Isometry3d M = pose(0.3, 0.2, -0.1, 40);
    for (int i = 0; i < 20; ++i) {
        const Eigen::Isometry3d T = pose(0.05 * i, 0, 0, 1.0 * i);
        gt.push_back({0.1 * i, M * T});
        est.push_back({0.1 * i, T});
    }
    const Eigen::Isometry3d A = eval::align_poses(gt, est);
    EXPECT_TRUE(A.isApprox(M, 1e-9));
}

TEST(MeshError, ShiftedPlaneHasTheShiftAsError) {
    const TriMesh gt = grid_plane(1.0f, 20, 0.0f);
    const TriMesh shifted = grid_plane(1.0f, 20, 0.015f);
    const auto m = eval::compare_meshes(shifted, gt, 20000, 7);
    EXPECT_NEAR(m.accuracy.median, 0.015, 1e-5);
    EXPECT_NEAR(m.accuracy.max, 0.015, 1e-5);
    EXPECT_NEAR(m.accuracy_p90, 0.015, 1e-5);
    EXPECT_DOUBLE_EQ(m.completeness_1cm, 0.0);
    EXPECT_DOUBLE_EQ(m.completeness_2cm, 1.0);
    const auto self = eval::compare_meshes(gt, gt, 5000, 3);
    EXPECT_NEAR(self.accuracy.max, 0.0, 1e-6);
}

TEST(MeshError, TransformMeshMovesVertices) {
    TriMesh m = grid_plane(1.0f, 2, 0.0f);
    eval::transform_mesh(m, pose(1, 2, 3, 90));
    const auto p = m.point(TriMesh::VertexHandle(2));  // (1, 0, 0) before
    EXPECT_NEAR(p[0], 1.0, 1e-6);
    EXPECT_NEAR(p[1], 3.0, 1e-6);
    EXPECT_NEAR(p[2], 3.0, 1e-6);
}
