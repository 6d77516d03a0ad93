#pragma once
/// @brief Pinhole camera: x right, y down, z forward; pixel (u, v) centres at integer coordinates.
#include <cmath>
#include <optional>
#include <string>
#include <string_view>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vscan {

struct Intrinsics {
    double fx = 0, fy = 0, cx = 0, cy = 0;
    int width = 640, height = 480;

    /// Intrinsics of pyramid level `level` (each level halves the resolution).
    /// With integer pixel centres, a 2x2 block average at level l+1 sits at (u + 0.5) / 2 - 0.5.
    [[nodiscard]] Intrinsics level(int level) const {
        Intrinsics k = *this;
        for (int l = 0; l < level; ++l) {
            k.fx *= 0.5;
            k.fy *= 0.5;
            k.cx = (k.cx + 0.5) * 0.5 - 0.5;
            k.cy = (k.cy + 0.5) * 0.5 - 0.5;
            k.width /= 2;
            k.height /= 2;
        }
        return k;
    }
    [[nodiscard]] Eigen::Vector3f backproject(float u, float v, float z) const {
        return {float((u - cx) / fx) * z, float((v - cy) / fy) * z, z};
    }
    /// Projects a camera-frame point; returns false when it is behind the camera.
    [[nodiscard]] bool project(const Eigen::Vector3f& p, float& u, float& v) const {
        if (p.z() <= 0) return false;
        u = float(fx * p.x() / p.z() + cx);
        v = float(fy * p.y() / p.z() + cy);
        return true;
    }
    [[nodiscard]] bool is_valid() const {
        return fx > 0 && fy > 0 && width > 0 && height > 0 && std::isfinite(fx) &&
               std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy);
    }
    /// @brief A dataset may state a negative focal length (ICL-NUIM: fy = -480, its camera's y
    /// axis points up). Such a camera is the pinhole with |fx|, |fy| in a frame whose axes are
    /// flipped: p_internal = S p_dataset with S = diag(axis_signs()). The pipeline runs on
    /// unmirrored() and converts its outputs back (poses T = S T' S, points x = S x').
    [[nodiscard]] Eigen::Vector3d axis_signs() const {
        return {fx < 0 ? -1.0 : 1.0, fy < 0 ? -1.0 : 1.0, 1.0};
    }
    [[nodiscard]] Intrinsics unmirrored() const {
        Intrinsics k = *this;
        k.fx = std::abs(fx);
        k.fy = std::abs(fy);
        return k;
    }
};

/// @brief A pose of the flipped internal frame in the dataset's frame and back: T = S T' S (a
/// proper rotation again, S = diag(signs) being its own inverse).
inline Eigen::Isometry3d conjugate_by_axes(const Eigen::Isometry3d& T,
                                           const Eigen::Vector3d& signs) {
    Eigen::Isometry3d out = T;
    const Eigen::Matrix3d S = signs.asDiagonal();
    out.linear() = S * T.linear() * S;
    out.translation() = S * T.translation();
    return out;
}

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

}  // namespace vscan
