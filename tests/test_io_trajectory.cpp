#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <unistd.h>
#include <cmath>

#include <filesystem>
#include <fstream>
#include <random>

#include "io/trajectory.hpp"
#include "random_draws.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

using vscan::test_util::TempDir;

Eigen::Isometry3d random_pose(std::mt19937& rng) {
    std::normal_distribution<double> n(0.0, 1.0);
    Eigen::Quaterniond q = test_util::draw4<Eigen::Quaterniond>([&] { return n(rng); });
    q.normalize();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.toRotationMatrix();
    T.translation() = test_util::draw3<Eigen::Vector3d>([&] { return n(rng); }) * 3.0;
    return T;
}

void write_text(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

/// Runs read_trajectory on `text` and returns the exception message ("" if none).
std::string read_error(const TempDir& dir, const std::string& text) {
    const std::string path = dir.file("bad.txt");
    write_text(path, text);
    try {
        (void)read_trajectory(path);
    } catch (const std::runtime_error& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST(Pose, RoundTripRandomPoses) {
    std::mt19937 rng(42);
    for (int k = 0; k < 200; ++k) {
        const Eigen::Isometry3d T = random_pose(rng);
        double t[3], q[4];
        pose_to_tum(T, t, q);
        EXPECT_GE(q[3], 0.0);
        EXPECT_NEAR(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), 1.0, 1e-12);
        const Eigen::Isometry3d back = pose_from_tum(t, q);
        EXPECT_TRUE(back.isApprox(T, 1e-12)) << k;
    }
}

TEST(Pose, KnownRotation) {
    // 90 degrees about z: q = (0, 0, sin 45, cos 45).
    const double t[3] = {1, 2, 3};
    const double q[4] = {0, 0, std::sqrt(0.5), std::sqrt(0.5)};
    const Eigen::Isometry3d T = pose_from_tum(t, q);
    EXPECT_TRUE((T * Eigen::Vector3d(1, 0, 0)).isApprox(Eigen::Vector3d(1, 3, 3), 1e-12));
    EXPECT_TRUE(T.translation().isApprox(Eigen::Vector3d(1, 2, 3)));
}

TEST(Pose, NegativeQwGivesSameRotationAndCanonicalOutput) {
    const double t[3] = {0, 0, 0};
    const double q[4] = {0.1, -0.2, 0.3, 0.9};
    const double minus_q[4] = {-0.1, 0.2, -0.3, -0.9};
    const Eigen::Isometry3d A = pose_from_tum(t, q);  // norm 0.98: normalised, accepted
    const Eigen::Isometry3d B = pose_from_tum(t, minus_q);
    EXPECT_TRUE(A.isApprox(B, 1e-12));
    double t_out[3], q_out[4];
    pose_to_tum(B, t_out, q_out);
    const double norm = std::sqrt(0.01 + 0.04 + 0.09 + 0.81);
    EXPECT_NEAR(q_out[0], 0.1 / norm, 1e-12);
    EXPECT_NEAR(q_out[1], -0.2 / norm, 1e-12);
    EXPECT_NEAR(q_out[2], 0.3 / norm, 1e-12);
    EXPECT_NEAR(q_out[3], 0.9 / norm, 1e-12);
}

TEST(Pose, RejectsBadQuaternions) {
    const double t[3] = {0, 0, 0};
    const double twice[4] = {0, 0, 0, 2};
    const double zero[4] = {0, 0, 0, 0};
    const double nan[4] = {0, 0, 0, std::nan("")};
    EXPECT_THROW((void)pose_from_tum(t, twice), std::invalid_argument);
    EXPECT_THROW((void)pose_from_tum(t, zero), std::invalid_argument);
    EXPECT_THROW((void)pose_from_tum(t, nan), std::invalid_argument);
    const double bad_t[3] = {0, std::nan(""), 0};
    const double unit[4] = {0, 0, 0, 1};
    EXPECT_THROW((void)pose_from_tum(bad_t, unit), std::invalid_argument);
}

TEST(Trajectory, WriteReadRoundTrip) {
    TempDir dir("trajectory_roundtrip");
    std::mt19937 rng(3);
    Trajectory trajectory;
    for (int k = 0; k < 50; ++k) {
        trajectory.push_back({1305031229.528784 + k / 30.0, random_pose(rng)});
    }
    const std::string path = dir.file("trajectory.txt");
    write_trajectory(path, trajectory);
    const Trajectory back = read_trajectory(path);
    ASSERT_EQ(back.size(), trajectory.size());
    for (size_t k = 0; k < back.size(); ++k) {
        EXPECT_NEAR(back[k].timestamp, trajectory[k].timestamp, 1e-6);  // 6 decimals
        // 9 significant digits on values of magnitude <= ~10.
        EXPECT_TRUE(back[k].T_world_camera.translation().isApprox(
            trajectory[k].T_world_camera.translation(), 1e-7));
        EXPECT_LT((back[k].T_world_camera.linear() - trajectory[k].T_world_camera.linear())
                      .cwiseAbs()
                      .maxCoeff(),
                  1e-8);
    }
    // No temporary file left beside the output.
    EXPECT_EQ(std::distance(fs::directory_iterator(dir.path), fs::directory_iterator{}), 1);
}

TEST(Trajectory, ReadsCommentsBlankLinesAndSortsByTime) {
    TempDir dir("trajectory_sort");
    const std::string path = dir.file("gt.txt");
    write_text(path,
               "# ground truth trajectory\n"
               "# timestamp tx ty tz qx qy qz qw\n"
               "\n"
               "2.0 1 2 3 0 0 0 1\n"
               "1.0\t4 5 6 0 0 0 1\r\n");
    const Trajectory t = read_trajectory(path);
    ASSERT_EQ(t.size(), 2u);
    EXPECT_DOUBLE_EQ(t[0].timestamp, 1.0);
    EXPECT_TRUE(t[0].T_world_camera.translation().isApprox(Eigen::Vector3d(4, 5, 6)));
    EXPECT_DOUBLE_EQ(t[1].timestamp, 2.0);
}

TEST(Trajectory, GarbageLinesNameFileAndLine) {
    TempDir dir("trajectory_garbage");
    const std::string header = "# comment\n1.0 0 0 0 0 0 0 1\n";
    const std::string file = dir.file("bad.txt");
    auto expect_line = [&](const std::string& line, const std::string& what) {
        const std::string message = read_error(dir, header + line);
        EXPECT_NE(message.find(file + ":3"), std::string::npos) << what << ": " << message;
    };
    expect_line("2.0 0 0 abc 0 0 0 1\n", "not a number");
    expect_line("2.0 0 0 0 0 0 1\n", "7 fields");
    expect_line("2.0 0 0 0 0 0 0 1 5\n", "9 fields");
    expect_line("2.0 0 nan 0 0 0 0 1\n", "NaN");
    expect_line("2.0 0 0 0 0 0 0 2\n", "non-unit quaternion");
    expect_line("2.0 0 0 0 0 0 0 0\n", "zero quaternion");
    expect_line("2.0 0 0 0 0 0 0 1x\n", "trailing garbage");
}

TEST(Trajectory, MissingFileNamesIt) {
    try {
        (void)read_trajectory("/nonexistent/vscan/groundtruth.txt");
        FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("/nonexistent/vscan/groundtruth.txt"),
                  std::string::npos);
    }
}
