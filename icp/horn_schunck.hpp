#pragma once
/// @brief Horn–Schunck (1981) optical flow, coarse to fine with warping. Conventions:
/// icp/flow.hpp.
#include "icp/flow.hpp"

namespace vscan::icp {

/// Horn–Schunck with coarse-to-fine warping.
struct HornSchunckConfig {
    int levels = 5;  ///< pyramid levels including full resolution (none under 24 px a side)
    /// Smoothness weight, in intensity units for images in [0, 1] (a classic value α for 0..255
    /// images is α / 255 here).
    float alpha = 0.08f;
    int warps = 2;        ///< re-linearisations (warps of J) per level
    int iterations = 30;  ///< sweeps of the update per warp
    float omega = 1.9f;   ///< over-relaxation of the in-place sweeps (1: Gauss-Seidel), in (0, 2)
};

/// @brief Horn–Schunck (1981): minimises Σ (Ix u + Iy v + It)² + α² (|∇u|² + |∇v|²) with the
/// classic iterative update u = ū - Ix (Ix ū + Iy v̄ + It) / (α² + Ix² + Iy²) (and the same
/// for v), ū the weighted average of the neighbours (1/6 edge, 1/12 corner). Coarse to fine
/// over a Gaussian pyramid; at each warp the data term is linearised around the current flow d0
/// (It = J(x + d0) - I(x) - ∇Iᵀ d0, the gradients averaged over I and the warped J), which
/// handles displacements of several pixels. Pixels warped out of J carry no data term. Every
/// pixel of the result is valid. The update runs in place with over-relaxation (SOR), in four
/// colour classes (x mod 2, y mod 2) so that it is parallel and deterministic.
[[nodiscard]] FlowField horn_schunck(const GrayImage& I, const GrayImage& J,
                                     const HornSchunckConfig& config = {});

}  // namespace vscan::icp
