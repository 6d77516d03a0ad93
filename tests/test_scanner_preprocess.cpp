// Frame preprocessing against analytic depth images: planes (fronto-parallel and tilted),
// a step edge, holes; pyramid sizes and intrinsics; bilateral noise reduction.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <iostream>
#include <limits>
#include <random>

#include "scanner/preprocess.hpp"
#include "test_cameras.hpp"

using namespace vscan;
using namespace vscan::scanner;

namespace {

using test_util::kinect;
/// Depth of the plane n . X = n . X0 (camera frame) along each pixel's ray, 0 where missed.
DepthImage plane_depth(const Intrinsics& K, const Eigen::Vector3d& n, const Eigen::Vector3d& X0) {
    DepthImage d(K.width, K.height, 0.0f);
    for (int v = 0; v < K.height; ++v)
        for (int u = 0; u < K.width; ++u) {
            const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
            const double t = n.dot(X0) / n.dot(ray);
            if (t > 0) d(u, v) = float(t);
        }
    return d;
}

void add_noise(DepthImage& d, double sigma, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, sigma);
    for (float& z : d.data)
        if (z > 0) z += float(noise(rng));
}

double angle_deg(const Eigen::Vector3f& a, const Eigen::Vector3d& b) {
    const double c = std::clamp(a.cast<double>().normalized().dot(b.normalized()), -1.0, 1.0);
    return std::acos(c) * 180.0 / M_PI;
}

/// Standard deviation of depth - truth over valid pixels at least `margin` from the border.
double residual_std(const DepthImage& d, const DepthImage& truth, int margin) {
    double s = 0, s2 = 0;
    size_t n = 0;
    for (int v = margin; v < d.height - margin; ++v)
        for (int u = margin; u < d.width - margin; ++u) {
            if (!(d(u, v) > 0) || !(truth(u, v) > 0)) continue;
            const double e = double(d(u, v)) - truth(u, v);
            s += e;
            s2 += e * e;
            ++n;
        }
    const double mean = s / double(n);
    return std::sqrt(s2 / double(n) - mean * mean);
}

}  // namespace

TEST(ScannerPreprocess, FrontoParallelPlane) {
    const Intrinsics K = kinect();
    const DepthImage depth(K.width, K.height, 2.0f);
    const FramePyramid p = preprocess(depth, K);
    ASSERT_EQ(p.levels.size(), 3u);
    for (size_t l = 0; l < p.levels.size(); ++l) {
        const PyramidLevel& level = p.levels[l];
        size_t normals = 0;
        for (int v = 0; v < level.K.height; ++v)
            for (int u = 0; u < level.K.width; ++u) {
                const Eigen::Vector3f& X = level.vertices(u, v);
                ASSERT_TRUE(valid(X));
                EXPECT_NEAR(X.z(), 2.0f, 1e-5f);
                EXPECT_NEAR(X.x(), (u - level.K.cx) / level.K.fx * 2.0, 1e-5);
                EXPECT_NEAR(X.y(), (v - level.K.cy) / level.K.fy * 2.0, 1e-5);
                const Eigen::Vector3f& n = level.normals(u, v);
                const bool border =
                    u == 0 || v == 0 || u == level.K.width - 1 || v == level.K.height - 1;
                EXPECT_EQ(valid(n), !border) << "level " << l << " at " << u << "," << v;
                if (!valid(n)) continue;
                ++normals;
                EXPECT_NEAR(n.norm(), 1.0f, 1e-5f);
                EXPECT_LT(angle_deg(n, {0, 0, -1}), 1.0);
            }
        EXPECT_EQ(normals, size_t(level.K.width - 2) * size_t(level.K.height - 2));
    }
}

TEST(ScannerPreprocess, TiltedPlaneNormalsAndVertices) {
    const Intrinsics K = kinect();
    // Facing the camera (n . X < 0 on the plane), tilted by about 35 degrees.
    const Eigen::Vector3d n = Eigen::Vector3d(0.5, -0.3, -1.0).normalized();
    const Eigen::Vector3d X0(0.0, 0.0, 2.0);
    const FramePyramid p = preprocess(plane_depth(K, n, X0), K);
    for (size_t l = 0; l < p.levels.size(); ++l) {
        const PyramidLevel& level = p.levels[l];
        double worst_angle = 0, worst_offset = 0;
        size_t count = 0;
        for (int v = 0; v < level.K.height; ++v)
            for (int u = 0; u < level.K.width; ++u) {
                const Eigen::Vector3f& X = level.vertices(u, v);
                const Eigen::Vector3f& N = level.normals(u, v);
                if (!valid(X)) continue;
                // Everywhere, the border included: the window shrinks symmetrically there.
                worst_offset = std::max(worst_offset, std::abs(n.dot(X.cast<double>() - X0)));
                if (!valid(N)) continue;
                ++count;
                worst_angle = std::max(worst_angle, angle_deg(N, n));
                EXPECT_LT(N.dot(X), 0.0f);
            }
        std::cout << "tilted plane level " << l << ": worst normal error " << worst_angle
                  << " deg, worst distance to plane " << worst_offset * 1e3 << " mm\n";
        EXPECT_GT(count, size_t(level.K.width * level.K.height) * 9 / 10);
        EXPECT_LT(worst_angle, 1.0);
        EXPECT_LT(worst_offset, 1e-3);
    }
}

TEST(ScannerPreprocess, PyramidSizesAndIntrinsics) {
    for (const auto& [w, h] : {std::pair{640, 480}, std::pair{161, 121}}) {
        Intrinsics K = kinect();
        K.width = w;
        K.height = h;
        K.cx = (w - 1) / 2.0;
        K.cy = (h - 1) / 2.0;
        PreprocessConfig config;
        config.levels = 4;
        const FramePyramid p = preprocess(DepthImage(w, h, 1.5f), K, config);
        ASSERT_EQ(p.levels.size(), 4u);
        for (int l = 0; l < 4; ++l) {
            const PyramidLevel& level = p.levels[size_t(l)];
            const Intrinsics expected = K.level(l);
            EXPECT_EQ(level.K.width, expected.width);
            EXPECT_EQ(level.K.height, expected.height);
            EXPECT_EQ(level.K.fx, expected.fx);
            EXPECT_EQ(level.K.fy, expected.fy);
            EXPECT_EQ(level.K.cx, expected.cx);
            EXPECT_EQ(level.K.cy, expected.cy);
            for (const auto* img : {&level.vertices, &level.normals}) {
                EXPECT_EQ(img->width, expected.width);
                EXPECT_EQ(img->height, expected.height);
            }
            EXPECT_EQ(level.depth.width, expected.width);
            EXPECT_EQ(level.depth.height, expected.height);
        }
    }
    EXPECT_EQ(preprocess(DepthImage(640, 480, 1.5f), kinect()).levels[2].K.width, 160);
}

TEST(ScannerPreprocess, BilateralReducesNoiseAndKeepsStepEdge) {
    const Intrinsics K = kinect();
    // A fronto-parallel step: 1.50 m left of column 320, 1.60 m from it on.
    DepthImage truth(K.width, K.height);
    for (int v = 0; v < K.height; ++v)
        for (int u = 0; u < K.width; ++u) truth(u, v) = u < 320 ? 1.5f : 1.6f;

    // Noiseless: the edge stays sharp (the range weight across 10 cm is exp(-5.6)).
    {
        const FramePyramid p = preprocess(truth, K);
        for (int v = 0; v < K.height; ++v)
            for (int u = 314; u < 326; ++u)
                ASSERT_NEAR(p.levels[0].depth(u, v), truth(u, v), 1e-3) << u << "," << v;
    }
    // Noisy, sigma 5 mm (Kinect-like at 1.5 m): the noise drops, the step survives.
    DepthImage noisy = truth;
    add_noise(noisy, 0.005, 11);
    const FramePyramid p = preprocess(noisy, K);
    const DepthImage& f = p.levels[0].depth;
    const double before = residual_std(noisy, truth, 4), after = residual_std(f, truth, 4);
    std::cout << "bilateral: noise std " << before * 1e3 << " mm -> " << after * 1e3 << " mm\n";
    EXPECT_GT(before / after, 2.0);
    for (int u : {317, 318, 319, 320, 321, 322}) {  // column means either side of the step
        double mean = 0;
        for (int v = 0; v < K.height; ++v) mean += f(u, v);
        mean /= K.height;
        EXPECT_NEAR(mean, truth(u, 0), 2e-3) << "column " << u;
    }
    // The step is a depth discontinuity: no normals straddle it at level 0.
    for (int v = 1; v < K.height - 1; ++v) {
        EXPECT_FALSE(valid(p.levels[0].normals(319, v)));
        EXPECT_FALSE(valid(p.levels[0].normals(320, v)));
    }
}

TEST(ScannerPreprocess, InvalidDepthStaysInvalidAndDoesNotLeak) {
    const Intrinsics K = kinect();
    DepthImage depth(K.width, K.height, 2.0f);
    for (int v = 100; v < 140; ++v)
        for (int u = 200; u < 260; ++u) depth(u, v) = 0.0f;  // a hole
    depth(10, 10) = std::numeric_limits<float>::quiet_NaN();
    depth(20, 20) = 0.1f;   // closer than min_depth
    depth(30, 30) = 10.0f;  // farther than max_depth
    depth(40, 40) = std::numeric_limits<float>::infinity();
    const FramePyramid p = preprocess(depth, K);
    const PyramidLevel& l0 = p.levels[0];
    for (const auto& [u, v] : {std::pair{10, 10}, {20, 20}, {30, 30}, {40, 40}, {230, 120}}) {
        EXPECT_EQ(l0.depth(u, v), 0.0f) << u << "," << v;
        EXPECT_FALSE(valid(l0.vertices(u, v)));
        EXPECT_FALSE(valid(l0.normals(u, v)));
        EXPECT_FALSE(valid(l0.normals(u + 1, v)));  // its neighbour has no normal either
    }
    // Valid pixels around the hole are not pulled towards 0.
    for (int v = 95; v < 145; ++v)
        for (int u = 195; u < 265; ++u)
            if (depth(u, v) > 0) {
                ASSERT_NEAR(l0.depth(u, v), 2.0f, 1e-5f) << u << "," << v;
            }
    // Coarser levels: a block averages only its valid depths, so no blending with 0.
    for (size_t l = 1; l < p.levels.size(); ++l)
        for (float z : p.levels[l].depth.data) {
            if (z > 0) {
                ASSERT_NEAR(z, 2.0f, 1e-5f);
            }
        }
    EXPECT_FALSE(valid(p.levels[1].vertices(115, 60)));  // inside the hole at level 1
}

TEST(ScannerPreprocess, PyramidDepthGateKeepsNearestSurface) {
    Intrinsics K = kinect();
    K.width = 4;
    K.height = 2;
    DepthImage d(4, 2);
    d.data = {1.0f,  1.05f, 2.0f, 3.0f,   // block 0: 1.0, 1.05, 1.02, 1.5 -> mean of first three
              1.02f, 1.5f,  0.0f, 3.0f};  // block 1: 2.0, 3.0, 0, 3.0 -> 2.0 alone
    PreprocessConfig config;
    config.levels = 2;
    config.bilateral_radius = 0;
    const FramePyramid p = preprocess(d, K, config);
    EXPECT_NEAR(p.levels[1].depth(0, 0), (1.0f + 1.05f + 1.02f) / 3, 1e-6);
    EXPECT_NEAR(p.levels[1].depth(1, 0), 2.0f, 1e-6);
}

TEST(ScannerPreprocess, RejectsMismatchedSize) {
    EXPECT_THROW((void)preprocess(DepthImage(320, 240, 1.0f), kinect()), std::invalid_argument);
    PreprocessConfig config;
    config.levels = 0;
    EXPECT_THROW((void)preprocess(DepthImage(640, 480, 1.0f), kinect(), config),
                 std::invalid_argument);
}

// A kept pyramid (what a frame loop reuses) gives bit for bit the pyramid of a fresh call, also
// after it held a different frame and a different filter setting (its timing is measured by
// vscan_microbench, BM_Preprocess).
TEST(ScannerPreprocess, KeptPyramidEqualsFreshOne) {
    const Intrinsics K = kinect();
    DepthImage first = plane_depth(K, Eigen::Vector3d(0, 0, -1), {0, 0, 1.5});
    DepthImage depth = plane_depth(K, Eigen::Vector3d(0.5, -0.3, -1.0).normalized(), {0, 0, 2});
    add_noise(depth, 0.005, 3);
    const auto same_bits = [](const auto& a, const auto& b) {
        return a.width == b.width && a.height == b.height &&
               std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(a.data[0])) == 0;
    };
    FramePyramid kept;
    preprocess(first, K, PreprocessConfig{}, kept);
    for (const int radius : {PreprocessConfig{}.bilateral_radius, 0}) {
        PreprocessConfig config;
        config.bilateral_radius = radius;
        preprocess(depth, K, config, kept);
        const FramePyramid fresh = preprocess(depth, K, config);
        ASSERT_EQ(kept.levels.size(), 3u);
        ASSERT_EQ(fresh.levels.size(), 3u);
        for (size_t l = 0; l < 3; ++l) {
            EXPECT_TRUE(same_bits(kept.levels[l].depth, fresh.levels[l].depth)) << l;
            EXPECT_TRUE(same_bits(kept.levels[l].vertices, fresh.levels[l].vertices)) << l;
            EXPECT_TRUE(same_bits(kept.levels[l].normals, fresh.levels[l].normals)) << l;
            EXPECT_EQ(kept.levels[l].K.fx, fresh.levels[l].K.fx) << l;
        }
        // The filter changed the noisy depth (radius 2) or left it exactly as given (radius 0).
        EXPECT_EQ(same_bits(fresh.levels[0].depth, depth), radius == 0) << radius;
    }
}
