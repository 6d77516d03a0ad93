#pragma once
/// @brief Files of the hand tracker: recorded postures (fingerfist.mat's layout), poses.csv and
/// joints.csv (ours, with a header row), and hand masks (8-bit PNG).
#include <string>
#include <vector>

#include "io/image.hpp"
#include "trackers/hand/hand_model.hpp"

namespace vscan::hand {

using Posture = Eigen::Matrix<double, kPoseDim, 1>;

/// Postures, one a line, 26 whitespace-separated numbers (htrack's fingerfist.mat, which is
/// text despite its name: translation in calibration millimetres, rotation about x, y, z in
/// radians, then abduction and three flexions per finger, thumb to pinky). Throws
/// std::runtime_error naming the file and line of a malformed row.
[[nodiscard]] std::vector<Posture> read_postures(const std::string& path);

struct PoseTrack {
    std::vector<double> timestamps;
    std::vector<HandPose> poses;
};
/// poses.csv: `timestamp,tx,...,pinky_flexion3` (parameter_names()), one row per frame.
void write_poses_csv(const std::string& path, const PoseTrack& track);
[[nodiscard]] PoseTrack read_poses_csv(const std::string& path);

struct JointTrack {
    std::vector<double> timestamps;
    std::vector<std::vector<Eigen::Vector3d>> joints;  ///< per frame, kJointCount
};
/// joints.csv: `timestamp,wrist_x,wrist_y,wrist_z,...` (joint_names()), metres, camera frame.
void write_joints_csv(const std::string& path, const JointTrack& track);
/// Throws std::runtime_error naming the file and line on a malformed row.
[[nodiscard]] JointTrack read_joints_csv(const std::string& path);

/// An 8-bit single-channel PNG (non-zero = hand). Throws std::runtime_error naming the file.
[[nodiscard]] Image<uint8_t> read_mask(const std::string& path);
void write_mask(const std::string& path, const Image<uint8_t>& mask);

}  // namespace vscan::hand
