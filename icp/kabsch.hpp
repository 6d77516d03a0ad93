#pragma once
/// @brief Closed-form rigid and similarity alignment of matched point sets (Kabsch 1976, Horn
/// 1987, Umeyama 1991) and the rotation closest to a matrix (orthogonal Procrustes), both from
/// the SVD of a 3x3 matrix with the sign fix that rules out reflections. Header-only, so that
/// the evaluation (datasets/evaluate.cpp) shares it without linking the core.
#include <Eigen/Geometry>
#include <Eigen/SVD>

namespace vscan::icp {

/// The SVD M = U S Vᵀ and D = diag(1, 1, d), d = sign det(U Vᵀ): U D Vᵀ is a proper rotation.
struct ProperSvd {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd;
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();

    explicit ProperSvd(const Eigen::Matrix3d& M)
        : svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV) {
        if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
    }
};

/// @brief The rotation closest to M in the Frobenius norm: U D Vᵀ.
[[nodiscard]] inline Eigen::Matrix3d closest_rotation(const Eigen::Matrix3d& M) {
    const ProperSvd s(M);
    return s.svd.matrixU() * s.D * s.svd.matrixV().transpose();
}

/// x ↦ scale · rotation · x + translation.
struct SimilarityFit {
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    Eigen::Vector3d translation = Eigen::Vector3d::Zero();
    double scale = 1.0;

    /// The rigid part (rotation and translation; scale dropped).
    [[nodiscard]] Eigen::Isometry3d rigid() const {
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = rotation;
        T.translation() = translation;
        return T;
    }
};

/// @brief The s, R, t minimising Σ_i |s R x_i + t - u_i|² over the matched columns of X and U
/// (s = 1 unless with_scale): with the centroids x̄, ū and H = Σ (x_i - x̄)(u_i - ū)ᵀ = U S Vᵀ,
/// R = V D Uᵀ, s = tr(D S) / Σ |x_i - x̄|² and t = ū - s R x̄ (Umeyama 1991, eqs. 40-42; H is
/// n times the transpose of his Σxy).
[[nodiscard]] inline SimilarityFit fit_similarity(const Eigen::Matrix3Xd& X,
                                                  const Eigen::Matrix3Xd& U,
                                                  bool with_scale = false) {
    SimilarityFit f;
    const Eigen::Vector3d x_mean = X.rowwise().mean(), u_mean = U.rowwise().mean();
    const Eigen::Matrix3Xd Xc = X.colwise() - x_mean, Uc = U.colwise() - u_mean;
    const ProperSvd s(Xc * Uc.transpose());
    f.rotation = s.svd.matrixV() * s.D * s.svd.matrixU().transpose();
    if (with_scale) {
        const double var = Xc.squaredNorm();
        const Eigen::Vector3d sv = s.svd.singularValues();
        f.scale = var > 0 ? (sv(0) + sv(1) + s.D(2, 2) * sv(2)) / var : 1.0;
    }
    f.translation = u_mean - f.scale * f.rotation * x_mean;
    return f;
}

}  // namespace vscan::icp
