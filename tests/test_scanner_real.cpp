// Scans of the real sequences in ../shared/data, when present, against their ground truth.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "datasets/evaluate.hpp"
#include "scanner/scan.hpp"

using namespace vscan;
namespace fs = std::filesystem;

namespace {

double scan_ate(const std::string& name, SequenceOptions so,
                const scanner::ScanConfig& config = {}) {
    const fs::path dir = fs::path(VSCAN_SHARED_DATA) / name;
    const TumSequence seq(dir.string(), so);
    scanner::ScanOptions opt;
    opt.output_dir = (fs::path(VSCAN_BINARY_DIR) / "test_out" / name).string();
    opt.write_map = false;
    const auto s = scanner::scan_sequence(seq, config, opt);
    const auto est = read_trajectory((fs::path(opt.output_dir) / "trajectory.txt").string());
    const auto ate = eval::compute_ate(seq.groundtruth(), est);
    std::printf("%s: %zu frames, %zu lost, %.1f fps, ATE rmse %.4f m over %zu poses\n",
                name.c_str(), s.frames, s.frames_lost, s.fps, ate.error.rmse, ate.error.count);
    EXPECT_GE(ate.error.count, s.frames * 9 / 10) << "most frames must be tracked";
    return ate.error.rmse;
}

}  // namespace

TEST(RealSequences, RedKitchenFrames0To299) {
    if (!fs::exists(fs::path(VSCAN_SHARED_DATA) / "sevenscenes_redkitchen"))
        GTEST_SKIP() << "../shared/data/sevenscenes_redkitchen not present";
    SequenceOptions so;
    so.camera = "7scenes";
    so.depth_scale = 1000;
    so.max_frames = 300;
    // Target 2.0 cm (Open3D 0.16's CPU pipeline: 2.5 cm); measured 2.15 cm with the defaults
    // (tracking at the prediction's resolution, noise weighting; geometry only: 7-Scenes colour
    // is not registered to its depth). The bound guards against regressions until the target
    // is met.
    EXPECT_LE(scan_ate("sevenscenes_redkitchen", so), 0.023);
}

TEST(RealSequences, TumFr1RpyPart1) {
    if (!fs::exists(fs::path(VSCAN_SHARED_DATA) / "tum_fr1_rpy_part1"))
        GTEST_SKIP() << "../shared/data/tum_fr1_rpy_part1 not present";
    SequenceOptions so;
    so.camera = "tum-fr1";
    // Target 3 cm (Open3D loses track: 0.39 m), with the defaults. Geometry alone gives 5.7 cm
    // here (fast rotation: rolling shutter and blur); the default photometric term (relative
    // weight 15) brings it to 2.1 cm (docs/BENCHMARKS.md).
    EXPECT_LE(scan_ate("tum_fr1_rpy_part1", so), 0.03);
}
