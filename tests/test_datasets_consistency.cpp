// Depth consistency: hand-computed answers on planes, and the synthetic sequence's ground
// truth against the same poses with a known error added.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "datasets/consistency.hpp"
#include "io/sequence.hpp"
#include "synth_cache.hpp"
#include "test_cameras.hpp"

namespace vscan {
namespace {

Intrinsics small_camera() { return test_util::pinhole(80, 60, 100); }

/// Depth image of the plane z = plane_z (world) seen by a camera at T_world_camera.
DepthImage plane_depth(const Intrinsics& K, const Eigen::Isometry3d& T_wc, double plane_z) {
    DepthImage d(K.width, K.height, 0.0f);
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width; ++u) {
            const Eigen::Vector3d r_cam((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
            const Eigen::Vector3d r = T_wc.linear() * r_cam;
            const double t = (plane_z - T_wc.translation().z()) / r.z();  // depth = t (r_cam.z = 1)
            if (t > 0) d(u, v) = float(t);
        }
    }
    return d;
}

eval::ConsistencyConfig one_pair() {
    eval::ConsistencyConfig c;
    c.gaps = {1};
    c.stride = 1;
    c.pixel_step = 1;
    return c;
}

// Two views of the plane z = 1, the second from 2 cm further back: with the right poses every
// pixel agrees; with both poses at the origin each is 2 cm off.
TEST(DepthConsistency, PlaneSeenFromTwoDistances) {
    const Intrinsics K = small_camera();
    Eigen::Isometry3d back = Eigen::Isometry3d::Identity();
    back.translation() = Eigen::Vector3d(0, 0, -0.02);
    const std::vector<DepthImage> depth{plane_depth(K, Eigen::Isometry3d::Identity(), 1.0),
                                        plane_depth(K, back, 1.0)};
    const auto image = [&](size_t k) { return depth.at(k); };

    const auto right =
        eval::depth_consistency(image, {Eigen::Isometry3d::Identity(), back}, K, one_pair());
    ASSERT_EQ(right.pairs.size(), 1u);
    EXPECT_EQ(right.pairs[0].i, 0u);
    EXPECT_EQ(right.pairs[0].j, 1u);
    // The view from further back is wider: its border pixels land outside the first image.
    // Pixel u lands at cx + (u - cx) 1.02.
    const auto inside = [](int n, double c) {
        int count = 0;
        for (int u = 0; u < n; ++u) {
            const long x = std::lround(c + (u - c) * 1.02);
            count += x >= 0 && x < n;
        }
        return size_t(count);
    };
    EXPECT_EQ(right.pairs[0].compared, inside(K.width, K.cx) * inside(K.height, K.cy));
    EXPECT_LT(right.pairs[0].median, 1e-5);
    EXPECT_DOUBLE_EQ(right.pairs[0].within_1cm, 1.0);

    const auto wrong = eval::depth_consistency(
        image, {Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity()}, K, one_pair());
    ASSERT_EQ(wrong.pairs.size(), 1u);
    EXPECT_NEAR(wrong.pairs[0].median, 0.02, 1e-5);
    EXPECT_DOUBLE_EQ(wrong.pairs[0].within_1cm, 0.0);
    ASSERT_EQ(wrong.gaps.size(), 1u);
    EXPECT_NEAR(wrong.gaps[0].mean_median, 0.02, 1e-5);
    EXPECT_NEAR(wrong.mean_median, 0.02, 1e-5);
}

// The second view turned 10 degrees about y: the right rotation leaves only the nearest-pixel
// rounding on a plane parallel to the first image; no rotation leaves the tilted plane's
// depth against the flat one (1 / cos of each ray's angle, over a centimetre at the centre).
TEST(DepthConsistency, PlaneSeenTurned) {
    const Intrinsics K = small_camera();
    Eigen::Isometry3d turned = Eigen::Isometry3d::Identity();
    turned.linear() = Eigen::AngleAxisd(10.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).matrix();
    const std::vector<DepthImage> depth{plane_depth(K, Eigen::Isometry3d::Identity(), 1.0),
                                        plane_depth(K, turned, 1.0)};
    const auto image = [&](size_t k) { return depth.at(k); };
    const auto right =
        eval::depth_consistency(image, {Eigen::Isometry3d::Identity(), turned}, K, one_pair());
    ASSERT_EQ(right.pairs.size(), 1u);
    EXPECT_LT(right.pairs[0].median, 1e-5);
    EXPECT_GT(right.pairs[0].compared, size_t(K.width * K.height) / 2);  // most of the view
    const auto wrong = eval::depth_consistency(
        image, {Eigen::Isometry3d::Identity(), Eigen::Isometry3d::Identity()}, K, one_pair());
    ASSERT_EQ(wrong.pairs.size(), 1u);
    // Centre pixel of view 2: depth 1 / cos(10°) against 1 in view 1.
    EXPECT_GT(wrong.pairs[0].median, 0.01);
    EXPECT_LT(wrong.pairs[0].within_1cm, 0.5);
}

// Pairs without both poses, or overlapping too little, are counted as skipped; bad settings
// are refused.
TEST(DepthConsistency, SkipsAndRefuses) {
    const Intrinsics K = small_camera();
    const DepthImage plane = plane_depth(K, Eigen::Isometry3d::Identity(), 1.0);
    const auto image = [&](size_t) { return plane; };
    Eigen::Isometry3d away = Eigen::Isometry3d::Identity();
    away.translation() = Eigen::Vector3d(5, 0, 0);  // looks past the first view's plane
    eval::ConsistencyConfig c = one_pair();
    const auto r = eval::depth_consistency(
        image, {Eigen::Isometry3d::Identity(), std::nullopt, Eigen::Isometry3d::Identity(), away},
        K, c);
    // (0,1) and (1,2) lack a pose; (2,3) does not overlap.
    EXPECT_TRUE(r.pairs.empty());
    EXPECT_EQ(r.skipped, 3u);
    EXPECT_EQ(r.mean_median, 0.0);
    c.gaps = {0};
    EXPECT_THROW((void)eval::depth_consistency(image, {std::nullopt}, K, c), std::invalid_argument);
    c = one_pair();
    c.stride = 0;
    EXPECT_THROW((void)eval::depth_consistency(image, {std::nullopt}, K, c), std::invalid_argument);
    c = one_pair();
    c.min_overlap = 2;
    EXPECT_THROW((void)eval::depth_consistency(image, {std::nullopt}, K, c), std::invalid_argument);

    // A gap given twice is one gap: each pair once.
    c = one_pair();
    c.gaps = {1, 1};
    const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
    const auto twice = eval::depth_consistency(image, {I, I, I}, K, c);
    EXPECT_EQ(twice.pairs.size(), 2u);
    ASSERT_EQ(twice.gaps.size(), 1u);
    EXPECT_EQ(twice.gaps[0].pairs, 2u);
}

// On the synthetic sequence the ground truth leaves the sensor noise; the same poses with 2 cm
// of random translation error each do markedly worse, at every gap.
TEST(DepthConsistency, SyntheticGroundTruthBeatsPerturbedPoses) {
    datasets::SynthConfig synth;
    synth.frames = 60;
    synth.seed = 1;
    const auto dir = test_util::cached_synthetic_sequence("synth_60", synth);
    const TumSequence seq(dir.string());
    std::vector<double> stamps;
    for (const auto& e : seq.entries()) stamps.push_back(e.depth_timestamp);
    const auto gt = eval::poses_at(stamps, seq.groundtruth());
    ASSERT_EQ(gt.size(), 60u);
    for (const auto& p : gt) ASSERT_TRUE(p.has_value());
    auto noisy = gt;
    std::mt19937 rng(7);
    std::normal_distribution<double> n(0.0, 0.02 / std::sqrt(3.0));
    for (auto& p : noisy) p->translation() += Eigen::Vector3d(n(rng), n(rng), n(rng));

    eval::ConsistencyConfig c;
    c.gaps = {5, 20};
    c.stride = 10;
    const auto depth = [&](size_t k) { return seq.load(k).depth; };
    const auto a = eval::depth_consistency(depth, gt, seq.intrinsics(), c);
    const auto b = eval::depth_consistency(depth, noisy, seq.intrinsics(), c);
    ASSERT_EQ(a.gaps.size(), 2u);
    ASSERT_EQ(b.gaps.size(), 2u);
    EXPECT_EQ(a.skipped, 0u);
    for (size_t g = 0; g < 2; ++g) {
        std::printf("gap %d: ground truth %.4f m %.3f, perturbed %.4f m %.3f\n", a.gaps[g].gap,
                    a.gaps[g].mean_median, a.gaps[g].mean_within_1cm, b.gaps[g].mean_median,
                    b.gaps[g].mean_within_1cm);
    }
    EXPECT_LT(a.mean_median, 0.010);  // the Kinect-like noise of two images (8.7 mm)
    for (size_t g = 0; g < 2; ++g) {
        EXPECT_GT(b.gaps[g].mean_median, a.gaps[g].mean_median + 0.006) << "gap " << a.gaps[g].gap;
        EXPECT_LT(b.gaps[g].mean_within_1cm, a.gaps[g].mean_within_1cm) << "gap " << a.gaps[g].gap;
    }
}

// poses_at: the pose at a stamp, interpolated between close neighbours, else the nearest
// within the tolerance, else none.
TEST(DepthConsistency, PosesAtMatchesStamps) {
    Trajectory t;
    for (int k = 0; k < 3; ++k) {
        StampedPose p;
        p.timestamp = 10.0 + k;
        p.T_world_camera.translation() = Eigen::Vector3d(k, 0, 0);
        t.push_back(p);
    }
    const auto poses = eval::poses_at({10.005, 11.5, 12.0, 13.0}, t, 0.02);
    ASSERT_EQ(poses.size(), 4u);
    ASSERT_TRUE(poses[0]);
    EXPECT_EQ(poses[0]->translation().x(), 0.0);
    EXPECT_FALSE(poses[1]);
    ASSERT_TRUE(poses[2]);
    EXPECT_EQ(poses[2]->translation().x(), 2.0);
    EXPECT_FALSE(poses[3]);

    // Two poses 10 ms apart, the second 1 m along x and turned 10 degrees about z: 4 ms after
    // the first is 40 % of the way.
    Trajectory fast(2);
    fast[0].timestamp = 20.0;
    fast[1].timestamp = 20.01;
    fast[1].T_world_camera.translation() = Eigen::Vector3d(1, 0, 0);
    fast[1].T_world_camera.linear() =
        Eigen::AngleAxisd(10.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const auto between = eval::poses_at({20.004}, fast, 0.02);
    ASSERT_TRUE(between[0]);
    EXPECT_NEAR(between[0]->translation().x(), 0.4, 1e-9);
    EXPECT_NEAR(Eigen::AngleAxisd(between[0]->linear()).angle() * 180.0 / M_PI, 4.0, 1e-9);
}

}  // namespace
}  // namespace vscan
