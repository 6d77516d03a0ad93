#include "trackers/deform/robust_terms.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "raycast/mesh_correspondence.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::deform {
namespace {

bool normals_compatible(const icp::DataTermConfig& c, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b) {
    if (c.max_normal_angle_deg >= 180.0 || !a.allFinite() || !b.allFinite()) return true;
    return a.dot(b) >= std::cos(c.max_normal_angle_deg * M_PI / 180.0);
}

/// The kernel's residual, as the core's terms: |n . e| with a plane term, else |e| (-1: no
/// normal).
float kernel_residual(const icp::DataTermConfig& c, const Eigen::Vector3d& e,
                      const Eigen::Vector3d& n) {
    if (c.plane_weight <= 0) return float(e.norm());
    if (!n.allFinite()) return -1.0f;
    return float(std::fabs(n.dot(e)));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
ModelToTargetTerm::ModelToTargetTerm(const icp::CorrespondenceSearch& target,
                                     const icp::DataTermConfig& config, double weight,
                                     const NormalOverrideSearch* test_normals,
                                     std::vector<char> border)
    : icp::MatchTerm(config, weight),
      target_(&target),
      test_normals_(test_normals),
      border_(std::move(border)) {
    if (config_.plane_weight > 0 && !target.has_normals())
        throw std::invalid_argument("point-to-plane needs target normals");
}

void ModelToTargetTerm::declare(const icp::Model& model, icp::SparsityPattern& pattern) const {
    icp::declare_points(model, pattern);
}

void ModelToTargetTerm::update(const icp::Model& model) {
    const size_t n = model.size();
    matches_.resize(n);
    const float gate_sq = config_.max_distance * config_.max_distance;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 256), [&](const auto& r) {
        icp::Match match;
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const Eigen::Vector3d m = model.point(i);
            icp::MatchState& s = matches_[i];
            s.residual = -1;
            s.model_index = int(i);
            if (!target_->find(m.cast<float>(), gate_sq, match)) continue;
            if (match.index >= 0 && size_t(match.index) < border_.size() &&
                border_[size_t(match.index)])
                continue;
            s.q = match.point.cast<double>();
            s.n = match.normal.cast<double>();
            const Eigen::Vector3d tested =
                test_normals_ ? test_normals_->normal_at(match).cast<double>() : s.n;
            if (!normals_compatible(config_, tested, model.normal(i))) continue;
            s.residual = kernel_residual(config_, m - s.q, s.n);
        }
    });
    inliers_ = icp::assign_weights(config_, matches_, rmse_);
}

// ---------------------------------------------------------------------------------------------
std::vector<Eigen::Vector3i> face_vertices(const TriMesh& mesh) {
    std::vector<Eigen::Vector3i> faces;
    faces.reserve(mesh.n_faces());
    for (auto f : mesh.faces()) {
        Eigen::Vector3i idx = Eigen::Vector3i::Constant(-1);
        int k = 0;
        for (auto v : mesh.fv_range(f)) {
            if (k < 3) idx[k] = v.idx();
            ++k;
        }
        faces.push_back(k == 3 ? idx : Eigen::Vector3i::Constant(-1));
    }
    return faces;
}

std::vector<Eigen::Vector3f> smoothed_normals(const TriMesh& mesh, int rings) {
    const size_t n = mesh.n_vertices();
    std::vector<Eigen::Vector3d> sum(n, Eigen::Vector3d::Zero());
    std::vector<std::vector<int>> adjacency(n);
    for (const Eigen::Vector3i& f : face_vertices(mesh)) {
        if (f.minCoeff() < 0) continue;
        Eigen::Vector3d p[3];
        for (int k = 0; k < 3; ++k) {
            const auto& q = mesh.point(TriMesh::VertexHandle(f[k]));
            p[k] = {q[0], q[1], q[2]};
        }
        Eigen::Vector3d a = (p[1] - p[0]).cross(p[2] - p[0]);
        if (a.norm() > 0) a.normalize();
        for (int k = 0; k < 3; ++k) {
            sum[size_t(f[k])] += a;
            adjacency[size_t(f[k])].push_back(f[(k + 1) % 3]);
            adjacency[size_t(f[k])].push_back(f[(k + 2) % 3]);
        }
    }
    for (auto& a : adjacency) {
        std::sort(a.begin(), a.end());
        a.erase(std::unique(a.begin(), a.end()), a.end());
    }
    for (int r = 0; r < rings; ++r) {
        std::vector<Eigen::Vector3d> next = sum;
        for (size_t i = 0; i < n; ++i)
            for (int j : adjacency[i]) next[i] += sum[size_t(j)];
        sum.swap(next);
    }
    std::vector<Eigen::Vector3f> normals(n);
    for (size_t i = 0; i < n; ++i) {
        const double len = sum[i].norm();
        normals[i] = len > 0 ? Eigen::Vector3f((sum[i] / len).cast<float>())
                             : Eigen::Vector3f::Constant(NAN);
    }
    return normals;
}

std::vector<char> border_points(const icp::PointCloud& cloud, int k, double share) {
    std::vector<char> border(cloud.size(), 0);
    if (!cloud.has_normals() || cloud.size() < size_t(k) + 1) return border;
    const icp::KdTreeSearch tree(cloud);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, cloud.size(), 256), [&](const auto& r) {
        std::vector<unsigned> idx(size_t(k) + 1);
        std::vector<float> d2(size_t(k) + 1);
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const Eigen::Vector3f& n = cloud.normals[i];
            if (!n.allFinite()) continue;
            const size_t found = tree.knn(cloud.points[i], idx.size(), idx.data(), d2.data());
            Eigen::Vector3f c = Eigen::Vector3f::Zero();
            double mean = 0;
            size_t m = 0;
            for (size_t a = 0; a < found; ++a) {
                if (idx[a] == i) continue;
                c += cloud.points[idx[a]];
                mean += std::sqrt(double(d2[a]));
                ++m;
            }
            if (m == 0) continue;
            c = c / float(m) - cloud.points[i];
            mean /= double(m);
            const Eigen::Vector3f t = c - n * n.dot(c);
            border[i] = mean > 0 && double(t.norm()) > share * mean;
        }
    });
    return border;
}

bool NormalOverrideSearch::find(const Eigen::Vector3f& query, float max_distance_sq,
                                icp::Match& match) const {
    if (!base_->find(query, max_distance_sq, match)) return false;
    const Eigen::Vector3f n = normal_at(match);
    if (n.allFinite()) match.normal = n;
    return true;
}

Eigen::Vector3f NormalOverrideSearch::normal_at(const icp::Match& match) const {
    if (match.face >= 0 && size_t(match.face) < faces_.size() && match.barycentric.allFinite() &&
        faces_[size_t(match.face)].minCoeff() >= 0) {
        const Eigen::Vector3i& f = faces_[size_t(match.face)];
        Eigen::Vector3f n = Eigen::Vector3f::Zero();
        for (int k = 0; k < 3; ++k) n += match.barycentric[k] * normals_[size_t(f[k])];
        const float len = n.norm();
        if (len > 0 && n.allFinite()) return n / len;
    } else if (match.index >= 0 && size_t(match.index) < normals_.size()) {
        return normals_[size_t(match.index)];
    }
    return Eigen::Vector3f::Constant(NAN);
}

// ---------------------------------------------------------------------------------------------
LocalMeshSearch::LocalMeshSearch(const TriMesh& mesh, int vertices)
    : faces_(face_vertices(mesh)), vertices_(std::max(1, vertices)) {
    icp::PointCloud cloud;
    for (auto v : mesh.vertices()) {
        const auto& q = mesh.point(v);
        points_.emplace_back(q[0], q[1], q[2]);
    }
    cloud.points = points_;
    tree_ = std::make_unique<icp::KdTreeSearch>(std::move(cloud));
    vertex_faces_.resize(points_.size());
    face_normals_.resize(faces_.size(), Eigen::Vector3f::Constant(NAN));
    for (size_t f = 0; f < faces_.size(); ++f) {
        const Eigen::Vector3i& t = faces_[f];
        if (t.minCoeff() < 0) continue;
        const Eigen::Vector3f n = (points_[size_t(t[1])] - points_[size_t(t[0])])
                                      .cross(points_[size_t(t[2])] - points_[size_t(t[0])]);
        if (n.norm() > 0) face_normals_[f] = n.normalized();
        for (int k = 0; k < 3; ++k) vertex_faces_[size_t(t[k])].push_back(int(f));
    }
}

LocalMeshSearch::~LocalMeshSearch() = default;

bool LocalMeshSearch::find(const Eigen::Vector3f& query, float max_distance_sq,
                           icp::Match& match) const {
    unsigned idx[16];
    float d2[16];
    const size_t found = tree_->knn(query, size_t(std::min(vertices_, 16)), idx, d2);
    if (found == 0) return false;
    float best = std::numeric_limits<float>::infinity();
    int best_face = -1;
    Eigen::Vector3f best_point = Eigen::Vector3f::Zero();
    for (size_t m = 0; m < found; ++m)
        for (int f : vertex_faces_[idx[m]]) {
            const Eigen::Vector3i& t = faces_[size_t(f)];
            const Eigen::Vector3f c = raycast::closest_point_on_triangle(
                query, points_[size_t(t[0])], points_[size_t(t[1])], points_[size_t(t[2])]);
            const float d = (c - query).squaredNorm();
            if (d < best) {
                best = d;
                best_face = f;
                best_point = c;
            }
        }
    if (best_face < 0) {  // isolated vertices: the nearest one
        if (!(d2[0] <= max_distance_sq)) return false;
        match.point = points_[idx[0]];
        match.normal = Eigen::Vector3f::Constant(NAN);
        match.distance_sq = d2[0];
        match.face = -1;
        match.index = int(idx[0]);
        match.barycentric = Eigen::Vector3f::Constant(NAN);
        return true;
    }
    if (!(best <= max_distance_sq)) return false;
    match.point = best_point;
    match.normal = face_normals_[size_t(best_face)];
    match.distance_sq = best;
    match.face = best_face;
    match.index = -1;
    match.barycentric = Eigen::Vector3f::Constant(NAN);
    const Eigen::Vector3i& t = faces_[size_t(best_face)];
    const Eigen::Vector3f corners[3] = {points_[size_t(t[0])], points_[size_t(t[1])],
                                        points_[size_t(t[2])]};
    raycast::set_barycentric(corners, t, best_point, match);
    return true;
}

}  // namespace vscan::deform
