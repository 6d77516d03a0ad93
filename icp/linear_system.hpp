#pragma once
/// @brief Normal equations of a small dense least-squares problem (Gauss-Newton / IRLS):
/// accumulation row by row, a thread-count-independent TBB reduction, and the solve.
///
/// Every residual r_i with Jacobian J_i (1 x N) and IRLS weight w_i adds w J^T J, w J^T r.
/// The step minimising sum w (r + J dx)^2 solves (J^T W J) dx = -J^T W r.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace vscan::icp {

/// @brief J^T W J, J^T W r and the costs of N-parameter residuals, in double precision.
template <int N>
struct LinearSystem {
    using Matrix = Eigen::Matrix<double, N, N>;
    using Vector = Eigen::Matrix<double, N, 1>;

    Matrix JtJ = Matrix::Zero();  ///< sum w J^T J (full, symmetric)
    Vector Jtr = Vector::Zero();  ///< sum w J^T r
    double cost = 0;              ///< sum w r^2 (the IRLS objective)
    double residual_sq = 0;       ///< sum r^2, unweighted: RMSE = sqrt(residual_sq / count)
    size_t count = 0;             ///< residuals added

    /// @brief Adds one residual r with Jacobian row J and weight w.
    void add(const Vector& J, double r, double w) {
        for (int i = 0; i < N; ++i) {
            const double wi = w * J(i);
            for (int j = i; j < N; ++j) JtJ(i, j) += wi * J(j);
            for (int j = 0; j < i; ++j) JtJ(i, j) = JtJ(j, i);  // exactly symmetric
        }
        Jtr += (w * r) * J;
        cost += w * r * r;
        residual_sq += r * r;
        ++count;
    }

    /// @brief Joins a system built from other residuals (the TBB reduction's join).
    LinearSystem& operator+=(const LinearSystem& other) {
        JtJ += other.JtJ;
        Jtr += other.Jtr;
        cost += other.cost;
        residual_sq += other.residual_sq;
        count += other.count;
        return *this;
    }

    friend LinearSystem operator+(LinearSystem a, const LinearSystem& b) { return a += b; }

    [[nodiscard]] double rmse() const { return count ? std::sqrt(residual_sq / count) : 0.0; }
};

using LinearSystem6 = LinearSystem<6>;

/// @brief A fast accumulator for a run of residuals (an image row, a leaf): rows sqrt(w) [J r]
/// are buffered in float, structure of arrays, and every kChunk of them become X^T X by
/// vectorised column dot products, added to a LinearSystem in double.
/// Several times faster than a scalar rank-1 update per residual; float over at most kChunk
/// residuals loses nothing that matters (relative ~1e-7; eigenvalues of J^T W J below about
/// 1e-6 x the largest are rounding noise), and the sums across chunks are in double.
/// Lives on the stack ((N + 1) x kChunk floats): no allocation.
///
/// Two ways to fill it: add() one residual at a time (then flush_into() at the end), or, for
/// kernels that compute a whole block of residuals at once in SIMD, write rows [0, m) of X
/// directly (a rejected residual is a row of zeros) and commit() them.
template <int N, int kChunk = 256>
struct RowAccumulator {
    static constexpr int kRows = kChunk;
    using Buffer = Eigen::Matrix<float, kChunk, N + 1>;  // column-major: each column contiguous

    Buffer X;  ///< column c < N: sqrt(w) J_c; column N: sqrt(w) r
    int rows = 0;
    size_t count = 0;
    double residual_sq = 0;

    /// @brief Adds residual r with Jacobian row J and weight w; flushes into `system` when full.
    void add(const float (&J)[N], float r, float w, LinearSystem<N>& system) {
        const float s = std::sqrt(w);
        for (int c = 0; c < N; ++c) X(rows, c) = s * J[c];
        X(rows, N) = s * r;
        residual_sq += double(r) * r;
        ++count;
        if (++rows == kChunk) flush_into(system);
    }

    /// @brief Adds rows [0, m) of X, written by the caller, holding `inliers` residuals whose
    /// unweighted squares sum to `sum_r2`, to `system`.
    void commit(int m, size_t inliers, double sum_r2, LinearSystem<N>& system) {
        rows = m;
        count += inliers;
        residual_sq += sum_r2;
        flush_into(system);
    }

    /// @brief Adds the buffered residuals to `system` and clears the buffer.
    void flush_into(LinearSystem<N>& system) {
        if (rows > 0) {
            // The upper triangle of X^T X as column dot products (vectorised by Eigen; faster
            // than its GEMM kernel at this shape), mirrored so that JtJ is exactly symmetric.
            const auto col = [&](int c) { return X.col(c).head(rows); };
            for (int i = 0; i < N; ++i) {
                for (int j = i; j < N; ++j) system.JtJ(i, j) += col(i).dot(col(j));
                for (int j = 0; j < i; ++j) system.JtJ(i, j) = system.JtJ(j, i);
                system.Jtr(i) += col(i).dot(col(N));
            }
            system.cost += col(N).squaredNorm();
        }
        system.residual_sq += residual_sq;
        system.count += count;
        rows = 0;
        count = 0;
        residual_sq = 0;
    }
};

/// @brief Sums row_fn(row, system) over rows [0, rows) in parallel.
///
/// With `deterministic`, tbb::parallel_deterministic_reduce over a fixed grain of rows: the
/// ranges and the order in which they are joined depend only on `rows` and `grain`, so the
/// floating-point result is bitwise identical for any number of threads. Otherwise a plain
/// tbb::parallel_reduce (marginally faster, run-to-run differences in the last bits).
///
/// System is LinearSystem<N> by default; any default-constructible type with operator+= (for
/// example several systems side by side) is reduced the same way.
template <int N, class RowFn, class System = LinearSystem<N>>
[[nodiscard]] System reduce_rows(int rows, const RowFn& row_fn, bool deterministic = true,
                                 int grain = 4) {
    const tbb::blocked_range<int> range(0, rows, grain);
    const auto body = [&](const tbb::blocked_range<int>& r, System s) {
        for (int row = r.begin(); row != r.end(); ++row) row_fn(row, s);
        return s;
    };
    const auto join = [](System a, const System& b) { return a += b; };
    if (deterministic) return tbb::parallel_deterministic_reduce(range, System{}, body, join);
    return tbb::parallel_reduce(range, System{}, body, join);
}

/// @brief A Gauss-Newton (or damped, Levenberg-Marquardt) step and the system's spectrum.
template <int N>
struct Step {
    Eigen::Matrix<double, N, 1> dx = Eigen::Matrix<double, N, 1>::Zero();
    double min_eigenvalue = 0;  ///< of J^T W J (undamped), clamped at 0
    double max_eigenvalue = 0;
    bool ok = false;  ///< a finite step from a non-empty system
    [[nodiscard]] double condition() const {
        return min_eigenvalue > 0 ? max_eigenvalue / min_eigenvalue
                                  : std::numeric_limits<double>::infinity();
    }
};

/// @brief Solves (H + lambda diag(H)) dx = -g by LDLT for a symmetric positive semi-definite H
/// of any size (fixed or dynamic); lambda = 0 is Gauss-Newton. Returns false (dx zero) for an
/// empty H; min_eigenvalue / max_eigenvalue receive H's spectrum (the smallest clamped at 0).
///
/// Where H is numerically singular (min eigenvalue <= 1e-12 x max: a plane seen alone, a
/// corridor) LDLT would amplify rounding noise in the null directions, so the step is taken
/// from the truncated eigen-decomposition instead: no motion along unobservable directions
/// (there the damping is applied to the eigenvalues, an approximation of diag scaling).
template <class Matrix, class Vector>
bool solve_symmetric(const Matrix& H, const Vector& g, double lambda, Vector& dx,
                     double& min_eigenvalue, double& max_eigenvalue) {
    dx.setZero(g.size());
    const Eigen::SelfAdjointEigenSolver<Matrix> eigen(H);
    const Eigen::Index n = H.rows();
    min_eigenvalue = std::max(0.0, eigen.eigenvalues()(0));  // PSD: below 0 is rounding
    max_eigenvalue = eigen.eigenvalues()(n - 1);
    if (!(max_eigenvalue > 0)) return false;
    constexpr double kSingular = 1e-12;
    if (min_eigenvalue > kSingular * max_eigenvalue) {
        Matrix A = H;
        A.diagonal() *= 1.0 + lambda;
        dx = -A.ldlt().solve(g);
    } else {
        const auto& V = eigen.eigenvectors();
        Vector y = -(V.transpose() * g);
        for (Eigen::Index i = 0; i < n; ++i) {
            const double l = eigen.eigenvalues()(i);
            y(i) = l > kSingular * max_eigenvalue ? y(i) / (l * (1.0 + lambda)) : 0.0;
        }
        dx = V * y;
    }
    return dx.allFinite();
}

/// @brief Solves (J^T W J + lambda diag(J^T W J)) dx = -J^T W r (solve_symmetric).
template <int N>
[[nodiscard]] Step<N> solve(const LinearSystem<N>& system, double lambda = 0.0) {
    Step<N> step;
    if (system.count == 0) return step;
    step.ok = solve_symmetric(system.JtJ, system.Jtr, lambda, step.dx, step.min_eigenvalue,
                              step.max_eigenvalue);
    return step;
}

}  // namespace vscan::icp
