// vscan synth: write the built-in synthetic RGB-D sequence (procedural room, Embree renderer).
#include <chrono>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

#include "datasets/synth.hpp"
#include "io/camera.hpp"
#include "tools/commands.hpp"

namespace vscan::cli {

Command add_synth_command(CLI::App& app) {
    struct Args {
        std::string directory, camera = "tum-fr1";
        int frames = 300;
        uint32_t seed = 1;
        double speed = 0.3;
        bool no_noise = false, quiet = false;
    };
    auto a = std::make_shared<Args>();
    auto* c = app.add_subcommand(
        "synth",
        "Write the built-in synthetic RGB-D sequence (TUM layout) with exact ground truth");
    c->description(
        "Renders a procedural furnished room (seeded: layout, furniture, textures) along a\n"
        "hand-held-like camera path with Kinect-like depth noise, and writes a TUM-format\n"
        "sequence: rgb/ and depth/ (16-bit PNG, 5000 per metre), rgb.txt, depth.txt,\n"
        "groundtruth.txt (camera-to-world), gt_mesh.ply (ground-truth surface, albedo colours)\n"
        "and synth.json (the settings). Frame k is stamped 1700000000 + k / 30 s.");
    c->footer(
        "Examples:\n"
        "  vscan synth synth_default                       # 300 frames, seed 1\n"
        "  vscan synth synth_s7 --frames 900 --seed 7       # a full loop round the room\n"
        "  vscan synth synth_clean --no-noise              # exact depth and colour");
    c->add_option("directory", a->directory, "Output directory (created if missing)")->required();
    c->add_option("-n,--frames", a->frames, "Number of frames (30 per second)")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000000));
    c->add_option("-s,--seed", a->seed, "Seed of the room layout, path and noise")
        ->capture_default_str();
    c->add_option("--speed", a->speed, "Mean camera speed, m/s")
        ->capture_default_str()
        ->check(CLI::Range(0.01, 1.5));
    c->add_option("--camera", a->camera, "Intrinsics preset: " + camera_preset_names())
        ->capture_default_str();
    c->add_flag("--no-noise", a->no_noise,
                "Exact depth and colour: no sensor noise, dropouts or shadows (range 0.4-4.5 m)");
    c->add_flag("-q,--quiet", a->quiet, "No progress on stderr");
    return {
        c, [a] {
            datasets::SynthConfig config;
            config.frames = a->frames;
            config.seed = a->seed;
            config.speed = a->speed;
            config.noise.enabled = !a->no_noise;
            const auto K = camera_preset(a->camera);
            if (!K)
                throw std::invalid_argument("unknown camera preset '" + a->camera +
                                            "' (known: " + camera_preset_names() + ")");
            if (K->axis_signs() != Eigen::Vector3d::Ones())
                throw std::invalid_argument("camera preset '" + a->camera +
                                            "' states a negative focal length; vscan synth renders "
                                            "upright pinhole cameras only (use e.g. tum-fr1)");
            config.K = *K;
            const auto start = std::chrono::steady_clock::now();
            std::function<void(int, int)> progress;
            if (!a->quiet) {
                std::fprintf(stderr, "synth: building the room (seed %u)...\n", a->seed);
                progress = [start](int done, int total) {
                    const double s =
                        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
                            .count();
                    std::fprintf(stderr, "\rsynth: frame %d/%d  %5.1f frames/s ", done, total,
                                 done / std::max(s, 1e-9));
                    std::fflush(stderr);
                };
            }
            const auto s = datasets::write_synthetic_sequence(a->directory, config, progress);
            if (!a->quiet) std::fprintf(stderr, "\n");
            std::printf(
                "%s: %d frames (%.1f s of camera time), path %.2f m, %zu triangles, "
                "%.1f %% pixels with depth, written in %.1f s\n",
                a->directory.c_str(), s.frames, s.duration, s.path_length, s.triangles,
                100.0 * s.valid_fraction, s.seconds);
            return 0;
        }};
}

}  // namespace vscan::cli
