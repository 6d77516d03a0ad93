#pragma once
/// @brief Stamped poses in TUM format: `timestamp tx ty tz qx qy qz qw`, T_world_camera.
#include <istream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace vscan {

struct StampedPose {
    double timestamp = 0;
    Eigen::Isometry3d T_world_camera = Eigen::Isometry3d::Identity();
};
using Trajectory = std::vector<StampedPose>;

/// Pose from TUM's translation + quaternion (qx qy qz qw); the quaternion is normalised, and
/// std::invalid_argument is thrown when its norm is far from 1 (|n - 1| > 0.1) or not finite.
Eigen::Isometry3d pose_from_tum(const double t[3], const double q_xyzw[4]);
/// Inverse of pose_from_tum: writes t and a unit quaternion with qw >= 0.
void pose_to_tum(const Eigen::Isometry3d& T, double t[3], double q_xyzw[4]);

/// Reads a TUM trajectory; '#' comments and blank lines are skipped. Throws std::runtime_error
/// naming the file and line for garbage lines, NaNs or bad quaternions. Result sorted by time.
Trajectory read_trajectory(const std::string& path);
/// read_trajectory from a stream; `name` names it in the errors ("name:line: ...").
Trajectory read_trajectory(std::istream& in, const std::string& name);
/// Writes atomically (temporary file + rename), fixed notation, 6 decimals for stamps and
/// 9 significant digits for poses.
void write_trajectory(const std::string& path, const Trajectory& trajectory);

}  // namespace vscan
