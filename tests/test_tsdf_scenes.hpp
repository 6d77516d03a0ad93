#pragma once
// Analytic scenes for the TSDF and raycast tests: depth (and colour) images rendered by exact
// ray-plane, ray-sphere and ray-box intersections, and camera poses that look at a target.
#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include <Eigen/Geometry>

#include "io/camera.hpp"
#include "io/image.hpp"
#include "test_cameras.hpp"

namespace vscan::test {

inline Intrinsics make_intrinsics(int width, int height, double f) {
    return test_util::pinhole(width, height, f);
}

/// Camera-to-world pose at `eye` looking at `target` (z forward, y down, x right).
inline Eigen::Isometry3d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                                 const Eigen::Vector3d& up = Eigen::Vector3d(0, -1, 0)) {
    const Eigen::Vector3d z = (target - eye).normalized();
    Eigen::Vector3d x = z.cross(up);
    if (x.norm() < 1e-6) x = z.cross(Eigen::Vector3d(1, 0, 0));
    x.normalize();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear().col(0) = x;
    T.linear().col(1) = y;
    T.linear().col(2) = z;
    T.translation() = eye;
    return T;
}

/// Points on a sphere of `radius` around `centre` (Fibonacci lattice), evenly spread.
inline std::vector<Eigen::Vector3d> sphere_of_eyes(int n, double radius,
                                                   const Eigen::Vector3d& centre) {
    std::vector<Eigen::Vector3d> eyes;
    const double golden = M_PI * (3.0 - std::sqrt(5.0));
    for (int i = 0; i < n; ++i) {
        const double y = 1.0 - 2.0 * (i + 0.5) / n;
        const double r = std::sqrt(1.0 - y * y);
        const double phi = golden * i;
        eyes.push_back(centre + radius * Eigen::Vector3d(r * std::cos(phi), y, r * std::sin(phi)));
    }
    return eyes;
}

/// Ray parameter t of the first hit of o + t d (t > 0), +inf on a miss.
using Shape = std::function<double(const Eigen::Vector3d& o, const Eigen::Vector3d& d)>;

inline Shape sphere(const Eigen::Vector3d& c, double r) {
    return [c, r](const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
        const Eigen::Vector3d oc = o - c;
        const double a = d.dot(d), b = d.dot(oc), cc = oc.dot(oc) - r * r;
        const double disc = b * b - a * cc;
        if (disc < 0) return std::numeric_limits<double>::infinity();
        const double t = (-b - std::sqrt(disc)) / a;
        return t > 0 ? t : std::numeric_limits<double>::infinity();
    };
}

/// The plane n . x = offset (n unit).
inline Shape plane(const Eigen::Vector3d& n, double offset) {
    return [n, offset](const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
        const double nd = n.dot(d);
        if (std::abs(nd) < 1e-12) return std::numeric_limits<double>::infinity();
        const double t = (offset - n.dot(o)) / nd;
        return t > 0 ? t : std::numeric_limits<double>::infinity();
    };
}

/// The inside of an axis-aligned box (a room seen from within).
inline Shape room(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    return [lo, hi](const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
        double t = std::numeric_limits<double>::infinity();
        for (int a = 0; a < 3; ++a) {
            if (d[a] > 0) t = std::min(t, (hi[a] - o[a]) / d[a]);
            if (d[a] < 0) t = std::min(t, (lo[a] - o[a]) / d[a]);
        }
        return t;
    };
}

/// Nearest of several shapes.
inline Shape scene(std::vector<Shape> shapes) {
    return [shapes](const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
        double t = std::numeric_limits<double>::infinity();
        for (const Shape& s : shapes) t = std::min(t, s(o, d));
        return t;
    };
}

/// Depth image (camera z, 0 on a miss) of `shape` seen from T_world_camera. With the ray
/// direction R (x', y', 1), the ray parameter is the camera depth itself.
inline DepthImage render_depth(const Shape& shape, const Intrinsics& K,
                               const Eigen::Isometry3d& T_world_camera) {
    DepthImage depth(K.width, K.height, 0.0f);
    const Eigen::Vector3d o = T_world_camera.translation();
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width; ++u) {
            const Eigen::Vector3d d =
                T_world_camera.linear() * Eigen::Vector3d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1);
            const double t = shape(o, d);
            if (std::isfinite(t)) depth(u, v) = float(t);
        }
    }
    return depth;
}

/// Colour image from a colour-of-world-point function, black where depth is 0 or NaN.
inline ColorImage render_color(const DepthImage& depth, const Intrinsics& K,
                               const Eigen::Isometry3d& T_world_camera,
                               const std::function<Rgb8(const Eigen::Vector3d&)>& color_at) {
    ColorImage color(K.width, K.height, Rgb8(0, 0, 0));
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width; ++u) {
            const float z = depth(u, v);
            if (!(z > 0)) continue;  // NaN too: no point to colour
            const Eigen::Vector3d p_cam((u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z);
            color(u, v) = color_at(T_world_camera * p_cam);
        }
    }
    return color;
}

}  // namespace vscan::test
