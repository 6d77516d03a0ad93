#include "scanner/tsdf_map.hpp"

#include <algorithm>
#include <filesystem>
#include <istream>
#include <ostream>
#include <stdexcept>

#include <openvdb/io/Stream.h>

#include "io/file_util.hpp"
#include "scanner/mesh_export.hpp"

namespace vscan::scanner {

TsdfMap::TsdfMap(const tsdf::VolumeConfig& volume, const raycast::RaycastConfig& raycast)
    : volume_(volume), raycast_(raycast) {}

void TsdfMap::integrate(const Frame& frame, const FramePyramid& pyramid, const Intrinsics& K,
                        const Eigen::Isometry3d& T_world_camera) {
    // The raw depth: projective TSDF integration does its own averaging over frames.
    volume_.integrate(frame.depth, frame.color, K, T_world_camera, growth_);
    // The pyramid's depth at the prediction's level, for the raycast at this pose.
    const size_t level = size_t(std::max(0, raycast_.level));
    has_fused_depth_ = level < pyramid.levels.size() && !pyramid.levels[level].depth.empty();
    if (has_fused_depth_) fused_depth_ = pyramid.levels[level].depth;
}

void TsdfMap::predict(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                      raycast::Prediction& out) {
    // In place: each pixel starts its ray from its own previous depth, and the images are
    // reused rather than allocated every frame.
    const Intrinsics K_level = K.level(raycast_.level);
    const bool fused = has_fused_depth_ && fused_depth_.width == K_level.width &&
                       fused_depth_.height == K_level.height;
    raycast::raycast_into(volume_, K, T_world_camera, raycast_, out.depth.empty() ? nullptr : &out,
                          out, fused ? &fused_depth_ : nullptr);
    has_fused_depth_ = false;
}

MapExportResult TsdfMap::export_to(const MapExportOptions& options) const {
    MapExportResult r;
    if (options.write_mesh)
        write_mesh_files(volume_.extract_mesh_arrays(options.mesh_min_weight), options, r);
    if (options.write_map) {
        write_atomically((std::filesystem::path(options.output_dir) / "map.vdb").string(),
                         [&](const std::string& tmp) { volume_.save(tmp); });
        r.files.push_back("map.vdb");
    }
    return r;
}

void TsdfMap::save_state(std::ostream& os) const {
    openvdb::GridPtrVec grids{volume_.tsdf, volume_.weight, volume_.color};
    openvdb::io::Stream stream(os);
    stream.write(grids);
    if (!os) throw std::runtime_error("TsdfMap::save_state: write failed");
}

void TsdfMap::load_state(std::istream& is) {
    openvdb::GridPtrVecPtr grids;
    try {
        openvdb::io::Stream stream(is);
        grids = stream.getGrids();
    } catch (const std::exception& e) {
        throw std::runtime_error(std::string("TSDF map state unreadable: ") + e.what());
    }
    openvdb::FloatGrid::Ptr tsdf, weight;
    tsdf::ColorGrid::Ptr color;
    for (const auto& g : *grids) {
        if (g->getName() == "tsdf") tsdf = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (g->getName() == "weight") weight = openvdb::gridPtrCast<openvdb::FloatGrid>(g);
        if (g->getName() == "color") color = tsdf::as_color_grid(g);
    }
    if (!tsdf || !weight || !color)
        throw std::runtime_error("TSDF map state lacks the tsdf / weight / color grids");
    volume_.tsdf = tsdf;
    volume_.weight = weight;
    volume_.color = color;
}

MapStatistics TsdfMap::statistics() const {
    return {"tsdf", "leaves", volume_.leaf_count(), volume_.memory_bytes()};
}

}  // namespace vscan::scanner
