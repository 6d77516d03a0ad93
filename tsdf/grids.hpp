#pragma once
/// @brief Internal to the tsdf module: OpenVDB's one-time set-up and the volume's grid and leaf
/// types, shared by volume.cpp, volume_io.cpp and the two phases of integration.
#include <mutex>
#include <string>

#include <openvdb/openvdb.h>

#include "tsdf/volume.hpp"

namespace vscan::tsdf {

using FloatLeaf = openvdb::FloatTree::LeafNodeType;
using ColorLeaf = ColorGrid::TreeType::LeafNodeType;
constexpr int kLeafDim = 8;  // FloatTree leaves are 8^3 voxels

/// openvdb::initialize() once per process: it registers the grid types that files name.
inline void initialize_openvdb() {
    static std::once_flag once;
    std::call_once(once, [] { openvdb::initialize(); });
}

/// An empty grid of the volume: named, with voxel_size as its linear transform.
template <class GridT>
typename GridT::Ptr make_grid(const std::string& name, float voxel_size,
                              const typename GridT::ValueType& background) {
    auto grid = GridT::create(background);
    grid->setName(name);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel_size));
    grid->setGridClass(openvdb::GRID_UNKNOWN);
    return grid;
}

/// Whether integration uses a pixel of depth d: inside [min_depth, max_depth] (false for NaN).
inline bool depth_in_range(float d, const VolumeConfig& c) {
    return d >= c.min_depth && d <= c.max_depth;
}

}  // namespace vscan::tsdf
