#pragma once
/// @brief KinectFusion's frame-to-model ICP: projective data association against an
/// image-shaped model, point-to-plane residual, coarse to fine, Gauss-Newton on SE(3).
#include <vector>

#include <Eigen/Geometry>

#include "icp/result.hpp"
#include "io/image.hpp"
#include "io/intrinsics.hpp"

namespace vscan::icp {

/// An image-shaped model: world-frame vertices and normals as seen by camera K at T_world_camera
/// (NaN where empty). Correspondences are found by projecting into it.
struct ProjectiveModel {
    const PointMap* vertices = nullptr;
    const PointMap* normals = nullptr;
    Intrinsics K;
    Eigen::Isometry3d T_world_camera = Eigen::Isometry3d::Identity();
    /// Optional: intensity in [0, 1] per model pixel (NaN where empty), for the photometric term.
    const Image<float>* intensity = nullptr;
    /// Optional: the previous frame's intensity, pixel for pixel with the model's maps (the
    /// model rendered at that frame's pose, as a frame-to-model tracker's prediction is), for
    /// the second photometric term (ProjectiveIcpConfig::frame_color_weight).
    const Image<float>* previous_intensity = nullptr;
};

/// One level of the source (the new frame), camera frame.
struct SourceLevel {
    const PointMap* vertices = nullptr;
    const PointMap* normals = nullptr;  ///< for the normal-angle gate
    /// Optional: intensity in [0, 1] per source pixel, for the photometric term.
    const Image<float>* intensity = nullptr;
};

struct ProjectiveIcpConfig {
    std::vector<int> iterations = {10, 5, 4};  ///< per level, finest first
    float max_distance = 0.10f;                ///< metres, correspondence gate
    float max_normal_angle_deg = 30.0f;        ///< normal-angle gate
    float huber_delta = 0.01f;                 ///< metres, robust weight on the residual
    /// Stop a level when |dx| (rad, m) falls below: 10 um / 10 urad, far under the sensor's
    /// noise, so a tighter tolerance only costs iterations (docs/SCANNER.md).
    double tolerance = 1e-5;
    bool deterministic = true;  ///< result independent of the thread count
    /// Relative weight lambda of the photometric term (0: geometry only): E = sum rho(r_plane) +
    /// w sum rho_c(r_photo), r_photo an intensity difference in [0, 1] units, with w = lambda
    /// sigma_g^2 / sigma_p^2 set at a level's first linearisation from each term's own mean
    /// robust-weighted square residual, then held for the level (each term weighted by its
    /// inverse variance; lambda 1 would trust a photometric row as much as a geometric one). Used
    /// at levels <= color_max_level where the source and the model have intensity images.
    float color_weight = 0.0f;
    float color_huber_delta = 0.1f;  ///< intensity units: robust weight on r_photo
    /// Relative weight of a second photometric term, against the previous frame's intensity
    /// (ProjectiveModel::previous_intensity) instead of the model's colour, balanced the same
    /// way (its own sigma^2) and at the same levels. The fused colour is blurred by the voxels
    /// and averaged over exposures but holds over many frames; one frame's is sharp and of
    /// nearly the same exposure but constrains only the motion since that frame. 0: off.
    float frame_color_weight = 0.0f;
    /// No photometric rows at the model's depth discontinuities: a model pixel whose 3D distance
    /// to its right or lower neighbour exceeds this fraction of its range from the model camera
    /// (a jump, or a surface steeper than about 75 degrees to the ray at the 320x240 level, whose
    /// pixels are 0.4 % of the range apart) is left out, and so is that neighbour. There the fused
    /// colour mixes foreground and background and its gradient is not the surface's. 0: off.
    float color_discontinuity = 0.015f;
    /// The photometric term runs at levels <= this (0: the finest only). The finest level's
    /// minimum is the answer; the coarse levels find the basin, and the term there only costs
    /// time.
    int color_max_level = 0;
    /// Weights each point-to-plane row by the depth sensor's axial noise at depth z (of the
    /// model point, in the model camera: the measured depth would correlate the weight with
    /// the noise), relative to 1 m: r' = r sigma(1) / sigma(z), sigma(z) = 0.0012 + 0.0019 (z -
    /// 0.4)^2 (Kinect, Nguyen, Izadi, Lovell 2012), before the Huber weight. Far, noisy points
    /// count less. 0 off, 1 the full inverse-variance weight; values between blend the exponent.
    float noise_weighting = 0.0f;
    /// The noise weighting applies at levels <= this (0: the finest only). The coarse levels
    /// find the motion with every point at full weight: far structure widens the basin of
    /// convergence under fast rotation.
    int noise_max_level = 0;
};

/// @brief A rolling-shutter camera: its rows are exposed one after another, top first, over
/// `readout` (a fraction of the time between the previous frame and this one), so under motion
/// each row sees the scene from its own pose. With readout > 0, align_projective takes the
/// camera to move at constant velocity from T_world_previous (the previous frame's pose, at the
/// middle of its exposure) to the estimate T (this frame's middle row), and each source row v of
/// h is first moved to where the middle row's camera would see it: p <- M^tau p with M =
/// T_world_previous^-1 T and tau = readout ((v + 0.5) / h - 0.5) (Kerl, Stueckler, Cremers, ICCV
/// 2015, model the same in a continuous-time trajectory). M follows the estimate at every
/// iteration; its dependence on T is left out of the Jacobian (a fixed point, as the
/// correspondences are).
struct RollingShutter {
    double readout = 0;  ///< 0: global shutter
    Eigen::Isometry3d T_world_previous = Eigen::Isometry3d::Identity();
};

/// @brief Aligns source levels (finest first; levels[l] matches model resolution only at l = 0:
/// the model is sampled at full resolution, with source pixels projected through model.K) to
/// the model, starting at T_world_camera_init. Returns T_world_camera of the source.
///
/// Levels run from the coarsest (index min(levels, iterations) - 1) to 0, each for up to
/// config.iterations[l] Gauss-Newton steps (0 skips a level). Per source vertex p (camera
/// frame): p_w = T p; the model pixel is round(project(model.K, T_model^-1 p_w)); a valid model
/// vertex q and normal n there, |p_w - q| < max_distance and angle(R n_src, n) <
/// max_normal_angle (skipped where levels[l].normals is null; an invalid source normal rejects)
/// make an inlier with residual r = n . (p_w - q), Huber weight, and Jacobian
/// [((p_w - c) x n)^T, n^T] for the left update T <- exp_se3_about(dx, c) T, c = the camera
/// centre at that iteration (icp/se3.hpp). A level stops when |dx| < tolerance.
///
/// Photometric term (combined 2D/3D registration, as in Whelan et al., "Robust real-time visual
/// odometry for dense RGB-D mapping", ICRA 2013, and ElasticFusion): with color_weight > 0 and
/// intensity images on both sides, every geometric inlier p of the source level whose
/// resolution is the model intensity image's (or of level l, if coarser) also gives r_photo =
/// I_model(project(p_m)) - I_source(p), bilinear in the model image, with Jacobian
/// [((p_w - c) x g)^T, g^T], g = R_world_model J_project(p_m)^T grad I_model (central
/// differences, bilinear), Huber weight (color_huber_delta). The two terms are accumulated
/// apart and joined with the weight w above. inliers and rmse report the geometric term alone;
/// min_eigenvalue and condition are of the system solved (both terms: texture makes a plane
/// seen alone well-conditioned).
///
/// Result: converged = the last level that ran stopped on the tolerance; inliers, inlier_ratio
/// (over valid source vertices), rmse (plain, unweighted RMSE of r over inliers, metres),
/// min_eigenvalue (of J^T W J / inliers) and condition come from the last linearisation, i.e.
/// before its own update, at the finest level run. Fewer than 6 inliers or a non-finite step
/// ends a level without updating. Deterministic (bitwise, any thread count) when
/// config.deterministic. Throws std::invalid_argument on missing maps or mismatched sizes
/// (model maps must be model.K.width x model.K.height).
[[nodiscard]] Result align_projective(const std::vector<SourceLevel>& levels,
                                      const ProjectiveModel& model,
                                      const Eigen::Isometry3d& T_world_camera_init,
                                      const ProjectiveIcpConfig& config = {},
                                      const RollingShutter& rolling_shutter = {});

}  // namespace vscan::icp
