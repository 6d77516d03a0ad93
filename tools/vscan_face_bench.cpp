// vscan face-bench: the face tracker on synthetic sequences rendered in memory (the ICT Face
// Model when present, else the built-in face), with the same 2D landmarks synth-face writes
// (unless --no-landmarks), scored against the exact weights, face-area vertices and head poses.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "tools/commands.hpp"
#include "trackers/face/face_tracker.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::cli {
namespace {

struct FaceBenchArgs {
    std::string model = "../shared/data/ict_facekit";
    double model_scale = 0.01;
    int frames = 90, sequences = 2, calibrate = 0, first_seed = 1;
    double subject_scale = 1.0;
    bool noise = true, unknown_identity = false, landmarks = true;
    face::LandmarkSynthConfig landmark;
    face::FaceAppearance appearance;
    std::string json;
    face::FaceTrackerConfig tracker;
};

}  // namespace

Command add_face_bench_command(CLI::App& app) {
    auto a = std::make_shared<FaceBenchArgs>();
    CLI::App* c =
        app.add_subcommand("face-bench",
                           "Face tracker on synthetic RGB-D (ICT Face Model or the built-in face): "
                           "weight RMSE, face vertex error, head pose error, fps");
    c->add_option("--model", a->model, "Blendshape folder, or `builtin` (missing: built-in)")
        ->capture_default_str();
    c->add_option("--model-scale", a->model_scale, "Model units to metres (ICT: 0.01)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--frames", a->frames, "Frames per sequence")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--sequences", a->sequences, "Sequences (seeds --first-seed, +1, ...)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--first-seed", a->first_seed,
                  "Seed of the first sequence (the others follow; their identities too)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_flag("--unknown-identity", a->unknown_identity,
                "Render people of random identity weights (the tracker starts from the mean face)");
    c->add_option("--subject-scale", a->subject_scale,
                  "Render people of this scale (the tracker starts from 1)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--calibrate", a->calibrate, "Frames to fit the identity and scale on first")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--calibrate-scale", a->tracker.calibrate_scale,
                  "Calibration fits the person's scale too (0 or 1)")
        ->capture_default_str();
    c->add_option("--scale-sigma", a->tracker.scale_sigma,
                  "Deviation of the scale's Gaussian prior about 1")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--calibration-skip", a->tracker.calibration_skip,
                  "Share of the calibration frames left out of the mean (the first ones)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    c->add_option("--alternate", a->tracker.alternate_rounds,
                  "Alternate pose and weights in N rounds instead of the joint solve (0: joint)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_flag("!--no-noise", a->noise, "Exact depth");
    c->add_option("--max-points", a->tracker.max_points)->capture_default_str();
    c->add_option("--subpixel", a->tracker.subpixel_lookup,
                  "Depth matches interpolated at the sub-pixel projection (0 or 1)")
        ->capture_default_str();
    c->add_option("--rigid-iterations", a->tracker.rigid_iterations)->capture_default_str();
    c->add_option("--full-iterations", a->tracker.full_iterations)->capture_default_str();
    c->add_option("--sparsity", a->tracker.sparsity_weight)->capture_default_str();
    c->add_option("--kernel", a->tracker.kernel_scale, "Tukey scale, metres")
        ->capture_default_str();
    c->add_option("--normal-angle", a->tracker.max_normal_angle_deg)->capture_default_str();
    c->add_option("--temporal", a->tracker.temporal_weight)->capture_default_str();
    c->add_option("--temporal-velocity", a->tracker.temporal_velocity,
                  "Share of the weights' velocity in the temporal prior's mean (0: the last "
                  "weights)")
        ->capture_default_str();
    c->add_option("--temporal-velocity-memory", a->tracker.temporal_velocity_memory,
                  "Running-mean factor of that velocity (0: the last change alone)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    c->add_flag("!--no-landmarks", a->landmarks, "Track from depth alone (no 2D landmarks)");
    c->add_option("--landmark-noise", a->landmark.noise_px,
                  "Gaussian noise of the rendered 2D landmarks, pixels per axis")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--landmark-weight", a->tracker.landmark_weight,
                  "Weight of the 2D landmark term (0: off)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--landmark-kernel", a->tracker.landmark_kernel_px, "Huber scale, pixels")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--rigid-landmarks", a->tracker.rigid_landmarks,
                  "The rigid stage uses the rigid landmarks too (0 or 1)")
        ->capture_default_str();
    c->add_option("--photometric", a->tracker.photometric_weight,
                  "Weight of the colour term (relative; 0: off)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--photometric-kernel", a->tracker.photometric_kernel,
                  "Huber scale of the colour term, grey levels in [0, 1]")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--photometric-blur", a->tracker.photometric_blur_px,
                  "Gaussian blur of the grey image, pixels")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--photometric-memory", a->tracker.photometric_memory,
                  "Frames the colour term's model texture averages (1: the previous frame)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--photometric-stride", a->tracker.photometric_stride,
                  "Every Nth of the depth term's model points in the colour term")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--rigid-photometric", a->tracker.rigid_photometric,
                  "The rigid stage uses the colour term too (0 or 1)")
        ->capture_default_str();
    c->add_option("--texture-contrast", a->appearance.texture_contrast,
                  "Contrast of the rendered skin texture (0: uniform skin)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--color-noise", a->appearance.color_noise,
                  "Gaussian noise of the rendered colour, levels of 255")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--json", a->json, "Write the figures as JSON");
    return {
        c, [a]() -> int {
            using namespace vscan::face;
            const bool ict = a->model != "builtin" && std::filesystem::is_directory(a->model);
            const BlendshapeRig rig =
                ict ? read_blendshape_folder(a->model, a->model_scale) : default_face();
            char landmark_text[96] = "depth only";
            if (a->landmarks && rig.landmarks() > 0)
                std::snprintf(landmark_text, sizeof landmark_text,
                              "%d landmarks (%.3g px noise, weight %.3g)", rig.landmarks(),
                              a->landmark.noise_px, a->tracker.landmark_weight);
            std::printf(
                "face-bench: %s (%d expressions, %d identity shapes, %zu vertices), %d "
                "sequence(s) of %d frames, %s%s, %s\n",
                ict ? a->model.c_str() : "built-in face", rig.expressions(), rig.identities(),
                rig.neutral.size(), a->sequences, a->frames,
                a->noise ? "sensor noise" : "exact depth",
                a->unknown_identity ? ", unknown identity" : "", landmark_text);
            std::printf("%-5s %10s %12s %10s %10s %9s %7s %7s %7s\n", "seq", "weight RMSE",
                        "face vert mm", "pose mm", "pose deg", "RMSE mm", "reinit", "fps", "scale");
            nlohmann::json out;
            out["sequences"] = nlohmann::json::array();
            double all_w = 0, all_v = 0, all_t = 0, all_r = 0, all_ms = 0;
            Eigen::VectorXd per_expression = Eigen::VectorXd::Zero(rig.expressions());
            // Per expression: signed error (bias), squared error and count where the truth is 0
            // and where it is not.
            const int E = rig.expressions();
            Eigen::VectorXd bias = Eigen::VectorXd::Zero(E), zero2 = bias, zeron = bias,
                            active2 = bias, activen = bias;
            double lag2 = 0;  // squared error of the previous frame's truth (what lag would cost)
            int all_n = 0;
            std::vector<int> face = rig.face_vertices;
            if (face.empty())
                for (int v = 0; v < int(rig.neutral.size()); ++v) face.push_back(v);
            for (int s = 0; s < a->sequences; ++s) {
                FaceSynthConfig sc;
                sc.frames = a->frames;
                sc.seed = uint32_t(a->first_seed + s);
                sc.noise.enabled = a->noise;
                sc.scale = a->subject_scale;
                if (a->unknown_identity && rig.identities() > 0) {
                    std::mt19937 rng(uint32_t(99 + a->first_seed + s));
                    std::normal_distribution<double> g(0, 1);
                    sc.identity = Eigen::VectorXd(rig.identities());
                    for (int j = 0; j < rig.identities(); ++j)
                        sc.identity[j] = std::clamp(g(rng), -2.0, 2.0);
                }
                const auto truth = synth_face_motion(rig, sc);
                FaceTracker tracker(rig, a->tracker);
                if (a->calibrate > 0) tracker.set_calibrating(true);
                double w2 = 0, vsum = 0, tsum = 0, rsum = 0, ms = 0, rm = 0;
                nlohmann::json fitted = nlohmann::json::array(), true_w = nlohmann::json::array();
                size_t wn = 0;
                for (int n = 0; n < a->frames; ++n) {
                    if (a->calibrate > 0 && n == a->calibrate) tracker.set_calibrating(false);
                    const bool marks = a->landmarks && rig.landmarks() > 0;
                    const FaceSynthFrame f = render_face(
                        rig, truth[size_t(n)], sc.K, sc.noise, datasets::frame_seed(sc.seed, n),
                        marks ? &a->landmark : nullptr, a->appearance);
                    const FaceFrameResult r = tracker.track(
                        f.depth, sc.K, std::nullopt, marks ? &f.landmarks : nullptr, &f.color);
                    ms += r.ms;
                    rm += r.rmse_mm;
                    const FaceState& g = truth[size_t(n)];
                    fitted.push_back(std::vector<double>(
                        r.state.weights.data(), r.state.weights.data() + r.state.weights.size()));
                    true_w.push_back(
                        std::vector<double>(g.weights.data(), g.weights.data() + g.weights.size()));
                    for (int k = 0; k < rig.expressions(); ++k, ++wn) {
                        const double d = r.state.weights[k] - g.weights[k];
                        w2 += d * d;
                        per_expression[k] += d * d;
                        bias[k] += d;
                        if (g.weights[k] > 0)
                            active2[k] += d * d, activen[k] += 1;
                        else
                            zero2[k] += d * d, zeron[k] += 1;
                        if (n > 0) {
                            const double l = truth[size_t(n - 1)].weights[k] - g.weights[k];
                            lag2 += l * l;
                        }
                    }
                    const auto est = rig.shape(r.state.weights, r.state.identity);
                    const auto gt = rig.shape(g.weights, g.identity);
                    double v = 0;
                    for (int i : face)
                        v += (r.state.pose * (r.state.scale * est[size_t(i)].cast<double>()) -
                              g.pose * (g.scale * gt[size_t(i)].cast<double>()))
                                 .norm();
                    vsum += 1e3 * v / double(face.size());
                    tsum += 1e3 * (r.state.pose.translation() - g.pose.translation()).norm();
                    rsum += Eigen::AngleAxisd(r.state.pose.linear() * g.pose.linear().transpose())
                                .angle() *
                            180 / M_PI;
                }
                const double n = a->frames;
                const double wr = std::sqrt(w2 / double(std::max<size_t>(wn, 1)));
                std::printf("%-5d %10.4f %12.3f %10.3f %10.3f %9.3f %7d %7.1f %7.4f\n", s, wr,
                            vsum / n, tsum / n, rsum / n, rm / n, tracker.reinitialisations(),
                            1e3 * n / ms, tracker.scale());
                out["sequences"].push_back({{"seed", sc.seed},
                                            {"weight_rmse", wr},
                                            {"face_vertex_error_mm", vsum / n},
                                            {"pose_error_mm", tsum / n},
                                            {"pose_error_deg", rsum / n},
                                            {"data_rmse_mm", rm / n},
                                            {"fps", 1e3 * n / ms},
                                            {"scale", tracker.scale()},
                                            {"weights", fitted},
                                            {"true_weights", true_w}});
                all_w += wr * wr * n;
                all_v += vsum;
                all_t += tsum;
                all_r += rsum;
                all_ms += ms;
                all_n += a->frames;
            }
            const double n = all_n;
            std::printf("%-5s %10.4f %12.3f %10.3f %10.3f %9s %7s %7.1f\n", "all",
                        std::sqrt(all_w / n), all_v / n, all_t / n, all_r / n, "", "",
                        1e3 * n / all_ms);
            std::printf(
                "(pose error: the head's origin, which lies behind the face; face vertex "
                "error: mean over the face area)\n");
            out["weight_rmse"] = std::sqrt(all_w / n);
            for (int k = 0; k < rig.expressions(); ++k)
                out["expression_weight_rmse"][rig.names[size_t(k)]] =
                    std::sqrt(per_expression[k] / n);
            out["one_frame_lag_weight_rmse"] = std::sqrt(lag2 / (n * E));
            // The expressions' observability on the face area: RMS displacement (mm) of the
            // expression at weight 1, and the most collinear other expression (cosine).
            std::vector<double> norm2(size_t(E), 0);
            for (int k = 0; k < E; ++k)
                for (int i : face)
                    norm2[size_t(k)] += rig.deltas[size_t(k)][size_t(i)].squaredNorm();
            for (int k = 0; k < E; ++k) {
                double best = 0;
                int partner = -1;
                for (int j = 0; j < E; ++j) {
                    if (j == k) continue;
                    double dot = 0;
                    for (int i : face)
                        dot +=
                            rig.deltas[size_t(k)][size_t(i)].dot(rig.deltas[size_t(j)][size_t(i)]);
                    const double c = dot / std::sqrt(norm2[size_t(k)] * norm2[size_t(j)] + 1e-30);
                    if (std::abs(c) > std::abs(best)) best = c, partner = j;
                }
                auto& x = out["expression"][rig.names[size_t(k)]];
                x["rmse"] = std::sqrt(per_expression[k] / n);
                x["bias"] = bias[k] / n;
                x["rmse_truth_zero"] = std::sqrt(zero2[k] / std::max(1.0, zeron[k]));
                x["rmse_truth_active"] = std::sqrt(active2[k] / std::max(1.0, activen[k]));
                x["active_share"] = activen[k] / n;
                x["rms_displacement_mm"] = 1e3 * std::sqrt(norm2[size_t(k)] / double(face.size()));
                x["collinear_with"] = partner >= 0 ? rig.names[size_t(partner)] : "";
                x["cosine"] = best;
            }
            out["face_vertex_error_mm"] = all_v / n;
            out["pose_error_mm"] = all_t / n;
            out["pose_error_deg"] = all_r / n;
            out["fps"] = 1e3 * n / all_ms;
            if (!a->json.empty()) write_file_atomically(a->json, out.dump(2) + "\n");
            return 0;
        }};
}

}  // namespace vscan::cli
