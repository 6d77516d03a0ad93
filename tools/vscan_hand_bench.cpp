// vscan hand-bench: the hand tracker on synthetic sequences rendered in memory (the built-in
// hand posed by windows of recorded postures, or by the built-in motion), scored against the
// exact joints: joint error, E3D, E2D, re-initialisations, frames per second.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "tools/commands.hpp"
#include "tools/thread_options.hpp"
#include "trackers/hand/hand_io.hpp"
#include "trackers/hand/synth_hand.hpp"
#include "trackers/hand/tracker.hpp"

namespace vscan::cli {
namespace {

struct HandBenchArgs {
    std::string postures = "../shared/data/htrack_hand_model/fingerfist.mat";
    std::string prior;  // postures to learn the pose prior from (default: the other half)
    int frames = 300;
    int windows = 2;
    int first = 3000;  // first posture of the first window
    bool noise = true;
    bool use_masks = true;
    double scale = 1.0;  // the rendered hand's scale (the tracker's model stays 1)
    bool calibrate = false;
    std::string json, truth_model;
    int threads = 0;
    int stride = 1;  // play every stride-th posture (faster motion)
    hand::HandTrackerConfig tracker;
};

}  // namespace

Command add_hand_bench_command(CLI::App& app) {
    auto args = std::make_shared<HandBenchArgs>();
    CLI::App* c = app.add_subcommand(
        "hand-bench",
        "Hand tracker on synthetic depth (windows of recorded postures, or the built-in motion): "
        "joint error, E3D, E2D, fps");
    c->add_option("--postures", args->postures,
                  "Postures in fingerfist.mat's layout (missing: the built-in motion)")
        ->capture_default_str();
    c->add_option("--frames", args->frames, "Frames per window")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--windows", args->windows, "Windows (consecutive, from --first)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--first", args->first, "First posture of the first window")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--prior", args->prior,
                  "Postures to learn the pose prior from (default: those of --postures outside "
                  "the benchmark's windows)");
    c->add_flag("!--no-noise", args->noise, "Exact depth (no sensor noise)");
    c->add_flag("!--no-masks", args->use_masks, "Segment the nearest blob instead of using masks");
    c->add_option("--scale", args->scale, "Scale of the rendered hand (the model starts at 1)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--truth-model", args->truth_model,
                  "Render another hand (htrack calibration format) than the tracker's built-in one")
        ->check(CLI::ExistingFile);
    c->add_option("--stride", args->stride, "Play every N-th posture (faster motion)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--fail-e3d", args->tracker.fail_e3d_mm, "Re-initialise above this E3D (mm)")
        ->capture_default_str();
    c->add_option("--fail-e2d", args->tracker.fail_e2d_px, "Re-initialise above this E2D (px)")
        ->capture_default_str();
    c->add_option("--max-points", args->tracker.max_points, "Data points per frame")
        ->capture_default_str();
    c->add_option("--rigid-iterations", args->tracker.rigid_iterations)->capture_default_str();
    c->add_option("--full-iterations", args->tracker.full_iterations)->capture_default_str();
    c->add_flag("--calibrate", args->calibrate,
                "Calibrate the hand's scale on the first 10 frames");
    c->add_option("--json", args->json, "Write the figures as JSON");
    add_threads_option(c, args->threads);
    return {
        c, [args]() -> int {
            const auto& a = *args;
            const auto threads = limit_threads(a.threads);
            using namespace vscan::hand;
            const HandGeometry truth_geometry =
                (a.truth_model.empty() ? default_hand() : read_htrack_calibration(a.truth_model))
                    .scaled(a.scale);
            std::vector<Posture> postures, all;
            const bool have_postures = std::filesystem::exists(a.postures);
            if (have_postures) {
                all = read_postures(a.postures);
                for (size_t i = 0; i < all.size(); i += size_t(a.stride))
                    postures.push_back(all[i]);
            }
            PosePrior prior = default_pose_prior();
            if (!a.prior.empty()) {
                prior = learn_pose_prior(read_postures(a.prior));
            } else if (have_postures) {
                // Learn from the postures outside the windows, so none is scored on its own data.
                std::vector<Posture> train;
                const size_t st = size_t(a.stride);
                const size_t lo = size_t(a.first) * st,
                             hi = (size_t(a.first) + size_t(a.frames) * size_t(a.windows)) * st;
                for (size_t i = 0; i < all.size(); ++i)
                    if (i < lo || i >= hi) train.push_back(all[i]);
                if (train.size() >= 2) prior = learn_pose_prior(train);
            }
            std::printf("hand-bench: %s, %d window(s) of %d frames, %s, %s, prior %s\n",
                        have_postures ? a.postures.c_str() : "built-in motion", a.windows, a.frames,
                        a.noise ? "sensor noise" : "exact depth",
                        a.use_masks ? "masks" : "nearest-blob segmentation", prior.source.c_str());
            std::printf("%-8s %10s %10s %9s %9s %7s %6s %8s\n", "window", "joint mm", "max mm",
                        "E3D mm", "E2D px", "reinit", "lost", "fps");
            nlohmann::json out;
            out["windows"] = nlohmann::json::array();
            double sum_joint = 0, sum_e3d = 0, sum_ms = 0, max_joint = 0;
            int total_frames = 0, total_lost = 0, total_reinit = 0;
            for (int w = 0; w < a.windows; ++w) {
                HandSynthConfig sc;
                sc.frames = a.frames;
                sc.seed = uint32_t(1 + w);
                sc.postures = postures;
                sc.first_posture = a.first + w * a.frames;
                sc.noise.enabled = a.noise;
                const auto poses = synth_hand_motion(truth_geometry, sc);
                HandTracker tracker(default_hand(), a.tracker, prior);
                std::vector<HandFrameResult> results;
                std::vector<HandPose> truths;
                std::vector<HandSynthFrame> first_frames;
                for (int k = 0; k < a.frames; ++k) {
                    HandSynthFrame f = render_hand(truth_geometry, poses[size_t(k)], sc.K, sc.noise,
                                                   datasets::frame_seed(sc.seed, k));
                    results.push_back(
                        tracker.track(f.depth, sc.K, a.use_masks ? &f.mask : nullptr));
                    truths.push_back(f.pose);
                    if (a.calibrate && k < 10) {
                        first_frames.push_back(f);
                        if (k == 9) {
                            // Calibrate on the first ten frames, then score those frames as
                            // fitted at the calibrated scale (what vscan hand reports).
                            std::vector<const DepthImage*> d;
                            std::vector<const Image<uint8_t>*> m;
                            std::vector<HandPose> p;
                            for (int i = 0; i < 10; ++i) {
                                d.push_back(&first_frames[size_t(i)].depth);
                                m.push_back(a.use_masks ? &first_frames[size_t(i)].mask : nullptr);
                                p.push_back(results[size_t(i)].pose);
                            }
                            const double s = calibrate_scale(tracker, d, m, p, sc.K);
                            for (int i = 0; i < 10; ++i) {
                                const double t = results[size_t(i)].ms;
                                results[size_t(i)] = tracker.fit(*d[size_t(i)], sc.K, m[size_t(i)],
                                                                 p[size_t(i)], false);
                                results[size_t(i)].ms = t;
                            }
                            tracker.set_previous(p.back());
                            std::printf("  calibrated scale %.3f (truth %.3f)\n", s, a.scale);
                        }
                    }
                }
                double joint = 0, worst = 0, e3d = 0, e2d = 0, ms = 0;
                int lost = 0;
                for (size_t k = 0; k < results.size(); ++k) {
                    const HandFrameResult& r = results[k];
                    const auto truth = joint_positions(truth_geometry, truths[k]);
                    const auto est = joint_positions(tracker.model().geometry(), r.pose);
                    double err = 0;
                    for (int j = 0; j < kJointCount; ++j)
                        err += (truth[size_t(j)] - est[size_t(j)]).norm();
                    err = 1e3 * err / kJointCount;
                    joint += err;
                    worst = std::max(worst, err);
                    if (err > 15.0) ++lost;
                    e3d += r.e3d_mm;
                    e2d += r.e2d_px;
                    ms += r.ms;
                }
                const double n = a.frames;
                std::printf("%-8d %10.2f %10.2f %9.2f %9.2f %7d %6d %8.1f\n", w, joint / n, worst,
                            e3d / n, e2d / n, tracker.reinitialisations(), lost, 1e3 * n / ms);
                out["windows"].push_back({{"first_posture", sc.first_posture},
                                          {"frames", a.frames},
                                          {"joint_error_mm", joint / n},
                                          {"max_joint_error_mm", worst},
                                          {"e3d_mm", e3d / n},
                                          {"e2d_px", e2d / n},
                                          {"reinitialisations", tracker.reinitialisations()},
                                          {"lost_frames", lost},
                                          {"fps", 1e3 * n / ms}});
                sum_joint += joint;
                sum_e3d += e3d;
                sum_ms += ms;
                max_joint = std::max(max_joint, worst);
                total_frames += a.frames;
                total_lost += lost;
                total_reinit += tracker.reinitialisations();
            }
            const double n = total_frames;
            std::printf("%-8s %10.2f %10.2f %9.2f %9s %7d %6d %8.1f\n", "all", sum_joint / n,
                        max_joint, sum_e3d / n, "", total_reinit, total_lost, 1e3 * n / sum_ms);
            std::printf("(lost: frames whose mean joint error exceeds 15 mm)\n");
            out["joint_error_mm"] = sum_joint / n;
            out["max_joint_error_mm"] = max_joint;
            out["e3d_mm"] = sum_e3d / n;
            out["lost_frames"] = total_lost;
            out["reinitialisations"] = total_reinit;
            out["fps"] = 1e3 * n / sum_ms;
            if (!a.json.empty()) write_file_atomically(a.json, out.dump(2) + "\n");
            return 0;
        }};
}

}  // namespace vscan::cli
