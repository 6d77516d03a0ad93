#include "trackers/hand/synth_hand.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <sstream>

#include "io/file_util.hpp"
#include "io/image_io.hpp"
#include "io/sequence.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::hand {

Intrinsics default_hand_intrinsics() {
    Intrinsics K;
    K.fx = K.fy = 260.0;
    K.cx = 159.5;
    K.cy = 119.5;
    K.width = 320;
    K.height = 240;
    return K;
}

datasets::NoiseConfig HandSynthConfig::hand_noise() {
    datasets::NoiseConfig n;
    n.min_depth = 0.15;
    n.projector_shadow = false;
    return n;
}

namespace {

/// Palm towards the camera (hand -z along camera -z), fingers up (hand y along camera -y).
Eigen::Matrix3d base_rotation() {
    return Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).matrix();
}

HandPose clamp_to_limits(const HandGeometry& g, HandPose p) {
    p.angles = p.angles.cwiseMax(g.lower).cwiseMin(g.upper);
    return p;
}

}  // namespace

std::vector<HandPose> synth_hand_motion(const HandGeometry& geometry,
                                        const HandSynthConfig& config) {
    std::vector<HandPose> poses;
    // The wrist sits below the image centre so that the fingers, pointing up, are in view.
    const Eigen::Vector3d base(0.0, 0.06, config.distance);
    if (!config.postures.empty()) {
        const auto& P = config.postures;
        const size_t first = size_t(std::max(config.first_posture, 0)) % P.size();
        const Eigen::Vector3d t0 = P[first].head<3>();
        for (int k = 0; k < config.frames; ++k) {
            const Posture& q = P[(first + size_t(k)) % P.size()];
            HandPose p;
            const Eigen::Matrix3d Rq = (Eigen::AngleAxisd(q[3], Eigen::Vector3d::UnitX()) *
                                        Eigen::AngleAxisd(q[4], Eigen::Vector3d::UnitY()) *
                                        Eigen::AngleAxisd(q[5], Eigen::Vector3d::UnitZ()))
                                           .matrix();
            p.R = base_rotation() * Rq;
            p.t = base + base_rotation() * (q.head<3>() - t0) * 1e-3;
            p.angles = q.tail<kAngles>();
            poses.push_back(clamp_to_limits(geometry, p));
        }
        return poses;
    }
    // Built-in motion: each angle a sum of two sines within its comfortable range, at its own
    // pace (0.15-0.5 Hz); the wrist turns by up to ~25 degrees and moves by a few centimetres.
    std::mt19937 rng(config.seed);
    std::uniform_real_distribution<double> phase(0, 2 * M_PI), freq(0.15, 0.5);
    std::array<double, kAngles> f1, f2, p1, p2;
    for (int i = 0; i < kAngles; ++i)
        f1[size_t(i)] = freq(rng), f2[size_t(i)] = freq(rng), p1[size_t(i)] = phase(rng),
        p2[size_t(i)] = phase(rng);
    std::array<double, 6> g1, q1;
    for (int i = 0; i < 6; ++i) g1[size_t(i)] = freq(rng) * 0.6, q1[size_t(i)] = phase(rng);
    for (int k = 0; k < config.frames; ++k) {
        const double t = k / config.fps;
        HandPose p;
        for (int i = 0; i < kAngles; ++i) {
            const bool abduction = i % 4 == 0;
            // Flexion between relaxed-open and three quarters closed; abduction near neutral.
            const double lo = abduction ? -0.15 : std::max(geometry.lower[i] * 0.75, -1.3);
            const double hi = abduction ? 0.2 : 0.1;
            const double s = 0.5 + 0.35 * std::sin(2 * M_PI * f1[size_t(i)] * t + p1[size_t(i)]) +
                             0.15 * std::sin(2 * M_PI * f2[size_t(i)] * t + p2[size_t(i)]);
            p.angles[i] = lo + (hi - lo) * s;
        }
        // Fingers of one hand move together more often than not: share the flexion pace.
        const Eigen::Vector3d rot(0.35 * std::sin(2 * M_PI * g1[0] * t + q1[0]),
                                  0.45 * std::sin(2 * M_PI * g1[1] * t + q1[1]),
                                  0.3 * std::sin(2 * M_PI * g1[2] * t + q1[2]));
        p.R = base_rotation() * Eigen::AngleAxisd(rot.norm(), rot.normalized()).matrix();
        p.t = base + Eigen::Vector3d(0.03 * std::sin(2 * M_PI * g1[3] * t + q1[3]),
                                     0.02 * std::sin(2 * M_PI * g1[4] * t + q1[4]),
                                     0.05 * std::sin(2 * M_PI * g1[5] * t + q1[5]));
        poses.push_back(clamp_to_limits(geometry, p));
    }
    return poses;
}

HandSynthFrame render_hand(const HandGeometry& geometry, const HandPose& pose, const Intrinsics& K,
                           const datasets::NoiseConfig& noise, uint64_t noise_seed) {
    const TriMesh mesh = hand_mesh(geometry, pose, nullptr, 2);
    const raycast::MeshScene scene(mesh);
    const raycast::MeshRender exact = scene.render(K, Eigen::Isometry3d::Identity());
    HandSynthFrame f;
    f.pose = pose;
    f.depth = noise.enabled ? datasets::apply_depth_noise(exact, K, noise, noise_seed, &scene)
                            : exact.depth;
    f.mask = Image<uint8_t>(K.width, K.height, 0);
    for (size_t i = 0; i < f.depth.size(); ++i)
        if (exact.depth.data[i] > 0 && f.depth.data[i] > 0) f.mask.data[i] = 255;
    return f;
}

HandSynthSummary write_hand_sequence(const std::string& directory, const HandGeometry& geometry,
                                     const HandSynthConfig& config,
                                     const std::function<void(int, int)>& progress) {
    const auto t0 = std::chrono::steady_clock::now();
    TumSequenceWriter writer(directory, 5000.0);  // depth only, no colour
    ensure_writable_directory(directory + "/mask");
    const auto poses = synth_hand_motion(geometry, config);
    PoseTrack gt_poses;
    JointTrack gt_joints;
    HandSynthSummary summary;
    for (int k = 0; k < int(poses.size()); ++k) {
        const double stamp = config.start_time + k / config.fps;
        const HandSynthFrame f = render_hand(geometry, poses[size_t(k)], config.K, config.noise,
                                             datasets::frame_seed(config.seed, k));
        const std::string name = writer.write_frame(stamp, f.depth, ColorImage{});
        write_mask(directory + "/mask/" + name, f.mask);
        gt_poses.timestamps.push_back(stamp);
        gt_poses.poses.push_back(f.pose);
        gt_joints.timestamps.push_back(stamp);
        gt_joints.joints.push_back(joint_positions(geometry, f.pose));
        size_t pixels = 0;
        for (uint8_t m : f.mask.data) pixels += m ? 1 : 0;
        summary.hand_pixels += double(pixels);
        ++summary.frames;
        if (progress) progress(k + 1, int(poses.size()));
    }
    writer.finish();
    write_poses_csv(directory + "/groundtruth_poses.csv", gt_poses);
    write_joints_csv(directory + "/groundtruth_joints.csv", gt_joints);
    write_camera_file(directory + "/camera.txt", config.K);
    if (summary.frames) summary.hand_pixels /= summary.frames;
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return summary;
}

}  // namespace vscan::hand
