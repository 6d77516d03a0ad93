#pragma once
/// @brief Camera presets (tum-fr1, icl-nuim, ...), intrinsics parsed from text and the camera
/// file of the trackers' sequences; the pinhole type itself is io/intrinsics.hpp.
#include <optional>
#include <string>
#include <string_view>

#include "io/intrinsics.hpp"

namespace vscan {

/// Named presets: tum-fr1, tum-fr2, tum-fr3, icl-nuim, ros-default, 7scenes.
std::optional<Intrinsics> camera_preset(std::string_view name);
/// Whether a preset's colour images are registered to its depth images (pixel for pixel): false
/// for 7scenes, true for the others and for names that are not presets (custom intrinsics are
/// taken to describe registered images).
[[nodiscard]] bool camera_color_registered(std::string_view name);
/// The preset names, comma-separated (for --help and error messages).
std::string camera_preset_names();
/// Preset guessed from a TUM directory name (`rgbd_dataset_freiburg1_*` → tum-fr1), if any.
std::optional<std::string> detect_camera_preset(std::string_view directory);
/// Largest image side the readers accept (a sanity bound against absurd declared sizes).
inline constexpr int kMaxImageSide = 16384;
/// Parses "fx,fy,cx,cy" (image size `width` x `height`) or "fx,fy,cx,cy,width,height";
/// throws std::invalid_argument naming the value on bad input (non-numbers, NaN / inf,
/// non-positive focal lengths, a size that is not a whole number in 1..kMaxImageSide).
Intrinsics parse_intrinsics(std::string_view text, int width = 640, int height = 480);

/// The camera file a synthetic tracker sequence carries (SEQ/camera.txt, written by
/// `vscan synth-hand` and `vscan synth-face`): `fx fy cx cy width height` on one line.
void write_camera_file(const std::string& path, const Intrinsics& K);
/// Reads it; std::runtime_error naming the file and line when it is not a valid camera. A file
/// that cannot be opened returns nothing (the caller says what else would have done).
[[nodiscard]] std::optional<Intrinsics> read_camera_file(const std::string& path);

}  // namespace vscan
