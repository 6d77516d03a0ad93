#pragma once
/// @brief 2D image registration, the parts its solvers share: flow fields, the Gaussian pyramid,
/// warping and flow statistics. The solvers: icp/lucas_kanade.hpp (dense and sparse
/// pyramidal Lucas–Kanade) and icp/horn_schunck.hpp; the Middlebury .flo files are
/// io/flow_io.hpp, the colour coding datasets/plots.hpp.
///
/// Conventions: intensities are floats, nominally in [0, 1] (to_gray); pixel centres sit at
/// integer coordinates; a flow vector d(x) maps a pixel x of the first image I to x + d(x) in the
/// second image J, so that I(x) ≈ J(x + d(x)). Pyramid level l + 1 samples level l at even
/// pixels, so x at level l is x / 2 at level l + 1.
#include <vector>

#include <Eigen/Core>

#include "icp/bilinear.hpp"
#include "icp/intensity.hpp"
#include "io/image.hpp"

namespace vscan::icp {

/// Per-pixel displacement (u, v) in pixels from I to J; NaN in both components marks a pixel
/// without a trustworthy estimate.
using FlowField = Image<Eigen::Vector2f>;

/// @brief Gaussian pyramid, finest first: each level blurs the previous with the 5-tap binomial
/// kernel [1 4 6 4 1] / 16 and keeps the even pixels (as cv::pyrDown), size (w + 1) / 2.
/// Stops early, so that the coarsest level keeps at least min_size pixels per side.
[[nodiscard]] std::vector<GrayImage> gaussian_pyramid(const GrayImage& image, int levels,
                                                      int min_size = 8);

/// @brief out(x) = image(x + flow(x)), bilinear with replicated borders: warp_image(J, d) ≈ I.
/// An invalid (NaN) flow vector gives NaN.
[[nodiscard]] GrayImage warp_image(const GrayImage& image, const FlowField& flow);

/// Magnitudes over the valid vectors of a flow field.
struct FlowStats {
    double mean_magnitude = 0.0;
    double max_magnitude = 0.0;
    size_t valid = 0;  ///< vectors that are not NaN
};
[[nodiscard]] FlowStats flow_stats(const FlowField& flow);

/// @brief Mean endpoint error |estimate - truth| over pixels at least `border` pixels from the
/// edge where both are valid; NaN when there is none.
[[nodiscard]] double mean_endpoint_error(const FlowField& estimate, const FlowField& truth,
                                         int border = 0);

}  // namespace vscan::icp
