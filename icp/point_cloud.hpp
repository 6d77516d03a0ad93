#pragma once
/// @brief Point sets for registration: positions with optional normals, voxel downsampling and
/// PCA normal estimation (k nearest neighbours through nanoflann).
#include <cstddef>
#include <vector>

#include <Eigen/Core>

namespace vscan::icp {

/// Positions and (optionally, same size) unit normals; an empty `normals` means none.
struct PointCloud {
    std::vector<Eigen::Vector3f> points;
    std::vector<Eigen::Vector3f> normals;

    [[nodiscard]] size_t size() const { return points.size(); }
    [[nodiscard]] bool empty() const { return points.empty(); }
    [[nodiscard]] bool has_normals() const {
        return !normals.empty() && normals.size() == points.size();
    }
};

/// @brief One point per occupied voxel of edge `voxel`: the centroid of the points in it (and
/// the normalised sum of their normals, sign-aligned to the first one). voxel <= 0 returns a
/// copy. Deterministic: voxels come out in order of their first point.
[[nodiscard]] PointCloud voxel_downsample(const PointCloud& cloud, float voxel);

/// @brief Replaces cloud.normals by PCA normals: the eigenvector of the smallest eigenvalue of
/// the covariance of the k nearest neighbours (Hoppe et al. 1992, "Surface reconstruction from
/// unorganized points"), oriented away from the cloud's centroid (a convention only:
/// point-to-plane residuals do not depend on the sign). Parallel over points.
void estimate_normals(PointCloud& cloud, int k = 12);

/// @brief Length of the diagonal of the axis-aligned bounding box (0 for an empty cloud).
[[nodiscard]] double bounding_diagonal(const PointCloud& cloud);

/// @brief True when every normal is finite and of unit length (within 1e-3): such normals
/// (read from a file, or computed from faces) are used as they are.
[[nodiscard]] bool normals_usable(const PointCloud& cloud);

}  // namespace vscan::icp
