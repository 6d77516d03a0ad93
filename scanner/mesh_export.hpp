#pragma once
/// @brief The mesh files of a map export, the same for every backend: mesh.ply and mesh.glb.
#include "io/mesh_io.hpp"
#include "scanner/map.hpp"
#include "tsdf/volume.hpp"

namespace vscan::scanner {

/// The arrays as the writers' flat view (valid while `mesh` lives and is not resized).
[[nodiscard]] MeshView mesh_view(const tsdf::MeshArrays& mesh);

/// Writes `mesh` (pipeline frame; marching cubes' arrays, taken over and freed when done) as
/// mesh.ply and mesh.glb into options.output_dir, mirrored by options.axis_signs where one is
/// not 1, and adds its vertex and face counts and the two file names to `result`. The files are
/// written from the arrays themselves: the export costs the arrays and the glTF buffer, no
/// half-edge mesh.
void write_mesh_files(tsdf::MeshArrays mesh, const MapExportOptions& options,
                      MapExportResult& result);

}  // namespace vscan::scanner
