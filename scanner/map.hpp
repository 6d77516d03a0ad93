#pragma once
/// @brief The map-backend seam of the scanner: what the tracking loop needs from a map
/// (integrate a tracked frame, predict the surface seen from a pose, export), whichever way the
/// map stores the surface (a TSDF volume, a surfel cloud).
#include <cstddef>
#include <iosfwd>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "io/camera.hpp"
#include "io/sequence.hpp"
#include "raycast/tsdf_raycast.hpp"
#include "scanner/preprocess.hpp"

namespace vscan::scanner {

/// Which backend a scan accumulates into.
enum class MapKind { kTsdf, kSurfels };

/// "tsdf" / "surfels".
[[nodiscard]] const char* map_kind_name(MapKind kind);
/// Parses "tsdf" or "surfels"; throws std::invalid_argument naming the value otherwise.
[[nodiscard]] MapKind parse_map_kind(const std::string& name);

/// Size of a map.
struct MapStatistics {
    std::string backend;       ///< map_kind_name() of the backend
    std::string element_name;  ///< what `elements` counts: "leaves" (8^3 TSDF leaves), "surfels"
    size_t elements = 0;
    size_t memory_bytes = 0;  ///< the map's own storage (not the prediction images)
};

struct MapExportOptions {
    std::string output_dir;        ///< must exist and be writable
    float mesh_min_weight = 2.0f;  ///< marching cubes drops surface seen fewer times
    bool write_map = true;         ///< the backend's native file(s)
    bool write_mesh = true;        ///< mesh.ply + mesh.glb
    /// The mesh is written in the frame diag(axis_signs) x (a camera stating a negative focal
    /// length: TumSequence::axis_signs); the native map files stay in the pipeline's frame.
    float axis_signs[3] = {1, 1, 1};
};

struct MapExportResult {
    size_t mesh_vertices = 0, mesh_faces = 0;
    std::vector<std::string> files;  ///< names written into output_dir
};

/// @brief A map backend. The scanner calls integrate() with every tracked frame, then
/// predict() at the same pose to get the model the next frame is tracked against.
class Map {
  public:
    virtual ~Map() = default;

    [[nodiscard]] virtual MapKind kind() const = 0;

    /// Fuses one tracked frame: the raw frame (depth in metres, colour possibly empty) and its
    /// preprocessed pyramid (camera-frame vertex / normal maps), at T_world_camera, camera K.
    virtual void integrate(const Frame& frame, const FramePyramid& pyramid, const Intrinsics& K,
                           const Eigen::Isometry3d& T_world_camera) = 0;

    /// The surface seen by camera K at T_world_camera: world vertices, normals, colour and
    /// depth. `out` is the previous prediction (or empty on the first call); it is overwritten
    /// in place, reusing its images.
    virtual void predict(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                         raycast::Prediction& out) = 0;

    /// Writes mesh.ply + mesh.glb (write_mesh) and the native map files (write_map) into
    /// options.output_dir, atomically.
    virtual MapExportResult export_to(const MapExportOptions& options) const = 0;

    [[nodiscard]] virtual MapStatistics statistics() const = 0;

    /// Checkpoints: writes the map's complete state (everything integrate() and predict()
    /// depend on) to a binary stream, so that a map of the same configuration that reads it back
    /// with load_state() continues exactly as this one would. The base versions throw
    /// std::logic_error naming the backend (a backend without checkpoint support).
    virtual void save_state(std::ostream& os) const;
    /// Replaces this map's state by one written by save_state(); throws std::runtime_error when
    /// the stream is truncated or was written by another backend.
    virtual void load_state(std::istream& is);

    /// A memory bound: with growth off the map keeps updating what it holds but stores nothing
    /// new (the TSDF allocates no leaves, the surfel map adds no surfels). On by default.
    virtual void set_growth(bool enabled) { growth_ = enabled; }
    [[nodiscard]] bool growth() const { return growth_; }

  protected:
    bool growth_ = true;
};

}  // namespace vscan::scanner
