// The mesh files of a map export (mesh_export.hpp).
#include "scanner/mesh_export.hpp"

#include <filesystem>

#include "io/mesh_io.hpp"

namespace vscan::scanner {

void write_mesh_files(TriMesh mesh, const MapExportOptions& options, MapExportResult& result) {
    const std::filesystem::path dir(options.output_dir);
    if (options.axis_signs[0] != 1 || options.axis_signs[1] != 1 || options.axis_signs[2] != 1)
        mesh = mirrored(mesh, options.axis_signs);
    result.mesh_vertices = mesh.n_vertices();
    result.mesh_faces = mesh.n_faces();
    write_ply((dir / "mesh.ply").string(), mesh);
    write_glb((dir / "mesh.glb").string(), mesh);
    result.files.insert(result.files.end(), {"mesh.ply", "mesh.glb"});
}

}  // namespace vscan::scanner
