#include "icp/sparse_icp.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "icp/kabsch.hpp"
#include "icp/linear_system.hpp"
#include "icp/residuals.hpp"
#include "icp/se3.hpp"

namespace vscan::icp {
namespace {

using Matrix3X = Eigen::Matrix3Xd;

/// Applies T to every column of X.
void transform_columns(Matrix3X& X, const Eigen::Isometry3d& T) {
    tbb::parallel_for(tbb::blocked_range<Eigen::Index>(0, X.cols(), 4096), [&](const auto& r) {
        for (Eigen::Index i = r.begin(); i != r.end(); ++i)
            X.col(i) = T * Eigen::Vector3d(X.col(i));
    });
}

/// One linearised step of min sum (n_i . (T x_i - q_i) - u_i)^2 (point-to-plane inner solve).
Eigen::Isometry3d fit_rigid_plane(const Matrix3X& X, const Matrix3X& Q, const Matrix3X& N,
                                  const Eigen::VectorXd& U) {
    const Eigen::Vector3d c = X.rowwise().mean();
    LinearSystem<6> s;
    for (Eigen::Index i = 0; i < X.cols(); ++i) {
        const Eigen::Vector3d x = X.col(i), n = N.col(i);
        s.add(rigid_point_jacobian(x, c).transpose() * n,
              n.dot(x - Eigen::Vector3d(Q.col(i))) - U(i), 1.0);
    }
    const Step<6> step = solve(s);
    return step.ok ? exp_se3_about(step.dx, c) : Eigen::Isometry3d::Identity();
}

double max_column_distance(const Matrix3X& A, const Matrix3X& B) {
    return A.cols() ? (A - B).colwise().norm().maxCoeff() : 0.0;
}

}  // namespace

double shrink_lp(double h, double mu, double p) {
    const double Ba = std::pow((2.0 / mu) * (1.0 - p), 1.0 / (2.0 - p));
    const double ha = Ba + (p / mu) * std::pow(Ba, p - 1.0);
    if (!(h > ha)) return 0.0;
    double beta = (Ba / h + 1.0) / 2.0;
    for (int k = 0; k < 3; ++k)
        beta = 1.0 - (p / mu) * std::pow(h, p - 2.0) * std::pow(beta, p - 1.0);
    return beta * h;
}

Result sparse_icp(const PointCloud& source, const CorrespondenceSearch& target,
                  const Eigen::Isometry3d& T_init, const SparseIcpConfig& config) {
    Result result;
    result.transform = T_init;
    const size_t n = source.size();
    if (n == 0) return result;
    const bool plane = config.point_to_plane && target.has_normals();
    double scale = config.scale;
    if (!(scale > 0)) scale = std::max(1e-12, bounding_diagonal(source));
    const float gate_sq =
        std::isfinite(config.max_distance) ? config.max_distance * config.max_distance : INFINITY;
    std::vector<Match> matches(n);
    std::vector<char> found(n);
    Eigen::Isometry3d T = T_init;  // original units
    Matrix3X X, Q, N, Xicp, Xinner;
    Eigen::VectorXd z1, c1;
    Matrix3X Z, C;
    for (int icp = 0; icp < config.max_icp; ++icp) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 256), [&](const auto& r) {
            for (size_t i = r.begin(); i != r.end(); ++i) {
                const Eigen::Vector3f m = (T * source.points[i].cast<double>()).cast<float>();
                found[i] = target.find(m, gate_sq, matches[i]) &&
                           (!plane || matches[i].normal.allFinite());
            }
        });
        std::vector<size_t> idx;
        for (size_t i = 0; i < n; ++i)
            if (found[i]) idx.push_back(i);
        const Eigen::Index M = Eigen::Index(idx.size());
        if (M < 6) break;
        // Unit-diagonal coordinates: mu and the stopping threshold do not depend on units.
        X.resize(3, M);
        Q.resize(3, M);
        N.resize(3, M);
        for (Eigen::Index k = 0; k < M; ++k) {
            const size_t i = idx[size_t(k)];
            X.col(k) = (T * source.points[i].cast<double>()) / scale;
            Q.col(k) = matches[i].point.cast<double>() / scale;
            N.col(k) = matches[i].normal.cast<double>();
        }
        Xicp = X;
        Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();  // on unit-diagonal X
        double mu = config.mu;
        const double p = config.p;
        if (plane) {
            z1.setZero(M);
            c1.setZero(M);
        } else {
            Z.setZero(3, M);
            C.setZero(3, M);
        }
        for (int outer = 0; outer < config.max_outer; ++outer) {
            double dual = 0;
            for (int inner = 0; inner < config.max_inner; ++inner) {
                Xinner = X;
                Eigen::Isometry3d step;
                if (plane) {
                    // z <- shrink(r + lambda / mu); target residual u = z - lambda / mu.
                    const Eigen::VectorXd r =
                        (N.array() * (X - Q).array()).colwise().sum().matrix().transpose();
                    const Eigen::VectorXd h = r + c1 / mu;
                    for (Eigen::Index k = 0; k < M; ++k)
                        z1(k) = std::copysign(shrink_lp(std::fabs(h(k)), mu, p), h(k));
                    step = fit_rigid_plane(X, Q, N, z1 - c1 / mu);
                } else {
                    const Matrix3X H = X - Q + C / mu;
                    for (Eigen::Index k = 0; k < M; ++k) {
                        const double len = H.col(k).norm();
                        Z.col(k) = len > 0
                                       ? Eigen::Vector3d(H.col(k) * (shrink_lp(len, mu, p) / len))
                                       : Eigen::Vector3d::Zero();
                    }
                    step = fit_similarity(X, Q + Z - C / mu).rigid();  // Kabsch
                }
                transform_columns(X, step);
                delta = step * delta;
                dual = max_column_distance(X, Xinner);
                if (dual < config.stop) break;
            }
            double primal;
            if (plane) {
                const Eigen::VectorXd r =
                    (N.array() * (X - Q).array()).colwise().sum().matrix().transpose();
                const Eigen::VectorXd P = r - z1;
                c1 += mu * P;
                primal = P.size() ? P.cwiseAbs().maxCoeff() : 0.0;
            } else {
                const Matrix3X P = X - Q - Z;
                C += mu * P;
                primal = P.cols() ? P.colwise().norm().maxCoeff() : 0.0;
            }
            mu = std::min(mu * config.alpha, config.max_mu);
            if (primal < config.stop && dual < config.stop) break;
        }
        Eigen::Isometry3d delta_units = delta;
        delta_units.translation() *= scale;
        T = delta_units * T;
        ++result.iterations;
        // Inliers: matches whose sparse residual z is exactly 0 (the lp solution fits them).
        size_t inliers = 0;
        double sum_r2 = 0;
        LinearSystem<6> system;
        const Eigen::Vector3d c = X.rowwise().mean() * scale;
        for (Eigen::Index k = 0; k < M; ++k) {
            const bool inlier = plane ? z1(k) == 0.0 : Z.col(k).isZero(0.0);
            if (!inlier) continue;
            const Eigen::Vector3d m = X.col(k) * scale, q = Q.col(k) * scale;
            const Eigen::Vector3d nrm = N.col(k);
            ++inliers;
            if (plane) {
                const double r = point_to_plane(m, q, nrm);
                sum_r2 += r * r;
                system.add(rigid_point_jacobian(m, c).transpose() * nrm, r, 1.0);
            } else {
                sum_r2 += (m - q).squaredNorm();
                add_point_to_point<6>(system, m, q, rigid_point_jacobian(m, c), 1.0);
            }
        }
        result.inliers = inliers;
        result.inlier_ratio = double(inliers) / double(n);
        result.rmse = inliers ? std::sqrt(sum_r2 / double(inliers)) : 0.0;
        const Step<6> s = solve(system);
        result.min_eigenvalue = inliers ? s.min_eigenvalue / double(inliers) : 0.0;
        result.condition = s.condition();
        if (max_column_distance(X, Xicp) < config.stop) {
            result.converged = true;
            break;
        }
    }
    result.transform = T;
    return result;
}

}  // namespace vscan::icp
