#pragma once
/// @brief Closest point on a triangle mesh as an icp::CorrespondenceSearch: the registration
/// core's mesh target, through Embree point queries (MeshScene::closest_point). Lives in
/// raycast/ because icp/ does not depend on Embree.
#include "icp/correspondence.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::raycast {

/// @brief Sets `match.barycentric` to the coordinates of `point` (on triangle `corners`, vertex
/// indices `t`) by areas (Ericson 2005, sec. 3.4), and `match.index` to the corner of the largest
/// one; leaves both as they are for a degenerate triangle.
inline void set_barycentric(const Eigen::Vector3f (&corners)[3], const Eigen::Vector3i& t,
                            const Eigen::Vector3f& point, icp::Match& match) {
    const Eigen::Vector3f e0 = corners[1] - corners[0], e1 = corners[2] - corners[0],
                          e2 = point - corners[0];
    const float d00 = e0.dot(e0), d01 = e0.dot(e1), d11 = e1.dot(e1);
    const float d20 = e2.dot(e0), d21 = e2.dot(e1), den = d00 * d11 - d01 * d01;
    if (den > 0) {
        const float b1 = (d11 * d20 - d01 * d21) / den, b2 = (d00 * d21 - d01 * d20) / den;
        match.barycentric = {1.0f - b1 - b2, b1, b2};
        int corner = 0;
        match.barycentric.maxCoeff(&corner);
        match.index = t[corner];
    }
}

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
