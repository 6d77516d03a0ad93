// Checkpoint and resume (a resumed scan gives the uninterrupted run's trajectory, byte for
// byte), the map memory bound, and an output directory that held an earlier run.
#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include <tbb/global_control.h>
#include <tbb/task_arena.h>
#include <nlohmann/json.hpp>

#include "datasets/synth.hpp"
#include "scanner/scan.hpp"
#include "synth_cache.hpp"
#include "temp_dir.hpp"

using namespace vscan;
namespace fs = std::filesystem;

namespace {

/// The frames scanned, and where the scans are checkpointed, interrupted and crashed: all of the
/// 40-frame sequence, or its first 16 in the sanitizer's short run (tests/synth_cache.hpp).
struct Plan {
    int frames, checkpoint_every, interrupt_at, crash_every, crash_at;
};
const Plan kPlan = test_util::short_run() ? Plan{16, 4, 10, 6, 9} : Plan{40, 10, 25, 15, 22};
const int kFrames = kPlan.frames;

Intrinsics small_camera() {
    Intrinsics K = datasets::SynthConfig::default_intrinsics().level(1);  // 320 x 240
    return K;
}

/// A 40-frame synthetic sequence at 320 x 240 (generated once, tests/synth_cache.hpp).
fs::path sequence_dir() {
    datasets::SynthConfig config;
    config.frames = 40;
    config.seed = 3;
    config.K = small_camera();
    return test_util::cached_synthetic_sequence("synth_checkpoint_40", config);
}

TumSequence sequence() {
    SequenceOptions so;
    so.intrinsics = small_camera();
    so.max_frames = kFrames;
    return TumSequence(sequence_dir().string(), so);
}

std::string read_text(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

nlohmann::json read_report(const fs::path& dir) {
    return nlohmann::json::parse(read_text(dir / "report.json"));
}

scanner::ScanOptions options(const fs::path& dir) {
    scanner::ScanOptions o;
    o.output_dir = dir.string();
    o.write_map = false;
    return o;
}

/// A scan stopped (as by SIGINT) once `at` frames are done.
scanner::ScanSummary interrupted_scan(const TumSequence& seq, const scanner::ScanConfig& config,
                                      scanner::ScanOptions o, size_t at) {
    std::atomic<bool> stop{false};
    o.stop = &stop;
    return scanner::scan_sequence(seq, config, o, [&](const auto&, size_t done, size_t) {
        if (done == at) stop = true;
    });
}

}  // namespace

TEST(ScannerCheckpoint, ResumeAfterInterruptionGivesTheUninterruptedTrajectory) {
    test_util::TempDir tmp("checkpoint");
    const TumSequence seq = sequence();
    const scanner::ScanConfig config;

    const auto full = scanner::scan_sequence(seq, config, options(tmp.path / "full"));
    ASSERT_EQ(full.frames_tracked, size_t(kFrames));

    const fs::path out = tmp.path / "resumed";
    auto o = options(out);
    o.checkpoint_every = kPlan.checkpoint_every;
    const auto first = interrupted_scan(seq, config, o, size_t(kPlan.interrupt_at));
    EXPECT_TRUE(first.interrupted);
    EXPECT_EQ(first.per_frame.size(), size_t(kPlan.interrupt_at));
    // After frames 10 and 20 (4 and 8), and at the interruption.
    EXPECT_EQ(first.checkpoints_written, 3u);
    ASSERT_TRUE(fs::exists(out / scanner::kCheckpointFile));
    EXPECT_TRUE(read_report(out).at("interrupted").get<bool>());

    o.resume = true;
    const auto second = scanner::scan_sequence(seq, config, o);
    EXPECT_FALSE(second.interrupted);
    EXPECT_EQ(second.resumed_at, size_t(kPlan.interrupt_at));
    EXPECT_EQ(second.per_frame.size(), size_t(kFrames));
    EXPECT_EQ(second.frames_tracked, full.frames_tracked);
    // Deterministic: the same poses to the last written digit, and the same map.
    EXPECT_EQ(read_text(out / "trajectory.txt"), read_text(tmp.path / "full" / "trajectory.txt"));
    EXPECT_EQ(second.mesh_vertices, full.mesh_vertices);
    EXPECT_EQ(second.mesh_faces, full.mesh_faces);
    EXPECT_EQ(second.map_leaves, full.map_leaves);
    // A completed scan leaves no checkpoint behind; its report covers every frame.
    EXPECT_FALSE(fs::exists(out / scanner::kCheckpointFile));
    const auto report = read_report(out);
    EXPECT_EQ(report.at("resumed_at").get<size_t>(), size_t(kPlan.interrupt_at));
    EXPECT_EQ(report.at("per_frame").size(), size_t(kFrames));
    EXPECT_FALSE(report.at("interrupted").get<bool>());
}

// The surfel backend here (the test above runs the TSDF's).
TEST(ScannerCheckpoint, ResumeAfterACrashContinuesFromThePeriodicCheckpoint) {
    test_util::TempDir tmp("checkpoint");
    const TumSequence seq = sequence();
    scanner::ScanConfig config;
    config.map = scanner::MapKind::kSurfels;
    const auto full = scanner::scan_sequence(seq, config, options(tmp.path / "full"));

    const fs::path out = tmp.path / "crashed";
    auto o = options(out);
    o.checkpoint_every = kPlan.crash_every;
    // A crash at frame 22 (9): no outputs, the checkpoint of frame 15 (6) stays.
    EXPECT_THROW(scanner::scan_sequence(seq, config, o,
                                        [](const auto&, size_t done, size_t) {
                                            if (done == size_t(kPlan.crash_at))
                                                throw std::runtime_error("crash");
                                        }),
                 std::runtime_error);
    ASSERT_TRUE(fs::exists(out / scanner::kCheckpointFile));
    EXPECT_FALSE(fs::exists(out / "trajectory.txt"));

    o.resume = true;
    const auto resumed = scanner::scan_sequence(seq, config, o);
    EXPECT_EQ(resumed.resumed_at, size_t(kPlan.crash_every));
    EXPECT_EQ(read_text(out / "trajectory.txt"), read_text(tmp.path / "full" / "trajectory.txt"));
    EXPECT_EQ(resumed.mesh_vertices, full.mesh_vertices);
    EXPECT_EQ(resumed.map_surfels, full.map_surfels);
}

// What makes the resume exact: the scan does not depend on how its work is split into threads.
TEST(ScannerCheckpoint, TrajectoryDoesNotDependOnTheThreadCount) {
    test_util::TempDir tmp("checkpoint");
    const TumSequence seq = sequence();
    const scanner::ScanConfig config;
    (void)scanner::scan_sequence(seq, config, options(tmp.path / "all"));
    {
        tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
        (void)scanner::scan_sequence(seq, config, options(tmp.path / "one"));
    }
    {
        // More threads than this machine's cores: an arena of 5 slots.
        tbb::task_arena five(5);
        five.execute(
            [&] { (void)scanner::scan_sequence(seq, config, options(tmp.path / "five")); });
    }
    const std::string all = read_text(tmp.path / "all" / "trajectory.txt");
    EXPECT_EQ(read_text(tmp.path / "one" / "trajectory.txt"), all);
    EXPECT_EQ(read_text(tmp.path / "five" / "trajectory.txt"), all);
}

TEST(ScannerCheckpoint, ResumeRefusesAMissingCorruptOrForeignCheckpoint) {
    test_util::TempDir tmp("checkpoint");
    const TumSequence seq = sequence();
    scanner::ScanConfig config;
    const fs::path out = tmp.path / "out";
    auto o = options(out);
    o.resume = true;
    try {
        (void)scanner::scan_sequence(seq, config, o);
        FAIL() << "resumed without a checkpoint";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("no checkpoint"), std::string::npos) << e.what();
    }

    o.resume = false;
    o.checkpoint_every = 5;
    (void)interrupted_scan(seq, config, o, 8);
    const fs::path ckpt = out / scanner::kCheckpointFile;
    ASSERT_TRUE(fs::exists(ckpt));
    const std::string good = read_text(ckpt);

    // Another voxel size: refused, naming the setting and both values.
    o.resume = true;
    scanner::ScanConfig other = config;
    other.volume.voxel_size = 0.02f;
    try {
        (void)scanner::scan_sequence(seq, other, o);
        FAIL() << "resumed with another voxel size";
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("voxel_size"), std::string::npos) << what;
        EXPECT_NE(what.find(ckpt.string()), std::string::npos) << what;
    }
    // Any other setting too, however deep: the fingerprint holds the whole configuration.
    other = config;
    other.preprocess.bilateral_radius = 3;
    try {
        (void)scanner::scan_sequence(seq, other, o);
        FAIL() << "resumed with another bilateral radius";
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("made with config.preprocess.bilateral_radius = 2, this run has "
                            "config.preprocess.bilateral_radius = 3"),
                  std::string::npos)
            << what;
    }

    // Truncated: refused, and the file is named.
    for (size_t keep : {size_t(5), good.size() / 2, good.size() - 3}) {
        {
            std::ofstream f(ckpt, std::ios::binary | std::ios::trunc);
            f.write(good.data(), std::streamsize(keep));
        }
        try {
            (void)scanner::scan_sequence(seq, config, o);
            FAIL() << "resumed from a checkpoint cut to " << keep << " bytes";
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find(ckpt.string()), std::string::npos) << e.what();
        }
    }
}

TEST(ScannerCheckpoint, MemoryBoundStopsTheMapGrowingWithAWarning) {
    test_util::TempDir tmp("checkpoint");
    const TumSequence seq = sequence();
    const scanner::ScanConfig config;
    const auto free_run = scanner::scan_sequence(seq, config, options(tmp.path / "free"));
    ASSERT_GT(free_run.map_mb, 1.0);

    auto o = options(tmp.path / "bounded");
    o.max_map_mb = free_run.map_mb * 0.6;
    std::vector<std::string> heard;
    o.on_warning = [&](const std::string& w) { heard.push_back(w); };
    const auto bounded = scanner::scan_sequence(seq, config, o);
    ASSERT_GE(bounded.growth_stopped_at_frame, 0);
    ASSERT_EQ(heard.size(), 1u);
    EXPECT_NE(heard[0].find("stops growing"), std::string::npos) << heard[0];
    EXPECT_LT(bounded.map_mb, free_run.map_mb * 0.9);
    EXPECT_LT(bounded.map_leaves, free_run.map_leaves);
    // The frames after the bound are still tracked, against the map as it was.
    EXPECT_EQ(bounded.frames_tracked, size_t(kFrames));
    const auto report = read_report(tmp.path / "bounded");
    EXPECT_EQ(report.at("map").at("growth_stopped_at_frame").get<int>(),
              bounded.growth_stopped_at_frame);
    EXPECT_DOUBLE_EQ(report.at("map").at("limit_mb").get<double>(), o.max_map_mb);
}

TEST(ScannerCheckpoint, AnEarlierRunsResultsAreReplacedNotMixed) {
    test_util::TempDir tmp("checkpoint");
    const fs::path out = tmp.path / "out";
    fs::create_directories(out);
    for (const char* stale : {"map.vdb", "surfels.ply", "report.json"})
        std::ofstream(out / stale) << "an earlier run";
    std::ofstream(out / "notes.txt") << "the user's";
    std::vector<std::string> heard;
    auto o = options(out);  // write_map = false: no new map.vdb
    o.on_warning = [&](const std::string& w) { heard.push_back(w); };
    const auto s = scanner::scan_sequence(sequence(), scanner::ScanConfig{}, o);
    EXPECT_FALSE(fs::exists(out / "map.vdb"));
    EXPECT_FALSE(fs::exists(out / "surfels.ply"));
    EXPECT_TRUE(fs::exists(out / "notes.txt"));  // not ours: left alone
    ASSERT_FALSE(heard.empty());
    EXPECT_NE(heard[0].find("map.vdb"), std::string::npos) << heard[0];
    EXPECT_NE(read_text(out / "report.json"), "an earlier run");
    EXPECT_EQ(s.frames_tracked, size_t(kFrames));
}
