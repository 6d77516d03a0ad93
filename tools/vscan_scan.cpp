// vscan scan: a recorded TUM-format RGB-D sequence → trajectory, mesh, map and report.
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "datasets/evaluate.hpp"
#include "io/camera.hpp"
#include "io/file_util.hpp"
#include "scanner/scan.hpp"
#include "tools/camera_options.hpp"
#include "tools/commands.hpp"
#include "tools/progress.hpp"
#include "tools/thread_options.hpp"

namespace vscan::cli {
namespace {

struct ScanArgs {
    std::string sequence, output = "out";
    CameraArgs cam;
    int first = 0, frames = -1, threads = 0;
    bool quiet = false, no_map = false, no_recovery = false;
    std::string map = "tsdf";
    std::string resume;  ///< output directory of the scan to continue
    scanner::ScanConfig config;
    scanner::ScanOptions options;
};

/// Exit codes of an interrupted scan: outputs written for the frames done / aborted at once.
constexpr int kExitInterrupted = 130;
constexpr int kExitAborted = 131;

std::atomic<bool> g_stop{false};

// First SIGINT / SIGTERM: finish the current frame, then write every output. Second: abort at
// once, unlinking any output being written so no partial file stays behind.
extern "C" void on_signal(int) {
    if (!g_stop.exchange(true)) {
        const char msg[] =
            "\nvscan: interrupted: finishing the frame and writing outputs "
            "(signal again to abort)\n";
        (void)!::write(2, msg, sizeof msg - 1);
        return;
    }
    vscan::remove_pending_temporaries();
    ::_exit(kExitAborted);
}

std::string progress_text(const scanner::FrameResult& r, size_t done, size_t total, double seconds,
                          size_t lost) {
    const int width = 30;
    const int filled = total ? int(double(width) * double(done) / double(total)) : 0;
    std::string bar(size_t(filled), '=');
    bar.resize(size_t(width), ' ');
    char line[200];
    std::snprintf(line, sizeof line, "[%s] %zu/%zu  %5.1f fps  %s  lost %zu   ", bar.c_str(), done,
                  total, seconds > 0 ? double(done) / seconds : 0.0,
                  r.tracked ? "tracking" : "LOST    ", lost);
    return line;
}

int run_scan(ScanArgs& a) {
    const auto threads = limit_threads(a.threads);

    SequenceOptions so;
    a.cam.apply(so);
    so.first_frame = a.first;
    so.max_frames = a.frames;
    const TumSequence sequence(a.sequence, so);
    if (!a.resume.empty()) {
        a.options.resume = true;
        a.output = a.resume;
    }
    a.options.output_dir = a.output;
    ProgressLine bar;  // a warning starts on a fresh line, not after the progress bar
    a.options.on_warning = [&](const std::string& w) {
        bar.break_line();
        std::fprintf(stderr, "warning: %s\n", w.c_str());
    };
    a.options.write_map = !a.no_map;
    a.config.recovery.enabled = !a.no_recovery;
    a.config.map = scanner::parse_map_kind(a.map);
    a.options.stop = &g_stop;
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);

    const auto& K = sequence.intrinsics();
    std::fprintf(stderr,
                 "vscan scan: %s\n  %zu frames, camera %s (fx %.1f fy %.1f cx %.1f cy %.1f), "
                 "voxel %.3f m, truncation %.3f m\n",
                 a.sequence.c_str(), sequence.size(), sequence.camera_name().c_str(), K.fx, K.fy,
                 K.cx, K.cy, a.config.volume.voxel_size, a.config.volume.truncation);

    const auto t0 = std::chrono::steady_clock::now();
    size_t lost = 0;
    scanner::ProgressFn progress;
    if (!a.quiet)
        progress = [&](const scanner::FrameResult& r, size_t done, size_t total) {
            if (!r.tracked) ++lost;
            const double s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            bar.show(progress_text(r, done, total, s, lost), done == total);
        };
    const auto s = scanner::scan_sequence(sequence, a.config, a.options, progress);
    bar.break_line();

    if (!s.warnings.empty())
        std::fprintf(stderr, "%zu warning(s), listed in %s/report.json\n", s.warnings.size(),
                     a.output.c_str());
    if (s.resumed_at) std::printf("resumed     from the checkpoint at frame %zu\n", s.resumed_at);
    std::printf("frames      %zu (tracked %zu, lost %zu, skipped %zu)\n", s.frames,
                s.frames_tracked, s.frames_lost, s.frames_skipped);
    std::printf("speed       %.1f fps (%.2f s)\n", s.fps, s.seconds);
    std::printf("stages      ");
    for (int k = 0; k < scanner::kStageCount; ++k)
        std::printf("%s %.1f ms%s", scanner::kStageNames[k], s.mean_ms[k],
                    k + 1 < scanner::kStageCount ? ", " : "\n");
    if (a.config.map == scanner::MapKind::kTsdf)
        std::printf("map         tsdf, %zu leaves, %.1f MiB; mesh %zu vertices, %zu faces\n",
                    s.map_leaves, s.map_mb, s.mesh_vertices, s.mesh_faces);
    else
        std::printf("map         surfels, %zu surfels, %.1f MiB; mesh %zu vertices, %zu faces\n",
                    s.map_surfels, s.map_mb, s.mesh_vertices, s.mesh_faces);
    if (s.growth_stopped_at_frame >= 0)
        std::printf("map limit   %.0f MiB reached at frame %d: the map stopped growing there\n",
                    a.options.max_map_mb, s.growth_stopped_at_frame);
    if (s.checkpoints_written)
        std::printf("checkpoints %zu written to %s/%s (%.0f ms each)\n", s.checkpoints_written,
                    a.output.c_str(), scanner::kCheckpointFile, s.checkpoint_ms);
    std::printf("peak memory %.0f MiB (%.0f MiB before the mesh export)\n", s.peak_rss_mb,
                s.peak_rss_scan_mb);
    if (!sequence.groundtruth().empty()) {
        try {
            const Trajectory est =
                read_trajectory((std::filesystem::path(a.output) / "trajectory.txt").string());
            const auto ate = eval::compute_ate(sequence.groundtruth(), est);
            std::printf("ATE         rmse %.4f m, mean %.4f m, max %.4f m over %zu poses\n",
                        ate.error.rmse, ate.error.mean, ate.error.max, ate.error.count);
        } catch (const std::exception& e) {
            std::printf("ATE         not computed: %s\n", e.what());
        }
    } else if (s.frames_tracked > 10) {
        // No ground truth: the one check left is how well the poses lay the depth on itself.
        std::printf(
            "accuracy    no groundtruth.txt; score the poses against the depth with\n"
            "            vscan eval --sequence %s --est %s/trajectory.txt%s\n",
            a.sequence.c_str(), a.output.c_str(), a.cam.command_line().c_str());
    }
    const char* map_files = !a.options.write_map ? ""
                            : a.config.map == scanner::MapKind::kTsdf
                                ? "map.vdb, "
                                : "surfels.ply, surfels.glb, ";
    std::printf("outputs     %s/{trajectory.txt, mesh.ply, mesh.glb, %sreport.json}\n",
                a.output.c_str(), map_files);
    if (s.interrupted) {
        std::printf(
            "interrupted after %zu of %zu frames; outputs cover the frames done; continue "
            "with the same arguments and --resume %s\n",
            s.per_frame.size() + s.frames_skipped, s.frames, a.output.c_str());
        return kExitInterrupted;
    }
    return 0;
}

}  // namespace

Command add_scan_command(CLI::App& app) {
    auto a = std::make_shared<ScanArgs>();
    auto* c = app.add_subcommand("scan", "Track and fuse a TUM-format RGB-D sequence");
    c->footer(
        "Example:\n  vscan scan rgbd_dataset_freiburg1_desk -o out\n"
        "  vscan scan 7scenes_redkitchen --camera 7scenes --depth-scale 1000 --frames 300 -o out\n"
        "  vscan scan synth_default --map surfels -o out_surfels\n"
        "  vscan scan synth_default -o out --checkpoint-every 100   # Ctrl-C, then:\n"
        "  vscan scan synth_default --resume out");
    c->add_option("sequence", a->sequence,
                  "Sequence directory (rgb.txt + depth.txt, or associations.txt)")
        ->required()
        ->check(CLI::ExistingDirectory);
    auto* output = c->add_option("-o,--output", a->output,
                                 "Output directory (created when missing; an earlier run's "
                                 "results there are replaced)")
                       ->capture_default_str();
    add_camera_options(c, a->cam);
    c->add_option("--voxel", a->config.volume.voxel_size, "Voxel size, metres")
        ->capture_default_str()
        ->check(CLI::Range(0.001, 0.5));
    c->add_option("--trunc", a->config.volume.truncation, "TSDF truncation, metres")
        ->capture_default_str()
        ->check(CLI::Range(0.002, 2.0));
    c->add_option("--max-depth", a->config.max_depth, "Ignore depth beyond, metres")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--first", a->first, "First frame to use")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--frames", a->frames, "Number of frames (default: all)");
    add_threads_option(c, a->threads);
    c->add_option("--mesh-min-weight", a->options.mesh_min_weight,
                  "Marching cubes skips surface observed fewer times")
        ->capture_default_str();
    c->add_option("--color-weight", a->config.icp.color_weight,
                  "Relative weight of the photometric term in tracking, balanced per frame by "
                  "each term's residual variance (0: geometry only; off where colour is not "
                  "registered to depth, as with --camera 7scenes)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--frame-color-weight", a->config.icp.frame_color_weight,
                  "Relative weight of the second photometric term, against the previous frame's "
                  "luma instead of the model's colour (balanced the same way; on only with "
                  "--color-weight above 0)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--noise-weighting", a->config.icp.noise_weighting,
                  "Down-weight far (noisier) depth in tracking: 0 off, 1 inverse variance of the "
                  "Kinect noise model")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 2.0));
    c->add_option("--rolling-shutter", a->config.rolling_shutter_ms,
                  "The depth camera's rolling-shutter readout, ms from its first row to its last "
                  "(0: global shutter): tracking moves each row to the middle row's pose at the "
                  "frame's velocity")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1000.0));
    c->add_option("--prediction-level", a->config.raycast.level,
                  "Raycast the model at this pyramid level (0 full resolution, 1 half); "
                  "tracking runs at level 1 and coarser whatever the level")
        ->capture_default_str()
        ->check(CLI::Range(0, 2));
    c->add_flag("--no-recovery", a->no_recovery,
                "Do not retry lost frames with a wider search from the last good pose");
    c->add_option("--map", a->map,
                  "Map backend: tsdf (OpenVDB volume) or surfels (point-based fusion, "
                  "docs/SURFELS.md)")
        ->capture_default_str()
        ->check(CLI::IsMember({"tsdf", "surfels"}));
    c->add_flag("--no-map", a->no_map,
                "Do not write the map's native files (map.vdb, or surfels.ply + surfels.glb)");
    c->add_option("--checkpoint-every", a->options.checkpoint_every,
                  "Save the map and tracking state to OUT/checkpoint.vscan every N frames "
                  "(0: only when interrupted)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--resume", a->resume,
                  "Continue the interrupted scan in this output directory from its checkpoint "
                  "(give the same sequence and settings; implies -o)")
        ->check(CLI::ExistingDirectory)
        ->excludes(output);
    c->add_option("--max-memory", a->options.max_map_mb,
                  "Bound on the map's memory, MiB: beyond it the map stops growing, with a "
                  "warning (0: no bound)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_flag("-q,--quiet", a->quiet, "No progress bar");
    return {c, [a] { return run_scan(*a); }};
}

}  // namespace vscan::cli
