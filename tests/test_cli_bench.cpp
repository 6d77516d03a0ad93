// `vscan bench` end to end through the built binary, on 12 frames of the cached synthetic
// sequence: the table has the sequence's row with its ATE and depth consistency, and
// results.json holds the figures. Skips when the vscan executable has not been built.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "synth_cache.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

TEST(CliBench, ScansEvaluatesAndTabulatesAManifest) {
    if (!fs::exists(kVscan)) GTEST_SKIP() << kVscan << " not built";
    vscan::datasets::SynthConfig synth;
    synth.frames = 60;
    synth.seed = 1;
    const fs::path seq = vscan::test_util::cached_synthetic_sequence("synth_60", synth);
    const fs::path dir = fs::temp_directory_path() / "vscan_test_cli_bench";
    fs::remove_all(dir);
    fs::create_directories(dir);
    nlohmann::json manifest;
    manifest["sequences"] = {{{"name", "short"},
                              {"path", seq.string()},
                              {"camera", "tum-fr1"},
                              {"depth_scale", 5000},
                              {"frames", 12}}};
    std::ofstream(dir / "manifest.json") << manifest.dump();
    const fs::path log = dir / "bench.log";
    const std::string cmd = "'" + kVscan + "' bench '" + (dir / "manifest.json").string() +
                            "' -o '" + (dir / "out").string() + "' --no-plots > '" + log.string() +
                            "' 2>&1";
    const int rc = std::system(cmd.c_str());
    std::stringstream output;
    output << std::ifstream(log).rdbuf();
    ASSERT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << output.str();
    EXPECT_NE(output.str().find("| short | 12 | 0 |"), std::string::npos) << output.str();
    EXPECT_NE(output.str().find("depth Δz scan / GT"), std::string::npos) << output.str();

    std::ifstream in(dir / "out" / "results.json");
    const auto results = nlohmann::json::parse(in);
    ASSERT_EQ(results.size(), 1u);
    const auto& r = results[0];
    EXPECT_EQ(r["report"]["frames"].get<int>(), 12);
    // 12 tracked frames of the synthetic room: millimetres from the ground truth.
    EXPECT_LT(r["ate_rmse"].get<double>(), 0.01);
    // One pair (0, 10); both trajectories leave the sensor noise of two images.
    ASSERT_TRUE(r.contains("consistency")) << r.dump();
    ASSERT_TRUE(r.contains("consistency_gt")) << r.dump();
    EXPECT_EQ(r["consistency"]["pairs"].get<int>(), 1);
    EXPECT_EQ(r["consistency_gt"]["pairs"].get<int>(), 1);
    EXPECT_LT(r["consistency"]["median"].get<double>(), 0.012);
    EXPECT_LT(r["consistency_gt"]["median"].get<double>(), 0.012);
}

}  // namespace
