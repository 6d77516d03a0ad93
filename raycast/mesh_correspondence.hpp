#pragma once
/// @brief Closest point on a triangle mesh as an icp::CorrespondenceSearch: the registration
/// core's mesh target, through Embree point queries (MeshScene::closest_point). Lives in
/// raycast/ because icp/ does not depend on Embree.
#include "icp/correspondence.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::raycast {

/// @brief Matches a query to the closest point of `scene`'s mesh (exact, any point on any
/// triangle, not just vertices), with that triangle's unit geometric normal, its face index,
/// the point's barycentric coordinates in it and the vertex index of the corner with the
/// largest barycentric weight. The scene must
/// outlive the search. Thread-safe (MeshScene::closest_point is).
class MeshCorrespondence final : public icp::CorrespondenceSearch {
  public:
    explicit MeshCorrespondence(const MeshScene& scene);
    [[nodiscard]] bool find(const Eigen::Vector3f& query, float max_distance_sq,
                            icp::Match& match) const override;
    [[nodiscard]] bool has_normals() const override { return true; }

  private:
    const MeshScene* scene_;
    std::vector<Eigen::Vector3f> face_normals_;   ///< unit, per face index
    std::vector<Eigen::Vector3i> face_vertices_;  ///< vertex indices, per face index
};

}  // namespace vscan::raycast
