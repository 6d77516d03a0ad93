// The TSDF volume: its configuration check and grids, and integrate()'s driver, which runs the
// two phases (touched_leaves.cpp: which 8^3 leaves the truncation band crosses;
// voxel_update.cpp: the update of one leaf) and allocates and releases the leaves between them.
// Projective integration after Newcombe et al., "KinectFusion", ISMAR 2011, Sec. 3.3, over the
// leaves of OpenVDB grids (Vizzo et al., "VDBFusion", Sensors 2022). Save/load: volume_io.cpp.
#include "tsdf/volume.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "tsdf/grids.hpp"
#include "tsdf/sampling.hpp"
#include "tsdf/touched_leaves.hpp"
#include "tsdf/voxel_update.hpp"

namespace vscan::tsdf {
namespace {

void validate(const VolumeConfig& c) {
    if (!(c.voxel_size > 0) || !std::isfinite(c.voxel_size)) {
        throw std::invalid_argument("tsdf::VolumeConfig: voxel_size must be > 0, got " +
                                    std::to_string(c.voxel_size));
    }
    if (!(c.truncation >= c.voxel_size) || !std::isfinite(c.truncation)) {
        throw std::invalid_argument("tsdf::VolumeConfig: truncation must be >= voxel_size, got " +
                                    std::to_string(c.truncation));
    }
    if (!(c.max_weight >= 1)) {
        throw std::invalid_argument("tsdf::VolumeConfig: max_weight must be >= 1, got " +
                                    std::to_string(c.max_weight));
    }
    if (!(c.min_depth >= 0) || !(c.max_depth > c.min_depth)) {
        throw std::invalid_argument("tsdf::VolumeConfig: need 0 <= min_depth < max_depth, got " +
                                    std::to_string(c.min_depth) + ", " +
                                    std::to_string(c.max_depth));
    }
}

}  // namespace

Volume::Volume(const VolumeConfig& config) : config_(config) {
    validate(config_);
    initialize_openvdb();
    tsdf = make_grid<openvdb::FloatGrid>("tsdf", config_.voxel_size, config_.truncation);
    weight = make_grid<openvdb::FloatGrid>("weight", config_.voxel_size, 0.0f);
    color = make_grid<ColorGrid>("color", config_.voxel_size, 0);
}

IntegrateStats Volume::integrate(const DepthImage& depth, const ColorImage& color_image,
                                 const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                                 bool allocate) {
    if (depth.empty()) return {};
    if (!K.is_valid()) throw std::invalid_argument("tsdf::Volume::integrate: invalid intrinsics");
    if (!color_image.empty() &&
        (color_image.width != depth.width || color_image.height != depth.height)) {
        throw std::invalid_argument(
            "tsdf::Volume::integrate: colour image is " + std::to_string(color_image.width) + "x" +
            std::to_string(color_image.height) + ", depth is " + std::to_string(depth.width) + "x" +
            std::to_string(depth.height));
    }
    const Eigen::Isometry3f T_wc = T_world_camera.cast<float>();
    const std::vector<openvdb::Coord> origins = touched_leaves(depth, K, T_wc, config_);

    // Allocation is single-threaded: OpenVDB's tree is not safe for concurrent topology edits.
    std::vector<LeafTriple> leaves;
    leaves.reserve(origins.size());
    {
        auto ta = tsdf->getUnsafeAccessor();
        auto wa = weight->getUnsafeAccessor();
        auto ca = color->getUnsafeAccessor();
        for (const openvdb::Coord& o : origins) {
            LeafTriple leaf;
            leaf.is_new = ta.probeLeaf(o) == nullptr;
            if (leaf.is_new && !allocate) continue;
            leaf.tsdf = ta.touchLeaf(o);
            leaf.weight = wa.touchLeaf(o);
            leaf.color = ca.touchLeaf(o);
            leaves.push_back(leaf);
        }
    }

    const Eigen::Isometry3f T_cw = T_wc.inverse();
    FrameData frame;
    frame.depth = &depth;
    frame.color = &color_image;
    frame.R_cw = T_cw.linear();
    frame.t_cw = T_cw.translation();
    frame.fx = float(K.fx);
    frame.fy = float(K.fy);
    frame.cx = float(K.cx);
    frame.cy = float(K.cy);
    const bool avx2 = use_avx2(config_, depth);  // once a frame, not per leaf
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.size(), 4), [&](const auto& r) {
        for (size_t i = r.begin(); i != r.end(); ++i) {
            update_leaf(leaves[i], frame, config_, avx2);
        }
    });

    // A new leaf in which no voxel got a measurement (the band clipped a corner of it at the
    // image border or a depth edge) holds nothing: give it back, so that empty leaves never
    // slow the raycaster down.
    IntegrateStats stats;
    stats.leaves_touched = leaves.size();
    for (const LeafTriple& leaf : leaves) {
        if (!leaf.is_new) continue;
        if (leaf.tsdf->isEmpty()) {
            const openvdb::Coord o = leaf.tsdf->origin();
            tsdf->tree().addTile(0, o, tsdf->background(), false);
            weight->tree().addTile(0, o, weight->background(), false);
            color->tree().addTile(0, o, color->background(), false);
            --stats.leaves_touched;
        } else {
            ++stats.leaves_new;
        }
    }
    return stats;
}

bool Volume::sample(const Eigen::Vector3f& p_world, float& sdf) const {
    FloatSampler sampler(*tsdf);
    return sampler.trilinear(p_world / config_.voxel_size, sdf);
}

Volume Volume::clone() const {
    Volume copy(config_);
    copy.tsdf = tsdf->deepCopy();
    copy.weight = weight->deepCopy();
    copy.color = color->deepCopy();
    return copy;
}

size_t Volume::leaf_count() const { return tsdf->tree().leafCount(); }

size_t Volume::memory_bytes() const {
    return size_t(tsdf->memUsage() + weight->memUsage() + color->memUsage());
}

}  // namespace vscan::tsdf
