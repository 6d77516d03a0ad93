#pragma once
/// @brief Sparse TSDF on OpenVDB: distance, weight and colour grids sharing one topology.
#include <string>
#include <vector>

#include <openvdb/openvdb.h>
#include <Eigen/Geometry>

#include "io/image.hpp"
#include "io/intrinsics.hpp"
#include "io/mesh.hpp"
#include "tsdf/color.hpp"

namespace vscan::tsdf {

struct VolumeConfig {
    float voxel_size = 0.01f;   ///< metres
    float truncation = 0.04f;   ///< metres; the band |sdf| <= truncation is stored
    float max_weight = 128.0f;  ///< weight cap: old measurements fade, dynamics heal
    float min_depth = 0.2f;     ///< metres; closer depth is ignored
    float max_depth = 4.0f;     ///< metres; farther depth is ignored
    /// Per-measurement weight 1 (KinectFusion) when false. When true, the weight falls off
    /// behind the surface (Bylow et al. 2013): 1 down to one voxel behind, then linearly to 0 at
    /// -truncation. That removes the outward bias of projective distances on convex shapes
    /// (mean +0.4 mm -> 0 on a 0.3 m sphere at 1 cm voxels), but weights become fractional, so
    /// a single frame may not reach extract_mesh's default min_weight on slanted surfaces.
    bool weight_falloff = false;
    /// A voxel's colour takes an observation only where the voxel lies within this many voxels
    /// of the observed surface along the ray (|sdf| <= color_band x voxel_size), and from its
    /// first observation whatever the distance, so that every voxel has one. The colour at a
    /// surface is interpolated from the voxels within a voxel of it; a ray that passes such a
    /// voxel further off the surface (a slant, a silhouette, free space in front of another
    /// surface) saw another point of the scene. Large values: every update (the old
    /// behaviour).
    float color_band = 0.5f;
    /// The voxel update runs a row of 8 voxels at a time with AVX2 where the CPU has it (x86-64,
    /// GCC or clang; checked at run time); false forces the scalar loop. Both give bit-identical
    /// grids (test_tsdf_simd compares them), so this changes speed only and is not saved.
    bool vectorised = true;
};

/// @brief Whether this build and CPU have the AVX2 voxel update (x86-64, GCC or clang, a CPU
/// with AVX2; checked once at run time). Without it `vectorised` has no effect.
[[nodiscard]] bool avx2_update_available();

/// Indexed triangle mesh as plain arrays: marching cubes' output before it becomes a TriMesh.
struct MeshArrays {
    std::vector<Eigen::Vector3f> positions;  ///< world frame, metres
    std::vector<Eigen::Vector3f> normals;    ///< unit TSDF gradient, towards positive distance
    std::vector<Rgb8> colors;
    std::vector<Eigen::Vector3i> triangles;  ///< counter-clockwise seen from outside
};

/// The arrays as an OpenMesh TriMesh (for the writers and algorithms that need one: .obj,
/// .off); a face that would make it non-manifold is kept on its own copies of its 3 vertices.
[[nodiscard]] TriMesh to_trimesh(const MeshArrays& arrays);

struct IntegrateStats {
    size_t leaves_touched = 0;  ///< 8^3 leaves updated by this frame
    size_t leaves_new = 0;      ///< of which newly allocated
};

/// A TSDF volume (KinectFusion on OpenVDB, vdbfusion-style). Copies share the grids (they are
/// shared pointers); clone() makes an independent one. integrate() must not run concurrently
/// with anything else on the same volume; the const members may run concurrently.
class Volume {
  public:
    /// Throws std::invalid_argument on a bad config (voxel_size <= 0, truncation < voxel_size,
    /// max_weight < 1, depth range empty).
    explicit Volume(const VolumeConfig& config = {});

    /// Projective integration of one depth (+ optional colour, same size or empty) frame.
    /// Allocates every 8^3 leaf the truncation band touches, then updates leaves in parallel:
    /// each voxel centre is projected into the image, sdf = depth - z (bilinear depth where the
    /// 4 pixels agree, else the nearest), skipped below -truncation (occluded), clamped to
    /// +truncation in front; running weighted average capped at max_weight. Voxels get active
    /// (observed) with their first update; colour comes from the nearest pixel.
    /// Depth outside [min_depth, max_depth], 0 or NaN is ignored. With allocate = false only
    /// leaves that already exist are updated: the map stops growing (a memory bound).
    IntegrateStats integrate(const DepthImage& depth, const ColorImage& color, const Intrinsics& K,
                             const Eigen::Isometry3d& T_world_camera, bool allocate = true);

    /// Marching cubes over active leaves, parallel over leaves, vertices shared between cubes.
    /// A cube is meshed only when all 8 corners are observed with weight >= min_weight; faces
    /// point towards positive distance (the observed, free side). A face that would make the
    /// TriMesh non-manifold is kept on its own copies of its 3 vertices.
    [[nodiscard]] TriMesh extract_mesh(float min_weight = 1.0f) const;
    /// The same mesh as plain arrays (about twice as fast: no OpenMesh connectivity).
    [[nodiscard]] MeshArrays extract_mesh_arrays(float min_weight = 1.0f) const;

    /// Trilinear TSDF sample at a world point; false where any corner is unobserved.
    bool sample(const Eigen::Vector3f& p_world, float& sdf) const;

    /// .vdb with grids "tsdf", "weight", "color" and the config as file metadata;
    /// throws std::runtime_error naming the file on failure.
    void save(const std::string& path) const;
    /// Reads a file written by save(), config included; throws std::runtime_error naming it.
    static Volume load(const std::string& path);

    /// A deep copy: same config, copies of the grids.
    [[nodiscard]] Volume clone() const;

    [[nodiscard]] const VolumeConfig& config() const { return config_; }
    [[nodiscard]] size_t leaf_count() const;    ///< allocated 8^3 leaves of the tsdf grid
    [[nodiscard]] size_t memory_bytes() const;  ///< memory of the three grids

    // Public data, as vdbfusion does: the raycaster reads the grids directly.
    // Index space: voxel (i,j,k) has its centre at world (i,j,k) * voxel_size.
    // A voxel is active exactly when observed (weight > 0), in all three grids.
    openvdb::FloatGrid::Ptr tsdf;    ///< signed distance in metres, clamped to [-trunc, trunc];
                                     ///< background +trunc
    openvdb::FloatGrid::Ptr weight;  ///< accumulated weight (0 = unobserved), background 0
    ColorGrid::Ptr color;            ///< RGB packed (tsdf/color.hpp), weighted like the distance

  private:
    VolumeConfig config_;
};

}  // namespace vscan::tsdf
