#pragma once
/// @brief Embree scene over a triangle mesh: rendering depth / normal / colour images from a
/// camera, and exact closest-point queries.
#include <limits>
#include <memory>

#include <Eigen/Geometry>

#include "io/intrinsics.hpp"
#include "io/image.hpp"
#include "io/mesh.hpp"

namespace vscan::raycast {

struct MeshRender {
    DepthImage depth;  ///< camera-frame z in metres, 0 where the ray misses
    PointMap normals;  ///< camera frame, unit, facing the camera; NaN where missed
    ColorImage color;  ///< interpolated vertex colour (black where missed)
    Image<int> face;   ///< face index hit, -1 where missed
};

/// @brief Options of MeshScene::render beyond the camera.
struct RenderOptions {
    /// Ignore triangles seen from behind (their normal (p1 - p0) x (p2 - p0) points away from
    /// the camera): a closed room seen from outside shows its inside, as in a dollhouse view.
    bool cull_back_faces = false;
    /// Interpolate vertex normals when the mesh has them (all unit length); else, and when
    /// false, the geometric (face) normal is used.
    bool interpolate_normals = true;
    float min_depth = 0.0f;  ///< hits closer than this (camera z, metres) are skipped
    float max_depth = std::numeric_limits<float>::infinity();  ///< farther hits count as misses
};

class MeshScene {
  public:
    /// Builds the Embree BVH (high build quality: the scene is static and rendered often).
    /// Colours are used when any vertex colour is non-black, else the mesh renders light grey
    /// (200, 200, 200). A mesh without faces is allowed: every ray misses.
    explicit MeshScene(const TriMesh& mesh);
    ~MeshScene();
    MeshScene(const MeshScene&) = delete;
    MeshScene& operator=(const MeshScene&) = delete;

    /// One primary ray per pixel centre, parallel over rows.
    [[nodiscard]] MeshRender render(const Intrinsics& K,
                                    const Eigen::Isometry3d& T_world_camera) const;
    /// Same, with options (back-face culling, normal source, depth range).
    [[nodiscard]] MeshRender render(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                                    const RenderOptions& options) const;

    /// Closest point on the mesh to p (world frame); returns the distance (infinity for a mesh
    /// without faces). Thread-safe: may be called from many threads at once.
    float closest_point(const Eigen::Vector3f& p, Eigen::Vector3f* closest = nullptr,
                        int* face = nullptr) const;

    /// True when the open segment from `from` to `to` hits the mesh (shadow / visibility test;
    /// both end points are excluded by a relative margin of 1e-4 of the length).
    [[nodiscard]] bool occluded(const Eigen::Vector3f& from, const Eigen::Vector3f& to) const;

    [[nodiscard]] const TriMesh& mesh() const;
    [[nodiscard]] size_t triangle_count() const;
    /// Whether render() interpolates vertex colours (else it uses the light-grey default).
    [[nodiscard]] bool has_colors() const;
    /// Whether the mesh carries usable (unit) vertex normals.
    [[nodiscard]] bool has_vertex_normals() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// Closest point to p on triangle (a, b, c), by Voronoi regions (Ericson, Real-Time Collision
/// Detection, 2005, section 5.1.5). Degenerate triangles are handled.
[[nodiscard]] Eigen::Vector3f closest_point_on_triangle(const Eigen::Vector3f& p,
                                                        const Eigen::Vector3f& a,
                                                        const Eigen::Vector3f& b,
                                                        const Eigen::Vector3f& c);

/// A shaded picture of `mesh` (Lambert + ambient, vertex colours if any) for `vscan render`.
/// `light_dir_camera` points from the surface towards the light (camera frame: the default is
/// up-right behind the viewer). Missed pixels get a dark grey background.
ColorImage shade(const MeshRender& render,
                 const Eigen::Vector3f& light_dir_camera = {0.3f, -0.5f, -1.0f});

/// A viewpoint that frames the whole mesh: looks from the front-upper-right, placed so that
/// every vertex is in the picture and the mesh fills it (95 % of the width or the height,
/// whichever binds; centred).
/// "Up" is the camera convention's -y (a scan's world is its first camera frame).
Eigen::Isometry3d auto_viewpoint(const TriMesh& mesh, const Intrinsics& K);
/// Same with an explicit world up direction (e.g. +z for z-up meshes). Right is world +x
/// (made orthogonal to up; +y if up is along x), front is right x up.
Eigen::Isometry3d auto_viewpoint(const TriMesh& mesh, const Intrinsics& K,
                                 const Eigen::Vector3f& up_world);

}  // namespace vscan::raycast
