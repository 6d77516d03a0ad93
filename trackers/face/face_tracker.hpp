#pragma once
/// @brief Per-frame face tracking from depth (Weise et al. 2011, on the core's solver):
///
///   1. the face's pixels: the nearest blob in a depth band (trackers/common/segment.hpp), or a
///      region of interest; their points and normals (an organised map);
///   2. the head pose by robust point-to-plane ICP against the current expression, on the rigid
///      vertices (the face without mouth and eyes), expression weights held;
///   3. pose and expression weights jointly: point-to-plane data term (model vertices to the
///      depth by projective lookup at their sub-pixel projection, the depth interpolated on the
///      vertex's ray), temporal smoothness about the weights predicted from the last ones and
///      their velocity, an l1 sparsity prior on the weights, damping, the weights' [0, 1]
///      bounds as the core's box;
///      plus, when the frame has 2D landmarks, the core's ProjectedLandmarkTerm on the rig's
///      landmark vertices (pixels, Huber kernel; the rigid landmarks in step 2 as well); and,
///      with colour, the colour term (photometric.hpp): each model point keeps the grey value
///      of the model's texture, a running mean of what the tracked frames saw at it;
///   4. failure detection: a frame whose data RMSE is far above the recent ones starts again
///      from the rigid pose with neutral weights, and keeps the better fit.
/// Identity weights (when the rig has identity shapes) and the person's scale are fitted on the
/// first frames (calibration) and then held.
#include <optional>
#include <vector>

#include "io/camera.hpp"
#include "io/image.hpp"
#include "trackers/common/segment.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/landmarks.hpp"

namespace vscan::face {

struct FaceTrackerConfig {
    trackers::SegmentConfig segment{0.25, 0.2, 2.0, 400};
    /// Model vertices in the data term (spread over the face: ICT's face area thinned by 2).
    /// The rigid stage's 2 iterations, the joint stage's 5 and the colour term on every other
    /// point pay for them (docs/FACE.md: 1500 points, 4 + 6 iterations and every point in the
    /// colour term ran at the same speed, ICT weight RMSE 0.075 against 0.070).
    int max_points = 2000;
    int rigid_iterations = 2;
    int full_iterations = 5;
    double max_distance = 0.02;  ///< correspondence gate, metres
    /// Depth-term matches interpolated at the model point's sub-pixel projection (else the
    /// nearest pixel of its 3x3 window).
    bool subpixel_lookup = true;
    double kernel_scale = 0.003;       ///< Tukey scale on the point-to-plane residual, metres
    double max_normal_angle_deg = 60;  ///< model and data normals further apart: no match
    double temporal_weight = 1;        ///< relative (see face_tracker.cpp)
    /// The temporal prior's mean: the last weights plus this share of their velocity (a running
    /// mean of the frame-to-frame change over about 1 / (1 - temporal_velocity_memory) frames);
    /// 0: the last weights.
    double temporal_velocity = 1;
    double temporal_velocity_memory = 0.5;
    double sparsity_weight = 1;
    double damping = 1;
    double fail_ratio = 3.0;  ///< RMSE over this x the recent median re-initialises
    /// 0: pose and weights solved jointly in the joint stage; N > 0: alternated instead, N
    /// rounds of the weights with the pose held then the pose with the weights held, the joint
    /// stage's iterations shared among them.
    int alternate_rounds = 0;
    bool calibrate_scale = true;  ///< calibration fits the person's scale too
    double scale_sigma = 0.1;     ///< the scale's prior: a Gaussian about 1 of this deviation
    /// Calibration holds the mean over the fitted frames after this share of them (the first
    /// ones are still converging from the mean face).
    double calibration_skip = 0.5;
    /// 2D landmarks (relative weight, see face_tracker.cpp; 0: not used), the Huber scale in
    /// pixels, and whether the rigid stage uses the rig's rigid landmarks too.
    double landmark_weight = 1;
    double landmark_kernel_px = 2;
    bool rigid_landmarks = true;
    /// The colour term (photometric.hpp; 0: off): relative weight (see face_tracker.cpp), the
    /// Huber scale on the grey residual ([0, 1]), the blur of the grey image (pixels), and
    /// whether the rigid stage uses it too.
    double photometric_weight = 1;
    double photometric_kernel = 0.002;
    double photometric_blur_px = 1.0;
    /// The model's texture: each point's grey value is the running mean of what the last
    /// `photometric_memory` frames saw at it (1: the previous frame alone).
    int photometric_memory = 100;
    int photometric_stride = 2;  ///< every Nth of the depth term's model points in the term
    bool rigid_photometric = false;
    /// The first frame's pose: model +z (the face's front) towards the camera, y up.
    bool facing_camera = true;
};

struct FaceFrameResult {
    FaceState state;
    bool face_found = false;
    bool reinitialised = false;
    bool identity_fitted = false;  ///< the identity weights were free (calibrating)
    double rmse_mm = 0;            ///< point-to-plane RMSE of the inlier matches
    size_t matches = 0;
    int landmarks = 0;            ///< 2D landmarks in the fit (seen, and the term on)
    double landmark_rmse_px = 0;  ///< RMSE of their reprojection, pixels
    int photometric = 0;          ///< model points in the colour term (0: not used)
    double photometric_rmse = 0;  ///< RMSE of their grey residuals ([0, 1]), inliers
    int iterations = 0;
    double ms = 0;
};

class FaceTracker {
  public:
    FaceTracker(const BlendshapeRig& rig, const FaceTrackerConfig& config = {});

    /// Tracks one frame (depth in metres). `roi` (x, y, w, h), if given, limits the face to it.
    /// `landmarks`, if given, are the frame's 2D landmarks (one per rig landmark, NaN where not
    /// seen; pixels of a camera with intrinsics K at the depth camera's pose); another count
    /// throws std::invalid_argument. `color`, if given (registered to the depth, same size),
    /// feeds the colour term from the second frame on (when photometric_weight > 0).
    FaceFrameResult track(const DepthImage& depth, const Intrinsics& K,
                          const std::optional<Eigen::Vector4i>& roi = std::nullopt,
                          const Landmarks2D* landmarks = nullptr,
                          const ColorImage* color = nullptr);
    /// Calibration: while on, identity weights and the scale are free (fitted with the pose and
    /// expression) and each frame's are collected; switching it off sets their mean and holds
    /// it.
    void set_calibrating(bool on);
    [[nodiscard]] const BlendshapeRig& rig() const { return *rig_; }
    [[nodiscard]] int reinitialisations() const { return reinitialisations_; }
    [[nodiscard]] bool calibrating() const { return calibrating_; }
    /// The identity weights held (after calibration) or being fitted.
    [[nodiscard]] const Eigen::VectorXd& identity() const { return previous_.identity; }
    /// The person's scale held (after calibration) or being fitted; 1 before.
    [[nodiscard]] double scale() const { return previous_.scale; }

  private:
    const BlendshapeRig* rig_;
    FaceTrackerConfig config_;
    FaceModel model_;
    size_t data_points_ = 0;               // model points 0..data_points_-1: the depth data term
    std::vector<size_t> rigid_points_;     // indices into the model's points
    std::vector<size_t> landmark_points_;  // per rig landmark, its model point
    bool have_previous_ = false, calibrating_ = false;
    FaceState previous_;
    Eigen::VectorXd velocity_;                 // the weights' running frame-to-frame change
    Eigen::VectorXd predicted_;                // the temporal prior's mean for this frame
    std::vector<FaceState> identity_samples_;  // the calibration frames' fits
    std::vector<double> recent_rmse_;
    int reinitialisations_ = 0;
    Image<float> previous_grey_;      // the last tracked frame's grey image (colour term)
    DepthImage previous_depth_;       // and its depth, for the visibility of its model points
    std::vector<double> texture_;     // per depth-term model point: grey, running mean
    std::vector<int> texture_count_;  // frames in it

    /// The colour term's observations: model points seen in the previous frame (facing the
    /// camera, not hidden), each with the grey value there.
    struct Photometric {
        const Image<float>* grey = nullptr;
        std::vector<std::pair<size_t, double>> points;
    };
    [[nodiscard]] Photometric photometric_points(const Intrinsics& K, const Image<float>& grey);
    FaceFrameResult solve(const PointMap& points, const PointMap& normals, const Intrinsics& K,
                          const FaceState& start, bool temporal, int iterations_scale,
                          const Landmarks2D* landmarks, const Photometric& photometric);
};

}  // namespace vscan::face
