// vscan mesh: mesh a saved map again.
#include <cstdio>

#include "io/mesh_io.hpp"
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
                const TriMesh mesh = volume.extract_mesh(a->min_weight);
                write_mesh(a->output, mesh);
                std::printf("%s: %zu vertices, %zu faces (from %zu leaves, voxel %.3f m)\n",
                            a->output.c_str(), size_t(mesh.n_vertices()), size_t(mesh.n_faces()),
                            volume.leaf_count(), volume.config().voxel_size);
                return 0;
            }};
}

}  // namespace vscan::cli
