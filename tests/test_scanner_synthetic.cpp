// End to end on the built-in synthetic default: generate, scan, and score against the exact
// ground truth (trajectory and mesh).
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "datasets/evaluate.hpp"
#include "datasets/synth.hpp"
#include "io/camera.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/trajectory.hpp"
#include "scanner/scan.hpp"
#include "synth_cache.hpp"

using namespace vscan;
namespace fs = std::filesystem;

// One test: ctest runs every test in its own process, so separate tests would each generate
// and scan the sequence again.
TEST(SynthScan, TracksFusesAndMeetsTheAccuracyBounds) {
    datasets::SynthConfig config;
    config.frames = 120;
    config.seed = 1;
    const fs::path seq = test_util::cached_synthetic_sequence("synth_120", config);
    const fs::path out = fs::path(VSCAN_BINARY_DIR) / "test_out" / "synth_120";
    scanner::ScanOptions opt;
    opt.output_dir = out.string();
    const auto summary =
        scanner::scan_sequence(TumSequence(seq.string()), scanner::ScanConfig{}, opt);

    {  // every frame is tracked
        EXPECT_EQ(summary.frames, 120u);
        EXPECT_EQ(summary.frames_tracked, 120u);
        EXPECT_EQ(summary.frames_lost, 0u);
        EXPECT_EQ(summary.frames_skipped, 0u);
    }

    {  // trajectory error within 5 mm
        const auto gt = read_trajectory((seq / "groundtruth.txt").string());
        const auto est = read_trajectory((out / "trajectory.txt").string());
        const auto ate = eval::compute_ate(gt, est);
        std::printf("synthetic ATE rmse %.4f m, max %.4f m over %zu poses\n", ate.error.rmse,
                    ate.error.max, ate.error.count);
        EXPECT_EQ(ate.error.count, 120u);
        EXPECT_LE(ate.error.rmse, 0.005);
    }

    {  // mesh within 3 mm of the ground truth
        const auto gt = read_trajectory((seq / "groundtruth.txt").string());
        const auto est = read_trajectory((out / "trajectory.txt").string());
        TriMesh mesh = read_mesh((out / "mesh.ply").string());
        ASSERT_GT(mesh.n_faces(), 10000u);
        eval::transform_mesh(mesh, eval::align_poses(gt, est));
        const auto m =
            eval::compare_meshes(mesh, read_mesh((seq / "gt_mesh.ply").string()), 100000);
        std::printf("synthetic mesh accuracy median %.4f m, p90 %.4f m\n", m.accuracy.median,
                    m.accuracy_p90);
        EXPECT_LE(m.accuracy.median, 0.003);
        EXPECT_LE(m.accuracy_p90, 0.015);
    }

    {  // outputs and report are complete
        for (const char* f : {"trajectory.txt", "mesh.ply", "mesh.glb", "map.vdb", "report.json"})
            EXPECT_TRUE(fs::exists(out / f)) << f;
        std::ifstream in(out / "report.json");
        const auto j = nlohmann::json::parse(in);
        for (const char* k : {"frames", "frames_tracked", "frames_lost", "seconds", "fps", "stages",
                              "peak_rss_mb", "peak_rss_scan_mb", "voxel_size"})
            EXPECT_TRUE(j.contains(k)) << k;
        // The peak before the export is part of the whole run's.
        EXPECT_GT(j["peak_rss_scan_mb"].get<double>(), 0.0);
        EXPECT_LE(j["peak_rss_scan_mb"].get<double>(), j["peak_rss_mb"].get<double>());
        EXPECT_EQ(j["frames"].get<int>(), 120);
        EXPECT_EQ(j["per_frame"].size(), 120u);
        for (const char* s : {"decode", "preprocess", "track", "integrate", "raycast"})
            EXPECT_TRUE(j["stages"].contains(s)) << s;
        // No temporary file is left behind.
        for (const auto& e : fs::directory_iterator(out))
            EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << e.path();
    }
}

// Where the camera's colour is not registered to its depth (the 7scenes preset), the
// photometric term is off whatever the config asks (with a warning when a weight other than
// the default was asked for), and report.json records the weight used.
TEST(SynthScan, UnregisteredColourTurnsThePhotometricTermOff) {
    datasets::SynthConfig synth;
    synth.frames = 60;
    synth.seed = 1;
    const fs::path seq = test_util::cached_synthetic_sequence("synth_60", synth);
    scanner::ScanConfig config;
    config.icp.color_weight = 60.0f;
    const auto run = [&](const std::string& camera, const std::string& name) {
        SequenceOptions so;
        so.camera = camera;
        so.max_frames = 3;
        scanner::ScanOptions opt;
        opt.output_dir = (fs::path(VSCAN_BINARY_DIR) / "test_out" / name).string();
        opt.write_map = false;
        opt.write_mesh = false;
        const auto s = scanner::scan_sequence(TumSequence(seq.string(), so), config, opt);
        std::ifstream in(fs::path(opt.output_dir) / "report.json");
        const nlohmann::json report = nlohmann::json::parse(in);
        return std::make_pair(s, report);
    };
    const auto [seven, seven_report] = run("7scenes", "synth_3_7scenes");
    EXPECT_EQ(seven_report["color_weight"].get<double>(), 0.0);
    ASSERT_FALSE(seven.warnings.empty());
    EXPECT_NE(seven.warnings.front().find("not registered"), std::string::npos)
        << seven.warnings.front();
    const auto [tum, tum_report] = run("tum-fr1", "synth_3_tumfr1");
    EXPECT_EQ(tum_report["color_weight"].get<double>(), 60.0);
    for (const std::string& w : tum.warnings)
        EXPECT_EQ(w.find("not registered"), std::string::npos) << w;
    // The default weight: on where the colour is registered, off without a word where not.
    config = scanner::ScanConfig{};
    ASSERT_GT(config.icp.color_weight, 0.0f);
    const auto [seven_default, seven_default_report] = run("7scenes", "synth_3_7scenes_default");
    EXPECT_EQ(seven_default_report["color_weight"].get<double>(), 0.0);
    for (const std::string& w : seven_default.warnings)
        EXPECT_EQ(w.find("not registered"), std::string::npos) << w;
    const auto [tum_default, tum_default_report] = run("tum-fr1", "synth_3_tumfr1_default");
    EXPECT_EQ(tum_default_report["color_weight"].get<double>(), double(config.icp.color_weight));
}

namespace {

template <class T>
Image<T> flipped_rows(const Image<T>& im) {
    Image<T> out = im;  // sized and filled: every pixel is overwritten below
    for (int v = 0; v < im.height; ++v)
        for (int u = 0; u < im.width; ++u) out(u, v) = im(u, im.height - 1 - v);
    return out;
}

}  // namespace

// ICL-NUIM states fy < 0: its images are those of a camera whose y axis points up, and its
// ground truth is in that frame. The synthetic sequence with every image flipped upside down is
// such a sequence exactly: intrinsics (fx, -fy, cx, H - 1 - cy) and the same ground truth. Its
// scan must come out in the dataset's frame: the original scan's accuracy, not a mirror image.
TEST(SynthScan, NegativeFocalLengthGivesTheDatasetsFrame) {
    datasets::SynthConfig synth;
    synth.frames = 60;
    synth.seed = 1;
    const fs::path seq = test_util::cached_synthetic_sequence("synth_60", synth);
    const fs::path flipped =
        fs::path(VSCAN_BINARY_DIR) / "test_out" / ("synth_flipped_" + std::to_string(::getpid()));
    fs::remove_all(flipped);
    fs::create_directories(flipped / "depth");
    fs::create_directories(flipped / "rgb");
    // Only the frames scanned are flipped, and listed.
    const int kScanned = test_util::short_run() ? 8 : 15;  // the sanitizer run's short form
    fs::copy_file(seq / "groundtruth.txt", flipped / "groundtruth.txt");
    const auto scanned = [&](int frame) { return frame < kScanned; };
    for (const char* list : {"depth.txt", "rgb.txt"})
        test_util::copy_file_list(seq / list, flipped / list, scanned);
    const auto files = [&](const char* list) {
        std::ifstream in(flipped / list);
        return parse_file_list(in, list);
    };
    for (const StampedFile& f : files("depth.txt"))
        write_png16((flipped / f.path).string(), flipped_rows(read_png16((seq / f.path).string())));
    for (const StampedFile& f : files("rgb.txt"))
        write_rgb_png((flipped / f.path).string(), flipped_rows(read_rgb((seq / f.path).string())));

    const Intrinsics K = synth.K;
    char text[160];
    std::snprintf(text, sizeof text, "%.10g,%.10g,%.10g,%.10g,%d,%d", K.fx, -K.fy, K.cx,
                  K.height - 1 - K.cy, K.width, K.height);
    const auto scan = [&](const fs::path& dir, const std::string& intrinsics,
                          const std::string& name) {
        SequenceOptions so;
        so.intrinsics = parse_intrinsics(intrinsics);
        so.max_frames = kScanned;
        scanner::ScanOptions opt;
        opt.output_dir = (fs::path(VSCAN_BINARY_DIR) / "test_out" / name).string();
        opt.write_map = false;
        const TumSequence sequence(dir.string(), so);
        (void)scanner::scan_sequence(sequence, scanner::ScanConfig{}, opt);
        const Trajectory est =
            read_trajectory((fs::path(opt.output_dir) / "trajectory.txt").string());
        return std::make_pair(eval::compute_ate(sequence.groundtruth(), est).error.rmse,
                              read_mesh((fs::path(opt.output_dir) / "mesh.ply").string()));
    };
    char plain[160];
    std::snprintf(plain, sizeof plain, "%.10g,%.10g,%.10g,%.10g,%d,%d", K.fx, K.fy, K.cx, K.cy,
                  K.width, K.height);
    const auto [ate, mesh] = scan(seq, plain, "synth_15_upright");
    const auto [ate_flipped, mesh_flipped] = scan(flipped, text, "synth_15_flipped");
    EXPECT_LT(ate, 0.01);
    EXPECT_LT(ate_flipped, 0.01);
    EXPECT_NEAR(ate_flipped, ate, 0.002);
    // The mesh too is in the dataset's frame: the same bounding box as the upright scan's.
    const auto box = [](const TriMesh& m) {
        Eigen::Vector3f lo = Eigen::Vector3f::Constant(INFINITY), hi = -lo;
        for (auto v : m.vertices()) {
            const auto& p = m.point(v);
            lo = lo.cwiseMin(Eigen::Vector3f(p[0], p[1], p[2]));
            hi = hi.cwiseMax(Eigen::Vector3f(p[0], p[1], p[2]));
        }
        return std::make_pair(lo, hi);
    };
    const auto [lo, hi] = box(mesh);
    const auto [lo_f, hi_f] = box(mesh_flipped);
    EXPECT_LT((lo - lo_f).norm(), 0.03f) << lo.transpose() << " vs " << lo_f.transpose();
    EXPECT_LT((hi - hi_f).norm(), 0.03f) << hi.transpose() << " vs " << hi_f.transpose();
    EXPECT_NEAR(double(mesh_flipped.n_faces()), double(mesh.n_faces()),
                0.02 * double(mesh.n_faces()));
    fs::remove_all(flipped);
}
