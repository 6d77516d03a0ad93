#pragma once
/// @brief Sparse ICP (Bouaziz, Tagliasacchi, Pauly, "Sparse Iterative Closest Point", SGP 2013):
/// minimises sum_i |z_i|^p, p < 1, subject to z_i = the residual of match i, by ADMM.
///
/// Per ICP iteration (matches fixed), ADMM alternates (paper eq. 5-7, their Algorithm 1):
///   z  <- shrink_p(residual + lambda / mu)       the lp proximal operator, per match
///   T  <- argmin sum |residual(T) - z + lambda / mu|^2   an ordinary rigid fit (inner solve)
///   lambda <- lambda + mu (residual - z),  mu <- min(alpha mu, max_mu)
/// Point-to-point: residual = T x - y (3-vector), inner solve closed form (Kabsch / Umeyama).
/// Point-to-plane: residual = n . (T x - y) (scalar), inner solve one linearised 6x6 step.
/// Data are scaled to a unit bounding-box diagonal inside, so mu does not depend on units.
#include <Eigen/Geometry>

#include "icp/correspondence.hpp"
#include "icp/point_cloud.hpp"
#include "icp/result.hpp"

namespace vscan::icp {

struct SparseIcpConfig {
    bool point_to_plane = false;
    float p = 0.5f;       ///< the norm's exponent, 0 < p <= 1
    double mu = 10.0;     ///< initial ADMM penalty (unit-diagonal data)
    double alpha = 1.2;   ///< penalty growth per outer iteration
    double max_mu = 1e5;  ///< penalty cap
    int max_icp = 30;     ///< correspondence updates
    int max_outer = 30;   ///< ADMM iterations per correspondence update
    int max_inner = 1;    ///< z / T alternations per ADMM iteration
    double stop = 1e-5;   ///< max point displacement (unit-diagonal data) that stops a loop
    float max_distance = INFINITY;  ///< correspondence gate, target units (lp handles the rest)
    double scale = 0;               ///< normalisation length; 0: the target's bounding-box diagonal
};

/// @brief The scalar lp proximal operator: argmin_z |z|^p + (mu / 2)(z - h)^2 for h >= 0,
/// exactly 0 below the threshold h_a = B_a + (p / mu) B_a^(p-1), B_a = (2 (1 - p) / mu)^(1/(2-p)),
/// and above it the fixed point beta = 1 - (p / mu) h^(p-2) beta^(p-1) iterated from
/// (B_a / h + 1) / 2 (Bouaziz et al. 2013, sec. 3.3 and their code); z = beta h.
[[nodiscard]] double shrink_lp(double h, double mu, double p);

/// @brief Runs Sparse ICP from T_init; Result.transform is T_target_source. rmse is the
/// residual's RMSE over matches whose residual is below 1% of the scale (the sparse solution's
/// inliers, which define inliers / inlier_ratio as well).
[[nodiscard]] Result sparse_icp(const PointCloud& source, const CorrespondenceSearch& target,
                                const Eigen::Isometry3d& T_init, const SparseIcpConfig& config);

}  // namespace vscan::icp
