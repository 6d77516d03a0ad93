#pragma once
/// @brief Grey-level images from colour: the Rec. 601 luma, as the photometric term's intensity
/// pyramid (scanner/preprocess.hpp) and the 2D registration (icp/flow.hpp) read a colour frame.
#include "io/image.hpp"

namespace vscan::icp {

/// Grayscale intensities, nominally in [0, 1].
using GrayImage = Image<float>;

/// @brief Luma (ITU-R BT.601: 0.299 R + 0.587 G + 0.114 B) scaled to [0, 1].
[[nodiscard]] inline float luma(const Rgb8& c) {
    return (0.299f * float(c[0]) + 0.587f * float(c[1]) + 0.114f * float(c[2])) * (1.0f / 255.0f);
}

/// @brief The luma of every pixel.
[[nodiscard]] inline GrayImage to_gray(const ColorImage& rgb) {
    GrayImage g(rgb.width, rgb.height);
    for (size_t i = 0; i < rgb.size(); ++i) g.data[i] = luma(rgb.data[i]);
    return g;
}

}  // namespace vscan::icp
