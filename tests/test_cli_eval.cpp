// `vscan eval` end to end through the built binary: bad trajectories give a message naming
// file and line and a non-zero exit; good ones give the known ATE; --plots writes the PNGs.
// Skips when the vscan executable has not been built.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/image_io.hpp"
#include "synth_cache.hpp"

namespace fs = std::filesystem;

namespace {

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

struct Result {
    int code = -1;
    std::string output;  ///< stdout and stderr together
};

// ctest runs each test as its own process, possibly in parallel: one directory per test.
fs::path test_dir() {
    return fs::temp_directory_path() /
           ("vscan_test_cli_eval_" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
}

Result run_vscan(const std::string& args) {
    const fs::path log = test_dir() / "vscan.log";
    const std::string cmd = "'" + kVscan + "' " + args + " > '" + log.string() + "' 2>&1";
    const int rc = std::system(cmd.c_str());
    Result r;
    r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
    std::ifstream in(log);
    std::stringstream ss;
    ss << in.rdbuf();
    r.output = ss.str();
    return r;
}

class CliEval : public ::testing::Test {
  protected:
    void SetUp() override {
        if (!fs::exists(kVscan)) GTEST_SKIP() << kVscan << " not built";
        dir_ = test_dir();
        fs::remove_all(dir_);
        fs::create_directories(dir_);
        // A helix, 10 Hz, identity rotations: the GT.
        std::ofstream gt(path("gt.txt"));
        gt << "# timestamp tx ty tz qx qy qz qw\n";
        for (int i = 0; i < 40; ++i) {
            const double t = 0.1 * i;
            gt << 1000 + t << " " << std::cos(t) << " " << std::sin(t) << " " << 0.2 * t
               << " 0 0 0 1\n";
        }
    }
    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    /// The GT with each line passed through `edit(index, line)`.
    std::string write_est(const std::string& name,
                          const std::function<std::string(int, const std::string&)>& edit) {
        std::ifstream in(path("gt.txt"));
        std::ofstream out(path(name));
        std::string line;
        int index = -1;
        while (std::getline(in, line)) {
            out << (index >= 0 ? edit(index, line) : line) << "\n";
            ++index;
        }
        return path(name);
    }

    std::string eval_args(const std::string& est) const {
        return "eval --gt '" + path("gt.txt") + "' --est '" + est + "'";
    }

    fs::path dir_;
};

}  // namespace

TEST_F(CliEval, GarbageLineNamesFileAndLine) {
    const std::string est = write_est("garbage.txt", [](int i, const std::string& l) {
        return i == 5 ? std::string("1000.5 0.1 0.2 hello 0 0 0 1") : l;
    });
    const Result r = run_vscan(eval_args(est));
    EXPECT_NE(r.code, 0);
    // Line 7: one comment line, then the sixth pose.
    EXPECT_NE(r.output.find(est + ":7:"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("'hello' is not a number"), std::string::npos) << r.output;
}

TEST_F(CliEval, NanNamesFileAndLine) {
    const std::string est = write_est("nan.txt", [](int i, const std::string& l) {
        return i == 2 ? std::string("1000.2 nan 0 0 0 0 0 1") : l;
    });
    const Result r = run_vscan(eval_args(est));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.output.find(est + ":4:"), std::string::npos) << r.output;
}

TEST_F(CliEval, NonUnitQuaternionNamesFileAndLine) {
    const std::string est = write_est("quat.txt", [](int i, const std::string& l) {
        return i == 0 ? std::string("1000 1 0 0 0 0 0 2") : l;
    });
    const Result r = run_vscan(eval_args(est));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.output.find(est + ":2:"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("norm"), std::string::npos) << r.output;
}

TEST_F(CliEval, WrongFieldCountNamesFileAndLine) {
    const std::string est = write_est("fields.txt", [](int i, const std::string& l) {
        return i == 9 ? std::string("1000.9 0 0 0 1") : l;
    });
    const Result r = run_vscan(eval_args(est));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.output.find(est + ":11:"), std::string::npos) << r.output;
}

TEST_F(CliEval, FewerThanTwoMatchesIsAClearError) {
    // Stamps 0.5 s away from every GT stamp except the first.
    const std::string est = write_est("shifted.txt", [](int i, const std::string& l) {
        if (i == 0) return l;
        std::istringstream in(l);
        double t;
        in >> t;
        std::string rest;
        std::getline(in, rest);
        std::ostringstream out;
        out.precision(12);
        out << t + 1000 << rest;
        return out.str();
    });
    const Result r = run_vscan(eval_args(est));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.output.find("only 1 poses match"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(est), std::string::npos) << r.output;
}

TEST_F(CliEval, EmptyEstimateIsAClearError) {
    std::ofstream(path("empty.txt")) << "# nothing\n";
    const Result r = run_vscan(eval_args(path("empty.txt")));
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.output.find("has no poses"), std::string::npos) << r.output;
}

TEST_F(CliEval, ShiftedEstimateHasKnownAteAndPlots) {
    // Every other pose 2 cm up, the rest 2 cm down: each error is 2 cm before alignment; the
    // rigid fit absorbs a little of it. 0.019992007 m is what TUM's evaluate_ate.py align()
    // (numpy) gives for these poses.
    const std::string est = write_est("alternating.txt", [](int i, const std::string& l) {
        std::istringstream in(l);
        double v[8];
        for (double& x : v) in >> x;
        v[3] += (i % 2 ? 0.02 : -0.02);
        std::ostringstream out;
        out.precision(12);
        for (double x : v) out << x << " ";
        return out.str();
    });
    // A minimal report.json for the stage plot.
    nlohmann::json report;
    report["stages"] = {{"decode", 1.0}, {"track", 2.0}};
    for (int i = 0; i < 40; ++i)
        report["per_frame"].push_back({{"index", i}, {"ms", {{"decode", 1.0}, {"track", 2.0}}}});
    std::ofstream(path("report.json")) << report.dump();
    const std::string plots = path("plots");
    const Result r = run_vscan(eval_args(est) + " --json --plots '" + plots + "' --report '" +
                               path("report.json") + "'");
    ASSERT_EQ(r.code, 0) << r.output;
    const auto j = nlohmann::json::parse(r.output);
    EXPECT_NEAR(j["ate"]["rmse"].get<double>(), 0.019992007, 1e-7);
    EXPECT_EQ(j["ate"]["count"].get<int>(), 40);
    EXPECT_EQ(j["plots"].size(), 3u);
    for (const char* name : {"trajectory_topview.png", "ate_over_time.png", "stage_times.png"}) {
        const auto img = vscan::read_rgb((fs::path(plots) / name).string());
        EXPECT_EQ(img.width, 1000) << name;
        EXPECT_EQ(img.height, 700) << name;
    }
}

TEST_F(CliEval, PlotOptionsNeedTheirInputs) {
    const Result no_traj = run_vscan("eval --mesh '" + path("gt.txt") + "' --gt-mesh '" +
                                     path("gt.txt") + "' --plots '" + path("p") + "'");
    EXPECT_NE(no_traj.code, 0);
    EXPECT_NE(no_traj.output.find("--plots needs --gt and --est"), std::string::npos)
        << no_traj.output;
    std::ofstream(path("r.json")) << "{}";
    const Result no_plots =
        run_vscan(eval_args(path("gt.txt")) + " --report '" + path("r.json") + "'");
    EXPECT_NE(no_plots.code, 0);
    EXPECT_NE(no_plots.output.find("--plots"), std::string::npos) << no_plots.output;
}

// --sequence scores an estimate without ground truth: the synthetic sequence's own poses
// leave only the sensor noise, and a trajectory 3 cm off along x for its second half does worse
// at the gaps that straddle the jump; with --gt both are scored.
TEST_F(CliEval, DepthConsistencyOfASequence) {
    vscan::datasets::SynthConfig synth;
    synth.frames = 60;
    synth.seed = 1;
    const fs::path seq = vscan::test_util::cached_synthetic_sequence("synth_60", synth);
    const std::string gt = (seq / "groundtruth.txt").string();
    const std::string est = path("jump.txt");
    {
        std::ifstream in(gt);
        std::ofstream out(est);
        out.precision(17);
        std::string line;
        int index = 0;
        while (std::getline(in, line)) {
            if (line.empty() || line[0] == '#') continue;
            std::istringstream fields(line);
            double v[8];
            for (double& x : v) fields >> x;
            if (index++ >= 30) v[1] += 0.03;
            for (double x : v) out << x << " ";
            out << "\n";
        }
    }
    const std::string args = "eval --sequence '" + seq.string() + "' --gaps 10 --stride 10";
    const Result r = run_vscan(args + " --est '" + est + "' --gt '" + gt + "' --json");
    ASSERT_EQ(r.code, 0) << r.output;
    const auto j = nlohmann::json::parse(r.output);
    // Pairs (0,10) .. (40,50): only (20,30) straddles the jump.
    EXPECT_EQ(j["consistency"]["ground truth"]["pairs"].get<int>(), 5);
    const double gt_median = j["consistency"]["ground truth"]["median"].get<double>();
    const double est_median = j["consistency"]["estimate"]["median"].get<double>();
    EXPECT_LT(gt_median, 0.010);
    EXPECT_GT(est_median, gt_median);
    const auto& per_pair = j["consistency"]["estimate"]["per_pair"];
    ASSERT_EQ(per_pair.size(), 5u);
    for (const auto& p : per_pair) {
        if (p["i"].get<int>() == 20) {
            EXPECT_GT(p["median"].get<double>(), 0.015) << p.dump();
        } else {
            EXPECT_LT(p["median"].get<double>(), 0.011) << p.dump();
        }
    }
    EXPECT_TRUE(j.contains("ate"));

    const Result alone = run_vscan(args + " --est '" + gt + "'");
    ASSERT_EQ(alone.code, 0) << alone.output;
    EXPECT_NE(alone.output.find("depth consistency"), std::string::npos) << alone.output;
    EXPECT_NE(alone.output.find("worst pair"), std::string::npos) << alone.output;
    EXPECT_EQ(alone.output.find("ATE"), std::string::npos) << alone.output;

    const Result no_est = run_vscan("eval --sequence '" + seq.string() + "'");
    EXPECT_NE(no_est.code, 0);
    EXPECT_NE(no_est.output.find("--sequence needs --est"), std::string::npos) << no_est.output;

    // An estimate whose stamps are all far from the sequence's.
    std::ofstream(path("elsewhere.txt")) << "5 0 0 0 0 0 0 1\n6 0 0 0 0 0 0 1\n";
    const Result elsewhere = run_vscan(args + " --est '" + path("elsewhere.txt") + "'");
    EXPECT_NE(elsewhere.code, 0);
    EXPECT_NE(elsewhere.output.find("has no pose at a depth stamp"), std::string::npos)
        << elsewhere.output;
}
