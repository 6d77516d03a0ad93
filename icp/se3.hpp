#pragma once
/// @brief The rigid parameterisation: twists in se(3) and their exponential map.
///
/// Twists are ROTATION FIRST: xi = (omega, v), omega the rotation vector (axis x angle, rad),
/// v the translational part (m). Updates multiply on the left, T <- exp(xi) T, so the
/// Jacobian of a world point p is d(exp(xi) p)/d(xi) at 0 = [ -[p]x | I ], and of a
/// point-to-plane residual n . (p - q) it is [ (p x n)^T, n^T ].
#include <cmath>

#include <Eigen/Geometry>

namespace vscan::icp {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// @brief Skew-symmetric matrix: skew(a) * b = a x b.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& a) {
    Eigen::Matrix3d S;
    S << 0, -a.z(), a.y(), a.z(), 0, -a.x(), -a.y(), a.x(), 0;
    return S;
}

/// @brief The Jacobian of a point moved by a left update about `pivot`,
/// d(exp_se3_about(xi, c) p)/d(xi) at xi = 0 for the moved point p: [ -[p - c]x | I ]. Its
/// point-to-plane row is n^T J = [ ((p - c) x n)^T, n^T ].
inline Eigen::Matrix<double, 3, 6> rigid_point_jacobian(const Eigen::Vector3d& p,
                                                        const Eigen::Vector3d& pivot) {
    Eigen::Matrix<double, 3, 6> J;
    J.leftCols<3>() = -skew(p - pivot);
    J.rightCols<3>().setIdentity();
    return J;
}

/// @brief Rodrigues' formula: R = I + (sin t / t) W + ((1 - cos t) / t^2) W^2, W = skew(omega),
/// t = |omega|; Taylor series below t = 1e-4 where the quotients lose precision.
inline Eigen::Matrix3d exp_so3(const Eigen::Vector3d& omega) {
    const double t2 = omega.squaredNorm();
    const Eigen::Matrix3d W = skew(omega);
    double a, b;
    if (t2 < 1e-8) {
        a = 1.0 - t2 / 6.0;
        b = 0.5 - t2 / 24.0;
    } else {
        const double t = std::sqrt(t2);
        a = std::sin(t) / t;
        b = (1.0 - std::cos(t)) / t2;
    }
    return Eigen::Matrix3d::Identity() + a * W + b * W * W;
}

/// @brief The exact SE(3) exponential of xi = (omega, v): rotation exp_so3(omega) and
/// translation V v with V = I + ((1 - cos t) / t^2) W + ((t - sin t) / t^3) W^2
/// (V is the left Jacobian of SO(3); Barfoot, "State Estimation for Robotics", ch. 7).
inline Eigen::Isometry3d exp_se3(const Vector6d& xi) {
    const Eigen::Vector3d omega = xi.head<3>();
    const double t2 = omega.squaredNorm();
    const Eigen::Matrix3d W = skew(omega);
    double a, b, c;
    if (t2 < 1e-8) {
        a = 1.0 - t2 / 6.0;
        b = 0.5 - t2 / 24.0;
        c = 1.0 / 6.0 - t2 / 120.0;
    } else {
        const double t = std::sqrt(t2);
        a = std::sin(t) / t;
        b = (1.0 - std::cos(t)) / t2;
        c = (t - std::sin(t)) / (t2 * t);
    }
    const Eigen::Matrix3d W2 = W * W;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::Matrix3d::Identity() + a * W + b * W2;
    T.translation() = (Eigen::Matrix3d::Identity() + b * W + c * W2) * xi.tail<3>();
    return T;
}

/// @brief exp(xi) with the rotation about `pivot` instead of the origin:
/// translate(pivot) * exp(xi) * translate(-pivot). Its Jacobian at a point p is that of exp_se3
/// at p - pivot, [ (p - pivot) x n, n ] for point-to-plane. Linearising about a pivot near the
/// data (the camera centre) keeps the system's conditioning independent of where the world
/// origin happens to be, and the rotation and translation columns of similar size.
inline Eigen::Isometry3d exp_se3_about(const Vector6d& xi, const Eigen::Vector3d& pivot) {
    Eigen::Isometry3d T = exp_se3(xi);
    T.translation() += pivot - T.linear() * pivot;
    return T;
}

}  // namespace vscan::icp
