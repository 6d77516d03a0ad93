#pragma once
/// @brief A voxel's colour in 32 bits: RGB at 10 bits a channel in fixed point with 2
/// fractional bits (0 ... 1020 is 0 ... 255 in quarter levels), red in the low bits, the top
/// two bits zero. A third of the 12 bytes of three floats: the colour grid was 60 % of the
/// map's memory and of the bytes the integration and the raycast move per voxel.
///
/// The running average of Volume::integrate is computed in float and stored rounded to the
/// quarter level. An observation then moves a channel only when it differs from the average
/// by more than w / 8 levels at accumulated weight w: the colour settles on the average of its
/// first observations (within 1.3 levels at w 10, 16 levels at the cap of 128) and keeps it,
/// as the 8-bit colour of InfiniTAM's voxels does, where a float average would keep drifting
/// with every frame's exposure.
#include <algorithm>
#include <cstdint>

#include <openvdb/openvdb.h>
#include <Eigen/Core>

namespace vscan::tsdf {

using ColorGrid = openvdb::Int32Grid;
using ColorAccessor = ColorGrid::ConstUnsafeAccessor;

constexpr float kColorSteps = 4.0f;  ///< code units per grey level
constexpr int32_t kColorMax = 1020;  ///< 255 levels

/// One channel's code: round(c * 4), clamped to [0, 1020] (NaN gives 0).
[[nodiscard]] inline int32_t color_channel_code(float c) {
    const float x = c * kColorSteps + 0.5f;
    if (!(x > 0.0f)) return 0;
    return std::min(int32_t(x), kColorMax);
}

[[nodiscard]] inline int32_t pack_color(float r, float g, float b) {
    return color_channel_code(r) | (color_channel_code(g) << 10) | (color_channel_code(b) << 20);
}

/// Channel k (0 red, 1 green, 2 blue) of a packed colour, in grey levels.
[[nodiscard]] inline float color_channel(int32_t code, int k) {
    return float((code >> (10 * k)) & 1023) * (1.0f / kColorSteps);
}

[[nodiscard]] inline Eigen::Vector3f unpack_color(int32_t code) {
    return {color_channel(code, 0), color_channel(code, 1), color_channel(code, 2)};
}

/// The colour grid of a map read from a file or a checkpoint: the packed grid as it is, or the
/// Vec3f grid of maps written before the packed colour (converted, same topology and states).
/// Null when `grid` is neither.
[[nodiscard]] ColorGrid::Ptr as_color_grid(const openvdb::GridBase::Ptr& grid);

}  // namespace vscan::tsdf
