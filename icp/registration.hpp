#pragma once
/// @brief Rigid registration of a point set to a target behind CorrespondenceSearch on the core
/// solver (icp/solver.hpp: a RigidModel and a PointToTargetTerm, IRLS with robust kernels,
/// Gauss-Newton or Levenberg-Marquardt); and the coarse-to-fine pipeline behind `vscan align`.
#include <vector>

#include <Eigen/Geometry>

#include "icp/correspondence.hpp"
#include "icp/kernels.hpp"
#include "icp/point_cloud.hpp"
#include "icp/result.hpp"
#include "icp/solver.hpp"

namespace vscan::icp {

/// One ICP run at one resolution.
struct IcpConfig {
    double point_weight = 0.0;  ///< w_point: weight of the point-to-point term
    double plane_weight = 1.0;  ///< w_plane: weight of the point-to-plane term (needs normals)
    /// On the point-to-plane residual, or on |m - q| for point-to-point rows.
    RobustKernel kernel{KernelType::Tukey, 0.05f};
    float trim_fraction = 0.7f;  ///< Trimmed kernel: fraction of matches kept per iteration
    float max_distance = 0.1f;   ///< correspondence gate (target units)
    int max_iterations = 30;
    /// Stop when the step is below this: |omega| (rad) and |v| / max_distance.
    double tolerance = 1e-4;
    SolverType solver = SolverType::GaussNewton;
    double lm_lambda = 1e-4;  ///< initial Levenberg-Marquardt damping (relative, diag scaling)
    /// A DampingTerm (E = damping |dx|^2) beside the data term; 0 adds none.
    double damping = 0.0;
};

/// @brief ICP from `T_target_source`: each iteration moves the source, finds matches within
/// max_distance, weights them by the kernel (Trimmed: its threshold recomputed from the
/// iteration's residuals) and takes one step of the core solver (minimise), which reduces the
/// normal equations deterministically (the same result for any thread count). The Result's
/// transform takes source into target; inliers, RMSE and conditioning are those of the last
/// linearisation. Throws std::invalid_argument if point-to-plane is asked of a target without
/// normals.
[[nodiscard]] Result register_rigid(const PointCloud& source, const CorrespondenceSearch& target,
                                    const Eigen::Isometry3d& T_target_source,
                                    const IcpConfig& config);

enum class Method { PointToPoint, PointToPlane, Sparse };

/// One level of the coarse-to-fine schedule; lengths are fractions of the target's bounding
/// box diagonal, so one schedule fits a bunny in metres and a dragon in hundreds of units.
struct AlignLevel {
    double voxel = 0;         ///< voxel downsampling of source and target (0: none)
    double max_distance = 0;  ///< correspondence gate
    double kernel_scale = 0;  ///< kernel scale (Tukey c, Huber delta, ...; lp's regulariser)
    int iterations = 30;
};

/// @brief The schedule that `vscan align` uses: a wide gate on a coarse level (rotations up to
/// ~45 deg), then shrinking gates and kernel scales towards full resolution.
[[nodiscard]] std::vector<AlignLevel> default_schedule();

struct AlignConfig {
    Method method = Method::PointToPlane;
    KernelType kernel = KernelType::Tukey;
    float trim_fraction = 0.7f;  ///< Trimmed kernel
    float p = 0.5f;              ///< Sparse / SparseLp exponent
    std::vector<AlignLevel> levels = default_schedule();
    int max_iterations = 0;  ///< > 0 replaces every level's iteration count
    SolverType solver = SolverType::GaussNewton;
    int normal_neighbours = 12;  ///< k of PCA normals where the clouds have none
    double tolerance = 1e-4;     ///< IcpConfig::tolerance of every level
    /// Multi-start on the first level: besides T_init, rotations by start_angle_deg about the
    /// 6 axis and 8 cube-diagonal directions (about the source centroid) are tried there and
    /// the start with the largest fitness (share of first-level source points within
    /// max(fitness_distance, voxel / 2) x D of the target) goes on. ICP alone converges from ~25
    /// deg; the starts cover rotations up to ~60 deg. 0 disables.
    double start_angle_deg = 35.0;
    double fitness_distance = 0.01;
};

/// @brief Aligns source to target: normals (PCA over k neighbours where missing or not unit),
/// then each level downsamples both clouds, builds one k-d tree over the target and runs
/// register_rigid (or sparse_icp for Method::Sparse) from the previous level's estimate.
/// With start_angle_deg > 0 the first level is run from 15 starts (see AlignConfig).
/// Result: transform T_target_source; iterations summed; the rest from the finest level.
[[nodiscard]] Result align(const PointCloud& source, const PointCloud& target,
                           const Eigen::Isometry3d& T_init, const AlignConfig& config = {});

}  // namespace vscan::icp
