#pragma once
/// @brief The geometric residuals of E_match and their Jacobians through a parameterisation.
///
/// For a moved source point m = apply(p) with Jacobian J_m = d m / d dx (3 x N) matched to
/// target point q with normal n:
///   point-to-point (Besl & McKay 1992): r = m - q (3 rows),        J = J_m
///   point-to-plane (Chen & Medioni 1992): r = n . (m - q) (1 row),  J = n^T J_m
/// Terms combine with weights, E_match = w_point sum |m - q|^2 + w_plane sum (n . (m - q))^2
/// (the seed's w1 3D + w2 2D form; the photometric 2D term lives with the image model).
#include <Eigen/Core>

#include "icp/linear_system.hpp"

namespace vscan::icp {

/// @brief Point-to-plane residual n . (m - q).
[[nodiscard]] inline double point_to_plane(const Eigen::Vector3d& m, const Eigen::Vector3d& q,
                                           const Eigen::Vector3d& n) {
    return n.dot(m - q);
}

/// @brief Its Jacobian row n^T J_m.
template <int N>
[[nodiscard]] Eigen::Matrix<double, N, 1> point_to_plane_jacobian(
    const Eigen::Vector3d& n, const Eigen::Matrix<double, 3, N>& J_m) {
    return J_m.transpose() * n;
}

/// @brief Adds the weighted point-to-point rows (m - q, J_m) with weight w to `system`.
template <int N>
void add_point_to_point(LinearSystem<N>& system, const Eigen::Vector3d& m, const Eigen::Vector3d& q,
                        const Eigen::Matrix<double, 3, N>& J_m, double w) {
    const Eigen::Vector3d r = m - q;
    for (int k = 0; k < 3; ++k) system.add(J_m.row(k).transpose(), r(k), w);
}

/// @brief Adds the weighted point-to-plane row to `system`.
template <int N>
void add_point_to_plane(LinearSystem<N>& system, const Eigen::Vector3d& m, const Eigen::Vector3d& q,
                        const Eigen::Vector3d& n, const Eigen::Matrix<double, 3, N>& J_m,
                        double w) {
    system.add(point_to_plane_jacobian<N>(n, J_m), point_to_plane(m, q, n), w);
}

}  // namespace vscan::icp
