#pragma once
/// @brief The KinectFusion loop for one frame: preprocess → track against the model prediction
/// → integrate into the map (TSDF or surfels) → predict the model for the next frame.
#include <array>
#include <memory>
#include <string>

#include <Eigen/Geometry>

#include "icp/projective.hpp"
#include "io/camera.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"
#include "raycast/tsdf_raycast.hpp"
#include "scanner/map.hpp"
#include "scanner/preprocess.hpp"
#include "scanner/surfel_map.hpp"
#include "tsdf/volume.hpp"

namespace vscan::scanner {

struct TrackingGates {
    double min_inlier_ratio = 0.20;  ///< of valid source pixels at the finest level
    double max_rmse = 0.015;         ///< metres, point-to-plane
    /// A wrong pose leaves large residuals over little overlap; fast motion (rolling shutter,
    /// blur) leaves large residuals while most of the frame still meets the model. So up to
    /// max_rmse_wide_overlap is accepted where the inlier ratio is at least wide_overlap_ratio.
    /// Measured: the synthetic jump's wrong poses 1.9-2.3 cm at ratios 0.22-0.25; fr1_rpy's
    /// fast rotations, tracked right, 1.5-2.1 cm at 0.41-0.56 (with the photometric term;
    /// rejecting them at 2 cm lost 13 of 100 frames). The lowest ratio of a right pose on the
    /// three benchmarks: 0.39 (synthetic, 0.5 cm).
    double max_rmse_wide_overlap = 0.04;
    double wide_overlap_ratio = 0.35;
    double min_eigenvalue = 1e-6;    ///< of JᵀJ / inliers: below it the geometry is degenerate
    double max_translation = 0.15;   ///< metres between consecutive frames
    double max_rotation_deg = 15.0;  ///< degrees between consecutive frames
    /// The motion gates are per frame interval at this rate: a gap of dt seconds since the last
    /// tracked frame allows max(1, dt * fps) times as much motion.
    double fps = 30.0;
};

/// What the scanner does when a frame fails the gates: before giving up on it, a wider search
/// against the same model from the last good pose (coarse levels, wide correspondence gates),
/// then the normal ICP from where that search ended; the result must pass the same gates.
struct RecoveryConfig {
    bool enabled = true;
    float max_distance = 0.4f;                  ///< metres, correspondence gate of the search
    float max_normal_angle_deg = 60.0f;         ///< normal gate of the wide search
    std::vector<int> iterations = {0, 15, 30};  ///< per level, finest first: coarse levels only
};

struct ScanConfig {
    MapKind map = MapKind::kTsdf;  ///< the backend the frames are fused into
    /// The TSDF backend's volume; its depth range is also the preprocessing range and the
    /// surfel backend's, and the surfel backend fuses its mesh at this voxel size.
    tsdf::VolumeConfig volume;
    SurfelConfig surfels;  ///< the surfel backend
    PreprocessConfig preprocess;
    /// Tracking runs at the prediction's resolution (level 1, 320x240) and coarser: the
    /// full-resolution level would match four source points to each model pixel, at four
    /// times the cost. Measured against {10, 5, 4} (geometric): RedKitchen 2.30 -> 2.15 cm at
    /// 21 -> 28 fps, fr1_rpy 5.70 -> 5.69 cm, synthetic 3.4 -> 3.5 mm. The photometric term on
    /// by default (lambda 15, wherever colour is registered to depth): fr1_rpy 5.69 -> 2.11 cm,
    /// synthetic 3.5 -> 3.3 mm. Noise weighting at that finest level (docs/BENCHMARKS.md).
    /// 6 iterations there instead of 10 (the photometric term converges more slowly): 3 ms a
    /// frame less, fr1_rpy 2.14 cm, synthetic 3.5 mm, RedKitchen unchanged.
    icp::ProjectiveIcpConfig icp{.iterations = {0, 6, 4},
                                 .color_weight = 15.0f,
                                 .color_max_level = 1,
                                 .noise_weighting = 1.0f,
                                 .noise_max_level = 1};
    /// Level 1 by default: a quarter of the rays, the same ATE (synthetic 0.9 mm, RedKitchen
    /// 2.88 vs 2.83 cm, fr1_rpy 8.7 vs 11.4 cm) at a third of the raycast time.
    raycast::RaycastConfig raycast{.level = 1};
    TrackingGates gates;
    RecoveryConfig recovery;
    /// Start ICP from the last pose times the last motion (else from the last pose). Off by
    /// default: measured on the synthetic default (60 frames) it raised ATE from 0.9 mm to
    /// 6.6 mm and lost 12 frames; on fr1_rpy it loses frames. See docs/BENCHMARKS.md.
    bool constant_velocity = false;
};

/// Stage timings of one frame, milliseconds ("raycast" is the map's prediction: a TSDF
/// raycast or a surfel splat).
enum Stage { kDecode, kPreprocess, kTrack, kIntegrate, kRaycast, kStageCount };
inline constexpr std::array<const char*, kStageCount> kStageNames = {
    "decode", "preprocess", "track", "integrate", "raycast"};

struct FrameResult {
    int index = 0;
    double timestamp = 0;
    bool tracked = false;    ///< false: tracking failed, the frame was not fused
    bool recovered = false;  ///< tracked only by the recovery search (see RecoveryConfig)
    std::string lost_reason;
    icp::Result icp;
    Eigen::Isometry3d T_world_camera = Eigen::Isometry3d::Identity();
    std::array<double, kStageCount> ms{};
};

class Scanner {
  public:
    Scanner(const Intrinsics& K, const ScanConfig& config = {});

    /// Runs the whole per-frame loop. The first frame defines the world frame (identity).
    FrameResult process(const Frame& frame);

    /// The map the frames are fused into (config().map says which backend).
    [[nodiscard]] const Map& map() const { return *map_; }
    /// The TSDF backend's volume; throws std::logic_error when the backend is not the TSDF.
    [[nodiscard]] const tsdf::Volume& volume() const;
    [[nodiscard]] const Trajectory& trajectory() const { return trajectory_; }
    [[nodiscard]] const ScanConfig& config() const { return config_; }

    /// Checkpoints: the tracking state (last pose and time, velocity, the prediction the next
    /// frame is tracked against, the trajectory) followed by the map's (Map::save_state). A
    /// scanner of the same intrinsics and configuration that reads it back with load_state()
    /// processes the following frames exactly as this one would.
    void save_state(std::ostream& os) const;
    /// Throws std::runtime_error when the stream is truncated or not a scanner state.
    void load_state(std::istream& is);
    /// The map accessible for its memory bound (Map::set_growth).
    [[nodiscard]] Map& map() { return *map_; }

  private:
    /// Why a tracking result is rejected, or empty when it is accepted.
    [[nodiscard]] std::string reject_reason(const icp::Result& r, const Eigen::Isometry3d& T_prev,
                                            double motion_scale) const;

    Intrinsics K_;
    ScanConfig config_;
    std::unique_ptr<Map> map_;
    Trajectory trajectory_;           ///< poses of tracked frames
    FramePyramid pyramid_;            ///< the current frame's, reused across frames
    raycast::Prediction prediction_;  ///< the model the next frame is tracked against
    bool has_prediction_ = false;
    Eigen::Isometry3d T_last_ = Eigen::Isometry3d::Identity();  ///< last tracked pose
    double t_last_ = 0;             ///< timestamp of the last tracked frame
    Image<float> model_intensity_;  ///< the prediction's luma, for the photometric term
    Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();  ///< T_prev⁻¹ T_last
    int frames_seen_ = 0;
};

}  // namespace vscan::scanner
