#pragma once
/// @brief The TSDF backend: KinectFusion's volume (tsdf::Volume on OpenVDB) behind the map
/// interface, predicted by raycasting (raycast::raycast_into).
#include "raycast/tsdf_raycast.hpp"
#include "scanner/map.hpp"
#include "tsdf/volume.hpp"

namespace vscan::scanner {

/// @brief tsdf::Volume as a map: integrate() is projective TSDF integration of the raw depth
/// and colour, predict() raycasts in place (each pixel starts from its previous depth and from
/// the depth just integrated), export writes mesh.ply / mesh.glb (marching cubes) and map.vdb.
class TsdfMap final : public Map {
  public:
    TsdfMap(const tsdf::VolumeConfig& volume, const raycast::RaycastConfig& raycast);

    [[nodiscard]] MapKind kind() const override { return MapKind::kTsdf; }
    void integrate(const Frame& frame, const FramePyramid& pyramid, const Intrinsics& K,
                   const Eigen::Isometry3d& T_world_camera) override;
    void predict(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                 raycast::Prediction& out) override;
    MapExportResult export_to(const MapExportOptions& options) const override;
    [[nodiscard]] MapStatistics statistics() const override;
    /// The three grids as an OpenVDB stream (exact: full-precision floats).
    void save_state(std::ostream& os) const override;
    void load_state(std::istream& is) override;

    [[nodiscard]] const tsdf::Volume& volume() const { return volume_; }

  private:
    tsdf::Volume volume_;
    raycast::RaycastConfig raycast_;
    /// The depth just integrated, at the prediction's level, for the raycast that follows it
    /// (raycast_into's fused_depth); has_fused_depth_ false once used (the image keeps its
    /// memory from frame to frame).
    Image<float> fused_depth_;
    bool has_fused_depth_ = false;
};

}  // namespace vscan::scanner
