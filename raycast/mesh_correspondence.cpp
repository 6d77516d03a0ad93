#include "raycast/mesh_correspondence.hpp"

namespace vscan::raycast {

MeshCorrespondence::MeshCorrespondence(const MeshScene& scene) : scene_(&scene) {
    // Face normals once, by face index (the index closest_point reports).
    const TriMesh& mesh = scene.mesh();
    face_normals_.reserve(mesh.n_faces());
    for (auto f : mesh.faces()) {
        Eigen::Vector3f p[3] = {Eigen::Vector3f::Zero(), Eigen::Vector3f::Zero(),
                                Eigen::Vector3f::Zero()};
        Eigen::Vector3i idx = Eigen::Vector3i::Constant(-1);
        int k = 0;
        for (auto v : mesh.fv_range(f)) {
            if (k == 3) break;
            const auto& q = mesh.point(v);
            idx[k] = v.idx();
            p[k++] = {q[0], q[1], q[2]};
        }
        face_vertices_.push_back(idx);
        const Eigen::Vector3f n = (p[1] - p[0]).cross(p[2] - p[0]);
        const float len = n.norm();
        face_normals_.push_back(len > 0 ? Eigen::Vector3f(n / len)
                                        : Eigen::Vector3f::Constant(NAN));
    }
}

bool MeshCorrespondence::find(const Eigen::Vector3f& query, float max_distance_sq,
                              icp::Match& match) const {
    Eigen::Vector3f closest;
    int face = -1;
    const float d = scene_->closest_point(query, &closest, &face);
    if (!(d * d <= max_distance_sq) || face < 0) return false;
    match.point = closest;
    match.normal = size_t(face) < face_normals_.size() ? face_normals_[size_t(face)]
                                                       : Eigen::Vector3f::Constant(NAN);
    match.distance_sq = d * d;
    match.face = face;
    match.index = -1;
    match.barycentric = Eigen::Vector3f::Constant(NAN);
    if (size_t(face) < face_vertices_.size() && face_vertices_[size_t(face)].minCoeff() >= 0) {
        const TriMesh& mesh = scene_->mesh();
        Eigen::Vector3f p[3];
        for (int k = 0; k < 3; ++k) {
            const auto& q = mesh.point(TriMesh::VertexHandle(face_vertices_[size_t(face)][k]));
            p[k] = {q[0], q[1], q[2]};
        }
        set_barycentric(p, face_vertices_[size_t(face)], closest, match);
    }
    return true;
}

}  // namespace vscan::raycast
