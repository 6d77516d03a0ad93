#pragma once
/// @brief Internal to the tsdf module: phase 1 of Volume::integrate, the 8^3 leaves that one
/// depth frame's truncation band touches.
#include <vector>

#include <openvdb/openvdb.h>
#include <Eigen/Geometry>

#include "tsdf/volume.hpp"

namespace vscan::tsdf {

/// Origins of the leaves that the band [d - truncation, d + truncation] of each valid pixel's
/// ray crosses (every one of them: exact, by 3D DDA), sorted as Coord's operator< and unique.
[[nodiscard]] std::vector<openvdb::Coord> touched_leaves(const DepthImage& depth,
                                                         const Intrinsics& K,
                                                         const Eigen::Isometry3f& T_wc,
                                                         const VolumeConfig& cfg);

}  // namespace vscan::tsdf
