#pragma once
/// @brief Synthetic hand sequences: the hand model posed along a motion, rendered with Embree
/// into depth and mask images with Kinect-like noise (datasets/synth.hpp's sensor model), with
/// exact ground truth (poses and joint positions).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "datasets/synth.hpp"
#include "io/camera.hpp"
#include "io/image.hpp"
#include "trackers/hand/hand_io.hpp"
#include "trackers/hand/hand_model.hpp"

namespace vscan::hand {

/// 320 x 240, fx = fy = 260 (a Kinect-like camera at half resolution, htrack's frame size).
[[nodiscard]] Intrinsics default_hand_intrinsics();

struct HandSynthConfig {
    int frames = 120;
    uint32_t seed = 1;
    Intrinsics K = default_hand_intrinsics();
    double fps = 30.0;
    double start_time = 1700000000.0;
    double distance = 0.45;  ///< metres from the camera to the wrist
    /// Postures to play (fingerfist.mat's layout), from `first_posture` on; empty: the built-in
    /// motion (every finger opening and closing at its own pace, the wrist turning and moving).
    std::vector<Posture> postures;
    int first_posture = 0;
    datasets::NoiseConfig noise = hand_noise();

    /// The sensor model for a hand at arm's length: Kinect noise, no projector shadow (the
    /// hand has nothing behind it to shadow), near range down to 0.15 m.
    static datasets::NoiseConfig hand_noise();
};

/// The poses of the sequence (frames entries): the built-in motion or the postures, played
/// with the palm towards the camera and the fingers up; angles clamped to the limits.
[[nodiscard]] std::vector<HandPose> synth_hand_motion(const HandGeometry& geometry,
                                                      const HandSynthConfig& config);

struct HandSynthFrame {
    DepthImage depth;     ///< metres, 0 = no return
    Image<uint8_t> mask;  ///< 255 where the hand was rendered and returned depth
    HandPose pose;
    double timestamp = 0;
};

/// Renders one frame of the hand in `pose` (camera at the origin, looking along +z).
[[nodiscard]] HandSynthFrame render_hand(const HandGeometry& geometry, const HandPose& pose,
                                         const Intrinsics& K, const datasets::NoiseConfig& noise,
                                         uint64_t noise_seed);

struct HandSynthSummary {
    int frames = 0;
    double seconds = 0;
    double hand_pixels = 0;  ///< mean per frame
};

/// Writes a TUM-layout sequence: depth/ (16-bit PNG, 5000 per metre), mask/ (8-bit PNG with
/// the depth image's file name), depth.txt, groundtruth_poses.csv, groundtruth_joints.csv and
/// camera.txt (`fx fy cx cy width height`). `progress(done, total)` after each frame.
HandSynthSummary write_hand_sequence(const std::string& directory, const HandGeometry& geometry,
                                     const HandSynthConfig& config,
                                     const std::function<void(int, int)>& progress = {});

}  // namespace vscan::hand
