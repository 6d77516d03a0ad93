// tsdf::Volume's AVX2 voxel update against the scalar reference loop: the same frames fused with
// VolumeConfig::vectorised on and off must give bit-identical grids (values, weights, colours,
// active masks and leaf sets), on a scene that exercises every branch of the update.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "test_tsdf_scenes.hpp"
#include "tsdf/volume.hpp"

namespace vscan::tsdf {
namespace {

using test::look_at;
using test::make_intrinsics;

/// A room with a sphere and a slanted plane in it, seen from inside: depth edges (sphere and
/// plane against the walls), voxels behind the camera and outside the image in touched leaves.
test::Shape make_scene() {
    return test::scene({test::room({-2.0, -1.5, -1.0}, {2.5, 1.2, 3.5}),
                        test::sphere({0.3, 0.1, 1.6}, 0.35),
                        test::plane(Eigen::Vector3d(0.3, -1.0, -0.2).normalized(), -0.6)});
}

/// One frame: rendered depth with noise, then invalid pixels (0 and NaN), depth outside the
/// range (too near, too far) and a colour image with a pattern that varies per pixel.
struct TestFrame {
    DepthImage depth;
    ColorImage color;
    Eigen::Isometry3d T_world_camera;
};

TestFrame make_frame(const test::Shape& shape, const Intrinsics& K, const Eigen::Isometry3d& T,
                     uint32_t seed, const VolumeConfig& cfg) {
    TestFrame f;
    f.T_world_camera = T;
    f.depth = test::render_depth(shape, K, T);
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.003f);
    std::uniform_real_distribution<float> unit(0.0f, 1.0f);
    for (float& d : f.depth.data) {
        if (d > 0) d += noise(rng);
        const float r = unit(rng);
        if (r < 0.02f) {
            d = 0.0f;
        } else if (r < 0.04f) {
            d = std::numeric_limits<float>::quiet_NaN();
        } else if (r < 0.05f) {
            d = 0.5f * cfg.min_depth;  // too near
        } else if (r < 0.06f) {
            d = cfg.max_depth + 0.5f;  // too far
        }
    }
    // A block of invalid depth: an edge between valid and invalid pixels inside the image.
    for (int v = K.height / 3; v < K.height / 2; ++v) {
        for (int u = K.width / 4; u < K.width / 3; ++u) f.depth(u, v) = 0.0f;
    }
    f.color = test::render_color(f.depth, K, T, [](const Eigen::Vector3d& p) {
        const auto channel = [](double x) { return uint8_t(int(std::floor(x * 97.0)) & 255); };
        return Rgb8(channel(p.x()), channel(p.y() + 3.0), channel(p.z() * 1.7 + 5.0));
    });
    return f;
}

/// Every leaf of `a` exists in `b` and the other way round, with equal active masks and
/// bitwise-equal voxel buffers (memcmp: -0 and +0, or NaN payloads, would show).
template <class GridT>
void expect_identical(const GridT& a, const GridT& b, const char* name) {
    ASSERT_EQ(a.tree().leafCount(), b.tree().leafCount()) << name;
    ASSERT_EQ(a.activeVoxelCount(), b.activeVoxelCount()) << name;
    ASSERT_GT(a.activeVoxelCount(), 0u) << name;
    using Leaf = typename GridT::TreeType::LeafNodeType;
    for (auto it = a.tree().cbeginLeaf(); it; ++it) {
        const Leaf* other = b.tree().probeConstLeaf(it->origin());
        ASSERT_NE(other, nullptr) << name << " leaf " << it->origin();
        ASSERT_TRUE(it->getValueMask() == other->getValueMask())
            << name << " active mask of leaf " << it->origin();
        ASSERT_EQ(std::memcmp(it->buffer().data(), other->buffer().data(),
                              sizeof(typename GridT::ValueType) * Leaf::SIZE),
                  0)
            << name << " values of leaf " << it->origin();
    }
}

void fuse_and_compare(VolumeConfig cfg, const Intrinsics& K, int frames) {
    const test::Shape shape = make_scene();
    cfg.vectorised = true;
    Volume simd(cfg);
    cfg.vectorised = false;
    Volume scalar(cfg);
    for (int k = 0; k < frames; ++k) {
        // Eyes near the room's middle, turning: the sphere and plane cross the image borders.
        const double a = 0.35 * k;
        const Eigen::Vector3d eye(0.1 * std::cos(a), 0.05 * k - 0.1, 0.1 * std::sin(a) - 0.2);
        const Eigen::Vector3d target(0.3 + 0.4 * std::sin(a), 0.1, 1.6);
        const TestFrame f = make_frame(shape, K, look_at(eye, target), uint32_t(100 + k), cfg);
        const IntegrateStats s1 = simd.integrate(f.depth, f.color, K, f.T_world_camera);
        const IntegrateStats s2 = scalar.integrate(f.depth, f.color, K, f.T_world_camera);
        EXPECT_EQ(s1.leaves_touched, s2.leaves_touched) << "frame " << k;
        EXPECT_EQ(s1.leaves_new, s2.leaves_new) << "frame " << k;
        EXPECT_GT(s1.leaves_touched, 100u) << "frame " << k;
    }
    expect_identical(*simd.tsdf, *scalar.tsdf, "tsdf");
    expect_identical(*simd.weight, *scalar.weight, "weight");
    expect_identical(*simd.color, *scalar.color, "color");
}

TEST(TsdfSimd, VectorisedUpdateIsBitwiseTheScalarOne) {
    if (!avx2_update_available()) GTEST_SKIP() << "CPU without AVX2: only the scalar loop runs";
    VolumeConfig cfg;
    cfg.max_weight = 4.0f;  // reached within the 6 frames: the cap is exercised
    fuse_and_compare(cfg, make_intrinsics(320, 240, 262.5), 6);
}

TEST(TsdfSimd, VectorisedUpdateIsBitwiseTheScalarOneWithWeightFalloff) {
    if (!avx2_update_available()) GTEST_SKIP() << "CPU without AVX2: only the scalar loop runs";
    VolumeConfig cfg;
    cfg.weight_falloff = true;  // fractional weights behind the surface
    cfg.voxel_size = 0.02f;
    cfg.truncation = 0.06f;
    cfg.max_depth = 3.0f;  // the far walls are partly out of range
    fuse_and_compare(cfg, make_intrinsics(640, 480, 525), 3);
}

TEST(TsdfSimd, VectorisedUpdateWithoutColourImage) {
    if (!avx2_update_available()) GTEST_SKIP() << "CPU without AVX2: only the scalar loop runs";
    const test::Shape shape = make_scene();
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    VolumeConfig cfg;
    Volume simd(cfg);
    cfg.vectorised = false;
    Volume scalar(cfg);
    for (int k = 0; k < 3; ++k) {
        const auto T = look_at({0.05 * k, 0, 0}, {0.3, 0.1, 1.6});
        const TestFrame f = make_frame(shape, K, T, uint32_t(7 + k), cfg);
        simd.integrate(f.depth, {}, K, T);
        scalar.integrate(f.depth, {}, K, T);
    }
    expect_identical(*simd.tsdf, *scalar.tsdf, "tsdf");
    expect_identical(*simd.weight, *scalar.weight, "weight");
    // No colour image: colours stay at the background, but the voxels are active all the same.
    expect_identical(*simd.color, *scalar.color, "color");
}

}  // namespace
}  // namespace vscan::tsdf
