#pragma once
/// @brief 2D face landmarks per frame: `landmarks/<stem>.txt` beside a sequence's depth/ and
/// rgb/ (the same stem as the frame's depth and colour files), one line per model landmark in
/// the model's order (BlendshapeRig::landmark_vertices): `x y` in pixels of the colour image
/// (pixel centres at integers, as icp::PinholeView::project), or `nan nan` for a landmark not
/// seen. Lines starting with `#` and blank lines are ignored.
#include <cstdint>
#include <functional>
#include <istream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "io/camera.hpp"
#include "io/image.hpp"
#include "trackers/face/face_model.hpp"

namespace vscan::face {

using Landmarks2D = std::vector<Eigen::Vector2d>;  ///< per model landmark; NaN: not seen

/// Calls `line_fn(line, number)` for every line of `in` that is neither blank nor a `#` comment
/// (a trailing CR dropped; number 1-based) and returns how many lines there were: the loop of the
/// face's text files (landmark files, a model folder's landmarks.txt).
size_t for_each_content_line(std::istream& in,
                             const std::function<void(const std::string&, size_t)>& line_fn);

/// Reads a landmark file of `expected` landmarks. Throws std::runtime_error naming the file and
/// line of an unparsable number, a lone `nan`, an infinite value or a wrong count of lines.
[[nodiscard]] Landmarks2D read_landmarks_file(const std::string& path, int expected);
/// Writes one (atomically), `%.3f %.3f` per landmark, `nan nan` where not seen.
void write_landmarks_file(const std::string& path, const Landmarks2D& landmarks);

/// How synthetic landmarks are made: the true mesh's landmark vertices projected, plus
/// Gaussian pixel noise (like a detector's error); hidden ones (the rendered depth at their
/// pixel more than `depth_tolerance` in front of them) and those outside the image are NaN.
struct LandmarkSynthConfig {
    double noise_px = 1.5;           ///< standard deviation per axis, pixels
    double depth_tolerance = 0.005;  ///< metres
};

/// The landmarks of `state` seen by camera `K` against `exact_depth` (the rendered depth without
/// sensor noise, metres, 0 where nothing was hit); noise drawn from `seed`.
[[nodiscard]] Landmarks2D project_landmarks(const BlendshapeRig& rig, const FaceState& state,
                                            const Intrinsics& K, const DepthImage& exact_depth,
                                            const LandmarkSynthConfig& config, uint64_t seed);

}  // namespace vscan::face
