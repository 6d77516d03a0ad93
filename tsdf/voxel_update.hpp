#pragma once
/// @brief Internal to the tsdf module: phase 2 of Volume::integrate, the update of one 8^3 leaf
/// by one frame, scalar or AVX2 (bit-identical).
#include <Eigen/Core>

#include "tsdf/grids.hpp"
#include "tsdf/volume.hpp"

namespace vscan::tsdf {

/// One leaf of each grid at the same origin.
struct LeafTriple {
    FloatLeaf* tsdf = nullptr;
    FloatLeaf* weight = nullptr;
    ColorLeaf* color = nullptr;
    bool is_new = false;  ///< allocated by this frame
};

/// What every leaf update of one frame reads: the images and the camera.
struct FrameData {
    const DepthImage* depth = nullptr;
    const ColorImage* color = nullptr;  ///< empty: no colour update
    Eigen::Matrix3f R_cw;
    Eigen::Vector3f t_cw;
    float fx = 0, fy = 0, cx = 0, cy = 0;
};

/// Whether integrate runs the AVX2 update for this config and image: the CPU has AVX2, the config
/// asks for it, and the image has 2 x 2 pixels at least (as interpolate_depth assumes) and fewer
/// than 2^31 (32-bit gather indices).
[[nodiscard]] bool use_avx2(const VolumeConfig& cfg, const DepthImage& d);

/// Fuses the frame into one leaf (the AVX2 loop when `avx2`, from use_avx2): every voxel centre
/// is projected into the depth image and fused with the projective distance, truncated; its
/// voxels get active with their first update.
void update_leaf(const LeafTriple& leaf, const FrameData& f, const VolumeConfig& cfg, bool avx2);

}  // namespace vscan::tsdf
