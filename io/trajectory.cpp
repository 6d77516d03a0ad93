#include "io/trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

#include "io/file_util.hpp"
#include "io/text_parse.hpp"

namespace vscan {

Eigen::Isometry3d pose_from_tum(const double t[3], const double q_xyzw[4]) {
    for (int i = 0; i < 3; ++i) {
        if (!std::isfinite(t[i])) throw std::invalid_argument("translation is not finite");
    }
    const Eigen::Quaterniond q(q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]);
    const double n = q.norm();
    // Recorded quaternions are rounded to ~4 digits; a norm far from 1 means a corrupt line.
    if (!std::isfinite(n) || std::abs(n - 1.0) > 0.1) {
        throw std::invalid_argument("quaternion (" + std::to_string(q_xyzw[0]) + ", " +
                                    std::to_string(q_xyzw[1]) + ", " + std::to_string(q_xyzw[2]) +
                                    ", " + std::to_string(q_xyzw[3]) + ") has norm " +
                                    std::to_string(n) + ", not 1");
    }
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
    return T;
}

void pose_to_tum(const Eigen::Isometry3d& T, double t[3], double q_xyzw[4]) {
    Eigen::Quaterniond q(T.linear());
    q.normalize();
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // q and -q are the same rotation; pick qw >= 0
    t[0] = T.translation().x();
    t[1] = T.translation().y();
    t[2] = T.translation().z();
    q_xyzw[0] = q.x();
    q_xyzw[1] = q.y();
    q_xyzw[2] = q.z();
    q_xyzw[3] = q.w();
}

Trajectory read_trajectory(const std::string& path) {
    std::ifstream in = io_detail::open_for_reading(path, "trajectory");
    return read_trajectory(in, path);
}

Trajectory read_trajectory(std::istream& in, const std::string& path) {
    using namespace io_detail;
    Trajectory trajectory;
    const auto record = [&](const std::vector<std::string_view>& tokens, size_t number) {
        double v[8];
        for (int i = 0; i < 8; ++i) {
            const auto value = parse_double(tokens[i]);
            if (!value) {
                throw parse_error(path, number, "'" + std::string(tokens[i]) + "' is not a number");
            }
            if (!std::isfinite(*value)) {
                throw parse_error(path, number,
                                  "non-finite value '" + std::string(tokens[i]) + "'");
            }
            v[i] = *value;
        }
        StampedPose pose;
        pose.timestamp = v[0];
        try {
            pose.T_world_camera = pose_from_tum(v + 1, v + 4);
        } catch (const std::invalid_argument& e) {
            throw parse_error(path, number, e.what());
        }
        trajectory.push_back(pose);
    };
    for_each_record(in, path, 8, "'timestamp tx ty tz qx qy qz qw' (8 numbers)", record);
    std::stable_sort(
        trajectory.begin(), trajectory.end(),
        [](const StampedPose& a, const StampedPose& b) { return a.timestamp < b.timestamp; });
    return trajectory;
}

void write_trajectory(const std::string& path, const Trajectory& trajectory) {
    std::string text = "# timestamp tx ty tz qx qy qz qw\n";
    char buffer[256];
    for (const StampedPose& pose : trajectory) {
        double t[3], q[4];
        pose_to_tum(pose.T_world_camera, t, q);
        std::snprintf(buffer, sizeof buffer, "%.6f %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n",
                      pose.timestamp, t[0], t[1], t[2], q[0], q[1], q[2], q[3]);
        text += buffer;
    }
    write_file_atomically(path, text);
}

}  // namespace vscan
