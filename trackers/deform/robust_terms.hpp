#pragma once
/// @brief What the non-rigid registration's data terms match against, and how they test a
/// match: the core's point-matching rows (icp::MatchTerm: rows, cost and report are the
/// core's) on the deformation's own matches.
///
/// - LocalMeshSearch: the closest point on the triangles around the nearest target vertex (a
///   k-d tree query and a few triangle tests) instead of on all triangles (a bounding-volume
///   search, slow and misled where long triangles cross the space: a target with spikes).
/// - smoothed_normals: a mesh target's normals from its unit face normals summed over a few
///   rings, so that one noisy or spiky face does not set a match's plane or fail its normal
///   test.
/// - ModelToTargetTerm: icp::PointToTargetTerm's matches (closest target point to each deformed
///   vertex), with a normal test of its own. The other direction (closest deformed vertex to
///   each target point) is the core's icp::TargetToModelTerm, on the smoothed normals.
#include <memory>
#include <vector>

#include "icp/correspondence.hpp"
#include "icp/point_cloud.hpp"
#include "icp/terms.hpp"
#include "io/mesh.hpp"

namespace vscan::deform {

/// @brief Vertex indices of every triangle of `mesh`, by face index (-1s for a non-triangle).
[[nodiscard]] std::vector<Eigen::Vector3i> face_vertices(const TriMesh& mesh);

/// @brief Unit vertex normals of a mesh, smoothed over `rings` rings of its vertex adjacency:
/// each vertex starts from the sum of its faces' unit normals (every face counts alike, so a
/// long spike face does not outweigh its neighbours, and the flanks of a spike, facing every
/// way round it, cancel), then `rings` times adds its neighbours' sums (Jacobi), then is
/// normalised. 0 rings: the vertex's own faces. NaN for a vertex without faces.
[[nodiscard]] std::vector<Eigen::Vector3f> smoothed_normals(const TriMesh& mesh, int rings);

/// @brief Per point of a cloud, whether it lies on the border of the sampled surface (a depth
/// view's silhouette, a hole's rim): the centroid of its `k` nearest points lies off the point
/// along the surface (in the tangent plane of its normal) by more than `share` of their mean
/// distance (inside a surface the neighbours surround the point and the offset is small; at a
/// border they all lie on one side). A point without a normal is not flagged.
[[nodiscard]] std::vector<char> border_points(const icp::PointCloud& cloud, int k = 16,
                                              double share = 0.4);

/// @brief A search whose matches carry given per-vertex normals instead of the base search's:
/// on a mesh match (face and barycentric coordinates) its corners' normals interpolated, on a
/// point match (index) the point's. The base must outlive it.
class NormalOverrideSearch final : public icp::CorrespondenceSearch {
  public:
    NormalOverrideSearch(const icp::CorrespondenceSearch& base, std::vector<Eigen::Vector3i> faces,
                         std::vector<Eigen::Vector3f> normals)
        : base_(&base), faces_(std::move(faces)), normals_(std::move(normals)) {}
    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            icp::Match& match) const override;
    [[nodiscard]] bool has_normals() const override { return true; }
    /// The given normal at a match of the base search (NaN where it has none).
    [[nodiscard]] Eigen::Vector3f normal_at(const icp::Match& match) const;

  private:
    const icp::CorrespondenceSearch* base_;
    std::vector<Eigen::Vector3i> faces_;
    std::vector<Eigen::Vector3f> normals_;
};

/// @brief Closest point on a triangle mesh among the triangles around its `vertices` nearest
/// vertices (a k-d tree, then those vertices' incident triangles): exact wherever the closest
/// point lies on a triangle touching one of them, which on a mesh of well-shaped triangles is
/// nearly everywhere, at the cost of a nearest-vertex query and a few triangle tests. Unlike a
/// bounding-volume search its cost does not grow with long triangles, and a long triangle
/// (a spike: a vertex displaced off the surface) is matched only near its own vertices. The
/// match carries the face's geometric normal, face index, barycentric coordinates and the
/// corner with the largest weight, as raycast::MeshCorrespondence.
class LocalMeshSearch final : public icp::CorrespondenceSearch {
  public:
    explicit LocalMeshSearch(const TriMesh& mesh, int vertices = 1);
    ~LocalMeshSearch() override;
    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            icp::Match& match) const override;
    [[nodiscard]] bool has_normals() const override { return true; }

  private:
    std::unique_ptr<icp::KdTreeSearch> tree_;
    std::vector<Eigen::Vector3f> points_;
    std::vector<Eigen::Vector3i> faces_;
    std::vector<Eigen::Vector3f> face_normals_;
    std::vector<std::vector<int>> vertex_faces_;
    int vertices_;
};

/// @brief Model points to the closest point of a fixed target (icp::PointToTargetTerm's
/// matches). The normal test compares the model's normal with `test_normals`' normal at the
/// match when given, else with the match's own.
class ModelToTargetTerm final : public icp::MatchTerm {
  public:
    ModelToTargetTerm(const icp::CorrespondenceSearch& target, const icp::DataTermConfig& config,
                      double weight = 1.0, const NormalOverrideSearch* test_normals = nullptr,
                      std::vector<char> border = {});
    [[nodiscard]] std::string name() const override { return "point_to_target"; }
    void declare(const icp::Model& model, icp::SparsityPattern& pattern) const override;
    void update(const icp::Model& model) override;

  private:
    const icp::CorrespondenceSearch* target_;
    const NormalOverrideSearch* test_normals_;
    std::vector<char> border_;  // per target point (Match::index): matches there are dropped
};

}  // namespace vscan::deform
