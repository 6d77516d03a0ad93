#pragma once
/// @brief Pinhole camera: x right, y down, z forward; pixel (u, v) centres at integer coordinates.
/// The type alone (header-only); the presets and the parsing of intrinsics are io/camera.hpp.
#include <cmath>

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

}  // namespace vscan
