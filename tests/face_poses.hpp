#pragma once
/// @brief What the face tests share: an expression's index by name and a head pose in front of
/// the camera.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace vscan::face::test {

constexpr double kDeg = M_PI / 180;

/// The index of `name` in `names`, -1 if absent.
inline int index_of(const std::vector<std::string>& names, const std::string& name) {
    const auto it = std::find(names.begin(), names.end(), name);
    return it == names.end() ? -1 : int(it - names.begin());
}

/// The head facing the camera (model +z towards it, y up) at `distance`, turned by `yaw` about
/// the camera's vertical and `pitch` about its horizontal axis.
inline Eigen::Isometry3d head_pose(double yaw, double pitch = 0, double distance = 0.65,
                                   const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                     .matrix();
    T.translation() = Eigen::Vector3d(0, 0, distance) + offset;
    return T;
}

}  // namespace vscan::face::test
