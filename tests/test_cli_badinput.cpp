// `vscan scan` end to end on broken sequences generated here: each case ends with a message
// naming the file, line or value and either a counted skip (exit 0, report.json frames_skipped)
// or a non-zero exit — never a crash, a hang or a half-written output. Skips when the vscan
// executable has not been built.
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"

namespace fs = std::filesystem;
using namespace vscan;
using vscan::test_util::TempDir;

namespace {

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

// A small camera so a scan takes a fraction of a second: 64x48, passed as the 6-value form.
constexpr int kWidth = 64, kHeight = 48;
const std::string kIntrinsics = "--intrinsics 60,60,31.5,23.5,64,48";

struct Result {
    int code = -1;  ///< exit code; 128 + n when killed by signal n (a crash)
    std::string output;
};

std::string quote(const std::string& s) { return "'" + s + "'"; }

/// Runs vscan with `args` under a 120 s timeout (exit 124 = hang), stdout and stderr together.
Result run_vscan(const std::string& args) {
    const std::string cmd = "timeout -k 5 120 " + quote(kVscan) + " " + args + " 2>&1";
    FILE* pipe = ::popen(cmd.c_str(), "r");
    Result r;
    if (!pipe) return r;
    char buffer[4096];
    size_t n = 0;
    while ((n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0) r.output.append(buffer, n);
    const int status = ::pclose(pipe);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    return r;
}

double stamp(int k) { return 1500.0 + k / 30.0; }

std::string stamp_text(int k) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.6f", stamp(k));
    return buffer;
}
std::string depth_file(int k) { return "depth/" + stamp_text(k) + ".png"; }
std::string rgb_file(int k) { return "rgb/" + stamp_text(k) + ".png"; }

void write_text(const std::string& path, const std::string& text) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
}

std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

/// A static camera in front of a bumpy surface (well conditioned for ICP), `frames` frames.
void write_sequence(const std::string& dir, int frames) {
    TumSequenceWriter writer(dir, 5000.0);
    for (int k = 0; k < frames; ++k) {
        DepthImage depth(kWidth, kHeight);
        ColorImage color(kWidth, kHeight, Rgb8::Zero());
        for (int v = 0; v < kHeight; ++v)
            for (int u = 0; u < kWidth; ++u) {
                depth(u, v) = 1.2f +
                              0.15f * std::sin(0.3f * float(u)) * std::cos(0.25f * float(v)) +
                              0.004f * float(v);
                color(u, v) = Rgb8(uint8_t(4 * u), uint8_t(5 * v), 90);
            }
        writer.write_frame(stamp(k), depth, color);
    }
    writer.finish();
}

/// Files in `dir` whose names say they are temporaries of write_atomically.
std::vector<std::string> temporaries(const fs::path& dir) {
    std::vector<std::string> found;
    std::error_code ec;
    if (!fs::exists(dir, ec)) return found;
    for (const auto& entry : fs::directory_iterator(dir))
        if (contains(entry.path().filename().string(), ".tmp.")) found.push_back(entry.path());
    return found;
}

class CliBadInput : public ::testing::Test {
  protected:
    void SetUp() override {
        if (!fs::exists(kVscan)) GTEST_SKIP() << kVscan << " not built";
        const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
        dir_ = std::make_unique<TempDir>("cli_bad_" + name);
        seq_ = dir_->path / "seq";
        out_ = dir_->path / "out";
    }
    std::string seq(const std::string& f = "") const { return (seq_ / f).string(); }
    std::string out(const std::string& f = "") const { return (out_ / f).string(); }

    /// vscan scan of the sequence into out/ with the small camera, plus `extra`.
    Result scan(const std::string& extra = "") const {
        return run_vscan("scan " + quote(seq_.string()) + " -o " + quote(out_.string()) + " -q " +
                         kIntrinsics + " " + extra);
    }
    /// A failing run: non-zero, no crash or hang, the message has `needle`, no output written.
    void expect_failure(const Result& r, const std::string& needle) const {
        EXPECT_NE(r.code, 0) << r.output;
        EXPECT_LT(r.code, 124) << "crash or hang: " << r.output;
        EXPECT_TRUE(contains(r.output, "error")) << r.output;
        EXPECT_TRUE(contains(r.output, needle)) << "no '" << needle << "' in: " << r.output;
        EXPECT_FALSE(fs::exists(out("report.json"))) << "outputs written by a failed run";
        EXPECT_FALSE(fs::exists(out("trajectory.txt")));
        EXPECT_TRUE(temporaries(out_).empty());
    }
    nlohmann::json report() const { return nlohmann::json::parse(read_text(out("report.json"))); }

    std::unique_ptr<TempDir> dir_;
    fs::path seq_, out_;
};

}  // namespace

TEST_F(CliBadInput, GoodSequenceScans) {
    write_sequence(seq(), 6);
    const Result r = scan();
    ASSERT_EQ(r.code, 0) << r.output;
    const auto j = report();
    EXPECT_EQ(j["frames"], 6);
    EXPECT_EQ(j["frames_skipped"], 0);
    EXPECT_EQ(j["frames_processed"], 6);
    EXPECT_TRUE(temporaries(out_).empty());
    // The summary lists the files written, the map among them only when it is written.
    EXPECT_TRUE(fs::exists(out("map.vdb")));
    EXPECT_TRUE(contains(r.output, "mesh.glb, map.vdb, report.json}")) << r.output;
    // `vscan mesh` meshes the saved map again: the scan's mesh, in every format.
    const TriMesh scanned = read_mesh(out("mesh.ply"));
    ASSERT_GT(scanned.n_faces(), 0u);
    for (const char* name : {"again.ply", "again.glb", "again.obj"}) {
        const std::string path = dir_->file(name);
        const Result m = run_vscan("mesh " + quote(out("map.vdb")) + " -o " + quote(path));
        ASSERT_EQ(m.code, 0) << m.output;
        const TriMesh again = read_mesh(path);
        EXPECT_EQ(again.n_faces(), scanned.n_faces()) << name;
        if (std::string(name) != "again.obj") {  // OpenMesh's OBJ reader may split vertices
            EXPECT_EQ(again.n_vertices(), scanned.n_vertices()) << name;
        }
    }
    const Result no_map = scan("--no-map");
    ASSERT_EQ(no_map.code, 0) << no_map.output;
    EXPECT_FALSE(fs::exists(out("map.vdb")));
    EXPECT_TRUE(contains(no_map.output, "mesh.glb, report.json}")) << no_map.output;
}

TEST_F(CliBadInput, OneBadFrameInALongSequenceIsSkippedAndCounted) {
    write_sequence(seq(), 20);
    write_text(seq(depth_file(11)), read_text(seq(depth_file(11))).substr(0, 100));  // truncated
    const Result r = scan();
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_TRUE(contains(r.output, "warning: frame 11 skipped")) << r.output;
    EXPECT_TRUE(contains(r.output, depth_file(11))) << r.output;
    const auto j = report();
    EXPECT_EQ(j["frames"], 20);
    EXPECT_EQ(j["frames_skipped"], 1);
    EXPECT_EQ(j["frames_processed"], 19);
    ASSERT_EQ(j["warnings"].size(), 1u);
    EXPECT_TRUE(contains(j["warnings"][0].get<std::string>(), depth_file(11)));
}

TEST_F(CliBadInput, EveryKindOfBadImageIsSkippedWithItsFileNamed) {
    write_sequence(seq(), 12);
    fs::remove(seq(depth_file(1)));                                               // missing
    write_text(seq(depth_file(2)), "");                                           // zero size
    write_text(seq(depth_file(3)), read_text(seq(depth_file(3))).substr(0, 60));  // truncated
    fs::copy_file(seq(rgb_file(4)), seq(depth_file(4)),
                  fs::copy_options::overwrite_existing);                          // 8-bit depth
    write_png16(seq(depth_file(5)), Image<uint16_t>(kWidth / 2, kHeight, 6000));  // wrong size
    // A header claiming 100000x100000 pixels (the rest of the file is the real frame's data).
    std::string absurd = read_text(seq(depth_file(6)));
    for (int k = 0; k < 2; ++k) {
        const uint32_t side = 100000;
        for (int b = 0; b < 4; ++b)
            absurd[size_t(16 + 4 * k + b)] = char((side >> (24 - 8 * b)) & 0xff);
    }
    write_text(seq(depth_file(6)), absurd);
    write_text(seq(rgb_file(7)), "garbage, not an image");  // corrupt colour
    fs::remove(seq(rgb_file(8)));                           // missing colour
    const Result r = scan();
    ASSERT_EQ(r.code, 0) << r.output;
    const auto j = report();
    EXPECT_EQ(j["frames_skipped"], 8);
    EXPECT_EQ(j["frames_processed"], 4);
    const std::string warnings = j["warnings"].dump();
    const std::pair<std::string, std::string> expected[] = {
        {depth_file(1), "does not exist"}, {depth_file(2), "empty"},
        {depth_file(3), "depth"},          {depth_file(4), "16-bit"},
        {depth_file(5), "32x48"},          {depth_file(6), "100000x100000"},
        {rgb_file(7), "cannot decode"},    {rgb_file(8), "does not exist"},
    };
    for (const auto& [file, why] : expected) {
        EXPECT_TRUE(contains(warnings, file)) << file << " not in " << warnings;
        EXPECT_TRUE(contains(r.output, file)) << file;
    }
    for (const auto& [file, why] : expected) EXPECT_TRUE(contains(warnings, why)) << why;
}

TEST_F(CliBadInput, NoDecodableFrameIsAnError) {
    write_sequence(seq(), 3);
    for (int k = 0; k < 3; ++k) write_text(seq(depth_file(k)), "");
    const Result r = scan();
    expect_failure(r, "could be decoded");
    EXPECT_TRUE(contains(r.output, depth_file(2))) << r.output;
}

TEST_F(CliBadInput, GarbageLinesNameFileAndLine) {
    write_sequence(seq(), 3);
    write_text(seq("depth.txt"), "# depth\n" + stamp_text(0) + " " + depth_file(0) + "\nbogus\n");
    expect_failure(scan(), seq("depth.txt") + ":3:");
    write_sequence(seq(), 3);
    write_text(seq("rgb.txt"), stamp_text(0) + " " + rgb_file(0) + " extra\n");
    expect_failure(scan(), seq("rgb.txt") + ":1:");
    write_text(seq("associations.txt"), "\n\n1500.0 rgb/x.png 15x0 depth/x.png\n");
    expect_failure(scan(), seq("associations.txt") + ":3:");
    fs::remove(seq("associations.txt"));
    write_sequence(seq(), 3);
    write_text(seq("groundtruth.txt"), "1500 0 0 0 0 0 0 1\n1500.1 0 0 0 nan 0 0 1\n");
    expect_failure(scan(), seq("groundtruth.txt") + ":2:");
}

TEST_F(CliBadInput, DuplicateAndUnsortedLinesAreWarnedAboutByLine) {
    write_sequence(seq(), 5);
    std::string depth;
    for (int k : {0, 2, 1, 3, 3, 4}) depth += stamp_text(k) + " " + depth_file(k) + "\n";
    write_text(seq("depth.txt"), depth);
    const Result r = scan();
    ASSERT_EQ(r.code, 0) << r.output;
    EXPECT_TRUE(contains(r.output, seq("depth.txt") + ":3:")) << r.output;  // unsorted
    EXPECT_TRUE(contains(r.output, seq("depth.txt") + ":5:")) << r.output;  // duplicate
    const auto j = report();
    EXPECT_EQ(j["frames"], 5);
    EXPECT_EQ(j["frames_skipped"], 0);
    EXPECT_TRUE(contains(j["warnings"].dump(), "repeats line 4")) << j["warnings"].dump();
}

TEST_F(CliBadInput, NoMatchingStampsIsAnError) {
    write_sequence(seq(), 3);
    write_text(seq("rgb.txt"), "99.0 " + rgb_file(0) + "\n");
    expect_failure(scan(), "no frames");
}

TEST_F(CliBadInput, BadIntrinsicsAndCameraNameTheValue) {
    write_sequence(seq(), 2);
    const std::string base = "scan " + quote(seq()) + " -o " + quote(out()) + " -q ";
    expect_failure(run_vscan(base + "--intrinsics nan,1,2,3"), "'nan'");
    expect_failure(run_vscan(base + "--intrinsics 0,1,2,3"), "positive");
    expect_failure(run_vscan(base + "--intrinsics 60,60,31.5,23.5,64,0"), "'0");
    expect_failure(run_vscan(base + "--intrinsics 60,60,31.5"), "got 3");
    expect_failure(run_vscan(base + "--camera kinect-v9"), "'kinect-v9'");
    // The default camera (640x480) does not fit the 64x48 images: every frame is refused.
    expect_failure(run_vscan(base), "640x480");
}

TEST_F(CliBadInput, EmptyAndMissingSequences) {
    fs::create_directories(seq_);
    expect_failure(scan(), seq_.string() + "' has neither");
    write_text(seq("depth.txt"), "# nothing\n");
    write_text(seq("rgb.txt"), "");
    expect_failure(scan(), "no frames");
    const std::string missing = (dir_->path / "does_not_exist").string();
    const Result r = run_vscan("scan " + quote(missing) + " -o " + quote(out()));
    EXPECT_NE(r.code, 0);
    EXPECT_LT(r.code, 124) << r.output;
    EXPECT_TRUE(contains(r.output, "does_not_exist")) << r.output;
}

TEST_F(CliBadInput, UnwritableOutputIsAnErrorBeforeScanning) {
    write_sequence(seq(), 2);
    const std::string file = (dir_->path / "a_file").string();
    write_text(file, "x");
    for (const std::string& o : {file, file + "/sub"}) {
        const Result r =
            run_vscan("scan " + quote(seq()) + " -q " + kIntrinsics + " -o " + quote(o));
        EXPECT_NE(r.code, 0) << r.output;
        EXPECT_LT(r.code, 124) << r.output;
        EXPECT_TRUE(contains(r.output, o)) << r.output;
    }
    EXPECT_EQ(read_text(file), "x");
}
