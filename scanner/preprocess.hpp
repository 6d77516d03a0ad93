#pragma once
/// @brief Frame preprocessing: bilateral filter → pyramid → vertex + normal maps (camera frame).
#include <vector>

#include "io/camera.hpp"
#include "io/image.hpp"

namespace vscan::scanner {

struct PreprocessConfig {
    int levels = 3;
    float bilateral_sigma_space = 4.5f;   ///< pixels (KinectFusion uses 4.5)
    float bilateral_sigma_depth = 0.03f;  ///< metres
    /// Pixels; 0 turns the filter off. 2 (a 5x5 window) is enough: tracking runs at level 1,
    /// whose 2x2 averages smooth too, so a wider window costs time for the same accuracy, and
    /// without the filter the noisier normals cost accuracy and iterations (docs/SCANNER.md).
    int bilateral_radius = 2;
    float min_depth = 0.2f, max_depth = 4.0f;
    float pyramid_depth_gate = 0.1f;  ///< metres: a 2x2 block only averages similar depths
    /// Degrees: no normal across a depth step, i.e. where a neighbour's depth differs from the
    /// centre's by more than tan(this) x the pixel footprint z / f of the level (a surface
    /// seen this obliquely, or a discontinuity).
    float normal_max_slope_deg = 85.0f;
};

struct PyramidLevel {
    Intrinsics K;
    DepthImage depth;        ///< filtered (level 0) or downsampled from it; 0 where invalid
    PointMap vertices;       ///< camera frame, NaN where invalid
    PointMap normals;        ///< camera frame, unit, pointing towards the camera; NaN where invalid
    Image<float> intensity;  ///< [0, 1], only after intensity_pyramid() (photometric tracking)
};

struct FramePyramid {
    std::vector<PyramidLevel> levels;  ///< 0 = full resolution
};

/// @brief The KinectFusion measurement pipeline (Newcombe et al. 2011, sec. 3.2):
/// 1. depth outside [min_depth, max_depth] or non-finite becomes invalid (0);
/// 2. bilateral filter (eq. 2): D(u) = sum_q N_s(|u - q|) N_d(|R(u) - R(q)|) R(q) / W over the
///    (2 radius + 1)^2 window, Gaussian N_s(t) = exp(-t^2 / 2 sigma_space^2) in pixels and N_d
///    in metres; invalid pixels stay invalid and do not contribute; near the image border the
///    window shrinks symmetrically (radius = distance to the border) so slopes stay unbiased;
/// 3. pyramid: level l + 1 averages each 2x2 block of level l over the valid depths within
///    pyramid_depth_gate of the block's nearest valid depth (so edges do not blend foreground
///    with background), sized w / 2 x h / 2 with K.level(l + 1);
/// 4. vertices V(u) = K_l^-1 (u, v, 1) D(u) (eq. 3); normals from central differences
///    (V(u+1,v) - V(u-1,v)) x (V(u,v+1) - V(u,v-1)) (eq. 4 made symmetric), invalid where a
///    neighbour is invalid or across a depth step (normal_max_slope_deg) and on the border,
///    oriented so that n . V < 0.
/// Depth must be in metres and depth.width x depth.height must equal K.width x K.height
/// (std::invalid_argument otherwise).
[[nodiscard]] FramePyramid preprocess(const DepthImage& depth, const Intrinsics& K,
                                      const PreprocessConfig& config = {});

/// @brief The same, into `pyramid`, reusing its images' memory where the sizes are unchanged.
/// What a frame loop should call with a pyramid it keeps: from the second frame on nothing is
/// allocated, and fresh multi-megabyte images (page faults) cost more than the filtering.
void preprocess(const DepthImage& depth, const Intrinsics& K, const PreprocessConfig& config,
                FramePyramid& pyramid);

/// @brief Fills each level's `intensity` from a colour image registered to the depth: level 0
/// its luma (icp/intensity.hpp), level l + 1 the 2x2 block mean of level l (the depth pyramid's
/// geometry). Throws std::invalid_argument when the colour image's size differs from level 0's.
void intensity_pyramid(const ColorImage& color, FramePyramid& pyramid);

/// @brief Luma of `color` where `vertices` is valid, NaN elsewhere: the model intensity of a
/// raycast prediction for the photometric term (icp::ProjectiveModel::intensity).
void masked_intensity(const ColorImage& color, const PointMap& vertices, Image<float>& out);

}  // namespace vscan::scanner
