// What scanner/map.hpp defines outside the backends: the backend names, and the base
// checkpoint functions, which refuse.
#include "scanner/map.hpp"

#include <stdexcept>
#include <string>

namespace vscan::scanner {
namespace {

[[noreturn]] void no_checkpoints(MapKind kind) {
    throw std::logic_error(std::string("the ") + map_kind_name(kind) +
                           " map backend does not support checkpoints");
}

}  // namespace

const char* map_kind_name(MapKind kind) { return kind == MapKind::kTsdf ? "tsdf" : "surfels"; }

MapKind parse_map_kind(const std::string& name) {
    if (name == "tsdf") return MapKind::kTsdf;
    if (name == "surfels") return MapKind::kSurfels;
    throw std::invalid_argument("map backend must be tsdf or surfels, got '" + name + "'");
}

void Map::save_state(std::ostream& /*os*/) const { no_checkpoints(kind()); }

void Map::load_state(std::istream& /*is*/) { no_checkpoints(kind()); }

}  // namespace vscan::scanner
