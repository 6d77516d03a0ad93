#pragma once
/// @brief The surfel backend: point-based fusion (Weise et al., In-hand scanning with online
/// loop closure, 3DIM 2009; Keller et al., Real-time 3D reconstruction in dynamic scenes using
/// point-based fusion, 3DV 2013; ElasticFusion's surfel map), on the CPU with flat arrays.
#include <cstdint>
#include <string>
#include <vector>

#include <tbb/enumerable_thread_specific.h>

#include "scanner/map.hpp"
#include "tsdf/volume.hpp"

namespace vscan::scanner {

struct SurfelConfig {
    float min_depth = 0.2f;  ///< metres; the scanner sets both from ScanConfig::volume
    float max_depth = 4.0f;
    /// Association gates: a measurement updates the surfel its pixel sees when they are closer
    /// than this (metres) and their normals agree within max_normal_angle_deg.
    float max_distance = 0.03f;
    float max_normal_angle_deg = 30.0f;
    /// Keller eq. 2: a measurement's confidence is exp(-gamma^2 / 2 sigma^2), gamma the pixel's
    /// distance from the principal point normalised to 1 at the image corner (lens edges are
    /// less trustworthy). 0 gives every measurement weight 1.
    float radial_sigma = 0.6f;
    /// A surfel is stable (predicted, exported) at this confidence; during the first frames the
    /// threshold is min(this, 0.5 x frames fused) so the model exists from frame one.
    float stable_confidence = 3.0f;
    float max_confidence = 100.0f;  ///< cap: old measurements fade, the map stays adaptive
    /// Frames an unstable surfel may live after its creation before it is removed.
    int unstable_window = 20;
    /// A surfel lies in free space when the measured depth at its pixel and all 8 neighbours
    /// is farther than its own depth plus this margin (metres): it is removed.
    float free_space_margin = 0.03f;
    /// Radius = sqrt(2) (z / f) / max(|cos(viewing angle)|, this): disks that overlap.
    float min_cos_view = 0.3f;
    /// The prediction splats disks of this x the radius. Below 1 the disks overlap less
    /// (splatting costs about the disks' area) at the price of a few holes, which tracking
    /// tolerates; the mesh export's renders always use the full radius (no holes).
    float predict_radius_scale = 0.71f;
    /// Pyramid level the surfels are made from: 0 = one surfel per pixel; 1 = per 2x2 block
    /// (the level's block-averaged depth), a quarter of the surfels at twice the radius, still
    /// finer than the default 1 cm voxels. Every pass costs about the surfel or pixel count.
    int integrate_level = 1;
    /// Pyramid level of the prediction (as raycast::RaycastConfig::level): its K is
    /// K.level(predict_level) and its images are that size.
    int predict_level = 1;
    /// Mesh export: at most this many poses of the fused frames (evenly spaced) are rendered
    /// from the surfels and integrated into a TSDF, which marching cubes then meshes.
    int mesh_views = 60;
};

/// The surfels as a structure of arrays; slot i is one surfel. A slot whose confidence is 0 is
/// free (removed) and reused by the next addition.
struct SurfelArrays {
    std::vector<Eigen::Vector3f> position;  ///< world frame, metres
    std::vector<Eigen::Vector3f> normal;    ///< world frame, unit, towards the observing camera
    std::vector<float> radius;              ///< metres
    std::vector<float> confidence;          ///< accumulated measurement weight; 0 = free slot
    std::vector<Rgb8> color;
    std::vector<int32_t> created;    ///< frame (count of fused frames) of the surfel's birth
    std::vector<int32_t> last_seen;  ///< frame of its last update

    [[nodiscard]] size_t size() const { return position.size(); }
    void resize(size_t n);
    [[nodiscard]] size_t memory_bytes() const;  ///< capacity of the arrays
};

/// Counts of the last integrate() call.
struct SurfelFrameStats {
    size_t updated = 0, added = 0, removed_unstable = 0, removed_free_space = 0;
};

/// @brief The surfel map. integrate(): every live surfel facing the camera is projected into an
/// index map (its centre's pixel, nearest wins); each measured pixel then updates the surfel
/// it sees (distance and normal gates) by confidence-weighted averaging (Keller eq. 5-6), is
/// covered by a neighbouring surfel's disk (nothing to do), or becomes a new surfel. Surfels in
/// free space, and unstable ones past the window, are removed. predict(): stable surfels in
/// the frustum are splatted as disks (ray-disk intersection, z-buffered) into vertex, normal,
/// colour and depth maps. All passes are TBB-parallel over surfels or pixels, with no per-frame
/// allocation once the arrays have grown.
class SurfelMap final : public Map {
  public:
    /// `mesh_volume` is the TSDF the surfels are fused into for the mesh export.
    explicit SurfelMap(const SurfelConfig& config = {}, const tsdf::VolumeConfig& mesh_volume = {});

    [[nodiscard]] MapKind kind() const override { return MapKind::kSurfels; }
    /// Uses pyramid level integrate_level (the filtered depth's vertex and normal maps there)
    /// and the frame's colour (block-averaged to that level); the raw depth is not used. With
    /// growth() off, unmatched measurements add no surfel (not even into free slots); updates and
    /// removals go on.
    void integrate(const Frame& frame, const FramePyramid& pyramid, const Intrinsics& K,
                   const Eigen::Isometry3d& T_world_camera) override;
    /// `K` is the frame's camera; the prediction is rendered at K.level(predict_level) and
    /// `out.K` says so (the images are that size), as the TSDF backend's raycast at a level.
    void predict(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                 raycast::Prediction& out) override;
    /// surfels.ply (binary: x y z nx ny nz red green blue radius confidence) and surfels.glb
    /// (glTF points) of the stable surfels (write_map); mesh.ply / mesh.glb (write_mesh): the
    /// stable surfels rendered at up to mesh_views poses of the fused frames, integrated into
    /// a tsdf::Volume, marching cubes at options.mesh_min_weight.
    MapExportResult export_to(const MapExportOptions& options) const override;
    [[nodiscard]] MapStatistics statistics() const override;

    /// Checkpoint: a header (magic "vscnsurf", version 1), then every array, the free list
    /// in its order, the frame count, the fused poses, the last camera and frame counts, as
    /// raw little-endian binary. A map of the same SurfelConfig that loads it continues
    /// bit-identically. load_state() throws std::runtime_error on a wrong header, a truncated
    /// stream or inconsistent counts, and then leaves this map unchanged.
    void save_state(std::ostream& os) const override;
    void load_state(std::istream& is) override;

    /// The stable surfels rendered from a pose (what the mesh export integrates): depth 0
    /// where no surfel; colour may be null.
    void render(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera, DepthImage& depth,
                ColorImage* color) const;
    /// The stable surfels fused into a TSDF volume (the mesh export's volume).
    [[nodiscard]] tsdf::Volume fuse_into_volume() const;

    [[nodiscard]] const SurfelArrays& surfels() const { return s_; }
    [[nodiscard]] size_t live_count() const { return s_.size() - free_.size(); }
    [[nodiscard]] size_t stable_count() const;
    [[nodiscard]] const SurfelFrameStats& last_frame() const { return last_; }
    [[nodiscard]] int frames_fused() const { return time_; }
    [[nodiscard]] const SurfelConfig& config() const { return config_; }

    /// Adds one surfel (for tests and seeding); returns its slot.
    size_t add_surfel(const Eigen::Vector3f& position, const Eigen::Vector3f& normal, float radius,
                      float confidence, const Rgb8& color = Rgb8(200, 200, 200));

  private:
    /// The confidence threshold of a stable surfel at this time.
    [[nodiscard]] float stable_threshold() const;
    /// integrate()'s view of the frame at integrate_level (surfel_map.cpp).
    struct LevelFrame;
    // integrate()'s steps, in this order (Keller et al. 2013, sec. 4).
    /// 1. Removes unstable surfels past the window and surfels in free space; every other
    /// surfel facing the camera competes for its centre's pixel of index_ (nearest wins).
    void remove_and_index(const LevelFrame& lf);
    /// The index map's surfels gathered into cache_, in pixel order.
    void cache_index_surfels(size_t npix);
    /// 2. Per measured pixel, in action_: the surfel it updates, kAdd or kNothing.
    void associate(const LevelFrame& lf);
    /// 3. Each surfel of the index map fuses the measurements that chose it.
    void update_surfels(const LevelFrame& lf);
    /// 4. The measurements that chose kAdd become surfels, into free slots first.
    void add_surfels(const LevelFrame& lf);
    struct Hit {  ///< one pixel a splatted disk covers
        uint32_t pixel, slot;
        float z, lateral2;  ///< depth of the ray-plane intersection; (lateral / radius)^2
    };
    using HitLists = tbb::enumerable_thread_specific<std::vector<Hit>>;
    /// Splats the surfels of confidence >= threshold; `pick` gets per pixel the key of the
    /// surfel it shows (kEmpty where none), `zbuf` is the nearest-hit work buffer, `hits` the
    /// per-thread hit lists that pass 2 reads.
    void splat(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera, float threshold,
               float radius_scale, std::vector<uint64_t>& zbuf, std::vector<uint64_t>& pick,
               HitLists& hits) const;
    /// Depth at which pixel (u, v)'s ray meets the plane of surfel `slot`.
    [[nodiscard]] float hit_depth(uint32_t slot, const Intrinsics& K, const Eigen::Isometry3f& T_cw,
                                  int u, int v) const;

    SurfelConfig config_;
    tsdf::VolumeConfig mesh_volume_;
    SurfelArrays s_;
    std::vector<uint32_t> free_;            ///< free slots, reused by additions
    int time_ = 0;                          ///< frames fused so far
    std::vector<Eigen::Isometry3d> poses_;  ///< of the fused frames, for the mesh export
    Intrinsics K_last_;
    SurfelFrameStats last_;
    // Per-pixel work buffers, reused across frames.
    std::vector<uint64_t> index_;  ///< association index map: (depth bits << 32) | slot
    std::vector<int32_t> action_;  ///< per pixel: the slot it measures, kAdd, or kNothing
    std::vector<uint32_t> add_pixels_;
    struct CachedSurfel {
        Eigen::Vector3f position, normal;
        float radius;
    };
    std::vector<CachedSurfel> cache_;    ///< per pixel: the index map's surfel
    std::vector<uint64_t> zbuf_, pick_;  ///< prediction splat buffers
    HitLists hits_;
    tbb::enumerable_thread_specific<std::vector<uint32_t>> removed_;
};

}  // namespace vscan::scanner
