// vscan hand: hand pose tracking from a depth sequence (kinematic chain on the registration
// core); vscan synth-hand: synthetic hand sequences with exact ground truth.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/camera.hpp"
#include "io/file_util.hpp"
#include "io/gltf_skin.hpp"
#include "io/image_io.hpp"
#include "io/mesh_io.hpp"
#include "io/sequence.hpp"
#include "raycast/mesh_raycast.hpp"
#include "tools/camera_options.hpp"
#include "tools/commands.hpp"
#include "tools/progress.hpp"
#include "tools/thread_options.hpp"
#include "trackers/hand/hand_io.hpp"
#include "trackers/hand/synth_hand.hpp"
#include "trackers/hand/tracker.hpp"

namespace vscan::cli {
namespace {

namespace fs = std::filesystem;
using namespace vscan::hand;

HandGeometry load_geometry(const std::string& model) {
    return model.empty() ? default_hand() : read_htrack_calibration(model);
}

/// The posed model as a glTF skin: one joint per bone, the wrist pose and angles per frame.
void write_hand_glb(const std::string& path, const HandGeometry& g,
                    const std::vector<double>& times, const std::vector<HandPose>& poses) {
    std::vector<int> bone;
    const TriMesh mesh = hand_mesh(g, HandPose{}, &bone, 1);
    SkinnedMesh s;
    for (auto v : mesh.vertices()) {
        const auto& p = mesh.point(v);
        const auto& n = mesh.normal(v);
        const auto& c = mesh.color(v);
        s.positions.emplace_back(p[0], p[1], p[2]);
        s.normals.emplace_back(n[0], n[1], n[2]);
        s.colors.emplace_back(c[0], c[1], c[2]);
    }
    for (auto f : mesh.faces()) {
        std::array<uint32_t, 3> t{};
        int k = 0;
        for (auto v : mesh.fv_range(f)) t[size_t(k++)] = uint32_t(v.idx());
        s.triangles.push_back(t);
    }
    s.joint = bone;
    for (const auto& b : g.bones) {
        SkinJoint j;
        j.name = b.name;
        j.parent = b.parent < 0 ? -1 : b.parent;
        j.rest_translation = b.rest.translation();
        j.rest_rotation = Eigen::Quaterniond(b.rest.linear());
        s.joints.push_back(j);
    }
    SkinAnimation a;
    for (size_t i = 0; i < poses.size(); ++i) {
        if (!a.times.empty() &&
            !(float(times[i] - times.front()) > float(a.times.back() - times.front())))
            continue;  // the writer needs increasing times
        a.times.push_back(times[i]);
        std::vector<Eigen::Quaterniond> r;
        for (const auto& b : g.bones) {
            Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
            const auto& th = poses[i].angles;
            if (b.angles == 2)
                D = Eigen::AngleAxisd(th[b.first_angle], Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(th[b.first_angle + 1], Eigen::Vector3d::UnitX());
            else if (b.angles == 1)
                D = Eigen::AngleAxisd(th[b.first_angle], Eigen::Vector3d::UnitX()).matrix();
            r.emplace_back(b.parent < 0 ? Eigen::Matrix3d(poses[i].R * b.rest.linear() * D)
                                        : Eigen::Matrix3d(b.rest.linear() * D));
        }
        a.rotations.push_back(r);
        a.root_translations.push_back(poses[i].t + poses[i].R * g.bones[0].rest.translation());
    }
    write_glb_skinned(path, s, a);
}

/// The depth image in grey (near bright) with the posed model drawn over it, shaded.
ColorImage overlay_image(const DepthImage& depth, const Intrinsics& K, const HandGeometry& g,
                         const HandPose& pose) {
    float lo = std::numeric_limits<float>::infinity(), hi = 0;
    for (float z : depth.data)
        if (z > 0) lo = std::min(lo, z), hi = std::max(hi, z);
    hi = std::min(hi, lo + 0.5f);
    ColorImage out(depth.width, depth.height, Rgb8(0, 0, 0));
    for (size_t i = 0; i < depth.size(); ++i) {
        const float z = depth.data[i];
        if (!(z > 0)) continue;
        const float t = hi > lo ? std::clamp((hi - z) / (hi - lo), 0.0f, 1.0f) : 1.0f;
        const auto v = uint8_t(60 + 180 * t);
        out.data[i] = Rgb8(v, v, v);
    }
    const raycast::MeshScene scene(hand_mesh(g, pose));
    const raycast::MeshRender r = scene.render(K, Eigen::Isometry3d::Identity());
    for (size_t i = 0; i < out.size(); ++i) {
        if (!(r.depth.data[i] > 0)) continue;
        const float shade = std::fabs(r.normals.data[i].z());
        const Rgb8 model(uint8_t(230 * shade), uint8_t(120 * shade), uint8_t(40 * shade));
        out.data[i] = ((out.data[i].cast<int>() + 2 * model.cast<int>()) / 3).cast<uint8_t>();
    }
    return out;
}

struct HandArgs {
    std::string sequence, output, model, prior, intrinsics;
    double depth_scale = 5000.0;
    int threads = 0, calibrate = 10, first_frame = 0, max_frames = -1;
    bool no_masks = false, no_meshes = false, quiet = false, overlay = false;
};

struct FrameRecord {
    double timestamp = 0;
    std::string file;
    HandFrameResult result;
    bool skipped = false;
    std::string error;
    double joint_error_mm = -1;
};

int run_hand(const HandArgs& a) {
    const auto threads = limit_threads(a.threads);
    // Everything that can be checked before work starts is checked here.
    SequenceOptions so;
    so.depth_scale = a.depth_scale;
    so.first_frame = a.first_frame;
    so.max_frames = a.max_frames;
    so.intrinsics = sequence_intrinsics(a.sequence, a.intrinsics);
    const HandGeometry geometry = load_geometry(a.model);
    const PosePrior prior =
        a.prior.empty() ? default_pose_prior() : learn_pose_prior(read_postures(a.prior));
    const TumSequence seq(a.sequence, so);
    if (seq.size() == 0) throw std::runtime_error("sequence '" + a.sequence + "' has no frames");
    const Intrinsics K = seq.intrinsics();
    const fs::path mask_dir = fs::path(a.sequence) / "mask";
    const bool masks = !a.no_masks && fs::is_directory(mask_dir);
    std::optional<JointTrack> truth;
    const fs::path gt = fs::path(a.sequence) / "groundtruth_joints.csv";
    if (fs::exists(gt)) truth = read_joints_csv(gt.string());
    ensure_writable_directory(a.output);
    if (!a.no_meshes) ensure_writable_directory(a.output + "/model");
    if (a.overlay) ensure_writable_directory(a.output + "/overlay");

    HandTracker tracker(geometry, {}, prior);
    std::vector<FrameRecord> records;
    std::vector<DepthImage> calib_depth;
    std::vector<Image<uint8_t>> calib_mask;
    std::vector<size_t> calib_index;
    std::vector<std::pair<size_t, DepthImage>> overlay_depth;  // --overlay: frames to draw on
    ProgressLine progress;
    const auto t0 = std::chrono::steady_clock::now();
    int skipped = 0;
    double scale = 1.0;
    for (size_t i = 0; i < seq.size(); ++i) {
        FrameRecord rec;
        rec.timestamp = seq.entries()[i].depth_timestamp;
        rec.file = seq.entries()[i].depth_path;
        try {
            const DepthImage depth = seq.load_depth(i);
            Image<uint8_t> mask;
            if (masks) {
                const fs::path m = mask_dir / fs::path(rec.file).filename();
                if (!fs::exists(m))
                    throw std::runtime_error("mask '" + m.string() + "' is missing");
                mask = read_mask(m.string());
                if (mask.width != depth.width || mask.height != depth.height)
                    throw std::runtime_error(
                        "mask '" + m.string() + "' is " + std::to_string(mask.width) + "x" +
                        std::to_string(mask.height) + ", its depth image " +
                        std::to_string(depth.width) + "x" + std::to_string(depth.height));
            }
            rec.result = tracker.track(depth, K, masks ? &mask : nullptr);
            if (a.overlay) overlay_depth.emplace_back(records.size(), depth);
            if (a.calibrate > 0 && rec.result.hand_found && int(calib_index.size()) < a.calibrate) {
                calib_depth.push_back(depth);
                calib_mask.push_back(mask);
                calib_index.push_back(records.size());
                if (int(calib_index.size()) == a.calibrate) {
                    // Per-user scale from the first frames, then those frames fitted again with it.
                    std::vector<const DepthImage*> d;
                    std::vector<const Image<uint8_t>*> mk;
                    std::vector<HandPose> p;
                    for (size_t k = 0; k < calib_index.size(); ++k) {
                        d.push_back(&calib_depth[k]);
                        mk.push_back(masks ? &calib_mask[k] : nullptr);
                        p.push_back(k + 1 == calib_index.size()
                                        ? rec.result.pose
                                        : records[calib_index[k]].result.pose);
                    }
                    scale = calibrate_scale(tracker, d, mk, p, K);
                    for (size_t k = 0; k + 1 < calib_index.size(); ++k) {
                        auto& r = records[calib_index[k]].result;
                        const bool reinit = r.reinitialised;
                        const double ms = r.ms;
                        r = tracker.fit(*d[k], K, mk[k], p[k], false);
                        r.reinitialised = reinit;
                        r.ms = ms;
                    }
                    const double ms = rec.result.ms;
                    const bool reinit = rec.result.reinitialised;
                    rec.result = tracker.fit(depth, K, masks ? &mask : nullptr, p.back(), false);
                    rec.result.ms = ms;
                    rec.result.reinitialised = reinit;
                    tracker.set_previous(rec.result.pose);  // tracking goes on from this fit
                    calib_depth.clear();
                    calib_mask.clear();
                }
            }
        } catch (const std::exception& e) {
            rec.skipped = true;
            rec.error = e.what();
            ++skipped;
            progress.break_line();
            std::fprintf(stderr, "vscan hand: warning: frame %zu skipped: %s\n", i, e.what());
        }
        records.push_back(rec);
        if (!a.quiet) {
            char line[160];
            std::snprintf(line, sizeof line, "hand: frame %zu/%zu  E3D %.2f mm  E2D %.2f px", i + 1,
                          seq.size(), rec.result.e3d_mm, rec.result.e2d_px);
            progress.show(line, i + 1 == seq.size());
        }
    }
    progress.break_line();
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    // Outputs: the tracked frames (a skipped frame has none).
    PoseTrack poses;
    JointTrack joints;
    const HandGeometry& fitted = tracker.model().geometry();
    for (auto& r : records) {
        if (r.skipped || !r.result.hand_found) continue;
        poses.timestamps.push_back(r.timestamp);
        poses.poses.push_back(r.result.pose);
        joints.timestamps.push_back(r.timestamp);
        joints.joints.push_back(joint_positions(fitted, r.result.pose));
        if (!a.no_meshes)
            write_ply(a.output + "/model/" + fs::path(r.file).stem().string() + ".ply",
                      hand_mesh(fitted, r.result.pose));
    }
    // Joint error against ground truth, matched by timestamp.
    double joint_sum = 0, joint_max = 0;
    int joint_frames = 0;
    if (truth) {
        size_t k = 0;
        for (auto& r : records) {
            if (r.skipped || !r.result.hand_found) continue;
            while (k < truth->timestamps.size() && truth->timestamps[k] < r.timestamp - 1e-4) ++k;
            if (k >= truth->timestamps.size() ||
                std::fabs(truth->timestamps[k] - r.timestamp) > 1e-4)
                continue;
            const auto est = joint_positions(fitted, r.result.pose);
            double e = 0;
            for (int j = 0; j < kJointCount; ++j)
                e += (est[size_t(j)] - truth->joints[k][size_t(j)]).norm();
            r.joint_error_mm = 1e3 * e / kJointCount;
            joint_sum += r.joint_error_mm;
            joint_max = std::max(joint_max, r.joint_error_mm);
            ++joint_frames;
        }
    }
    for (const auto& [k, depth] : overlay_depth) {
        const auto& r = records[k];
        if (r.skipped || !r.result.hand_found) continue;
        write_rgb_png(a.output + "/overlay/" + fs::path(r.file).stem().string() + ".png",
                      overlay_image(depth, K, fitted, r.result.pose));
    }
    write_poses_csv(a.output + "/poses.csv", poses);
    write_joints_csv(a.output + "/joints.csv", joints);
    if (poses.poses.size() >= 1)
        write_hand_glb(a.output + "/hand.glb", fitted, poses.timestamps, poses.poses);

    nlohmann::json report;
    report["sequence"] = a.sequence;
    report["model"] = geometry.source;
    report["pose_prior"] = prior.source;
    report["scale"] = scale;
    report["masks"] = masks;
    nlohmann::json frames = nlohmann::json::array();
    int tracked = 0, reinit = 0, lost = 0;
    double e3d = 0, e2d = 0, ms = 0;
    for (const auto& r : records) {
        nlohmann::json f = {{"timestamp", r.timestamp}, {"file", r.file}};
        if (r.skipped) {
            f["status"] = "skipped";
            f["error"] = r.error;
        } else if (!r.result.hand_found) {
            f["status"] = "no hand";
            ++lost;
        } else {
            f["status"] = r.result.reinitialised ? "reinitialised" : "tracked";
            f["e3d_mm"] = r.result.e3d_mm;
            f["e2d_px"] = r.result.e2d_px;
            f["iterations"] = r.result.iterations;
            f["points"] = r.result.points;
            if (r.joint_error_mm >= 0) f["joint_error_mm"] = r.joint_error_mm;
            ++tracked;
            reinit += r.result.reinitialised ? 1 : 0;
            e3d += r.result.e3d_mm;
            e2d += r.result.e2d_px;
        }
        f["ms"] = r.result.ms;
        ms += r.result.ms;
        frames.push_back(f);
    }
    report["frames"] = frames;
    nlohmann::json totals = {{"frames", records.size()},
                             {"tracked", tracked},
                             {"no_hand", lost},
                             {"skipped", skipped},
                             {"reinitialisations", reinit},
                             {"mean_e3d_mm", tracked ? e3d / tracked : 0.0},
                             {"mean_e2d_px", tracked ? e2d / tracked : 0.0},
                             {"tracking_fps", ms > 0 ? 1e3 * double(records.size()) / ms : 0.0},
                             {"seconds", seconds}};
    if (joint_frames) {
        totals["mean_joint_error_mm"] = joint_sum / joint_frames;
        totals["max_joint_error_mm"] = joint_max;
    }
    report["totals"] = totals;
    write_file_atomically(a.output + "/report.json", report.dump(2) + "\n");

    std::printf(
        "vscan hand: %zu frames, %d tracked, %d without a hand, %d skipped, %d "
        "re-initialised; scale %.3f\n",
        records.size(), tracked, lost, skipped, reinit, scale);
    std::printf("  E3D %.2f mm, E2D %.2f px (means); tracking %.1f fps (%.1f s in all)\n",
                tracked ? e3d / tracked : 0.0, tracked ? e2d / tracked : 0.0,
                ms > 0 ? 1e3 * double(records.size()) / ms : 0.0, seconds);
    if (joint_frames)
        std::printf(
            "  joint error vs groundtruth_joints.csv: mean %.2f mm, max %.2f mm (%d frames)\n",
            joint_sum / joint_frames, joint_max, joint_frames);
    std::printf("  wrote %s/{poses.csv, joints.csv, hand.glb, report.json%s}\n", a.output.c_str(),
                a.no_meshes ? "" : ", model/*.ply");
    return tracked > 0 ? 0 : 1;
}

struct SynthHandArgs {
    std::string directory, poses, model, size = "320x240";
    int frames = 120, first = 0;
    uint32_t seed = 1;
    double scale = 1.0, distance = 0.45;
    bool no_noise = false;
};

int run_synth_hand(const SynthHandArgs& a) {
    HandSynthConfig c;
    c.frames = a.frames;
    c.seed = a.seed;
    c.first_posture = a.first;
    c.distance = a.distance;
    c.noise.enabled = !a.no_noise;
    int w = 0, h = 0;
    char x = 0;
    std::istringstream s(a.size);
    if (!(s >> w >> x >> h) || x != 'x' || w < 16 || h < 16 || !s.eof())
        throw std::runtime_error("--size '" + a.size + "': expected WIDTHxHEIGHT, e.g. 320x240");
    const double f = double(w) / 320.0;
    c.K.fx = c.K.fy = 260.0 * f;
    c.K.cx = (w - 1) / 2.0;
    c.K.cy = (h - 1) / 2.0;
    c.K.width = w;
    c.K.height = h;
    if (!a.poses.empty()) c.postures = read_postures(a.poses);
    const HandGeometry g = load_geometry(a.model).scaled(a.scale);
    ProgressLine progress;
    const auto summary = write_hand_sequence(a.directory, g, c, [&](int done, int total) {
        char line[96];
        std::snprintf(line, sizeof line, "synth-hand: frame %d/%d", done, total);
        progress.show(line, done == total);
    });
    progress.break_line();
    std::printf("vscan synth-hand: %d frames (%s, %s) in %.1f s, %.0f hand pixels a frame -> %s\n",
                summary.frames, a.poses.empty() ? "built-in motion" : a.poses.c_str(),
                c.noise.enabled ? "sensor noise" : "exact depth", summary.seconds,
                summary.hand_pixels, a.directory.c_str());
    return 0;
}

}  // namespace

Command add_hand_command(CLI::App& app) {
    auto a = std::make_shared<HandArgs>();
    CLI::App* c =
        app.add_subcommand("hand",
                           "Track a hand's 26-parameter pose through a depth sequence (TUM layout, "
                           "optional mask/ folder)");
    c->add_option("sequence", a->sequence,
                  "Sequence directory (depth.txt + depth/, optional mask/)")
        ->required()
        ->check(CLI::ExistingDirectory);
    c->add_option("-o,--output", a->output, "Output directory")->required();
    add_tracker_camera_options(c, a->intrinsics, a->depth_scale);
    c->add_option("--model", a->model,
                  "Hand calibration in htrack's format (default: built-in hand)")
        ->check(CLI::ExistingFile);
    c->add_option(
         "--pose-prior", a->prior,
         "Postures (fingerfist.mat layout) to learn the pose prior from (default: built-in)")
        ->check(CLI::ExistingFile);
    c->add_option("--calibrate", a->calibrate,
                  "Frames to calibrate the hand's scale on (0: keep the model's)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--first-frame", a->first_frame, "First frame")->check(CLI::NonNegativeNumber);
    c->add_option("--max-frames", a->max_frames, "At most this many frames (-1: all)");
    c->add_flag("--no-masks", a->no_masks, "Ignore mask/ and segment the nearest blob");
    c->add_flag("--no-meshes", a->no_meshes, "Do not write model/<frame>.ply");
    c->add_flag("--overlay", a->overlay,
                "Write overlay/<frame>.png: the posed model drawn over the depth image");
    add_threads_option(c, a->threads);
    c->add_flag("-q,--quiet", a->quiet, "No progress line");
    return {c, [a] { return run_hand(*a); }};
}

Command add_synth_hand_command(CLI::App& app) {
    auto a = std::make_shared<SynthHandArgs>();
    CLI::App* c =
        app.add_subcommand("synth-hand",
                           "Render a synthetic hand depth sequence (TUM layout + mask/) with exact "
                           "ground truth poses and joints");
    c->add_option("directory", a->directory, "Output directory")->required();
    c->add_option("--frames", a->frames, "Frames")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--seed", a->seed, "Seed (motion and noise)")->capture_default_str();
    c->add_option("--poses", a->poses,
                  "Postures in fingerfist.mat's layout (default: built-in motion)")
        ->check(CLI::ExistingFile);
    c->add_option("--first", a->first, "First posture played from --poses")
        ->check(CLI::NonNegativeNumber);
    c->add_option("--size", a->size, "Image size WIDTHxHEIGHT")->capture_default_str();
    c->add_option("--model", a->model, "Hand calibration in htrack's format (default: built-in)")
        ->check(CLI::ExistingFile);
    c->add_option("--scale", a->scale, "Scale of the rendered hand")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--distance", a->distance, "Wrist distance from the camera, metres")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_flag("--no-noise", a->no_noise, "Exact depth (no sensor noise)");
    return {c, [a] { return run_synth_hand(*a); }};
}

}  // namespace vscan::cli
