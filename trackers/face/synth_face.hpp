#pragma once
/// @brief Synthetic face sequences (a rig posed along a head motion and an expression
/// trajectory, rendered with Embree, Kinect-like noise) and the face tracker's files
/// (coefficients.csv).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "datasets/synth.hpp"
#include "io/camera.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/landmarks.hpp"

namespace vscan::face {

/// The rendered skin: a procedural albedo fixed to the neutral's vertices (so it moves with the
/// skin), the base skin tone times 1 + contrast n, n a sum of value-noise octaves of 2, 4, 8 and
/// 16 mm wavelength in [-1, 1] (blotches and freckles), and camera noise on the colour.
struct FaceAppearance {
    double texture_contrast = 0.2;  ///< 0: a uniform skin (no texture for the colour term)
    double color_noise = 2.0;       ///< Gaussian, grey levels of 255 per channel (with noise)
};
/// The per-vertex colour (0..255) of `rig`'s skin under `appearance`.
[[nodiscard]] std::vector<Eigen::Vector3f> skin_albedo(const BlendshapeRig& rig,
                                                       const FaceAppearance& appearance);

struct FaceSynthConfig {
    int frames = 90;
    uint32_t seed = 1;
    Intrinsics K = datasets::SynthConfig::default_intrinsics();  ///< 640 x 480, tum-fr1
    double fps = 30.0;
    double start_time = 1700000000.0;
    double distance = 0.65;  ///< metres from the camera to the head's origin
    datasets::NoiseConfig noise;
    Eigen::VectorXd identity;  ///< the rendered person's identity weights (empty: neutral)
    double scale = 1.0;        ///< the rendered person's scale (FaceState::scale)
    bool landmarks = true;     ///< write landmarks/<stem>.txt (when the rig has landmarks)
    LandmarkSynthConfig landmark;
    FaceAppearance appearance;
};

/// Head poses (yaw up to 25 degrees, pitch 12, roll 6, a few centimetres of motion, facing the
/// camera) and expression weights (each expression raised now and then, at most a few at once,
/// in [0, 1]) per frame.
[[nodiscard]] std::vector<FaceState> synth_face_motion(const BlendshapeRig& rig,
                                                       const FaceSynthConfig& config);

struct FaceSynthFrame {
    DepthImage depth;
    ColorImage color;
    Landmarks2D landmarks;  ///< with `landmarks` given: one per rig landmark (NaN: not seen)
};
/// Renders one frame (colour: skin_albedo, unlit, plus colour noise when `noise` is on); with
/// `landmarks`, also the rig's 2D landmarks (project_landmarks against the exact depth, noise
/// drawn from `noise_seed`).
[[nodiscard]] FaceSynthFrame render_face(const BlendshapeRig& rig, const FaceState& state,
                                         const Intrinsics& K, const datasets::NoiseConfig& noise,
                                         uint64_t noise_seed,
                                         const LandmarkSynthConfig* landmarks = nullptr,
                                         const FaceAppearance& appearance = {});

/// coefficients.csv: `timestamp,tx,ty,tz,qx,qy,qz,qw,<expression names>` (the head pose takes
/// model coordinates into the camera frame, metres).
struct CoefficientTrack {
    std::vector<std::string> names;
    std::vector<double> timestamps;
    std::vector<FaceState> states;
};
void write_coefficients_csv(const std::string& path, const CoefficientTrack& track);
/// Throws std::runtime_error naming the file and line of a malformed row.
[[nodiscard]] CoefficientTrack read_coefficients_csv(const std::string& path);

/// Writes a TUM-layout sequence: depth/, rgb/, depth.txt, rgb.txt, groundtruth.txt (the head
/// pose per frame, TUM format), groundtruth_coefficients.csv, camera.txt, with
/// `config.landmarks` (and a rig with landmarks) landmarks/<stem>.txt and landmarks/README;
/// with `meshes`, gt_mesh/<stem>.ply per frame.
void write_face_sequence(const std::string& directory, const BlendshapeRig& rig,
                         const FaceSynthConfig& config, bool meshes,
                         const std::function<void(int, int)>& progress = {});

}  // namespace vscan::face
