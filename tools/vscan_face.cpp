// vscan face: head pose and blendshape weights per frame from a depth sequence (and 2D
// landmarks when landmarks/ gives them); vscan synth-face: synthetic face sequences with exact
// ground truth and 2D landmarks.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "io/gltf_morph.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "tools/camera_options.hpp"
#include "tools/commands.hpp"
#include "tools/progress.hpp"
#include "tools/thread_options.hpp"
#include "trackers/face/face_tracker.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;
using namespace vscan::face;

BlendshapeRig load_rig(const std::string& model, double scale) {
    return model.empty() ? default_face() : read_blendshape_folder(model, scale);
}

/// The neutral with the expressions as morph targets, animated by the tracked weights and pose.
void write_face_glb(const std::string& path, const BlendshapeRig& rig,
                    const Eigen::VectorXd& identity, double scale, const std::vector<double>& times,
                    const std::vector<FaceState>& states) {
    MorphMesh m;
    FaceState rest;
    rest.identity = identity;
    rest.scale = scale;
    const TriMesh neutral = face_mesh(rig, rest);
    for (auto v : neutral.vertices()) {
        const auto& p = neutral.point(v);
        const auto& n = neutral.normal(v);
        m.positions.emplace_back(p[0], p[1], p[2]);
        m.normals.emplace_back(n[0], n[1], n[2]);
    }
    for (const auto& t : rig.triangles)
        m.triangles.push_back({uint32_t(t[0]), uint32_t(t[1]), uint32_t(t[2])});
    m.target_names = rig.names;
    m.targets = rig.deltas;
    for (auto& target : m.targets)
        for (auto& d : target) d *= float(scale);
    MorphAnimation a;
    for (size_t i = 0; i < states.size(); ++i) {
        if (!a.times.empty() &&
            !(float(times[i] - times.front()) > float(a.times.back() - times.front())))
            continue;
        a.times.push_back(times[i]);
        std::vector<float> w;
        for (int k = 0; k < states[i].weights.size(); ++k) w.push_back(float(states[i].weights[k]));
        a.weights.push_back(w);
        a.translations.push_back(states[i].pose.translation());
        a.rotations.emplace_back(states[i].pose.linear());
    }
    write_glb_morph(path, m, a);
}

struct FaceArgs {
    std::string sequence, output, model, intrinsics, roi, landmarks;
    double model_scale = 1.0, depth_scale = 5000.0, landmark_weight = 1.0,
           photometric = FaceTrackerConfig().photometric_weight;
    int calibrate = 0, threads = 0, max_frames = -1;
    bool meshes = false, quiet = false;
};

int run_face(const FaceArgs& a) {
    const auto threads = limit_threads(a.threads);
    SequenceOptions so;
    so.depth_scale = a.depth_scale;
    so.max_frames = a.max_frames;
    so.intrinsics = sequence_intrinsics(a.sequence, a.intrinsics);
    std::optional<Eigen::Vector4i> roi;
    if (!a.roi.empty()) {
        Eigen::Vector4i r;
        char c1 = 0, c2 = 0, c3 = 0;
        std::istringstream s(a.roi);
        if (!(s >> r[0] >> c1 >> r[1] >> c2 >> r[2] >> c3 >> r[3]) || c1 != ',' || c2 != ',' ||
            c3 != ',' || r[2] <= 0 || r[3] <= 0 || !(s >> std::ws).eof())
            throw std::runtime_error("--roi '" + a.roi + "': expected x,y,width,height in pixels");
        roi = r;
    }
    const BlendshapeRig rig = load_rig(a.model, a.model_scale);
    const TumSequence seq(a.sequence, so);
    const Intrinsics K = seq.intrinsics();
    std::optional<CoefficientTrack> truth;
    if (fs::exists(fs::path(a.sequence) / "groundtruth_coefficients.csv"))
        truth =
            read_coefficients_csv((fs::path(a.sequence) / "groundtruth_coefficients.csv").string());
    // 2D landmarks: DIR/<depth stem>.txt per frame, all read (and checked) before anything is
    // written; a frame without a file is tracked from depth alone.
    std::string landmark_dir = a.landmarks;
    if (landmark_dir.empty() && fs::is_directory(fs::path(a.sequence) / "landmarks"))
        landmark_dir = (fs::path(a.sequence) / "landmarks").string();
    std::vector<std::optional<Landmarks2D>> landmarks(seq.size());
    size_t landmark_frames = 0;
    if (!landmark_dir.empty() && a.landmark_weight > 0) {
        if (rig.landmarks() == 0)
            throw std::runtime_error("landmarks in '" + landmark_dir + "', but the model (" +
                                     rig.source +
                                     ") has no landmark vertices (give its folder a "
                                     "landmarks.txt, or pass --landmark-weight 0)");
        for (size_t i = 0; i < seq.size(); ++i) {
            const fs::path file = fs::path(landmark_dir) /
                                  (fs::path(seq.entries()[i].depth_path).stem().string() + ".txt");
            if (fs::exists(file)) {
                landmarks[i] = read_landmarks_file(file.string(), rig.landmarks());
                ++landmark_frames;
            }
        }
    }
    if (!landmark_dir.empty() && a.landmark_weight > 0 && landmark_frames == 0)
        std::fprintf(stderr,
                     "vscan face: warning: no landmark file in %s matches a frame (<depth "
                     "stem>.txt): tracking from depth alone\n",
                     landmark_dir.c_str());
    ensure_writable_directory(a.output);
    if (a.meshes) ensure_writable_directory(a.output + "/model");

    FaceTrackerConfig config;
    config.landmark_weight = a.landmark_weight;
    config.photometric_weight = a.photometric;
    FaceTracker tracker(rig, config);
    if (a.calibrate > 0) tracker.set_calibrating(true);
    CoefficientTrack out;
    out.names = rig.names;
    nlohmann::json frames = nlohmann::json::array();
    ProgressLine progress;
    const auto t0 = std::chrono::steady_clock::now();
    int tracked = 0, skipped = 0, lost = 0;
    double ms = 0, rmse = 0, w2 = 0;
    size_t wn = 0;
    Eigen::VectorXd identity = Eigen::VectorXd::Zero(rig.identities());
    double scale = 1.0;
    size_t colour_frames = 0;
    for (size_t i = 0; i < seq.size(); ++i) {
        if (a.calibrate > 0 && int(i) == a.calibrate) tracker.set_calibrating(false);
        const double stamp = seq.entries()[i].depth_timestamp;
        nlohmann::json f = {{"timestamp", stamp}, {"file", seq.entries()[i].depth_path}};
        try {
            // Colour for the colour term, when it is on and the sequence has it (registered).
            Frame frame;
            if (a.photometric > 0)
                frame = seq.load(i);
            else
                frame.depth = seq.load_depth(i);
            const bool colour = a.photometric > 0 && !frame.color.empty() &&
                                frame.color.width == frame.depth.width &&
                                frame.color.height == frame.depth.height;
            const FaceFrameResult r =
                tracker.track(frame.depth, K, roi, landmarks[i] ? &*landmarks[i] : nullptr,
                              colour ? &frame.color : nullptr);
            if (r.photometric > 0) ++colour_frames;
            ms += r.ms;
            f["ms"] = r.ms;
            if (!r.face_found) {
                f["status"] = "no face";
                ++lost;
            } else {
                f["status"] = r.reinitialised ? "reinitialised" : "tracked";
                f["rmse_mm"] = r.rmse_mm;
                f["matches"] = r.matches;
                f["iterations"] = r.iterations;
                if (r.landmarks > 0) {
                    f["landmarks"] = r.landmarks;
                    f["landmark_rmse_px"] = r.landmark_rmse_px;
                }
                if (r.photometric > 0) {
                    f["photometric_points"] = r.photometric;
                    f["photometric_rmse"] = r.photometric_rmse;
                }
                out.timestamps.push_back(stamp);
                out.states.push_back(r.state);
                identity = r.state.identity;
                scale = r.state.scale;
                rmse += r.rmse_mm;
                ++tracked;
                if (a.meshes)
                    write_ply(a.output + "/model/" +
                                  fs::path(seq.entries()[i].depth_path).stem().string() + ".ply",
                              face_mesh(rig, r.state));
                if (truth) {
                    for (size_t k = 0; k < truth->timestamps.size(); ++k)
                        if (std::fabs(truth->timestamps[k] - stamp) < 1e-4 &&
                            truth->states[k].weights.size() == r.state.weights.size()) {
                            const double e =
                                (truth->states[k].weights - r.state.weights).squaredNorm();
                            f["weight_rmse"] =
                                std::sqrt(e / double(std::max<long>(r.state.weights.size(), 1)));
                            w2 += e;
                            wn += size_t(r.state.weights.size());
                        }
                }
            }
        } catch (const std::exception& e) {
            f["status"] = "skipped";
            f["error"] = e.what();
            ++skipped;
            progress.break_line();
            std::fprintf(stderr, "vscan face: warning: frame %zu skipped: %s\n", i, e.what());
        }
        frames.push_back(f);
        if (!a.quiet) {
            char line[128];
            std::snprintf(line, sizeof line, "face: frame %zu/%zu", i + 1, seq.size());
            progress.show(line, i + 1 == seq.size());
        }
    }
    progress.break_line();
    if (tracker.calibrating()) {  // --calibrate covered the whole sequence: hold the mean now
        tracker.set_calibrating(false);
        identity = tracker.identity();
        scale = tracker.scale();
    }
    write_coefficients_csv(a.output + "/coefficients.csv", out);
    if (!out.states.empty())
        write_face_glb(a.output + "/face.glb", rig, identity, scale, out.timestamps, out.states);
    nlohmann::json report = {{"sequence", a.sequence}, {"model", rig.source}, {"frames", frames}};
    nlohmann::json totals = {
        {"frames", seq.size()},
        {"tracked", tracked},
        {"no_face", lost},
        {"skipped", skipped},
        {"reinitialisations", tracker.reinitialisations()},
        {"landmark_frames", landmark_frames},
        {"photometric_frames", colour_frames},
        {"scale", scale},
        {"mean_rmse_mm", tracked ? rmse / tracked : 0.0},
        {"tracking_fps", ms > 0 ? 1e3 * double(seq.size()) / ms : 0.0},
        {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
    if (wn) totals["weight_rmse"] = std::sqrt(w2 / double(wn));
    report["totals"] = totals;
    write_file_atomically(a.output + "/report.json", report.dump(2) + "\n");
    std::printf(
        "vscan face: %zu frames, %d tracked, %d without a face, %d skipped, %d re-initialised\n",
        seq.size(), tracked, lost, skipped, tracker.reinitialisations());
    std::printf("  data RMSE %.2f mm (mean), tracking %.1f fps\n", tracked ? rmse / tracked : 0.0,
                ms > 0 ? 1e3 * double(seq.size()) / ms : 0.0);
    if (landmark_frames)
        std::printf("  2D landmarks on %zu frames, from %s\n", landmark_frames,
                    landmark_dir.c_str());
    if (colour_frames) std::printf("  colour term on %zu frames\n", colour_frames);
    if (a.calibrate > 0) std::printf("  calibrated scale %.4f\n", scale);
    if (wn)
        std::printf("  weight RMSE vs groundtruth_coefficients.csv: %.3f\n",
                    std::sqrt(w2 / double(wn)));
    std::printf("  wrote %s/{coefficients.csv, face.glb, report.json%s}\n", a.output.c_str(),
                a.meshes ? ", model/*.ply" : "");
    return tracked > 0 ? 0 : 1;
}

struct SynthFaceArgs {
    std::string directory, model;
    double model_scale = 1.0;
    int frames = 90;
    uint32_t seed = 1;
    double landmark_noise = 1.5, subject_scale = 1.0;
    FaceAppearance appearance;
    bool meshes = false, no_noise = false, no_landmarks = false;
};

}  // namespace

Command add_face_command(CLI::App& app) {
    auto a = std::make_shared<FaceArgs>();
    CLI::App* c = app.add_subcommand(
        "face", "Track the head pose and blendshape weights of a face through a depth sequence");
    c->add_option("sequence", a->sequence, "Sequence directory (TUM layout)")
        ->required()
        ->check(CLI::ExistingDirectory);
    c->add_option("-o,--output", a->output, "Output directory")->required();
    c->add_option(
         "--model", a->model,
         "Blendshape folder (OBJ files of one topology; the ICT Face Model works as it is) "
         "(default: built-in face)")
        ->check(CLI::ExistingDirectory);
    c->add_option("--model-scale", a->model_scale, "Model units to metres (ICT: 0.01)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    add_tracker_camera_options(c, a->intrinsics, a->depth_scale);
    c->add_option("--calibrate", a->calibrate,
                  "Frames to fit the identity weights on (0: neutral identity)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--roi", a->roi, "x,y,width,height: look for the face only there");
    c->add_option("--landmarks", a->landmarks,
                  "Folder of 2D landmark files <depth stem>.txt (default: SEQ/landmarks when "
                  "present)")
        ->check(CLI::ExistingDirectory);
    c->add_option("--landmark-weight", a->landmark_weight,
                  "Weight of the 2D landmark term, relative (0: depth alone)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--photometric", a->photometric,
                  "Weight of the colour term, relative (0: off; needs registered colour)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_flag("--meshes", a->meshes, "Write model/<frame>.ply, the fitted face per frame");
    c->add_option("--max-frames", a->max_frames, "At most this many frames (-1: all)");
    add_threads_option(c, a->threads);
    c->add_flag("-q,--quiet", a->quiet, "No progress line");
    return {c, [a] { return run_face(*a); }};
}

Command add_synth_face_command(CLI::App& app) {
    auto a = std::make_shared<SynthFaceArgs>();
    CLI::App* c = app.add_subcommand(
        "synth-face", "Render a synthetic RGB-D face sequence with exact head poses and weights");
    c->add_option("directory", a->directory, "Output directory")->required();
    c->add_option("--model", a->model, "Blendshape folder (default: built-in face)")
        ->check(CLI::ExistingDirectory);
    c->add_option("--model-scale", a->model_scale, "Model units to metres (ICT: 0.01)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--frames", a->frames, "Frames")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--seed", a->seed, "Seed (motion and noise)")->capture_default_str();
    c->add_flag("--meshes", a->meshes, "Also write gt_mesh/<frame>.ply");
    c->add_flag("--no-noise", a->no_noise, "Exact depth");
    c->add_option("--landmark-noise", a->landmark_noise,
                  "Gaussian noise of the 2D landmarks, pixels per axis")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_flag("--no-landmarks", a->no_landmarks, "Do not write landmarks/");
    c->add_option("--subject-scale", a->subject_scale,
                  "The person's scale (FaceState::scale: the mesh times this about the model's "
                  "origin)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--texture-contrast", a->appearance.texture_contrast,
                  "Contrast of the skin texture (0: uniform skin)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--color-noise", a->appearance.color_noise,
                  "Gaussian noise of the colour, levels of 255 (with noise)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    return {c, [a] {
                const BlendshapeRig rig = load_rig(a->model, a->model_scale);
                FaceSynthConfig sc;
                sc.frames = a->frames;
                sc.seed = a->seed;
                sc.noise.enabled = !a->no_noise;
                sc.landmarks = !a->no_landmarks;
                sc.landmark.noise_px = a->landmark_noise;
                sc.scale = a->subject_scale;
                sc.appearance = a->appearance;
                ProgressLine progress;
                write_face_sequence(a->directory, rig, sc, a->meshes, [&](int done, int total) {
                    char line[96];
                    std::snprintf(line, sizeof line, "synth-face: frame %d/%d", done, total);
                    progress.show(line, done == total);
                });
                progress.break_line();
                std::printf("vscan synth-face: %d frames of %s (%d expressions) -> %s\n", a->frames,
                            rig.source.c_str(), rig.expressions(), a->directory.c_str());
                if (sc.landmarks && rig.landmarks() > 0)
                    std::printf("  landmarks/: %d 2D landmarks per frame, %.3g px noise\n",
                                rig.landmarks(), sc.landmark.noise_px);
                return 0;
            }};
}

}  // namespace vscan::cli
