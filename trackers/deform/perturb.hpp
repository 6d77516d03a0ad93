#pragma once
/// @brief The perturbations of non-rigid registration benchmarks, and the per-vertex error
/// against a ground truth of equal vertex order. Seeded, so every run builds the same targets.
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "icp/point_cloud.hpp"
#include "io/mesh.hpp"

namespace vscan::deform {

/// @brief Mean length of the mesh's edges (0 without faces).
[[nodiscard]] double mean_edge_length(const TriMesh& mesh);

/// @brief Every vertex displaced by isotropic Gaussian noise of standard deviation `sigma`
/// (per axis); faces kept.
[[nodiscard]] TriMesh add_noise(const TriMesh& mesh, double sigma, uint64_t seed);

/// @brief A share `fraction` of the vertices (drawn without repeats) displaced in a random
/// direction by a length uniform in [min_offset, max_offset]; faces kept.
[[nodiscard]] TriMesh add_outliers(const TriMesh& mesh, double fraction, double min_offset,
                                   double max_offset, uint64_t seed);

/// @brief The part of `mesh` that one depth camera sees: a width x height pinhole image
/// (Embree) from a camera `distance` diagonals from the bounding-box centre, looking at it
/// along `direction` (from the camera to the centre), back-projected to points with the
/// rendered normals. Also returns the visible vertices' indices (a vertex whose projection
/// lands on a pixel hitting one of its faces, within 1 % of the diagonal in depth).
[[nodiscard]] icp::PointCloud render_view(const TriMesh& mesh, const Eigen::Vector3d& direction,
                                          int width, int height, double distance,
                                          std::vector<int>* visible = nullptr);

/// @brief `count` points drawn uniformly on the mesh's surface (area-weighted triangles, uniform
/// barycentrics) with their faces' normals: the same shape sampled independently of its vertices.
[[nodiscard]] icp::PointCloud sample_surface(const TriMesh& mesh, size_t count, uint64_t seed);

/// Per-vertex error of a result against a ground truth in the same order, as percentages of
/// the ground truth's bounding-box diagonal.
struct VertexError {
    double rmse = 0, median = 0, max = 0;  ///< % of the diagonal
    size_t count = 0;
};
/// @brief Over all vertices, or over `subset` when it is not empty.
[[nodiscard]] VertexError vertex_error(const std::vector<Eigen::Vector3d>& result,
                                       const TriMesh& truth, const std::vector<int>& subset = {});

/// @brief `count` vertices spread over the mesh by farthest-point sampling from vertex 0.
[[nodiscard]] std::vector<int> farthest_points(const TriMesh& mesh, int count);

}  // namespace vscan::deform
