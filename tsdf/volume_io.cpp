// Volume::save / Volume::load: the three grids and the configuration in one .vdb file.
#include "tsdf/volume.hpp"

#include <stdexcept>
#include <string>

#include <openvdb/io/File.h>

#include "tsdf/grids.hpp"

namespace vscan::tsdf {
namespace {

float read_float_meta(const openvdb::MetaMap& meta, const std::string& name, float fallback) {
    if (auto m = meta.getMetadata<openvdb::FloatMetadata>(name)) return m->value();
    if (auto m = meta.getMetadata<openvdb::DoubleMetadata>(name)) return float(m->value());
    return fallback;
}

}  // namespace

ColorGrid::Ptr as_color_grid(const openvdb::GridBase::Ptr& grid) {
    if (auto packed = openvdb::gridPtrCast<ColorGrid>(grid)) return packed;
    const auto old = openvdb::gridPtrCast<openvdb::Vec3fGrid>(grid);
    if (!old) return nullptr;
    // Maps written before the packed colour: the same leaves and active states, each voxel's
    // three floats rounded to the packed code.
    auto tree = std::make_shared<ColorGrid::TreeType>(old->tree(), 0, openvdb::TopologyCopy());
    for (auto leaf = tree->beginLeaf(); leaf; ++leaf) {
        const auto* from = old->tree().probeConstLeaf(leaf->origin());
        if (!from) continue;
        for (openvdb::Index i = 0; i < ColorLeaf::SIZE; ++i) {
            const openvdb::Vec3f& c = from->getValue(i);
            leaf->setValueOnly(i, pack_color(c.x(), c.y(), c.z()));
        }
    }
    auto packed = ColorGrid::create(tree);
    packed->setName(old->getName());
    packed->setTransform(old->transform().copy());
    packed->setGridClass(openvdb::GRID_UNKNOWN);
    return packed;
}

void Volume::save(const std::string& path) const {
    try {
        openvdb::io::File file(path);
        openvdb::MetaMap meta;
        meta.insertMeta("voxel_size", openvdb::FloatMetadata(config_.voxel_size));
        meta.insertMeta("truncation", openvdb::FloatMetadata(config_.truncation));
        meta.insertMeta("max_weight", openvdb::FloatMetadata(config_.max_weight));
        meta.insertMeta("min_depth", openvdb::FloatMetadata(config_.min_depth));
        meta.insertMeta("max_depth", openvdb::FloatMetadata(config_.max_depth));
        meta.insertMeta("weight_falloff", openvdb::BoolMetadata(config_.weight_falloff));
        meta.insertMeta("color_band", openvdb::FloatMetadata(config_.color_band));
        file.write({tsdf, weight, color}, meta);
        file.close();
    } catch (const std::exception& e) {
        throw std::runtime_error("tsdf::Volume::save: cannot write '" + path + "': " + e.what());
    }
}

Volume Volume::load(const std::string& path) {
    initialize_openvdb();
    try {
        openvdb::io::File file(path);
        file.open();
        const openvdb::MetaMap::Ptr meta = file.getMetadata();
        VolumeConfig cfg;
        cfg.voxel_size = read_float_meta(*meta, "voxel_size", cfg.voxel_size);
        cfg.truncation = read_float_meta(*meta, "truncation", cfg.truncation);
        cfg.max_weight = read_float_meta(*meta, "max_weight", cfg.max_weight);
        cfg.min_depth = read_float_meta(*meta, "min_depth", cfg.min_depth);
        cfg.max_depth = read_float_meta(*meta, "max_depth", cfg.max_depth);
        if (auto m = meta->getMetadata<openvdb::BoolMetadata>("weight_falloff")) {
            cfg.weight_falloff = m->value();
        }
        // Maps written before the band read as the default.
        cfg.color_band = read_float_meta(*meta, "color_band", cfg.color_band);
        Volume volume(cfg);
        auto tsdf_grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("tsdf"));
        auto weight_grid = openvdb::gridPtrCast<openvdb::FloatGrid>(file.readGrid("weight"));
        auto color_grid = as_color_grid(file.readGrid("color"));
        file.close();
        if (!tsdf_grid || !weight_grid || !color_grid) {
            throw std::runtime_error("grids tsdf/weight/color missing or of the wrong type");
        }
        volume.tsdf = tsdf_grid;
        volume.weight = weight_grid;
        volume.color = color_grid;
        return volume;
    } catch (const std::exception& e) {
        throw std::runtime_error("tsdf::Volume::load: cannot read '" + path + "': " + e.what());
    }
}

}  // namespace vscan::tsdf
