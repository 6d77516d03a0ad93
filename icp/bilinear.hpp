#pragma once
/// @brief Bilinear interpolation of images at continuous pixel positions (pixel centres at
/// integers): the blend of the four neighbours with weights (1 - f, f), shared by the 2D terms
/// and the photometric term's model lookup.
namespace vscan::icp {

/// @brief (1 - fy) ((1 - fx) v00 + fx v10) + fy ((1 - fx) v01 + fx v11): the pixels around
/// the point, v10 right of v00 and v01 below it, at fractional offsets (fx, fy) in [0, 1]. T: a
/// scalar or a fixed-size Eigen vector (a value with its gradient), S its scalar.
template <class T, class S>
[[nodiscard]] inline T bilinear_blend(const T& v00, const T& v10, const T& v01, const T& v11, S fx,
                                      S fy) {
    return (1 - fy) * ((1 - fx) * v00 + fx * v10) + fy * ((1 - fx) * v01 + fx * v11);
}

}  // namespace vscan::icp
