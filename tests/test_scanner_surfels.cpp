// The surfel backend (scanner/surfel_map.hpp): update, addition, removal and prediction on
// hand-made frames with hand-computed answers, and a scan of the synthetic default against
// its ground truth.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <tbb/task_arena.h>
#include <nlohmann/json.hpp>

#include "datasets/evaluate.hpp"
#include "datasets/synth.hpp"
#include "io/mesh_io.hpp"
#include "scanner/scan.hpp"
#include "scanner/surfel_map.hpp"
#include "scanner/tsdf_map.hpp"
#include "synth_cache.hpp"
#include "temp_dir.hpp"
#include "test_cameras.hpp"

using namespace vscan;
using scanner::SurfelMap;
namespace fs = std::filesystem;

namespace {

Intrinsics small_camera() { return test_util::pinhole(64, 48, 50); }

/// A fronto-parallel wall at depth z, seen by K.
Frame wall(const Intrinsics& K, float z) {
    Frame f;
    f.depth = DepthImage(K.width, K.height, z);
    f.color = ColorImage(K.width, K.height, Rgb8(100, 150, 200));
    return f;
}

scanner::FramePyramid pyramid_of(const Frame& f, const Intrinsics& K, int levels = 1) {
    scanner::PreprocessConfig pc;
    pc.levels = levels;
    return scanner::preprocess(f.depth, K, pc);
}

size_t valid_measurements(const scanner::FramePyramid& p) {
    size_t n = 0;
    for (size_t k = 0; k < p.levels[0].vertices.size(); ++k)
        n += valid(p.levels[0].vertices.data[k]) && valid(p.levels[0].normals.data[k]);
    return n;
}

/// Every measurement weighs 1, so confidences are measurement counts.
scanner::SurfelConfig unit_weights() {
    scanner::SurfelConfig c;
    c.radial_sigma = 0;
    c.integrate_level = c.predict_level = 0;  // one surfel per pixel of the one-level pyramid
    return c;
}

const Eigen::Isometry3d kIdentity = Eigen::Isometry3d::Identity();

/// The 60-frame synthetic default (generated once, tests/synth_cache.hpp).
fs::path synth_60() {
    datasets::SynthConfig config;
    config.frames = 60;
    config.seed = 1;
    return test_util::cached_synthetic_sequence("synth_60", config);
}

std::string state_of(const scanner::Map& map) {
    std::ostringstream os(std::ios::binary);
    map.save_state(os);
    return os.str();
}

void load_from(scanner::Map& map, const std::string& bytes) {
    std::istringstream is(bytes, std::ios::binary);
    map.load_state(is);
}

/// Byte-exact equality of two predictions (NaN invalid points compare equal as bytes).
template <class T>
bool same_bytes(const Image<T>& a, const Image<T>& b) {
    return a.width == b.width && a.height == b.height && a.data.size() == b.data.size() &&
           std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(T)) == 0;
}

}  // namespace

TEST(SurfelMap, FreshFrameAddsOneSurfelPerValidMeasurement) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    SurfelMap map(unit_weights());
    map.integrate(f, p, K, kIdentity);
    const size_t expected = valid_measurements(p);
    ASSERT_GT(expected, 2000u);  // all but the border, where normals are undefined
    EXPECT_EQ(map.last_frame().added, expected);
    EXPECT_EQ(map.last_frame().updated, 0u);
    EXPECT_EQ(map.live_count(), expected);
    // Radius sqrt(2) z / f for a surface facing the camera at the principal point; larger
    // (1 / cos of the viewing angle) elsewhere.
    const auto& s = map.surfels();
    for (size_t i = 0; i < s.size(); ++i) {
        const float cos_view = std::abs(s.position[i].normalized().z());
        EXPECT_NEAR(s.radius[i], std::sqrt(2.0f) * 1.0f / 50.0f / cos_view, 1e-5f);
        EXPECT_NEAR(s.position[i].z(), 1.0f, 1e-5f);
        EXPECT_NEAR(s.normal[i].z(), -1.0f, 1e-5f);
        EXPECT_EQ(s.color[i], Rgb8(100, 150, 200));
    }
}

TEST(SurfelMap, PlaneSeenTwiceKeepsOneLayer) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    SurfelMap map(unit_weights());
    map.integrate(f, p, K, kIdentity);
    const size_t n = map.live_count();
    map.integrate(f, p, K, kIdentity);  // the same view again: every surfel is re-measured
    EXPECT_EQ(map.last_frame().added, 0u);
    EXPECT_EQ(map.last_frame().updated, n);
    EXPECT_EQ(map.live_count(), n);
    for (size_t i = 0; i < map.surfels().size(); ++i)
        EXPECT_FLOAT_EQ(map.surfels().confidence[i], 2.0f);

    // Moved 1 cm sideways (half a pixel at 1 m): the wall is still one layer; only the newly
    // seen strip at the image border may add surfels (at most two columns).
    Eigen::Isometry3d T = kIdentity;
    T.translation() = Eigen::Vector3d(0.01, 0, 0);
    map.integrate(f, p, K, T);
    EXPECT_LE(map.last_frame().added, size_t(2 * K.height));
    EXPECT_LE(map.live_count(), n + size_t(2 * K.height));
    for (size_t i = 0; i < map.surfels().size(); ++i)
        EXPECT_NEAR(map.surfels().position[i].z(), 1.0f, 1e-5f);
}

TEST(SurfelMap, ConfidenceWeightedUpdateMovesThePositionAsComputedByHand) {
    const auto K = small_camera();
    SurfelMap map(unit_weights());
    const Frame near = wall(K, 1.00f), far = wall(K, 1.03f);
    const auto pn = pyramid_of(near, K), pf = pyramid_of(far, K);
    map.integrate(near, pn, K, kIdentity);
    map.integrate(near, pn, K, kIdentity);  // confidence 2 at depth 1.00
    map.integrate(far, pf, K, kIdentity);   // one measurement at 1.03
    // Keller eq. 5: (2 * 1.00 + 1 * 1.03) / 3 = 1.01 along each pixel's ray. That holds near
    // the optical axis, where a measurement's nearest surfel (along the normal) is its own
    // pixel's; farther out the 3 cm step shifts it to a neighbour, which then averages two.
    const Eigen::Vector3f expected = K.backproject(30, 22, 1.01f);
    const auto& s = map.surfels();
    size_t found = 0, central = 0;
    double confidence_sum = 0;
    for (size_t i = 0; i < s.size(); ++i) {
        confidence_sum += s.confidence[i];
        if (std::abs(s.position[i].x()) > 0.1f || std::abs(s.position[i].y()) > 0.1f) continue;
        ++central;
        EXPECT_NEAR(s.position[i].z(), 1.01f, 2e-5f);
        EXPECT_FLOAT_EQ(s.confidence[i], 3.0f);
        if ((s.position[i] - expected).norm() < 1e-4f) ++found;
    }
    EXPECT_GT(central, 50u);
    EXPECT_EQ(found, 1u);
    EXPECT_EQ(map.last_frame().added, 0u);
    // Every measurement went into exactly one surfel: total confidence = 3 x surfels.
    EXPECT_DOUBLE_EQ(confidence_sum, 3.0 * double(map.live_count()));
}

TEST(SurfelMap, SurfelInFrontOfALaterMeasuredWallIsRemoved) {
    const auto K = small_camera();
    SurfelMap map(unit_weights());
    // A stable surfel floating 0.5 m in front of the camera, on the optical axis.
    map.add_surfel({0, 0, 0.5f}, {0, 0, -1}, 0.01f, 10.0f);
    ASSERT_EQ(map.live_count(), 1u);
    const Frame f = wall(K, 1.0f);  // the camera sees through it to a wall at 1 m
    map.integrate(f, pyramid_of(f, K), K, kIdentity);
    EXPECT_EQ(map.last_frame().removed_free_space, 1u);
    for (size_t i = 0; i < map.surfels().size(); ++i) {
        if (map.surfels().confidence[i] > 0) {
            EXPECT_NEAR(map.surfels().position[i].z(), 1.0f, 1e-5f);
        }
    }

    // A surfel just behind the wall is occluded, not in free space: it stays.
    SurfelMap map2(unit_weights());
    map2.add_surfel({0, 0, 1.2f}, {0, 0, -1}, 0.01f, 10.0f);
    map2.integrate(f, pyramid_of(f, K), K, kIdentity);
    EXPECT_EQ(map2.last_frame().removed_free_space, 0u);
    EXPECT_EQ(map2.surfels().confidence[0], 10.0f);
}

TEST(SurfelMap, UnstableSurfelsAreRemovedAfterTheWindow) {
    const auto K = small_camera();
    auto config = unit_weights();
    config.unstable_window = 2;
    SurfelMap map(config);
    // Out of view (behind the camera): never confirmed by a measurement.
    const size_t lonely = map.add_surfel({0, 0, -1}, {0, 0, 1}, 0.01f, 1.0f);
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    for (int k = 0; k < 3; ++k) map.integrate(f, p, K, kIdentity);
    EXPECT_EQ(map.surfels().confidence[lonely], 0.0f) << "removed after the window";
    EXPECT_EQ(map.last_frame().removed_unstable, 1u);
    // The wall's surfels reached confidence 3 = stable before their window ran out.
    EXPECT_EQ(map.stable_count(), map.live_count());
    // The freed slot is reused by the next addition.
    const size_t size_before = map.surfels().size();
    map.add_surfel({0, 0, 2}, {0, 0, -1}, 0.01f, 1.0f);
    EXPECT_EQ(map.surfels().size(), size_before);
}

TEST(SurfelMap, PredictsAKnownPlane) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    SurfelMap map(unit_weights());
    for (int k = 0; k < 3; ++k) map.integrate(f, p, K, kIdentity);

    // From 5 cm closer: the wall at depth 0.95, normal towards the camera, everywhere but
    // where the border (no surfels) shows.
    Eigen::Isometry3d T = kIdentity;
    T.translation() = Eigen::Vector3d(0, 0, 0.05);
    raycast::Prediction pred;
    map.predict(K, T, pred);
    ASSERT_EQ(pred.vertices.width, K.width);
    size_t hits = 0, interior = 0;
    for (int v = 4; v < K.height - 4; ++v)
        for (int u = 4; u < K.width - 4; ++u) {
            ++interior;
            if (!valid(pred.vertices(u, v))) continue;
            ++hits;
            EXPECT_NEAR(pred.depth(u, v), 0.95f, 1e-5f);
            EXPECT_NEAR(pred.vertices(u, v).z(), 1.0f, 1e-5f);
            const Eigen::Vector3f ray = K.backproject(float(u), float(v), 0.95f);
            EXPECT_NEAR(pred.vertices(u, v).x(), ray.x(), 1e-5f);
            EXPECT_NEAR(pred.normals(u, v).z(), -1.0f, 1e-5f);
            EXPECT_EQ(pred.color(u, v), Rgb8(100, 150, 200));
        }
    EXPECT_EQ(hits, interior) << "overlapping disks leave no hole";
    EXPECT_TRUE(pred.T_world_camera.isApprox(T));

    // The mesh export's render agrees with the prediction.
    DepthImage depth;
    map.render(K, T, depth, nullptr);
    EXPECT_NEAR(depth(32, 24), 0.95f, 1e-5f);
}

TEST(SurfelMap, DefaultLevelsFuseAndPredictAtHalfResolution) {
    // The defaults: surfels from pyramid level 1 (one per 2x2 block, twice the radius) and the
    // prediction at K.level(1), laid out as the TSDF raycast's at level 1.
    auto K = small_camera();
    K.fx = K.fy = 100;  // 128 x 96, level 1 is 64 x 48
    K.cx = 63.5;
    K.cy = 47.5;
    K.width = 128;
    K.height = 96;
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K, 2);
    auto config = scanner::SurfelConfig{};
    config.radial_sigma = 0;
    ASSERT_EQ(config.integrate_level, 1);
    ASSERT_EQ(config.predict_level, 1);
    SurfelMap map(config);
    map.integrate(f, p, K, kIdentity);
    size_t valid1 = 0;
    for (size_t k = 0; k < p.levels[1].vertices.size(); ++k)
        valid1 += valid(p.levels[1].vertices.data[k]) && valid(p.levels[1].normals.data[k]);
    EXPECT_EQ(map.live_count(), valid1);
    const Intrinsics K1 = K.level(1);
    const auto& s = map.surfels();
    for (size_t i = 0; i < s.size(); ++i) {
        const float cos_view = std::abs(s.position[i].normalized().z());
        EXPECT_NEAR(s.radius[i], std::sqrt(2.0f) * 1.0f / float(K1.fx) / cos_view, 1e-5f);
        EXPECT_EQ(s.color[i], Rgb8(100, 150, 200));  // the 2x2 block's mean colour
    }
    for (int k = 0; k < 2; ++k) map.integrate(f, p, K, kIdentity);
    EXPECT_EQ(map.live_count(), valid1) << "one layer";

    Eigen::Isometry3d T = kIdentity;
    T.translation() = Eigen::Vector3d(0, 0, 0.05);
    raycast::Prediction pred;
    map.predict(K, T, pred);
    EXPECT_EQ(pred.K.width, K1.width);
    EXPECT_EQ(pred.K.height, K1.height);
    EXPECT_DOUBLE_EQ(pred.K.fx, K1.fx);
    EXPECT_DOUBLE_EQ(pred.K.cx, K1.cx);
    EXPECT_EQ(pred.vertices.width, K1.width);
    EXPECT_EQ(pred.depth.height, K1.height);
    size_t hits = 0;
    for (int v = 4; v < K1.height - 4; ++v)
        for (int u = 4; u < K1.width - 4; ++u) {
            if (!valid(pred.vertices(u, v))) continue;
            ++hits;
            EXPECT_NEAR(pred.depth(u, v), 0.95f, 1e-5f);
            const Eigen::Vector3f ray = K1.backproject(float(u), float(v), 0.95f);
            EXPECT_NEAR(pred.vertices(u, v).x(), ray.x(), 1e-5f);
        }
    EXPECT_GE(hits, size_t(0.9 * (K1.width - 8) * (K1.height - 8)));
}

TEST(SurfelMap, WritesSurfelPlyGltfPointsAndAFusedMesh) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    auto config = unit_weights();
    config.stable_confidence = 2;
    tsdf::VolumeConfig vc;
    vc.voxel_size = 0.01f;
    SurfelMap map(config, vc);
    for (int k = 0; k < 3; ++k) map.integrate(f, p, K, kIdentity);
    test_util::TempDir dir("surfel_export");
    scanner::MapExportOptions opt;
    opt.output_dir = dir.path.string();
    opt.mesh_min_weight = 1;
    const auto r = map.export_to(opt);
    for (const char* name : {"surfels.ply", "surfels.glb", "mesh.ply", "mesh.glb"})
        EXPECT_TRUE(fs::exists(dir.path / name)) << name;
    const TriMesh points = read_mesh(dir.file("surfels.glb"));
    EXPECT_EQ(points.n_vertices(), map.stable_count());
    EXPECT_EQ(points.n_faces(), 0u);
    // Binary PLY: header + 35 bytes per surfel.
    std::ifstream in(dir.file("surfels.ply"), std::ios::binary);
    std::string line, header;
    while (std::getline(in, line) && line != "end_header") header += line + "\n";
    EXPECT_NE(header.find("element vertex " + std::to_string(map.stable_count())),
              std::string::npos);
    EXPECT_NE(header.find("property float radius"), std::string::npos);
    EXPECT_NE(header.find("property float confidence"), std::string::npos);
    const auto body_start = in.tellg();
    in.seekg(0, std::ios::end);
    EXPECT_EQ(size_t(in.tellg() - body_start), map.stable_count() * 35);
    // The fused mesh is the wall: every vertex at depth 1 (within a tenth of a voxel).
    EXPECT_GT(r.mesh_faces, 1000u);
    const TriMesh mesh = read_mesh(dir.file("mesh.ply"));
    for (auto vh : mesh.vertices()) EXPECT_NEAR(mesh.point(vh)[2], 1.0f, 1e-3f);
    EXPECT_EQ(map.statistics().backend, "surfels");
    EXPECT_EQ(map.statistics().elements, map.live_count());
    EXPECT_GE(map.statistics().memory_bytes, map.live_count() * 43);
}

TEST(SurfelMap, CheckpointContinuesBitIdentically) {
    const TumSequence seq(synth_60().string());
    const auto gt = read_trajectory((synth_60() / "groundtruth.txt").string());
    ASSERT_GE(gt.size(), 12u);
    const Intrinsics& K = seq.intrinsics();
    auto config = scanner::SurfelConfig{};
    config.unstable_window = 2;  // removals within a few frames: a non-empty free list
    SurfelMap a(config);
    raycast::Prediction pa, pb;
    const int k = 6, n = 12;
    std::vector<Frame> frames;
    std::vector<scanner::FramePyramid> pyramids;
    for (int i = 0; i < n; ++i) {
        frames.push_back(seq.load(size_t(i)));
        pyramids.push_back(pyramid_of(frames.back(), K, 3));  // as the scanner's
    }
    for (int i = 0; i < k; ++i) {
        a.integrate(frames[i], pyramids[i], K, gt[i].T_world_camera);
        a.predict(K, gt[i].T_world_camera, pa);
    }
    ASSERT_LT(a.live_count(), a.surfels().size()) << "the free list is exercised";
    const std::string saved = state_of(a);

    SurfelMap b(config);
    load_from(b, saved);
    EXPECT_EQ(state_of(b), saved) << "round trip";
    EXPECT_EQ(b.frames_fused(), k);
    EXPECT_EQ(b.live_count(), a.live_count());

    size_t reused = 0;
    for (int i = k; i < n; ++i) {
        const size_t free_before = a.surfels().size() - a.live_count();
        a.integrate(frames[i], pyramids[i], K, gt[i].T_world_camera);
        b.integrate(frames[i], pyramids[i], K, gt[i].T_world_camera);
        reused += std::min(free_before, a.last_frame().added);
        a.predict(K, gt[i].T_world_camera, pa);
        b.predict(K, gt[i].T_world_camera, pb);
        EXPECT_TRUE(same_bytes(pa.vertices, pb.vertices)) << "frame " << i;
        EXPECT_TRUE(same_bytes(pa.normals, pb.normals)) << "frame " << i;
        EXPECT_TRUE(same_bytes(pa.depth, pb.depth)) << "frame " << i;
        EXPECT_TRUE(same_bytes(pa.color, pb.color)) << "frame " << i;
    }
    EXPECT_GT(reused, 0u) << "freed slots were reused after the checkpoint";
    // Every array, the free list's order, the frame count and poses: the whole state.
    EXPECT_EQ(state_of(b), state_of(a));
    const auto& sa = a.surfels();
    const auto& sb = b.surfels();
    ASSERT_EQ(sa.size(), sb.size());
    EXPECT_EQ(std::memcmp(sa.position.data(), sb.position.data(), sa.size() * 12), 0);
    EXPECT_EQ(sa.confidence, sb.confidence);
    EXPECT_EQ(sa.radius, sb.radius);
    EXPECT_EQ(sa.last_seen, sb.last_seen);
}

TEST(SurfelMap, ResultsDoNotDependOnTheThreadCount) {
    const TumSequence seq(synth_60().string());
    const auto gt = read_trajectory((synth_60() / "groundtruth.txt").string());
    const Intrinsics& K = seq.intrinsics();
    auto config = scanner::SurfelConfig{};
    config.unstable_window = 2;
    auto run = [&](int threads, raycast::Prediction& pred, size_t& memory) {
        SurfelMap map(config);
        tbb::task_arena arena(threads);
        arena.execute([&] {
            for (int i = 0; i < 8; ++i) {
                const Frame f = seq.load(size_t(i));
                map.integrate(f, pyramid_of(f, K, 3), K, gt[size_t(i)].T_world_camera);
                map.predict(K, gt[size_t(i)].T_world_camera, pred);
            }
        });
        memory = map.statistics().memory_bytes;
        return state_of(map);
    };
    raycast::Prediction p1, p4;
    size_t memory_1 = 0, memory_4 = 0;
    const std::string one = run(1, p1, memory_1);
    EXPECT_EQ(run(4, p4, memory_4), one);
    // The memory figure too (report.json, --max-memory): the free list grows the same way.
    EXPECT_EQ(memory_4, memory_1);
    EXPECT_TRUE(same_bytes(p1.vertices, p4.vertices));
    EXPECT_TRUE(same_bytes(p1.normals, p4.normals));
    EXPECT_TRUE(same_bytes(p1.color, p4.color));
}

TEST(SurfelMap, LoadStateRejectsTruncatedAndForeignStreams) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    SurfelMap a(unit_weights());
    for (int i = 0; i < 3; ++i) a.integrate(f, p, K, kIdentity);
    const std::string saved = state_of(a);

    SurfelMap b(unit_weights());
    b.add_surfel({0, 0, 1}, {0, 0, -1}, 0.01f, 5.0f);
    const std::string before = state_of(b);
    // Cut anywhere: in the header, the counts, the arrays, the poses, the end mark.
    for (size_t cut : {size_t(0), size_t(5), size_t(12), size_t(40), size_t(100), saved.size() / 2,
                       saved.size() - 200, saved.size() - 1})
        EXPECT_THROW(load_from(b, saved.substr(0, cut)), std::runtime_error) << "cut at " << cut;
    std::string garbage(saved.size(), '\0');
    for (size_t i = 0; i < garbage.size(); ++i) garbage[i] = char((i * 2654435761u) >> 13);
    EXPECT_THROW(load_from(b, garbage), std::runtime_error);
    // The right header but a corrupted count: fails on the stream's end, without allocating
    // what the count claims.
    std::string bad_count = saved;
    const uint64_t huge = uint64_t(1) << 31;
    std::memcpy(bad_count.data() + 8 + 4 + 4 + 32 + 8 + 32, &huge, 8);
    EXPECT_THROW(load_from(b, bad_count), std::runtime_error);
    // Another backend's state.
    scanner::TsdfMap tsdf(tsdf::VolumeConfig{}, raycast::RaycastConfig{});
    EXPECT_THROW(load_from(b, state_of(tsdf)), std::runtime_error);
    EXPECT_EQ(state_of(b), before) << "a failed load leaves the map unchanged";
}

TEST(SurfelMap, WithoutGrowthNothingIsAddedButUpdatesAndRemovalsGoOn) {
    const auto K = small_camera();
    const Frame f = wall(K, 1.0f);
    const auto p = pyramid_of(f, K);
    SurfelMap map(unit_weights());
    map.integrate(f, p, K, kIdentity);
    const size_t n = map.live_count();
    ASSERT_GT(n, 2000u);
    map.set_growth(false);
    EXPECT_FALSE(map.growth());
    // A stable surfel floating in front of the wall: free space, removed even without growth.
    map.add_surfel({0, 0, 0.5f}, {0, 0, -1}, 0.01f, 10.0f);
    // Moved 10 cm sideways (5 pixels at 1 m): a new strip of wall comes into view.
    Eigen::Isometry3d T = kIdentity;
    T.translation() = Eigen::Vector3d(0.1, 0, 0);
    map.integrate(f, p, K, T);
    EXPECT_EQ(map.last_frame().added, 0u);
    EXPECT_GT(map.last_frame().updated, n / 2);
    EXPECT_EQ(map.last_frame().removed_free_space, 1u);
    EXPECT_EQ(map.live_count(), n);
    // Growth back on: the strip is added.
    map.set_growth(true);
    map.integrate(f, p, K, T);
    EXPECT_GE(map.last_frame().added, size_t(4 * (K.height - 4)));
}

// One test: ctest runs each test in its own process.
TEST(SurfelScan, SyntheticDefaultMeetsTheAccuracyBounds) {
    const fs::path seq = synth_60();
    test_util::TempDir out("surfel_scan");
    scanner::ScanConfig config;
    config.map = scanner::MapKind::kSurfels;
    config.surfels.mesh_views = 12;  // keeps the test fast
    scanner::ScanOptions opt;
    opt.output_dir = out.path.string();
    const auto summary = scanner::scan_sequence(TumSequence(seq.string()), config, opt);
    EXPECT_EQ(summary.frames_tracked, 60u);
    EXPECT_EQ(summary.frames_lost, 0u);

    const auto gt = read_trajectory((seq / "groundtruth.txt").string());
    const auto est = read_trajectory(out.file("trajectory.txt"));
    const auto ate = eval::compute_ate(gt, est);
    std::printf("surfels: synthetic 60 frames ATE rmse %.4f m, max %.4f m; %zu surfels, %.1f MiB\n",
                ate.error.rmse, ate.error.max, summary.map_surfels, summary.map_mb);
    EXPECT_EQ(ate.error.count, 60u);
    // The TSDF backend gives 0.9 mm here (docs/BENCHMARKS.md); the target is within 20%.
    EXPECT_LE(ate.error.rmse, 0.0011);

    TriMesh mesh = read_mesh(out.file("mesh.ply"));
    ASSERT_GT(mesh.n_faces(), 10000u);
    eval::transform_mesh(mesh, eval::align_poses(gt, est));
    const auto m = eval::compare_meshes(mesh, read_mesh((seq / "gt_mesh.ply").string()), 100000);
    std::printf("surfels: synthetic mesh accuracy median %.4f m, p90 %.4f m\n", m.accuracy.median,
                m.accuracy_p90);
    EXPECT_LE(m.accuracy.median, 0.003);
    EXPECT_LE(m.accuracy_p90, 0.015);

    std::ifstream in(out.path / "report.json");
    const auto j = nlohmann::json::parse(in);
    EXPECT_EQ(j["map"]["backend"], "surfels");
    EXPECT_EQ(j["map"]["surfels"].get<size_t>(), summary.map_surfels);
    EXPECT_GT(summary.map_surfels, 30000u);  // one per 2x2 pixels: about 65 000
    for (const char* f : {"trajectory.txt", "mesh.ply", "mesh.glb", "surfels.ply", "surfels.glb"})
        EXPECT_TRUE(fs::exists(out.path / f)) << f;
    EXPECT_FALSE(fs::exists(out.path / "map.vdb"));
}
