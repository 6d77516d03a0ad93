// vscan: KinectFusion-style scanning on a CPU, and the tools around it.
#include <malloc.h>

#include <cstdio>
#include <exception>
#include <vector>

#include <OpenMesh/Core/System/omstream.hh>

#include "tools/commands.hpp"

int main(int argc, char** argv) {
    // Per-frame images are ~1 MB each: with glibc's defaults every one is a fresh mmap whose
    // pages fault in again (5–7 ms per zeroed 900 KB buffer measured here). Keeping large blocks
    // on the heap halves frame decode time.
    mallopt(M_MMAP_THRESHOLD, 64 << 20);
    mallopt(M_TRIM_THRESHOLD, 256 << 20);
    // OpenMesh reports every non-manifold face it is handed ("complex edge"); marching cubes
    // and mesh readers handle those themselves (duplicated vertices), so the flood is noise.
    omerr().disable();
    CLI::App app{"vscan: depth streams to tracked poses and meshes (OpenVDB TSDF, CPU)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "vscan 0.1.0");
    std::vector<vscan::cli::Command> commands = {
        vscan::cli::add_synth_command(app),      vscan::cli::add_scan_command(app),
        vscan::cli::add_mesh_command(app),       vscan::cli::add_render_command(app),
        vscan::cli::add_eval_command(app),       vscan::cli::add_bench_command(app),
        vscan::cli::add_flow_command(app),       vscan::cli::add_align_command(app),
        vscan::cli::add_deform_command(app),     vscan::cli::add_deform_bench_command(app),
        vscan::cli::add_articulate_command(app), vscan::cli::add_articulate_bench_command(app),
        vscan::cli::add_hand_command(app),       vscan::cli::add_synth_hand_command(app),
        vscan::cli::add_hand_bench_command(app), vscan::cli::add_face_command(app),
        vscan::cli::add_synth_face_command(app), vscan::cli::add_face_bench_command(app),
    };
    CLI11_PARSE(app, argc, argv);
    // Every command's errors end here, named by the command: "vscan align: error: ...".
    for (auto& c : commands) {
        if (!c.app->parsed()) continue;
        try {
            return c.run();
        } catch (const std::exception& e) {
            std::fprintf(stderr, "vscan %s: error: %s\n", c.app->get_name().c_str(), e.what());
            return 1;
        }
    }
    return 1;
}
