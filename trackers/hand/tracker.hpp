#pragma once
/// @brief Per-frame hand tracking from depth (htrack's articulated ICP, Tagliasacchi et al.
/// 2015, on the core's solver):
///
///   1. the hand's pixels: a given mask, or the nearest blob in a depth band
///   (trackers::segment_nearest_blob);
///   2. data points: those pixels back-projected, thinned to at most `max_points`;
///   3. rigid-only iterations (finger angles held), then all 26 parameters, warm-started from
///      the previous frame, minimising
///        E = E_data (data -> model surface, point-to-plane + point-to-point, robust kernel)
///          + E_2D (model samples outside the mask pulled in along its distance transform)
///          + E_pose (Gaussian pose-space prior) + E_temporal (|theta - theta_prev|^2)
///          + E_collision (finger-finger) + damping, joint limits as the core's box bounds;
///   4. failure detection: E3D or E2D over a threshold (or a frame after a lost one) starts
///      re-initialisation from canonical poses aligned to the points' principal axes (several
///      wrist rotations), keeping the best fit.
#include <optional>
#include <string>
#include <vector>

#include "icp/solver.hpp"
#include "io/camera.hpp"
#include "io/image.hpp"
#include "trackers/common/segment.hpp"
#include "trackers/hand/hand_model.hpp"
#include "trackers/hand/hand_terms.hpp"

namespace vscan::hand {

struct HandTrackerConfig {
    trackers::SegmentConfig segment;  ///< the nearest blob when there is no mask
    int max_points = 500;             ///< data points per frame after thinning
    int rigid_iterations = 4;         ///< finger angles held
    int full_iterations = 10;         ///< all parameters
    double max_distance = 0.04;       ///< metres: data points farther from the model are ignored
    double kernel_scale = 0.012;      ///< Huber scale on the point-to-plane residual (metres)
    double point_weight = 0.2;        ///< point-to-point share beside point-to-plane
    double silhouette_weight = 1;     ///< relative to the data term (see tracker.cpp)
    double pose_prior_weight = 1;
    double temporal_weight = 1;
    double collision_weight = 1;
    double damping = 1;
    /// Failure detection: a fit whose E3D (mm) or E2D (pixels) exceeds both its floor here and
    /// `fail_ratio` x the median of the last 30 tracked frames is re-initialised (relative, so
    /// that a noisier sensor does not re-initialise every frame).
    double fail_e3d_mm = 3.0;
    double fail_e2d_px = 2.0;
    double fail_ratio = 2.0;
    int reinit_rolls = 3;           ///< wrist rotations tried per principal-axis hypothesis
    double sample_spacing = 0.006;  ///< model surface samples for the silhouette term (metres)
};

/// What one frame gave.
struct HandFrameResult {
    HandPose pose;
    bool hand_found = false;     ///< pixels were found (else the pose is the last one)
    bool reinitialised = false;  ///< failure detection started a re-initialisation
    double e3d_mm = 0;           ///< mean distance of the data points to the model surface
    double e2d_px = 0;   ///< mean distance-transform value of the model's samples that project
                         ///< outside the hand mask, over all samples (0: inside everywhere)
    int iterations = 0;  ///< solver steps
    size_t points = 0;   ///< data points used
    double ms = 0;       ///< tracking time of the frame (wall clock)
};

class HandTracker {
  public:
    HandTracker(HandGeometry geometry, const HandTrackerConfig& config = {},
                PosePrior prior = default_pose_prior());

    /// Tracks one frame. `mask` (optional) is the sensor's hand mask; throws
    /// std::invalid_argument when its size differs from the depth's.
    HandFrameResult track(const DepthImage& depth, const Intrinsics& K,
                          const Image<uint8_t>* mask = nullptr);
    /// Fits one frame from `start` (no temporal term, no failure detection): what tracking and
    /// re-initialisation run, exposed for tests and calibration.
    HandFrameResult fit(const DepthImage& depth, const Intrinsics& K, const Image<uint8_t>* mask,
                        const HandPose& start, bool use_temporal);

    /// The best fit (E3D + 0.5 E2D) of one frame from `start` (if given) and from every
    /// canonical pose aligned to its points: what re-initialisation and calibration run.
    HandFrameResult fit_search(const DepthImage& depth, const Intrinsics& K,
                               const Image<uint8_t>* mask, const HandPose* start);

    /// Sets the hand's scale (per-user calibration), keeping the current pose.
    void set_scale(double s);
    [[nodiscard]] double scale() const { return scale_; }
    [[nodiscard]] const HandModel& model() const { return model_; }
    [[nodiscard]] const HandTrackerConfig& config() const { return config_; }
    [[nodiscard]] int reinitialisations() const { return reinitialisations_; }
    /// The pose the next frame starts from (after calibration refits the first frames).
    void set_previous(const HandPose& pose) {
        previous_ = pose;
        have_previous_ = true;
    }
    /// Forgets the previous frame: the next one is initialised from canonical poses.
    void reset() { have_previous_ = false; }
    /// The E3D and E2D above which the next frame counts as failed (see HandTrackerConfig).
    [[nodiscard]] std::pair<double, double> failure_thresholds() const;

  private:
    HandGeometry base_geometry_;
    HandTrackerConfig config_;
    PosePrior prior_;
    HandModel model_;
    double scale_ = 1.0;
    bool have_previous_ = false;
    HandPose previous_;
    int reinitialisations_ = 0;
    std::vector<double> recent_e3d_, recent_e2d_;  // of the last tracked frames
    icp::SolverWorkspace workspace_;

    struct FrameData;
    [[nodiscard]] FrameData prepare(const DepthImage& depth, const Intrinsics& K,
                                    const Image<uint8_t>* mask) const;
    /// `iterations_scale` multiplies the full-parameter iterations (starts far from the answer).
    HandFrameResult solve(const FrameData& data, const HandPose& start, bool use_temporal,
                          int iterations_scale = 1);
    [[nodiscard]] std::vector<HandPose> canonical_poses(const FrameData& data) const;
};

/// Picks the scale (in [lo, hi]) that fits the given frames best, by golden-section search on
/// the mean of E3D (mm) + 0.5 E2D (pixels) of each frame's best fit (on a coarse grid: the
/// first frame searched from canonical poses too, each later one from its pose or the previous
/// frame's fit, so that a first frame initialised wrongly at the wrong scale does not hold the
/// search): E3D alone cannot see a model too large (its extra surface has no
/// data), the silhouette does. Sets the scale on the tracker, updates `poses` to the fits at
/// that scale and returns it.
double calibrate_scale(HandTracker& tracker, const std::vector<const DepthImage*>& depths,
                       const std::vector<const Image<uint8_t>*>& masks,
                       std::vector<HandPose>& poses, const Intrinsics& K, double lo = 0.7,
                       double hi = 1.3);

}  // namespace vscan::hand
