#include "icp/correspondence.hpp"

#include <algorithm>
#include <cmath>

#include "icp/kdtree.hpp"

namespace vscan::icp {
namespace {

using CloudAdaptor = VectorAdaptor<Eigen::Vector3f>;
using Tree = KdTree<Eigen::Vector3f>;

/// Nearest neighbour within a radius: the search starts with the gate as its worst distance,
/// so subtrees beyond the gate are never visited (a far outlier costs a few nodes, not a
/// descent to the nearest leaf and back).
struct NearestWithin {
    float worst;
    unsigned index = 0;
    bool found = false;
    explicit NearestWithin(float radius_sq) : worst(radius_sq) {}
    [[nodiscard]] float worstDist() const { return worst; }
    [[nodiscard]] bool full() const { return found; }
    bool addPoint(float dist, unsigned i) {
        if (dist <= worst) {
            worst = dist;
            index = i;
            found = true;
        }
        return true;
    }
};

}  // namespace

struct KdTreeSearch::Impl {
    PointCloud cloud;
    CloudAdaptor adaptor;
    std::unique_ptr<Tree> tree;
};

KdTreeSearch::KdTreeSearch(PointCloud target, int leaf_size) : impl_(std::make_unique<Impl>()) {
    impl_->cloud = std::move(target);
    impl_->adaptor.points = &impl_->cloud.points;
    impl_->tree = std::make_unique<Tree>(3, impl_->adaptor,
                                         nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
    impl_->tree->buildIndex();
}

KdTreeSearch::~KdTreeSearch() = default;

bool KdTreeSearch::find(const Eigen::Vector3f& query, float max_distance_sq, Match& match) const {
    if (impl_->cloud.empty()) return false;
    NearestWithin result(max_distance_sq);
    impl_->tree->findNeighbors(result, query.data(), nanoflann::SearchParams());
    if (!result.found) return false;
    const unsigned index = result.index;
    const float d2 = result.worst;
    match.point = impl_->cloud.points[index];
    if (impl_->cloud.has_normals()) match.normal = impl_->cloud.normals[index];
    match.distance_sq = d2;
    match.index = int(index);
    return true;
}

bool KdTreeSearch::has_normals() const { return impl_->cloud.has_normals(); }

size_t KdTreeSearch::knn(const Eigen::Vector3f& query, size_t k, unsigned* indices,
                         float* dist_sq) const {
    if (impl_->cloud.empty()) return 0;
    return impl_->tree->knnSearch(query.data(), k, indices, dist_sq);
}

size_t KdTreeSearch::within(const Eigen::Vector3f& query, float radius,
                            std::vector<unsigned>& out) const {
    out.clear();
    if (impl_->cloud.empty()) return 0;
    std::vector<std::pair<unsigned, float>> found;  // nanoflann's L2 metric: squared radius
    nanoflann::SearchParams params;
    params.sorted = false;
    impl_->tree->radiusSearch(query.data(), radius * radius, found, params);
    out.reserve(found.size());
    for (const auto& f : found) out.push_back(f.first);
    return out.size();
}

const PointCloud& KdTreeSearch::cloud() const { return impl_->cloud; }

// ---------------------------------------------------------------------------------------------
ProjectiveSearch::ProjectiveSearch(PointMap points, PointMap normals, const Intrinsics& K,
                                   int radius)
    : points_(std::move(points)),
      normals_(std::move(normals)),
      K_(K),
      radius_(std::max(radius, 0)) {
    if (!normals_.empty() && (normals_.width != points_.width || normals_.height != points_.height))
        throw std::invalid_argument("projective search: normal map and point map differ in size");
}

bool ProjectiveSearch::find(const Eigen::Vector3f& query, float max_distance_sq,
                            Match& match) const {
    float u, v;
    if (!K_.project(query, u, v)) return false;
    const int cu = int(std::lround(u)), cv = int(std::lround(v));
    float best = max_distance_sq;
    int found = -1;
    for (int y = cv - radius_; y <= cv + radius_; ++y)
        for (int x = cu - radius_; x <= cu + radius_; ++x) {
            if (!points_.inside(x, y)) continue;
            const Eigen::Vector3f& p = points_(x, y);
            if (!valid(p) || (!normals_.empty() && !valid(normals_(x, y)))) continue;
            const float d2 = (p - query).squaredNorm();
            if (d2 <= best) best = d2, found = y * points_.width + x;
        }
    if (found < 0) return false;
    match.point = points_.data[size_t(found)];
    match.normal = normals_.empty() ? Eigen::Vector3f::Constant(NAN) : normals_.data[size_t(found)];
    match.distance_sq = best;
    match.index = found;
    return true;
}

bool SubpixelProjectiveSearch::find(const Eigen::Vector3f& query, float max_distance_sq,
                                    Match& match) const {
    float u, v;
    if (!K_.project(query, u, v)) return false;
    const int x0 = int(std::floor(u)), y0 = int(std::floor(v));
    const float a = u - float(x0), b = v - float(y0);
    bool ok = points_.inside(x0, y0) && points_.inside(x0 + 1, y0 + 1);
    Eigen::Vector3f p = Eigen::Vector3f::Zero(), n = Eigen::Vector3f::Zero();
    float zmin = INFINITY, zmax = -INFINITY;
    for (int k = 0; k < 4 && ok; ++k) {
        const int x = x0 + (k & 1), y = y0 + (k >> 1);
        const Eigen::Vector3f& q = points_(x, y);
        const Eigen::Vector3f& m = normals_(x, y);
        if (!valid(q) || !valid(m)) {
            ok = false;
            break;
        }
        const float w = ((k & 1) ? a : 1 - a) * ((k >> 1) ? b : 1 - b);
        p += w * q, n += w * m;
        zmin = std::min(zmin, q.z()), zmax = std::max(zmax, q.z());
    }
    if (!ok || zmax - zmin > max_step_ || !(n.norm() > 0)) {
        const int cu = int(std::lround(u)), cv = int(std::lround(v));
        if (!points_.inside(cu, cv) || !valid(points_(cu, cv)) || !valid(normals_(cu, cv)))
            return nearest_->find(query, max_distance_sq, match);
        const float d2 = (points_(cu, cv) - query).squaredNorm();
        if (d2 > max_distance_sq) return false;
        match.point = points_(cu, cv);
        match.normal = normals_(cu, cv);
        match.distance_sq = d2;
        match.index = cv * points_.width + cu;
        return true;
    }
    // On the ray: the depth interpolated, not the points (a chord of the surface).
    p = K_.backproject(u, v, p.z());
    const float d2 = (p - query).squaredNorm();
    if (d2 > max_distance_sq) return false;
    match.point = p;
    match.normal = n.normalized();
    match.distance_sq = d2;
    match.index = int(std::lround(v)) * points_.width + int(std::lround(u));
    return true;
}

}  // namespace vscan::icp
