#pragma once
/// @brief Bilinear interpolation of images at continuous pixel positions (pixel centres at
/// integers). Two formulas, each kept bit for bit by its users: the blend of the four
/// neighbours with weights (1 - f, f) (the 2D terms, the photometric term's model lookup) and
/// the lerp form a + f (b - a) with replicated borders (the optical flow).
#include <algorithm>
#include <cmath>
#include <limits>

#include "io/image.hpp"

namespace vscan::icp {

/// @brief (1 - fy) ((1 - fx) v00 + fx v10) + fy ((1 - fx) v01 + fx v11): the pixels around
/// the point, v10 right of v00 and v01 below it, at fractional offsets (fx, fy) in [0, 1]. T: a
/// scalar or a fixed-size Eigen vector (a value with its gradient), S its scalar.
template <class T, class S>
[[nodiscard]] inline T bilinear_blend(const T& v00, const T& v10, const T& v01, const T& v11, S fx,
                                      S fy) {
    return (1 - fy) * ((1 - fx) * v00 + fx * v10) + fy * ((1 - fx) * v01 + fx * v11);
}

/// @brief Bilinear interpolation of a non-empty image at (x, y), not NaN, with the coordinates
/// clamped to the image (replicated border). T: a scalar or a fixed-size Eigen vector (a flow
/// field).
template <class T>
[[nodiscard]] inline T bilinear_clamped(const Image<T>& im, float x, float y) {
    x = std::clamp(x, 0.0f, float(im.width - 1));
    y = std::clamp(y, 0.0f, float(im.height - 1));
    const int x0 = int(x), y0 = int(y);
    const int x1 = std::min(x0 + 1, im.width - 1), y1 = std::min(y0 + 1, im.height - 1);
    const float fx = x - float(x0), fy = y - float(y0);
    const T* r0 = im.row(y0);
    const T* r1 = im.row(y1);
    const T top = r0[x0] + fx * (r0[x1] - r0[x0]);
    const T bottom = r1[x0] + fx * (r1[x1] - r1[x0]);
    return top + fy * (bottom - top);
}

/// @brief bilinear_clamped, or NaN for an empty image or a NaN coordinate.
[[nodiscard]] inline float sample_bilinear(const Image<float>& image, float x, float y) {
    if (image.empty() || std::isnan(x) || std::isnan(y))
        return std::numeric_limits<float>::quiet_NaN();
    return bilinear_clamped(image, x, y);
}

}  // namespace vscan::icp
