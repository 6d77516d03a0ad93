// vscan mesh: mesh a saved map again.
#include <cstdio>
#include <string>

#include "io/mesh_io.hpp"
#include "scanner/mesh_export.hpp"
#include "tools/commands.hpp"
#include "tsdf/volume.hpp"

namespace vscan::cli {

Command add_mesh_command(CLI::App& app) {
    struct Args {
        std::string map, output = "mesh.glb";
        float min_weight = 2.0f;
    };
    auto a = std::make_shared<Args>();
    auto* c = app.add_subcommand("mesh", "Extract a mesh from a saved map (.vdb)");
    c->footer("Example:\n  vscan mesh out/map.vdb -o out/mesh.glb");
    c->add_option("map", a->map, "map.vdb written by vscan scan")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("-o,--output", a->output, "Mesh file: .ply, .glb, .obj or .off")
        ->capture_default_str();
    c->add_option("--min-weight", a->min_weight, "Skip surface observed fewer times")
        ->capture_default_str();
    return {c, [a] {
                const auto volume = tsdf::Volume::load(a->map);
                const tsdf::MeshArrays arrays = volume.extract_mesh_arrays(a->min_weight);
                // .ply and .glb straight from marching cubes' arrays (as vscan scan writes
                // them); .obj and .off through OpenMesh's writers.
                const std::string ext = lowercase_extension(a->output);
                size_t vertices = arrays.positions.size(), faces = arrays.triangles.size();
                if (ext == ".ply") {
                    write_ply(a->output, scanner::mesh_view(arrays));
                } else if (ext == ".glb") {
                    write_glb(a->output, scanner::mesh_view(arrays));
                } else {
                    const TriMesh mesh = tsdf::to_trimesh(arrays);
                    write_mesh(a->output, mesh);
                    vertices = mesh.n_vertices();
                    faces = mesh.n_faces();
                }
                std::printf("%s: %zu vertices, %zu faces (from %zu leaves, voxel %.3f m)\n",
                            a->output.c_str(), vertices, faces, volume.leaf_count(),
                            volume.config().voxel_size);
                return 0;
            }};
}

}  // namespace vscan::cli
