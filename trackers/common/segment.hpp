#pragma once
/// @brief What the trackers share beyond the core: finding the tracked object's pixels in a
/// depth image.
#include <cstdint>

#include "io/image.hpp"

namespace vscan::trackers {

struct SegmentConfig {
    double band = 0.20;      ///< metres behind the nearest point that still count as the object
    double min_depth = 0.1;  ///< metres; nearer returns are ignored
    double max_depth = 1.5;
    int min_pixels = 60;  ///< a smaller blob (or mask) means nothing found
};

/// The pixels of the object nearest the camera (a hand, a face): `mask` (non-zero = object,
/// same size as the depth) restricted to valid depth when given; else the nearest blob: the pixels
/// within `band` of the nearest valid depth (its 1st percentile, so a few flying pixels do not
/// decide), 8-connected, the component holding the nearest of them. Returns 255 / 0 per pixel;
/// empty when nothing is found.
[[nodiscard]] Image<uint8_t> segment_nearest_blob(const DepthImage& depth,
                                                  const Image<uint8_t>* mask,
                                                  const SegmentConfig& config = {});

}  // namespace vscan::trackers
