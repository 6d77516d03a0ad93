#pragma once
/// @brief The mesh files of a map export, the same for every backend: mesh.ply and mesh.glb.
#include "io/mesh.hpp"
#include "scanner/map.hpp"

namespace vscan::scanner {

/// Writes `mesh` (pipeline frame) as mesh.ply and mesh.glb into options.output_dir, mirrored by
/// options.axis_signs where one is not 1, and adds its vertex and face counts and the two file
/// names to `result`.
void write_mesh_files(TriMesh mesh, const MapExportOptions& options, MapExportResult& result);

}  // namespace vscan::scanner
