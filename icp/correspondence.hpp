#pragma once
/// @brief Correspondence search behind one small interface: for a (moved) source point, the
/// matching target point and its normal, within a gate.
///
/// Implementations: KdTreeSearch (closest point of a target point set, nanoflann, built once
/// and reused across iterations), raycast::MeshCorrespondence (closest point on a triangle mesh,
/// Embree point queries; in raycast/ because icp/ does not depend on Embree). The projective
/// lookup of the scanner (icp/projective.cpp) is the same operation specialised to an
/// image-shaped model: it projects the point into the model camera instead of searching, and
/// is kept inline there because the frame-rate loop vectorises it.
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "icp/point_cloud.hpp"
#include "io/image.hpp"
#include "io/intrinsics.hpp"

namespace vscan::icp {

/// A match: target point, its unit normal (NaN when the target has none), the squared
/// distance from the query, and where on the target it lies: the target point's index (a
/// point set) or the triangle and the barycentric coordinates of the point in it (a mesh;
/// index is then the triangle's corner of the largest barycentric weight), -1 where unknown.
struct Match {
    Eigen::Vector3f point = Eigen::Vector3f::Zero();
    Eigen::Vector3f normal = Eigen::Vector3f::Constant(NAN);
    float distance_sq = 0;
    int index = -1;
    int face = -1;
    Eigen::Vector3f barycentric = Eigen::Vector3f::Constant(NAN);
};

class CorrespondenceSearch {
  public:
    virtual ~CorrespondenceSearch() = default;
    /// @brief The target's closest match to `query` (target frame) if it lies within
    /// sqrt(max_distance_sq); false otherwise. Must be thread-safe (called from TBB workers).
    [[nodiscard]] virtual bool find(const Eigen::Vector3f& query, float max_distance_sq,
                                    Match& match) const = 0;
    /// @brief Whether matches carry normals (point-to-plane needs them).
    [[nodiscard]] virtual bool has_normals() const = 0;
};

/// @brief Closest point of a target point set: a nanoflann k-d tree built once in the
/// constructor. The cloud is copied (the search owns what it indexes).
class KdTreeSearch final : public CorrespondenceSearch {
  public:
    explicit KdTreeSearch(PointCloud target, int leaf_size = 10);
    ~KdTreeSearch() override;
    KdTreeSearch(const KdTreeSearch&) = delete;
    KdTreeSearch& operator=(const KdTreeSearch&) = delete;

    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            Match& match) const override;
    [[nodiscard]] bool has_normals() const override;
    /// @brief Indices and squared distances of the k nearest target points, nearest first;
    /// returns how many were found (fewer than k for a small cloud).
    size_t knn(const Eigen::Vector3f& query, size_t k, unsigned* indices, float* dist_sq) const;
    /// @brief Indices of the target points within `radius` of `query` (any order); `out` is
    /// cleared first. Returns how many.
    size_t within(const Eigen::Vector3f& query, float radius, std::vector<unsigned>& out) const;
    [[nodiscard]] const PointCloud& cloud() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

/// @brief Projective lookup in an organised point map (a depth image back-projected, with its
/// normals): the query is projected with the camera's intrinsics and the closest valid point in
/// a (2 radius + 1)^2 window around its pixel is the match (with normals, only pixels that
/// have one) (KinectFusion's projective data
/// association, as a search any term can use). O(window) per query, no index to build. The
/// maps are copied; invalid entries have NaN x (io/image.hpp).
class ProjectiveSearch final : public CorrespondenceSearch {
  public:
    ProjectiveSearch(PointMap points, PointMap normals, const Intrinsics& K, int radius = 1);
    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            Match& match) const override;
    [[nodiscard]] bool has_normals() const override { return !normals_.empty(); }

  private:
    PointMap points_, normals_;
    Intrinsics K_;
    int radius_;
};

/// Projective lookup at the model point's sub-pixel projection: the depth interpolated
/// bilinearly between the four pixels around it and put on the model point's ray, with their
/// normals interpolated, when all four are valid and within `max_step` of each other in depth;
/// else the pixel the point projects into, and where that has no depth, the closest valid pixel
/// of the 3x3 window (`nearest`, as ProjectiveSearch).
/// Why: the closest of nine noisy pixels is the one whose noise happens to bring it nearest the
/// model point. Its residuals shrink towards 0 and the fit follows the noise. Interpolated
/// depth is not chosen by its noise, and averages four pixels' noise. Measured (docs/FACE.md):
/// ICT, 3 sequences, weight RMSE 0.098 -> 0.077 (with the velocity prior). On exact depth it is
/// no better than the closest pixel: 0.027 against 0.019 worst weight on the built-in face. The
/// maps and `nearest` are not copied: they must outlive the search.
class SubpixelProjectiveSearch final : public CorrespondenceSearch {
  public:
    SubpixelProjectiveSearch(const PointMap& points, const PointMap& normals, const Intrinsics& K,
                             float max_step, const ProjectiveSearch& nearest)
        : points_(points), normals_(normals), K_(K), max_step_(max_step), nearest_(&nearest) {}
    // The max_step gate (1 cm) keeps the interpolation off depth edges (a nose's or chin's
    // silhouette); 2 mm, inside the noise, left most matches on the fallback: weight RMSE
    // 0.04 -> 0.08 in FaceTracker.SubpixelLookupFitsNoisyDepthCloser (built-in face).
    [[nodiscard]] bool has_normals() const override { return true; }
    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            Match& match) const override;

  private:
    const PointMap& points_;
    const PointMap& normals_;
    Intrinsics K_;
    float max_step_;
    const ProjectiveSearch* nearest_;
};

}  // namespace vscan::icp
