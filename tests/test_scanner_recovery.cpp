// Lost tracking and its recovery, on a synthetic sequence with a jump: frames are cut out of the
// middle of the lists, so the camera moves far between two consecutive frames.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "datasets/evaluate.hpp"
#include "datasets/synth.hpp"
#include "scanner/scan.hpp"
#include "synth_cache.hpp"

using namespace vscan;
namespace fs = std::filesystem;

namespace {

constexpr int kFrames = 90;
constexpr int kCutFirst = 25, kCutLast = 74;                    // frames removed: 50 frames, 1.7 s
constexpr int kShortFirst = kCutFirst - 10, kShortFrames = 15;  // the short run's range

/// The cached synthetic sequence, and a copy of its lists without frames [kCutFirst, kCutLast]
/// (the images are shared through symlinks).
fs::path jump_sequence() {
    datasets::SynthConfig config;
    config.frames = kFrames;
    config.seed = 1;
    const fs::path base = test_util::cached_synthetic_sequence("synth_90", config);
    const fs::path done = test_util::test_data_dir() / "synth_90_jump";
    if (!fs::exists(done / "depth.txt")) {
        const fs::path jump = test_util::private_tmp(done);
        fs::remove_all(jump);
        fs::create_directories(jump);
        for (const char* d : {"rgb", "depth"}) fs::create_directory_symlink(base / d, jump / d);
        fs::copy_file(base / "groundtruth.txt", jump / "groundtruth.txt");
        for (const char* list : {"rgb.txt", "depth.txt"})
            test_util::copy_file_list(base / list, jump / list, [](int frame) {
                return frame < kCutFirst || frame > kCutLast;
            });
        test_util::publish_dir(jump, done, "depth.txt");
    }
    return done;
}

scanner::ScanSummary scan(const fs::path& seq, const std::string& name, bool recovery,
                          double* ate_rmse) {
    scanner::ScanConfig config;
    config.recovery.enabled = recovery;
    scanner::ScanOptions opt;
    opt.output_dir = (fs::path(VSCAN_BINARY_DIR) / "test_out" / name).string();
    opt.write_map = false;
    opt.write_mesh = false;
    // The sanitizer's short run (tests/synth_cache.hpp) starts 10 frames before the jump and
    // stops 5 after it: the same jump, against a smaller map.
    SequenceOptions so;
    if (test_util::short_run()) {
        so.first_frame = kShortFirst;
        so.max_frames = kShortFrames;
    }
    const auto s = scanner::scan_sequence(TumSequence(seq.string(), so), config, opt);
    const auto gt = read_trajectory((seq / "groundtruth.txt").string());
    const auto est = read_trajectory((fs::path(opt.output_dir) / "trajectory.txt").string());
    *ate_rmse = eval::compute_ate(gt, est).error.rmse;
    return s;
}

}  // namespace

// One test: each ctest case runs in its own process and would generate the sequence again.
TEST(ScannerRecovery, JumpIsLostWithoutRecoveryAndTrackedWithIt) {
    const fs::path seq = jump_sequence();
    const int frames = test_util::short_run() ? kShortFrames : kFrames - (kCutLast - kCutFirst + 1);

    double ate_without = 0, ate_with = 0;
    const auto without = scan(seq, "synth_90_jump_norecovery", false, &ate_without);
    const auto with = scan(seq, "synth_90_jump_recovery", true, &ate_with);
    std::printf(
        "jump of %d frames: without recovery %zu lost (ATE %.4f m over the tracked); "
        "with recovery %zu lost, %zu recovered, ATE %.4f m\n",
        kCutLast - kCutFirst + 1, without.frames_lost, ate_without, with.frames_lost,
        with.frames_recovered, ate_with);

    EXPECT_EQ(without.frames, size_t(frames));
    // Without recovery the frames after the jump are lost: nothing after it is fused.
    EXPECT_GT(without.frames_lost, 0u);
    EXPECT_EQ(without.frames_recovered, 0u);
    // With it, the first frame after the jump is found again and every later frame tracks.
    EXPECT_EQ(with.frames_lost, 0u);
    EXPECT_GE(with.frames_recovered, 1u);
    EXPECT_EQ(with.frames_tracked, size_t(frames));
    EXPECT_LT(ate_with, 0.005);
}
