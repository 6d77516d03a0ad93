// Evaluation plots: PNGs of the requested size, with the curves drawn in their colours where
// the data is, report.json read back in pipeline order, and no partial file on failure; the
// Middlebury colour coding of optical flow.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include <nlohmann/json.hpp>

#include "datasets/plots.hpp"
#include "io/image_io.hpp"

using namespace vscan;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
    const fs::path d = fs::temp_directory_path() / ("vscan_test_plots_" + name);
    fs::remove_all(d);
    fs::create_directories(d);
    return d;
}

// A circle of radius 1 m in the x-y plane (z nearly constant), 2 s per lap.
Trajectory circle(int n, double dt, double z_wobble) {
    Trajectory t;
    for (int i = 0; i < n; ++i) {
        const double a = 2 * M_PI * i / n;
        StampedPose p;
        p.timestamp = 100 + i * dt;
        p.T_world_camera.translation() =
            Eigen::Vector3d(std::cos(a), std::sin(a), z_wobble * std::sin(3 * a));
        t.push_back(p);
    }
    return t;
}

bool near(const Rgb8& p, const unsigned char c[3], int tol) {
    return std::abs(int(p[0]) - c[0]) <= tol && std::abs(int(p[1]) - c[1]) <= tol &&
           std::abs(int(p[2]) - c[2]) <= tol;
}

size_t count_colour(const ColorImage& img, const unsigned char c[3], int tol = 12) {
    size_t n = 0;
    for (const auto& p : img.data) n += near(p, c, tol);
    return n;
}

/// |a - b| <= 1 per channel (the wheel's rounding).
bool within_one(const Rgb8& a, const Rgb8& b) {
    return (a.cast<int>() - b.cast<int>()).cwiseAbs().maxCoeff() <= 1;
}

}  // namespace

TEST(Plots, TrajectoryTopViewDrawsBothCurvesWhereTheyAre) {
    const fs::path dir = temp_dir("topview");
    const Trajectory gt = circle(200, 0.01, 0.01);
    // The estimate: the GT moved rigidly, so the aligned estimate lies on the GT circle; shift
    // every pose 10 cm outward first so the two curves are distinguishable.
    Trajectory est = gt;
    for (auto& p : est) {
        Eigen::Vector3d q = p.T_world_camera.translation();
        q.head<2>() *= 1.1;
        p.T_world_camera.translation() = q;
    }
    const auto ate = eval::compute_ate(gt, est);
    const std::string path = (dir / "topview.png").string();
    eval::plot_trajectory_topview(path, gt, est, ate, {1000, 700, "circle"});
    const ColorImage img = read_rgb(path);
    ASSERT_EQ(img.width, 1000);
    ASSERT_EQ(img.height, 700);
    EXPECT_GT(count_colour(img, eval::plot_colors::kGroundTruth), 500u);
    EXPECT_GT(count_colour(img, eval::plot_colors::kEstimate), 500u);
    // The image is mostly white background with axes: corners are white.
    const unsigned char white[3] = {255, 255, 255};
    EXPECT_TRUE(near(img(2, 2), white, 0));
    EXPECT_TRUE(near(img(997, 697), white, 0));
    // First and last row / column holding colour c, within a window.
    auto extent = [&](const unsigned char c[3], int u0, int u1, int v0, int v1, bool rows) {
        int first = -1, last = -1;
        for (int v = v0; v < v1; ++v)
            for (int u = u0; u < u1; ++u)
                if (near(img(u, v), c, 12)) {
                    const int k = rows ? v : u;
                    if (first < 0 || k < first) first = k;
                    last = std::max(last, k);
                }
        return std::pair{first, last};
    };
    // x and y spread most, equal scale: the GT circle is as tall as it is wide. Its vertical
    // extent in the middle columns (the legend sits in a corner, away from them), its
    // horizontal one in the middle rows (the start dots sit on the right, at y = 0).
    const auto [gt_top, gt_bottom] =
        extent(eval::plot_colors::kGroundTruth, 430, 630, 0, 700, true);
    ASSERT_GT(gt_bottom - gt_top, 300);
    const int cy = (gt_top + gt_bottom) / 2;
    const auto [gt_left, gt_right] =
        extent(eval::plot_colors::kGroundTruth, 0, 1000, cy - 40, cy - 20, false);
    const double r_px = 0.5 * (gt_bottom - gt_top);
    EXPECT_NEAR(gt_right - gt_left, 2 * r_px * std::cos(std::asin(30 / r_px)), 8);
    // The aligned estimate keeps its 10 % larger radius (rigid fit, scale 1): it lies about
    // 0.1 r outside the GT at the top and on the left.
    const auto [est_top, est_bottom] = extent(eval::plot_colors::kEstimate, 430, 630, 0, 700, true);
    EXPECT_NEAR(gt_top - est_top, 0.1 * r_px, 5);
    EXPECT_NEAR(est_bottom - gt_bottom, 0.1 * r_px, 5);
    const auto [est_left, est_right] =
        extent(eval::plot_colors::kEstimate, 0, 1000, cy - 2, cy + 3, false);
    EXPECT_NEAR(gt_left - est_left, 0.1 * r_px, 6);
}

TEST(Plots, AteOverTimeDrawsTheErrorCurve) {
    const fs::path dir = temp_dir("ate");
    const Trajectory gt = circle(100, 0.05, 0.3);
    Trajectory est = gt;
    for (size_t i = 0; i < est.size(); ++i) {
        Eigen::Vector3d q = est[i].T_world_camera.translation();
        q.z() += 0.02 * std::sin(0.3 * double(i));
        est[i].T_world_camera.translation() = q;
    }
    const auto ate = eval::compute_ate(gt, est);
    ASSERT_GT(ate.error.rmse, 0.001);
    const std::string path = (dir / "ate.png").string();
    eval::plot_ate_over_time(path, est, ate, {900, 600, ""});
    const ColorImage img = read_rgb(path);
    ASSERT_EQ(img.width, 900);
    ASSERT_EQ(img.height, 600);
    EXPECT_GT(count_colour(img, eval::plot_colors::kEstimate), 400u);
    EXPECT_EQ(count_colour(img, eval::plot_colors::kGroundTruth, 6), 0u);
}

TEST(Plots, StageTimesFromReportInPipelineOrder) {
    const fs::path dir = temp_dir("stages");
    nlohmann::json j;
    j["stages"] = {
        {"raycast", 2.0}, {"decode", 1.0}, {"track", 5.0}, {"integrate", 3.0}, {"preprocess", 4.0}};
    j["per_frame"] = nlohmann::json::array();
    for (int i = 0; i < 50; ++i)
        j["per_frame"].push_back({{"index", i},
                                  {"ms",
                                   {{"decode", 1.0},
                                    {"preprocess", 4.0},
                                    {"track", 5.0 + (i % 5)},
                                    {"integrate", 3.0},
                                    {"raycast", 2.0}}}});
    const std::string report = (dir / "report.json").string();
    std::ofstream(report) << j.dump();
    const eval::StageTimes t = eval::read_stage_times(report);
    ASSERT_EQ(t.names,
              (std::vector<std::string>{"decode", "preprocess", "track", "integrate", "raycast"}));
    ASSERT_EQ(t.frames.size(), 50u);
    EXPECT_DOUBLE_EQ(t.ms[2][3], 8.0);
    const std::string path = (dir / "stages.png").string();
    eval::plot_stage_times(path, t);
    const ColorImage img = read_rgb(path);
    ASSERT_EQ(img.width, 1000);
    ASSERT_EQ(img.height, 700);
    // Each stage's band is filled with its palette colour: decode is tab:blue, preprocess
    // tab:orange (the same RGB as the trajectory colours), green for track.
    const unsigned char green[3] = {44, 160, 44};
    EXPECT_GT(count_colour(img, eval::plot_colors::kGroundTruth), 2000u);
    EXPECT_GT(count_colour(img, eval::plot_colors::kEstimate), 2000u);
    EXPECT_GT(count_colour(img, green), 2000u);
}

TEST(Plots, ReadStageTimesNamesTheBadFile) {
    const fs::path dir = temp_dir("badreport");
    const std::string bad = (dir / "report.json").string();
    std::ofstream(bad) << "{ not json";
    try {
        (void)eval::read_stage_times(bad);
        FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
    EXPECT_THROW((void)eval::read_stage_times((dir / "missing.json").string()), std::runtime_error);
}

TEST(Plots, MismatchedStageSeriesAreRejected) {
    eval::StageTimes t;
    t.frames = {0, 1, 2};
    t.names = {"a"};
    t.ms = {{1.0, 2.0}};
    EXPECT_THROW(eval::plot_stage_times((temp_dir("mismatch") / "x.png").string(), t),
                 std::invalid_argument);
}

TEST(Plots, UnwritablePathThrowsNamingItAndLeavesNoFile) {
    const fs::path dir = temp_dir("unwritable");
    const Trajectory gt = circle(20, 0.1, 0.0);
    const auto ate = eval::compute_ate(gt, gt);
    const std::string path = (dir / "no_such_dir" / "plot.png").string();
    try {
        eval::plot_ate_over_time(path, gt, ate);
        FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir / "no_such_dir"));
    // A directory where the file should go: the rename fails, the temporary is removed.
    const fs::path blocker = dir / "plot.png";
    fs::create_directories(blocker / "inside");
    EXPECT_THROW(eval::plot_ate_over_time(blocker.string(), gt, ate), std::runtime_error);
    size_t entries = 0;
    for (const auto& e : fs::directory_iterator(dir)) ++entries, (void)e;
    EXPECT_EQ(entries, 1u);  // only the blocking directory
}

TEST(Plots, MiddleburyFlowColourWheel) {
    EXPECT_EQ(eval::flow_color(0, 0), Rgb8(255, 255, 255));  // no motion is white
    // colorcode.cpp's angle is atan2(-v, -u) / pi: pure +x gives atan2(-0, -1) = -pi, the
    // first wheel colour, pure red; -x lands on colour 27 = CB 2: (0, 255 - 255 * 2 / 11, 255).
    EXPECT_EQ(eval::flow_color(1, 0), Rgb8(255, 0, 0));
    EXPECT_EQ(eval::flow_color(-1, 0), Rgb8(0, 209, 255));
    // +y (down, image coordinates) halfway between RY colours 13 and 14: (255, 229.5, 0).
    EXPECT_TRUE(within_one(eval::flow_color(0, 1), Rgb8(255, 229, 0)));
    // Just above +x wraps to the last colour, MR 5: (255, 0, 255 - 255 * 5 / 6) = (255, 0, 43).
    EXPECT_TRUE(within_one(eval::flow_color(1, -1e-4f), Rgb8(255, 0, 43)));
    // Half the maximum: halfway to white. Beyond the maximum: darkened by 0.75.
    EXPECT_TRUE(within_one(eval::flow_color(0.5f, 0), Rgb8(255, 128, 128)));
    EXPECT_EQ(eval::flow_color(2, 0), Rgb8(191, 0, 0));

    Image<Eigen::Vector2f> flow(3, 1, Eigen::Vector2f::Zero());
    flow(1, 0) = Eigen::Vector2f(4, 0);
    flow(2, 0) = Eigen::Vector2f::Constant(std::numeric_limits<float>::quiet_NaN());
    const ColorImage c = eval::flow_to_color(flow);  // normalised by the largest magnitude, 4
    EXPECT_EQ(c(0, 0), Rgb8(255, 255, 255));
    EXPECT_EQ(c(1, 0), Rgb8(255, 0, 0));
    EXPECT_EQ(c(2, 0), Rgb8(0, 0, 0));  // unknown is black
    EXPECT_TRUE(within_one(eval::flow_to_color(flow, 8.0f)(1, 0), Rgb8(255, 128, 128)));
}
