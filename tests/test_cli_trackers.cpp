// `vscan hand` and `vscan face` end to end on sequences that `vscan synth-hand` and
// `vscan synth-face` write: every output is written and scored against the ground truth the
// synthesisers leave, and bad input (no intrinsics, a mask of the wrong size, a model folder of
// mixed topology, a malformed calibration) is refused with a message naming the file.
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "io/image_io.hpp"
#include "run_command.hpp"
#include "temp_dir.hpp"

namespace vscan {
namespace {

namespace fs = std::filesystem;
using test_util::TempDir;

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

int run(const std::string& cmd, std::string* out = nullptr) {
    return test_util::run_command(cmd + " 2>&1", out);
}

nlohmann::json read_json(const std::string& path) {
    std::ifstream in(path);
    return nlohmann::json::parse(in);
}

size_t lines(const std::string& path) {
    std::ifstream in(path);
    size_t n = 0;
    for (std::string l; std::getline(in, l);) n += l.empty() ? 0 : 1;
    return n;
}

TEST(CliHand, TracksASyntheticSequenceAndWritesEveryOutput) {
    TempDir dir("cli_hand");
    const std::string seq = dir.file("seq"), out = dir.file("out");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-hand " + seq + " --frames 12", &log), 0) << log;
    ASSERT_TRUE(fs::exists(seq + "/groundtruth_joints.csv"));
    ASSERT_EQ(run(kVscan + " hand " + seq + " -o " + out + " -q --calibrate 0 --overlay", &log), 0)
        << log;
    for (const char* f : {"poses.csv", "joints.csv", "hand.glb", "report.json"})
        EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
    EXPECT_EQ(lines(out + "/poses.csv"), 13u);  // header + 12 frames
    EXPECT_EQ(lines(out + "/joints.csv"), 13u);
    size_t plys = 0, pngs = 0;
    for (const auto& e : fs::directory_iterator(out + "/model"))
        plys += e.path().extension() == ".ply";
    for (const auto& e : fs::directory_iterator(out + "/overlay"))
        pngs += e.path().extension() == ".png";
    EXPECT_EQ(plys, 12u);
    EXPECT_EQ(pngs, 12u);
    const auto report = read_json(out + "/report.json");
    EXPECT_EQ(report["totals"]["tracked"], 12);
    EXPECT_EQ(report["frames"].size(), 12u);
    // The built-in hand tracks its own rendering: the joints within a few millimetres.
    EXPECT_LT(report["totals"]["mean_joint_error_mm"].get<double>(), 6.0)
        << report["totals"].dump();
    EXPECT_LT(report["totals"]["mean_e3d_mm"].get<double>(), 2.5);
}

TEST(CliHand, RefusesBadInputNamingTheFile) {
    TempDir dir("cli_hand_bad");
    const std::string seq = dir.file("seq");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-hand " + seq + " --frames 2", &log), 0) << log;
    // No intrinsics: camera.txt removed and no --intrinsics.
    fs::rename(seq + "/camera.txt", seq + "/camera.bak");
    EXPECT_NE(run(kVscan + " hand " + seq + " -o " + dir.file("o1") + " -q", &log), 0);
    EXPECT_NE(log.find("intrinsics"), std::string::npos) << log;
    fs::rename(seq + "/camera.bak", seq + "/camera.txt");
    // A malformed calibration names its file and line.
    const std::string calib = dir.file("bad.calib");
    std::ofstream(calib) << "root root 1 0 0\n";
    EXPECT_NE(run(kVscan + " hand " + seq + " -o " + dir.file("o2") + " -q --model " + calib, &log),
              0);
    EXPECT_NE(log.find(calib + ":1"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(dir.file("o2") + "/poses.csv"));
    // A mask of the wrong size: that frame is skipped, counted and named.
    std::string first_mask;
    for (const auto& e : fs::directory_iterator(seq + "/mask")) first_mask = e.path().string();
    write_png16(first_mask, Image<uint16_t>(8, 8, 0));
    const int rc =
        run(kVscan + " hand " + seq + " -o " + dir.file("o3") + " -q --calibrate 0", &log);
    EXPECT_EQ(rc, 0) << log;  // the other frame is tracked
    EXPECT_NE(log.find(first_mask), std::string::npos) << log;
    const auto report = read_json(dir.file("o3") + "/report.json");
    EXPECT_EQ(report["totals"]["skipped"], 1);
    EXPECT_EQ(report["totals"]["tracked"], 1);
}

TEST(CliFace, TracksASyntheticSequenceAndWritesEveryOutput) {
    TempDir dir("cli_face");
    const std::string seq = dir.file("seq"), out = dir.file("out");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-face " + seq + " --frames 10", &log), 0) << log;
    for (const char* f :
         {"groundtruth.txt", "groundtruth_coefficients.csv", "camera.txt", "rgb.txt"})
        EXPECT_TRUE(fs::exists(seq + "/" + f)) << f;
    ASSERT_EQ(run(kVscan + " face " + seq + " -o " + out + " -q --meshes", &log), 0) << log;
    for (const char* f : {"coefficients.csv", "face.glb", "report.json"})
        EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
    EXPECT_EQ(lines(out + "/coefficients.csv"), 11u);
    std::ifstream header(out + "/coefficients.csv");
    std::string h;
    std::getline(header, h);
    EXPECT_EQ(h.rfind("timestamp,tx,ty,tz,qx,qy,qz,qw,jawOpen,", 0), 0u) << h;
    size_t plys = 0;
    for (const auto& e : fs::directory_iterator(out + "/model"))
        plys += e.path().extension() == ".ply";
    EXPECT_EQ(plys, 10u);
    const auto report = read_json(out + "/report.json");
    EXPECT_EQ(report["totals"]["tracked"], 10);
    EXPECT_LT(report["totals"]["weight_rmse"].get<double>(), 0.15) << report["totals"].dump();
}

TEST(CliFace, RefusesAModelFolderOfMixedTopology) {
    TempDir dir("cli_face_bad");
    const std::string model = dir.file("model");
    fs::create_directories(model);
    std::ofstream(model + "/neutral.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    std::ofstream(model + "/smile.obj") << "v 0 0 0\nv 1 0 0\n";
    const std::string seq = dir.file("seq");
    std::string log;
    ASSERT_EQ(run(kVscan + " synth-face " + seq + " --frames 1", &log), 0) << log;
    EXPECT_NE(run(kVscan + " face " + seq + " -o " + dir.file("o") + " -q --model " + model, &log),
              0);
    EXPECT_NE(log.find(model + "/smile.obj"), std::string::npos) << log;
    EXPECT_FALSE(fs::exists(dir.file("o") + "/coefficients.csv"));
}

}  // namespace
}  // namespace vscan
