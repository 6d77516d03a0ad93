#pragma once
/// @brief Internal to io/ (mesh_io.cpp: PLY, OBJ, OFF and the dispatch by extension; gltf_io.cpp:
/// .glb): what the mesh formats share. Not part of the public contract.
#include <cstdint>
#include <string>
#include <vector>

#include "io/mesh.hpp"
#include "io/mesh_io.hpp"

namespace vscan::io_detail {

/// Colour given to vertices of a file that has none (a neutral light grey).
inline const OpenMesh::Vec3uc kDefaultColor(200, 200, 200);

/// The mesh as flat arrays, skipping elements marked deleted (a mesh edited without
/// garbage_collection() still holds them), so every writer sees the same compact indexing.
/// Vertices keep their order; a mesh without normals gets zero ones, without colours
/// kDefaultColor.
struct FlatMesh {
    std::vector<float> positions, normals;  // 3 per vertex
    std::vector<uint8_t> colors;            // 3 per vertex
    std::vector<uint32_t> indices;          // 3 per triangle
    [[nodiscard]] size_t vertex_count() const { return positions.size() / 3; }
};

FlatMesh flatten(const TriMesh& mesh);
/// The writers' view of a flattened mesh (valid while `flat` lives).
inline MeshView view_of(const FlatMesh& flat) {
    return {flat.positions.data(), flat.normals.data(), flat.colors.data(),
            flat.indices.data(),   flat.vertex_count(), flat.indices.size() / 3};
}

/// Reads the first mesh of a .glb (as written by write_glb; node transforms are ignored).
TriMesh read_glb(const std::string& path);

}  // namespace vscan::io_detail
