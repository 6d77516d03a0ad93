// The map interface (scanner/map.hpp): the TSDF backend behind it behaves exactly as the volume
// and raycaster it wraps, and the scanner picks the backend from its config.
#include <gtest/gtest.h>

#include <cstring>
#include <stdexcept>

#include "scanner/scanner.hpp"
#include "scanner/tsdf_map.hpp"
#include "temp_dir.hpp"
#include "test_cameras.hpp"

using namespace vscan;
namespace fs = std::filesystem;

namespace {

Intrinsics camera() { return test_util::pinhole(128, 96, 100); }

/// A slanted wall: depth 1.0 m at the left edge to 1.3 m at the right.
Frame slanted_wall(const Intrinsics& K) {
    Frame f;
    f.depth = DepthImage(K.width, K.height);
    f.color = ColorImage(K.width, K.height, Rgb8(10, 20, 30));
    for (int v = 0; v < K.height; ++v)
        for (int u = 0; u < K.width; ++u) f.depth(u, v) = 1.0f + 0.3f * float(u) / float(K.width);
    return f;
}

/// A four-sided pyramid pointing away from the camera: planes in four directions, so ICP is
/// constrained in all six degrees of freedom.
Frame pyramid_scene(const Intrinsics& K) {
    Frame f;
    f.depth = DepthImage(K.width, K.height);
    for (int v = 0; v < K.height; ++v)
        for (int u = 0; u < K.width; ++u)
            f.depth(u, v) = 1.3f - 0.4f * std::abs(float(u) - float(K.cx)) / float(K.width) -
                            0.3f * std::abs(float(v) - float(K.cy)) / float(K.height);
    return f;
}

bool same_bits(const PointMap& a, const PointMap& b) {
    return a.width == b.width && a.height == b.height &&
           std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(a.data[0])) == 0;
}

}  // namespace

TEST(TsdfMap, IntegrateAndPredictEqualTheVolumeAndRaycastItWraps) {
    const auto K = camera();
    const Frame f = slanted_wall(K);
    const auto pyramid = scanner::preprocess(f.depth, K);
    Eigen::Isometry3d T2 = Eigen::Isometry3d::Identity();
    T2.translation() = Eigen::Vector3d(0.02, -0.01, 0.03);

    scanner::TsdfMap map(tsdf::VolumeConfig{}, raycast::RaycastConfig{});
    tsdf::Volume volume{tsdf::VolumeConfig{}};
    raycast::Prediction via_map, direct;
    map.integrate(f, pyramid, K, Eigen::Isometry3d::Identity());
    volume.integrate(f.depth, f.color, K, Eigen::Isometry3d::Identity());
    map.predict(K, Eigen::Isometry3d::Identity(), via_map);
    direct = raycast::raycast(volume, K, Eigen::Isometry3d::Identity());
    EXPECT_TRUE(same_bits(via_map.vertices, direct.vertices));
    EXPECT_TRUE(same_bits(via_map.normals, direct.normals));

    // The second prediction is in place, from the previous one's depth, as the scanner did.
    map.integrate(f, pyramid, K, T2);
    volume.integrate(f.depth, f.color, K, T2);
    map.predict(K, T2, via_map);
    raycast::raycast_into(volume, K, T2, raycast::RaycastConfig{}, &direct, direct);
    EXPECT_TRUE(same_bits(via_map.vertices, direct.vertices));
    EXPECT_TRUE(same_bits(via_map.normals, direct.normals));
    EXPECT_EQ(via_map.depth.data, direct.depth.data);

    const auto stats = map.statistics();
    EXPECT_EQ(stats.backend, "tsdf");
    EXPECT_EQ(stats.element_name, "leaves");
    EXPECT_EQ(stats.elements, volume.leaf_count());
    EXPECT_EQ(stats.memory_bytes, volume.memory_bytes());

    test_util::TempDir dir("tsdf_map");
    scanner::MapExportOptions opt;
    opt.output_dir = dir.path.string();
    const auto r = map.export_to(opt);
    EXPECT_EQ(r.mesh_faces, volume.extract_mesh(opt.mesh_min_weight).n_faces());
    for (const char* name : {"mesh.ply", "mesh.glb", "map.vdb"})
        EXPECT_TRUE(fs::exists(dir.path / name)) << name;
    EXPECT_EQ(dir.entries(), 3u);
}

TEST(MapKind, ParsesTheBackendNames) {
    EXPECT_EQ(scanner::parse_map_kind("tsdf"), scanner::MapKind::kTsdf);
    EXPECT_EQ(scanner::parse_map_kind("surfels"), scanner::MapKind::kSurfels);
    EXPECT_STREQ(scanner::map_kind_name(scanner::MapKind::kSurfels), "surfels");
    EXPECT_THROW((void)scanner::parse_map_kind("octree"), std::invalid_argument);
}

TEST(Scanner, RunsEitherBackendBehindTheInterface) {
    const auto K = camera();
    const Frame f = pyramid_scene(K);
    for (auto kind : {scanner::MapKind::kTsdf, scanner::MapKind::kSurfels}) {
        scanner::ScanConfig config;
        config.map = kind;
        scanner::Scanner scanner(K, config);
        for (int k = 0; k < 3; ++k) {
            const auto r = scanner.process(f);
            EXPECT_TRUE(r.tracked) << scanner::map_kind_name(kind) << " frame " << k;
            // A static camera stays at the origin.
            EXPECT_LT(r.T_world_camera.translation().norm(), 1e-3);
        }
        EXPECT_EQ(scanner.map().kind(), kind);
        EXPECT_EQ(scanner.trajectory().size(), 3u);
        EXPECT_GT(scanner.map().statistics().elements, 0u);
        if (kind == scanner::MapKind::kTsdf)
            EXPECT_GT(scanner.volume().leaf_count(), 0u);
        else
            EXPECT_THROW((void)scanner.volume(), std::logic_error);
    }
}
