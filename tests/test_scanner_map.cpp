// The map interface (scanner/map.hpp): the TSDF backend behind it behaves exactly as the volume
// and raycaster it wraps, and the scanner picks the backend from its config.
#include <gtest/gtest.h>

#include <cstring>
#include <stdexcept>

#include <algorithm>
#include <array>

#include "io/mesh_io.hpp"
#include "scanner/mesh_export.hpp"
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
    // The map's raycast starts from the depth it has just fused (the pyramid's, at the
    // prediction's level 0 here), as well as from its previous prediction.
    const Image<float>* fused = &pyramid.levels[0].depth;
    raycast::raycast_into(volume, K, Eigen::Isometry3d::Identity(), raycast::RaycastConfig{},
                          nullptr, direct, fused);
    EXPECT_TRUE(same_bits(via_map.vertices, direct.vertices));
    EXPECT_TRUE(same_bits(via_map.normals, direct.normals));

    // The second prediction is in place, from the previous one's depth, as the scanner did.
    map.integrate(f, pyramid, K, T2);
    volume.integrate(f.depth, f.color, K, T2);
    map.predict(K, T2, via_map);
    raycast::raycast_into(volume, K, T2, raycast::RaycastConfig{}, &direct, direct, fused);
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

// The export writes marching cubes' arrays as they are: the files hold exactly the triangles of
// Volume::extract_mesh (which goes through OpenMesh) and, mirrored, every position and normal
// flipped with the faces' winding reversed so that they still face along their normals.
TEST(MeshExport, WritesTheArraysAndMirrorsWithTheWinding) {
    tsdf::Volume volume{tsdf::VolumeConfig{}};
    const Intrinsics K = camera();
    const Frame wall = slanted_wall(K);
    for (int i = 0; i < 3; ++i)
        volume.integrate(wall.depth, wall.color, K, Eigen::Isometry3d::Identity());
    const TriMesh reference = volume.extract_mesh(1.0f);
    ASSERT_GT(reference.n_faces(), 100u);

    const auto face_corners = [](const TriMesh& m) {
        std::vector<std::array<float, 9>> corners;
        for (auto f : m.faces()) {
            std::array<float, 9> c{};
            int k = 0;
            for (auto v : m.fv_range(f)) {
                for (int a = 0; a < 3; ++a) c[size_t(3 * k + a)] = m.point(v)[a];
                ++k;
            }
            corners.push_back(c);
        }
        std::sort(corners.begin(), corners.end());
        return corners;
    };
    test_util::TempDir dir("mesh_export");
    for (const float sy : {1.0f, -1.0f}) {
        scanner::MapExportOptions options;
        options.output_dir = dir.path.string();
        options.axis_signs[1] = sy;
        scanner::MapExportResult result;
        scanner::write_mesh_files(volume.extract_mesh_arrays(1.0f), options, result);
        EXPECT_EQ(result.mesh_faces, reference.n_faces());
        for (const char* name : {"mesh.ply", "mesh.glb"}) {
            const TriMesh read = read_mesh((dir.path / name).string());
            ASSERT_EQ(read.n_faces(), reference.n_faces()) << name;
            EXPECT_EQ(read.n_vertices(), result.mesh_vertices) << name;
            // Same triangles, corner for corner, once mirrored back.
            TriMesh back = read;
            for (auto v : back.vertices()) back.point(v)[1] *= sy;
            if (sy < 0) {
                // Mirrored back, a face's corners come in reversed order: compare as sets.
                auto a = face_corners(back), b = face_corners(reference);
                const auto canon = [](std::vector<std::array<float, 9>>& list) {
                    for (auto& c : list) {
                        std::array<std::array<float, 3>, 3> p{};
                        for (int k = 0; k < 3; ++k)
                            for (int m = 0; m < 3; ++m)
                                p[size_t(k)][size_t(m)] = c[size_t(3 * k + m)];
                        std::sort(p.begin(), p.end());
                        for (int k = 0; k < 3; ++k)
                            for (int m = 0; m < 3; ++m)
                                c[size_t(3 * k + m)] = p[size_t(k)][size_t(m)];
                    }
                    std::sort(list.begin(), list.end());
                };
                canon(a);
                canon(b);
                EXPECT_EQ(a, b) << name;
            } else {
                EXPECT_EQ(face_corners(back), face_corners(reference)) << name;
            }
            // Every face's winding agrees with its vertices' normals (the wall faces the camera,
            // mirrored or not).
            size_t agree = 0;
            for (auto f : read.faces()) {
                std::array<Eigen::Vector3f, 3> p;
                Eigen::Vector3f n = Eigen::Vector3f::Zero();
                int k = 0;
                for (auto v : read.fv_range(f)) {
                    p[size_t(k++)] =
                        Eigen::Vector3f(read.point(v)[0], read.point(v)[1], read.point(v)[2]);
                    n += Eigen::Vector3f(read.normal(v)[0], read.normal(v)[1], read.normal(v)[2]);
                }
                agree += (p[1] - p[0]).cross(p[2] - p[0]).dot(n) > 0;
            }
            EXPECT_EQ(agree, read.n_faces()) << name << " mirrored " << (sy < 0);
        }
    }
}
