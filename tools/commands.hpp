#pragma once
/// @brief Each `vscan` subcommand lives in its own tools/vscan_<name>.cpp and registers itself
/// here; main() only dispatches. Executables are thin: parse options, call the library, print.
#include <functional>

#include <CLI/CLI.hpp>

namespace vscan::cli {

/// Adds a subcommand to `app`; the returned function runs it after parsing and returns the
/// process exit code.
using Runner = std::function<int()>;
struct Command {
    CLI::App* app = nullptr;
    Runner run;
};

Command add_scan_command(CLI::App& app);
Command add_mesh_command(CLI::App& app);
Command add_synth_command(CLI::App& app);
Command add_render_command(CLI::App& app);
Command add_eval_command(CLI::App& app);
Command add_bench_command(CLI::App& app);
Command add_flow_command(CLI::App& app);
Command add_align_command(CLI::App& app);
Command add_deform_command(CLI::App& app);
Command add_deform_bench_command(CLI::App& app);
Command add_articulate_command(CLI::App& app);
Command add_articulate_bench_command(CLI::App& app);
Command add_hand_command(CLI::App& app);
Command add_synth_hand_command(CLI::App& app);
Command add_hand_bench_command(CLI::App& app);
Command add_face_command(CLI::App& app);
Command add_synth_face_command(CLI::App& app);
Command add_face_bench_command(CLI::App& app);

}  // namespace vscan::cli
