// `vscan synth-face` writes landmarks/ and `vscan face` reads it end to end: the files are
// used (report.json counts them), --landmark-weight 0 and --no-landmarks turn them off, and a
// bad landmark file stops the run naming the file and line, with nothing written.
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "run_command.hpp"
#include "temp_dir.hpp"

namespace vscan {
namespace {

namespace fs = std::filesystem;
using test_util::TempDir;

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

int run(const std::string& cmd, std::string* log) {
    return test_util::run_command(cmd + " 2>&1", log);
}

nlohmann::json read_json(const std::string& path) {
    std::ifstream in(path);
    return nlohmann::json::parse(in);
}

TEST(CliFaceLandmarks, SynthFaceWritesThemAndFaceUsesThem) {
    TempDir dir("cli_face_landmarks");
    const std::string seq = dir.file("seq");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-face " + seq + " --frames 4", &log), 0) << log;
    ASSERT_TRUE(fs::exists(seq + "/landmarks/README"));
    size_t files = 0;
    for (const auto& e : fs::directory_iterator(seq + "/depth")) {
        const std::string stem = e.path().stem().string();
        EXPECT_TRUE(fs::exists(seq + "/landmarks/" + stem + ".txt")) << stem;
        ++files;
    }
    EXPECT_EQ(files, 4u);
    ASSERT_EQ(run(kVscan + " face " + seq + " -o " + dir.file("out") + " -q", &log), 0) << log;
    auto report = read_json(dir.file("out") + "/report.json");
    EXPECT_EQ(report["totals"]["landmark_frames"], 4);
    EXPECT_GE(report["frames"][1]["landmarks"].get<int>(), 25) << report["frames"][1].dump();
    EXPECT_LT(report["frames"][1]["landmark_rmse_px"].get<double>(), 4.0);
    // Off: the weight 0, or a folder elsewhere that has no file for these frames.
    ASSERT_EQ(
        run(kVscan + " face " + seq + " -o " + dir.file("off") + " -q --landmark-weight 0", &log),
        0)
        << log;
    report = read_json(dir.file("off") + "/report.json");
    EXPECT_EQ(report["totals"]["landmark_frames"], 0);
    EXPECT_FALSE(report["frames"][1].contains("landmarks"));
    fs::create_directories(dir.file("empty"));
    ASSERT_EQ(run(kVscan + " face " + seq + " -o " + dir.file("elsewhere") + " -q --landmarks " +
                      dir.file("empty"),
                  &log),
              0)
        << log;
    EXPECT_EQ(read_json(dir.file("elsewhere") + "/report.json")["totals"]["landmark_frames"], 0);
    ASSERT_EQ(run(kVscan + " synth-face " + dir.file("bare") + " --frames 1 --no-landmarks", &log),
              0)
        << log;
    EXPECT_FALSE(fs::exists(dir.file("bare") + "/landmarks"));
}

TEST(CliFaceLandmarks, ABadLandmarkFileStopsTheRunNamingFileAndLine) {
    TempDir dir("cli_face_landmarks_bad");
    const std::string seq = dir.file("seq");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-face " + seq + " --frames 2", &log), 0) << log;
    std::string file;
    for (const auto& e : fs::directory_iterator(seq + "/landmarks"))
        if (e.path().extension() == ".txt") file = e.path().string();
    ASSERT_FALSE(file.empty());
    // An unparsable number on line 2.
    std::ofstream(file) << "100 200\n100 2x0\n";
    EXPECT_NE(run(kVscan + " face " + seq + " -o " + dir.file("o1") + " -q", &log), 0);
    EXPECT_NE(log.find(file + ":2:"), std::string::npos) << log;
    EXPECT_NE(log.find("2x0"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(dir.file("o1")));
    // Too few lines for the model's 31 landmarks.
    std::ofstream(file) << "100 200\n";
    EXPECT_NE(run(kVscan + " face " + seq + " -o " + dir.file("o2") + " -q", &log), 0);
    EXPECT_NE(log.find(file + ":2:"), std::string::npos) << log;
    EXPECT_NE(log.find("31 landmarks"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(dir.file("o2")));
}

}  // namespace
}  // namespace vscan
