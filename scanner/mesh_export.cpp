// The mesh files of a map export (mesh_export.hpp).
#include "scanner/mesh_export.hpp"

#include <filesystem>
#include <utility>

namespace vscan::scanner {

MeshView mesh_view(const tsdf::MeshArrays& mesh) {
    static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float) && sizeof(Rgb8) == 3 &&
                      sizeof(Eigen::Vector3i) == 3 * sizeof(uint32_t),
                  "the arrays must be flat for the writers' view");
    return {mesh.positions.empty() ? nullptr : mesh.positions.data()->data(),
            mesh.normals.empty() ? nullptr : mesh.normals.data()->data(),
            mesh.colors.empty() ? nullptr : mesh.colors.data()->data(),
            mesh.triangles.empty()
                ? nullptr
                : reinterpret_cast<const uint32_t*>(mesh.triangles.data()->data()),
            mesh.positions.size(),
            mesh.triangles.size()};
}

void write_mesh_files(tsdf::MeshArrays mesh, const MapExportOptions& options,
                      MapExportResult& result) {
    const std::filesystem::path dir(options.output_dir);
    const auto& s = options.axis_signs;
    if (s[0] != 1 || s[1] != 1 || s[2] != 1) {
        const Eigen::Vector3f signs(s[0], s[1], s[2]);
        for (auto& p : mesh.positions) p = p.cwiseProduct(signs);
        for (auto& n : mesh.normals) n = n.cwiseProduct(signs);
        // A reflection turns the faces inside out: reverse the winding so that they still face
        // the way their normals do.
        if (s[0] * s[1] * s[2] < 0)
            for (auto& t : mesh.triangles) std::swap(t[1], t[2]);
    }
    const MeshView view = mesh_view(mesh);
    result.mesh_vertices = view.vertices;
    result.mesh_faces = view.triangles;
    write_ply((dir / "mesh.ply").string(), view);
    write_glb((dir / "mesh.glb").string(), view);
    result.files.insert(result.files.end(), {"mesh.ply", "mesh.glb"});
}

}  // namespace vscan::scanner
