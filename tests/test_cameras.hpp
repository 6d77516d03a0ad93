#pragma once
// The small pinhole cameras the tests share.
#include "io/intrinsics.hpp"

namespace vscan::test_util {

/// A camera of width x height pixels with focal length f pixels and the principal point at the
/// image centre ((width - 1) / 2, (height - 1) / 2: pixel centres at integers).
inline Intrinsics pinhole(int width, int height, double f) {
    Intrinsics K;
    K.width = width;
    K.height = height;
    K.fx = K.fy = f;
    K.cx = (width - 1) * 0.5;
    K.cy = (height - 1) * 0.5;
    return K;
}

/// The Kinect / TUM default: 640 x 480, f = 525.
inline Intrinsics kinect() { return pinhole(640, 480, 525.0); }

}  // namespace vscan::test_util
