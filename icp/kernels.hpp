#pragma once
/// @brief Robust kernels as IRLS weights, all with one signature: w = weight(r).
///
/// Iteratively reweighted least squares minimises sum rho(r_i) by solving, at each iteration,
/// the weighted problem sum w_i r_i^2 with w(r) = rho'(r) / r (Zhang 1997, "Parameter estimation
/// techniques", sec. 5). Every kernel below has w(0) = 1, so the scale only says where outliers
/// begin, in the residual's own units (metres for point-to-plane).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

namespace vscan::icp {

enum class KernelType {
    L2,     ///< rho = r^2 / 2;                         w = 1
    Huber,  ///< rho = r^2/2 (|r| <= s), s|r| - s^2/2;   w = 1 if |r| <= s, else s / |r|
    Tukey,  ///< biweight, rho flat beyond s;            w = (1 - (r/s)^2)^2 if |r| <= s, else 0
    GemanMcClure,  ///< rho = (r^2/2) / (1 + r^2/s^2);          w = 1 / (1 + r^2/s^2)^2
    Cauchy,        ///< rho = (s^2/2) log(1 + r^2/s^2);         w = 1 / (1 + r^2/s^2)
    /// Welsch (Leclerc): rho = (s^2/2)(1 - exp(-r^2/(2 s^2)));     w = exp(-r^2/(2 s^2)); its
    /// weight never reaches 0 but falls faster than any power, the kernel of robust non-rigid
    /// registration (Yao et al. 2020, "Quasi-Newton solver for robust non-rigid registration").
    Welsch,
    /// Trimmed least squares: w = 1 if |r| <= s, else 0, with s the per-iteration threshold that
    /// keeps the best fraction of the residuals (trim_threshold below; Chetverikov et al. 2002,
    /// "The trimmed iterative closest point algorithm").
    Trimmed,
    /// Sparse lp, p < 1 (Bouaziz et al. 2013, "Sparse Iterative Closest Point"): rho = |r|^p,
    /// w = p max(|r|, s)^(p - 2); s regularises the weight near 0, where it is unbounded. Not
    /// normalised to w(0) = 1: w(s) = p s^(p-2) (only ratios matter within one term).
    SparseLp,
};

/// A kernel and its scale s (Huber's delta, Tukey's c, ...); s is unused by L2.
struct RobustKernel {
    KernelType type = KernelType::L2;
    float scale = 1.0f;
    float p = 0.5f;  ///< exponent of SparseLp (0 < p < 1); unused by the others

    /// @brief The IRLS weight of residual r (formulas at KernelType).
    [[nodiscard]] float weight(float r) const {
        switch (type) {
            case KernelType::L2:
                return 1.0f;
            case KernelType::Huber:
                return huber_weight(r, scale);
            case KernelType::Tukey: {
                const float u = r / scale;
                const float a = 1.0f - u * u;
                return a > 0.0f ? a * a : 0.0f;
            }
            case KernelType::GemanMcClure: {
                const float u = r / scale;
                const float a = 1.0f + u * u;
                return 1.0f / (a * a);
            }
            case KernelType::Cauchy: {
                const float u = r / scale;
                return 1.0f / (1.0f + u * u);
            }
            case KernelType::Welsch: {
                const float u = r / scale;
                return std::exp(-0.5f * u * u);
            }
            case KernelType::Trimmed:
                return std::fabs(r) <= scale ? 1.0f : 0.0f;
            case KernelType::SparseLp:
                return p * std::pow(std::max(std::fabs(r), scale), p - 2.0f);
        }
        return 1.0f;
    }

    /// @brief Huber's weight on its own for inner loops that fix the kernel: min(1, delta/|r|)
    /// is the same weight without a branch, so loops calling it vectorise (r = 0 gives 1).
    [[nodiscard]] static float huber_weight(float r, float delta) {
        return std::min(1.0f, delta / std::fabs(r));
    }
};

/// @brief The threshold of the Trimmed kernel: the keep_fraction quantile of |r| (the
/// ceil(keep_fraction n)-th smallest), recomputed every iteration from that iteration's
/// residuals. Reorders `abs_residuals` (nth_element, O(n)); an empty input gives 0;
/// keep_fraction is clamped to (0, 1].
[[nodiscard]] inline float trim_threshold(std::vector<float>& abs_residuals, float keep_fraction) {
    if (abs_residuals.empty()) return 0.0f;
    const float f = std::clamp(keep_fraction, 1e-6f, 1.0f);
    const size_t n = abs_residuals.size();
    const size_t k = std::min(n - 1, size_t(std::ceil(f * double(n))) - 1);
    std::nth_element(abs_residuals.begin(), abs_residuals.begin() + std::ptrdiff_t(k),
                     abs_residuals.end());
    return abs_residuals[k];
}

}  // namespace vscan::icp
