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
    /// max_rmse_wide_overlap is accepted where the inlier ratio is at least wide_overlap_ratio
    /// (the residuals and ratios these bounds separate: docs/SCANNER.md, "Tracking gates").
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
    /// The sensor's depth range, metres: the one setting of every stage that reads depth. The
    /// Scanner writes it into the volume's, the preprocessing's and the surfel backend's range
    /// and the raycast's near plane; a ScanConfig that sets one of those copies to another
    /// value is refused (std::invalid_argument). The raycast's far end (raycast.max_depth) is
    /// the length of a ray, not a sensor limit: a surface fused from another pose may lie
    /// beyond max_depth of this one.
    float min_depth = 0.2f, max_depth = 4.0f;
    tsdf::VolumeConfig volume;  ///< the TSDF backend; the surfel backend meshes at its voxel size
    SurfelConfig surfels;       ///< the surfel backend
    PreprocessConfig preprocess;
    /// Tracking runs at the prediction's resolution (level 1, 320x240) and coarser: a
    /// full-resolution level would match four source points to each model pixel, at four times
    /// the cost, for no gain in accuracy. The photometric term (lambda 15) and the noise
    /// weighting run at that finest level; 6 iterations there, 4 at the coarse one. A second
    /// photometric term (lambda 10) compares the frame with the previous frame's luma, which
    /// is sharp where the fused colour is blurred; it is on only with the first (color_weight
    /// 0 is geometry only). The measurements behind these defaults: docs/SCANNER.md.
    icp::ProjectiveIcpConfig icp{.iterations = {0, 6, 4},
                                 .color_weight = 15.0f,
                                 .frame_color_weight = 10.0f,
                                 .color_max_level = 1,
                                 .noise_weighting = 1.0f,
                                 .noise_max_level = 1};
    /// The depth camera's rolling-shutter readout, milliseconds (0: a global shutter): the
    /// time from its first row to its last. Tracking then moves each row to the middle row's
    /// pose at the frame's own velocity (icp::RollingShutter). Off by default: it is a property
    /// of the sensor, and a wrong value costs accuracy (docs/BENCHMARKS.md).
    float rolling_shutter_ms = 0.0f;
    /// The prediction at level 1 (a quarter of the rays): tracking runs at that resolution.
    raycast::RaycastConfig raycast{.level = 1};
    TrackingGates gates;
    RecoveryConfig recovery;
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

    /// Checkpoints: the tracking state (last pose and time, the prediction the next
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
    /// The last tracked frame's luma at the prediction's resolution (empty without colour), for
    /// the frame-to-frame photometric term: the prediction is rendered at that frame's pose.
    Image<float> previous_intensity_;
};

}  // namespace vscan::scanner
