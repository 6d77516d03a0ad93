// tsdf::Volume: projective integration against analytic planes and spheres, weights, colour,
// save / load.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include <openvdb/io/File.h>

#include "random_draws.hpp"
#include "test_tsdf_scenes.hpp"
#include "tsdf/volume.hpp"

namespace vscan::tsdf {
namespace {

using test::look_at;
using test::make_intrinsics;
using test::render_depth;

/// Zero crossing of sample() along p(s) = a + s (b - a), s in [0, 1], by a fine scan and linear
/// interpolation. Returns false when no + to - crossing is found.
bool zero_crossing(const Volume& vol, const Eigen::Vector3f& a, const Eigen::Vector3f& b,
                   Eigen::Vector3f& hit) {
    const int n = 400;
    float f_prev = 0;
    bool have_prev = false;
    for (int i = 0; i <= n; ++i) {
        const Eigen::Vector3f p = a + (b - a) * (float(i) / n);
        float f = 0;
        if (!vol.sample(p, f)) {
            have_prev = false;
            continue;
        }
        if (have_prev && f_prev > 0 && f <= 0) {
            const float s = (float(i - 1) + f_prev / (f_prev - f)) / n;
            hit = a + (b - a) * s;
            return true;
        }
        f_prev = f;
        have_prev = true;
    }
    return false;
}

TEST(TsdfVolume, FrontoParallelWallZeroCrossingAndValues) {
    const Intrinsics K = make_intrinsics(640, 480, 525);
    const double wall = 1.503;  // off the voxel centres on purpose
    Volume vol;
    const auto depth = render_depth(test::plane({0, 0, 1}, wall), K, Eigen::Isometry3d::Identity());
    const IntegrateStats stats = vol.integrate(depth, {}, K, Eigen::Isometry3d::Identity());
    EXPECT_GT(stats.leaves_touched, 100u);
    EXPECT_EQ(stats.leaves_new, stats.leaves_touched);
    EXPECT_EQ(vol.leaf_count(), stats.leaves_touched);
    EXPECT_GT(vol.memory_bytes(), stats.leaves_touched * 512 * 4);

    for (float x : {-0.5f, -0.2f, 0.0f, 0.13f, 0.4f}) {
        for (float y : {-0.3f, 0.0f, 0.21f}) {
            Eigen::Vector3f hit;
            ASSERT_TRUE(zero_crossing(vol, {x, y, 1.4f}, {x, y, 1.6f}, hit)) << x << " " << y;
            EXPECT_NEAR(hit.z(), wall, 1e-3) << x << " " << y;
            float f = 0;
            ASSERT_TRUE(vol.sample({x, y, float(wall - 0.01)}, f));
            EXPECT_NEAR(f, 0.01f, 1e-3f);
            ASSERT_TRUE(vol.sample({x, y, float(wall + 0.01)}, f));
            EXPECT_NEAR(f, -0.01f, 1e-3f);
            // Far in front the value is truncated; far behind nothing was observed.
            ASSERT_TRUE(vol.sample({x, y, float(wall - 0.05)}, f));
            EXPECT_FLOAT_EQ(f, vol.config().truncation);
            EXPECT_FALSE(vol.sample({x, y, float(wall + 0.1)}, f));
        }
    }
}

TEST(TsdfVolume, TiltedPlaneZeroCrossing) {
    const Intrinsics K = make_intrinsics(640, 480, 525);
    const Eigen::Vector3d n = Eigen::Vector3d(0.4, -0.25, -1.0).normalized();
    const Eigen::Vector3d on_plane(0.05, -0.02, 1.8);
    const double offset = n.dot(on_plane);
    Volume vol;
    for (const auto& eye : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.2, 0.1, 0.1),
                            Eigen::Vector3d(-0.15, 0.05, 0.2)}) {
        const auto T = look_at(eye, on_plane);
        vol.integrate(render_depth(test::plane(n, offset), K, T), {}, K, T);
    }
    const Eigen::Vector3d t1 = n.unitOrthogonal(), t2 = n.cross(t1);
    for (double a : {-0.3, 0.0, 0.25}) {
        for (double b : {-0.2, 0.1, 0.3}) {
            // Lines along the plane normal (pointing to the camera side) through plane points.
            const Eigen::Vector3d p = on_plane + a * t1 + b * t2;
            const Eigen::Vector3f from = (p - 0.1 * n).cast<float>();
            const Eigen::Vector3f to = (p + 0.1 * n).cast<float>();
            Eigen::Vector3f hit;
            ASSERT_TRUE(zero_crossing(vol, to, from, hit)) << a << " " << b;
            EXPECT_NEAR(n.dot(hit.cast<double>()) - offset, 0.0, 1.5e-3) << a << " " << b;
        }
    }
}

TEST(TsdfVolume, LeafSearchIsTheSameWhenTheFrustumBoxIsTooLargeForABitmap) {
    // The leaf search marks touched leaves in a bitmap over the frustum's box of leaf cells, and
    // falls back to a sorted list when that box is too large (here: max_depth 1000 m). Every
    // depth is within both ranges, so both volumes must come out voxel for voxel the same.
    const Intrinsics K = make_intrinsics(640, 480, 525);
    const Eigen::Vector3d n = Eigen::Vector3d(0.4, -0.25, -1.0).normalized();
    const Eigen::Vector3d on_plane(0.05, -0.02, 1.8);
    VolumeConfig far_config;
    far_config.max_depth = 1000.0f;
    Volume bitmap, list(far_config);
    for (const auto& eye : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.2, 0.1, 0.1)}) {
        const auto T = look_at(eye, on_plane);
        const auto depth = render_depth(test::plane(n, n.dot(on_plane)), K, T);
        const IntegrateStats a = bitmap.integrate(depth, {}, K, T);
        const IntegrateStats b = list.integrate(depth, {}, K, T);
        EXPECT_GT(a.leaves_touched, 100u);
        EXPECT_EQ(a.leaves_touched, b.leaves_touched);
        EXPECT_EQ(a.leaves_new, b.leaves_new);
    }
    ASSERT_EQ(bitmap.leaf_count(), list.leaf_count());
    ASSERT_EQ(bitmap.tsdf->activeVoxelCount(), list.tsdf->activeVoxelCount());
    auto other = list.tsdf->getConstAccessor();
    for (auto it = bitmap.tsdf->cbeginValueOn(); it; ++it) {
        float v = 0;
        ASSERT_TRUE(other.probeValue(it.getCoord(), v)) << it.getCoord();
        ASSERT_EQ(*it, v) << it.getCoord();
    }
}

struct RadiusError {
    double mean = 0, worst = 0;
};

/// Signed error of the zero crossing against the radius along 200 random directions, for a
/// sphere of radius 0.3 m fused from `views` viewpoints all around it.
RadiusError sphere_radius_error(const VolumeConfig& cfg, int views) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    const double r = 0.3;
    Volume vol(cfg);
    for (const auto& eye : test::sphere_of_eyes(views, 1.0, Eigen::Vector3d::Zero())) {
        const auto T = look_at(eye, Eigen::Vector3d::Zero());
        vol.integrate(render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T), {}, K, T);
    }
    std::mt19937 rng(7);
    std::normal_distribution<float> gauss;
    RadiusError err;
    const int n = 200;
    for (int i = 0; i < n; ++i) {
        const Eigen::Vector3f dir =
            test_util::draw3<Eigen::Vector3f>([&] { return gauss(rng); }).normalized();
        Eigen::Vector3f hit;
        EXPECT_TRUE(zero_crossing(vol, dir * 0.36f, dir * 0.24f, hit)) << dir.transpose();
        const double e = double(hit.norm()) - r;
        err.mean += e / n;
        err.worst = std::max(err.worst, std::abs(e));
    }
    return err;
}

TEST(TsdfVolume, SphereFromSeveralViewsZeroCrossingAtRadius) {
    // Constant weights: projective distances give a small outward bias on a convex shape.
    const RadiusError constant = sphere_radius_error({}, 26);
    EXPECT_LT(std::abs(constant.mean), 0.6e-3);
    EXPECT_LT(constant.worst, 2.5e-3);
    VolumeConfig falloff;
    falloff.weight_falloff = true;
    const RadiusError fall = sphere_radius_error(falloff, 26);
    EXPECT_LT(std::abs(fall.mean), 0.2e-3);
    EXPECT_LT(fall.worst, 2e-3);
    EXPECT_LT(fall.worst, constant.worst);
}

TEST(TsdfVolume, WeightsAccumulateAndAreCapped) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    VolumeConfig cfg;
    cfg.max_weight = 3;
    Volume vol(cfg);
    const auto depth = render_depth(test::plane({0, 0, 1}, 1.0), K, Eigen::Isometry3d::Identity());
    auto weight_at_wall = [&] { return vol.weight->tree().getValue(openvdb::Coord(0, 0, 100)); };
    EXPECT_EQ(weight_at_wall(), 0.0f);
    vol.integrate(depth, {}, K, Eigen::Isometry3d::Identity());
    EXPECT_EQ(weight_at_wall(), 1.0f);
    const IntegrateStats again = vol.integrate(depth, {}, K, Eigen::Isometry3d::Identity());
    EXPECT_EQ(again.leaves_new, 0u);
    EXPECT_EQ(weight_at_wall(), 2.0f);
    for (int i = 0; i < 5; ++i) vol.integrate(depth, {}, K, Eigen::Isometry3d::Identity());
    EXPECT_EQ(weight_at_wall(), 3.0f);
    EXPECT_TRUE(vol.tsdf->tree().isValueOn(openvdb::Coord(0, 0, 100)));
    EXPECT_NEAR(vol.tsdf->tree().getValue(openvdb::Coord(0, 0, 100)), 0.0f, 1e-6f);
    // Weight and TSDF share one topology.
    EXPECT_EQ(vol.weight->tree().leafCount(), vol.tsdf->tree().leafCount());
    EXPECT_EQ(vol.weight->tree().activeVoxelCount(), vol.tsdf->tree().activeVoxelCount());
}

TEST(TsdfVolume, DepthOutsideRangeIsIgnored) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    VolumeConfig cfg;
    cfg.max_depth = 2.0f;
    Volume vol(cfg);
    vol.integrate(render_depth(test::plane({0, 0, 1}, 2.5), K, Eigen::Isometry3d::Identity()), {},
                  K, Eigen::Isometry3d::Identity());
    EXPECT_EQ(vol.leaf_count(), 0u);
    DepthImage nan_depth(K.width, K.height, std::numeric_limits<float>::quiet_NaN());
    vol.integrate(nan_depth, {}, K, Eigen::Isometry3d::Identity());
    EXPECT_EQ(vol.leaf_count(), 0u);
}

TEST(TsdfVolume, ColourIsAveraged) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    Volume vol;
    const auto depth = render_depth(test::plane({0, 0, 1}, 1.0), K, Eigen::Isometry3d::Identity());
    vol.integrate(depth, ColorImage(K.width, K.height, Rgb8(200, 100, 0)), K,
                  Eigen::Isometry3d::Identity());
    vol.integrate(depth, ColorImage(K.width, K.height, Rgb8(100, 50, 250)), K,
                  Eigen::Isometry3d::Identity());
    const Eigen::Vector3f c = unpack_color(vol.color->tree().getValue(openvdb::Coord(0, 0, 100)));
    EXPECT_EQ(c.x(), 150.0f);  // means on the quarter-level grid are exact
    EXPECT_EQ(c.y(), 75.0f);
    EXPECT_EQ(c.z(), 125.0f);
    // A third frame: (150 * 2 + 0) / 3 = 100, (75 * 2 + 255) / 3 = 135, (125 * 2 + 1) / 3 =
    // 83.67, stored to the nearest quarter (83.75).
    vol.integrate(depth, ColorImage(K.width, K.height, Rgb8(0, 255, 1)), K,
                  Eigen::Isometry3d::Identity());
    const Eigen::Vector3f c3 = unpack_color(vol.color->tree().getValue(openvdb::Coord(0, 0, 100)));
    EXPECT_EQ(c3.x(), 100.0f);
    EXPECT_EQ(c3.y(), 135.0f);
    EXPECT_EQ(c3.z(), 83.75f);
    EXPECT_THROW(
        vol.integrate(depth, ColorImage(10, 10, Rgb8(0, 0, 0)), K, Eigen::Isometry3d::Identity()),
        std::invalid_argument);
}

// A voxel's colour takes only observations that put it within half a voxel of the measured
// surface (VolumeConfig::color_band), and its first one whatever the distance.
TEST(TsdfVolume, ColourTakesOnlyObservationsNearTheSurface) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    const auto I = Eigen::Isometry3d::Identity();
    const auto near = render_depth(test::plane({0, 0, 1}, 1.0), K, I);
    const auto far = render_depth(test::plane({0, 0, 1}, 1.02), K, I);  // 2 voxels behind
    const ColorImage red(K.width, K.height, Rgb8(200, 0, 0)),
        blue(K.width, K.height, Rgb8(0, 0, 200));
    const auto colour = [](const Volume& v, int z) {
        return unpack_color(v.color->tree().getValue(openvdb::Coord(0, 0, z)));
    };
    for (float band : {0.5f, 1e9f}) {
        VolumeConfig cfg;
        cfg.color_band = band;
        Volume vol(cfg);
        vol.integrate(near, red, K, I);
        vol.integrate(far, blue, K, I);
        // z = 1.00 m: on the first surface, 2 cm in front of the second.
        const Eigen::Vector3f at_near = colour(vol, 100);
        // z = 1.02 m: 2 cm behind the first surface (its first observation, red), then on the
        // second: the mean.
        const Eigen::Vector3f at_far = colour(vol, 102);
        EXPECT_EQ(at_far, Eigen::Vector3f(100, 0, 100)) << band;
        if (band < 1) {
            EXPECT_EQ(at_near, Eigen::Vector3f(200, 0, 0));  // the blue frame passed it by
        } else {
            EXPECT_EQ(at_near, Eigen::Vector3f(100, 0, 100));  // every update: mixed
        }
    }
}

TEST(TsdfVolume, SaveLoadRoundTrip) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    VolumeConfig cfg;
    cfg.voxel_size = 0.02f;
    cfg.truncation = 0.06f;
    cfg.max_weight = 64.0f;
    cfg.min_depth = 0.3f;
    cfg.max_depth = 3.5f;
    cfg.weight_falloff = true;
    cfg.color_band = 1.5f;
    Volume vol(cfg);
    const auto T = look_at({0.1, 0.0, -0.9}, Eigen::Vector3d::Zero());
    const auto depth = render_depth(test::sphere(Eigen::Vector3d::Zero(), 0.3), K, T);
    vol.integrate(depth, ColorImage(K.width, K.height, Rgb8(10, 20, 30)), K, T);

    const auto path =
        (std::filesystem::temp_directory_path() / "vscan_test_tsdf_volume.vdb").string();
    vol.save(path);
    const Volume back = Volume::load(path);
    std::filesystem::remove(path);
    EXPECT_EQ(back.config().voxel_size, cfg.voxel_size);
    EXPECT_EQ(back.config().truncation, cfg.truncation);
    EXPECT_EQ(back.config().max_weight, cfg.max_weight);
    EXPECT_EQ(back.config().min_depth, cfg.min_depth);
    EXPECT_EQ(back.config().max_depth, cfg.max_depth);
    EXPECT_TRUE(back.config().weight_falloff);
    EXPECT_EQ(back.config().color_band, cfg.color_band);
    EXPECT_EQ(back.leaf_count(), vol.leaf_count());
    EXPECT_EQ(back.tsdf->activeVoxelCount(), vol.tsdf->activeVoxelCount());
    EXPECT_EQ(back.tsdf->background(), cfg.truncation);
    EXPECT_EQ(back.color->tree().getValue(openvdb::Coord(0, 0, -15)),
              vol.color->tree().getValue(openvdb::Coord(0, 0, -15)));
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> uni(-0.35f, 0.35f);
    int compared = 0;
    for (int i = 0; i < 2000; ++i) {
        const auto p = test_util::draw3<Eigen::Vector3f>([&] { return uni(rng); });
        float a = 0, b = 0;
        const bool ok_a = vol.sample(p, a), ok_b = back.sample(p, b);
        ASSERT_EQ(ok_a, ok_b);
        if (ok_a) {
            EXPECT_EQ(a, b);
            ++compared;
        }
    }
    EXPECT_GT(compared, 50);
}

TEST(TsdfVolume, ColourCodeRoundsToQuarterLevelsAndClamps) {
    EXPECT_EQ(unpack_color(pack_color(0.0f, 127.3f, 255.0f)),
              Eigen::Vector3f(0.0f, 127.25f, 255.0f));
    EXPECT_EQ(unpack_color(pack_color(12.125f, 12.124f, 12.376f)),
              Eigen::Vector3f(12.25f, 12.0f, 12.5f));  // halves round up
    EXPECT_EQ(unpack_color(pack_color(-3.0f, 300.0f, std::nanf(""))),
              Eigen::Vector3f(0.0f, 255.0f, 0.0f));
    EXPECT_GE(pack_color(255.0f, 255.0f, 255.0f), 0);  // the top bits stay clear
}

// A map written before the packed colour holds a Vec3f "color" grid: it loads, converted.
TEST(TsdfVolume, LoadsAMapWithTheOlderFloatColourGrid) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    Volume vol;
    const auto depth = render_depth(test::plane({0, 0, 1}, 1.0), K, Eigen::Isometry3d::Identity());
    vol.integrate(depth, ColorImage(K.width, K.height, Rgb8(10, 20, 30)), K,
                  Eigen::Isometry3d::Identity());
    auto old = openvdb::Vec3fGrid::create(openvdb::Vec3f(0.0f));
    old->setName("color");
    old->setTransform(vol.tsdf->transform().copy());
    old->tree().topologyUnion(vol.tsdf->tree());
    for (auto it = old->tree().beginValueOn(); it; ++it) it.setValue({10.3f, 20.0f, 254.9f});
    const auto path =
        (std::filesystem::temp_directory_path() / "vscan_test_tsdf_old_colour.vdb").string();
    openvdb::io::File(path).write({vol.tsdf, vol.weight, old});
    const Volume back = Volume::load(path);
    std::filesystem::remove(path);
    ASSERT_TRUE(back.color);
    EXPECT_EQ(back.color->activeVoxelCount(), vol.tsdf->activeVoxelCount());
    EXPECT_EQ(back.color->tree().leafCount(), vol.tsdf->tree().leafCount());
    EXPECT_EQ(unpack_color(back.color->tree().getValue(openvdb::Coord(0, 0, 100))),
              Eigen::Vector3f(10.25f, 20.0f, 255.0f));
    EXPECT_EQ(back.color->tree().getValue(openvdb::Coord(0, 0, 0)), 0);  // unobserved: black
}

TEST(TsdfVolume, CloneIsIndependent) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    Volume vol;
    const auto depth = render_depth(test::plane({0, 0, 1}, 1.0), K, Eigen::Isometry3d::Identity());
    vol.integrate(depth, {}, K, Eigen::Isometry3d::Identity());
    Volume copy = vol.clone();
    const Volume shared = vol;  // a plain copy shares the grids
    EXPECT_EQ(copy.leaf_count(), vol.leaf_count());
    copy.integrate(render_depth(test::plane({0, 0, 1}, 1.5), K, Eigen::Isometry3d::Identity()), {},
                   K, Eigen::Isometry3d::Identity());
    EXPECT_GT(copy.leaf_count(), vol.leaf_count());
    EXPECT_EQ(vol.weight->tree().getValue(openvdb::Coord(0, 0, 100)), 1.0f);
    EXPECT_EQ(shared.tsdf, vol.tsdf);
}

TEST(TsdfVolume, LoadMissingFileThrowsNamingIt) {
    const std::string path = "/nonexistent/dir/no_such_volume.vdb";
    try {
        (void)Volume::load(path);
        FAIL() << "load did not throw";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST(TsdfVolume, InvalidConfigThrows) {
    VolumeConfig cfg;
    cfg.voxel_size = 0;
    EXPECT_THROW(Volume{cfg}, std::invalid_argument);
    cfg = {};
    cfg.truncation = 0.001f;
    EXPECT_THROW(Volume{cfg}, std::invalid_argument);
    cfg = {};
    cfg.max_depth = 0.1f;
    EXPECT_THROW(Volume{cfg}, std::invalid_argument);
}

}  // namespace
}  // namespace vscan::tsdf
