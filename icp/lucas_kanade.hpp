#pragma once
/// @brief Pyramidal Lucas–Kanade (Bouguet 2000): a dense flow field with box-filtered windows
/// (FOLKI, Le Besnerais & Champagnat 2005) and the sparse point tracker of
/// cv::calcOpticalFlowPyrLK. Conventions: icp/flow.hpp.
#include <vector>

#include <Eigen/Core>

#include "icp/flow.hpp"

namespace vscan::icp {

/// Pyramidal Lucas–Kanade with a constant displacement per window (Bouguet 2000).
struct LucasKanadeConfig {
    int levels = 4;       ///< pyramid levels including full resolution (none under 24 px a side)
    int window = 15;      ///< side of the square window, pixels (odd)
    int iterations = 10;  ///< Gauss–Newton iterations per level, at most
    /// Sparse: stop a point's level when |δ| < epsilon (pixels). Dense: stop a level when the
    /// mean |δ| over the valid pixels is below it.
    float epsilon = 0.01f;
    /// Smallest eigenvalue of the window's structure tensor per window pixel (intensity² / px²,
    /// for intensities in [0, 1]) below which the window is ill-conditioned: aperture problem or
    /// no texture. 1.5e-6 is OpenCV's default minEigThreshold = 1e-4 for 8-bit images.
    float min_eigenvalue = 1.5e-6f;
};

/// @brief Dense LK: a flow vector for every pixel, each solved over the window centred on it.
///
/// Per level (coarsest first) the window sums of Ix², IxIy, Iy² (gradients of I, fixed per
/// level as in Bouguet's formulation) give G; each Gauss–Newton iteration box-filters
/// ∇I (∇Iᵀ d(x') - It(x')), It = J(x' + d(x')) - I(x'), and sets d(x) = G⁻¹ · that sum: the
/// window's LK step with each window pixel x' linearised about its own current estimate
/// (Le Besnerais & Champagnat 2005, "FOLKI"). It equals Bouguet's step where the flow is
/// locally constant and makes the box filters (cost independent of the window) possible.
/// Invalid, NaN in the result: G ill-conditioned (min_eigenvalue), or an estimate that ran more
/// than window / 2 pixels away from the coarser level's (kept while iterating).
[[nodiscard]] FlowField lucas_kanade_dense(const GrayImage& I, const GrayImage& J,
                                           const LucasKanadeConfig& config = {});

/// One point tracked by lucas_kanade_track.
struct TrackedPoint {
    Eigen::Vector2f position = Eigen::Vector2f::Zero();  ///< in J
    bool found = false;  ///< false: ill-conditioned window at some level, or left the image
    float error = 0.0f;  ///< mean |J - I| over the final window
};

/// @brief Sparse LK: tracks each point of I into J with Bouguet's iterative pyramidal scheme
/// (the algorithm of cv::calcOpticalFlowPyrLK): subpixel windows sampled bilinearly, the guess
/// doubled from level to level, iterations per level until |δ| < epsilon. Parallel over points.
[[nodiscard]] std::vector<TrackedPoint> lucas_kanade_track(
    const GrayImage& I, const GrayImage& J, const std::vector<Eigen::Vector2f>& points,
    const LucasKanadeConfig& config = {});

}  // namespace vscan::icp
