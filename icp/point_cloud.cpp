#include "icp/point_cloud.hpp"

#include <cmath>
#include <cstdint>
#include <unordered_map>

#include <tbb/parallel_for.h>
#include <Eigen/Eigenvalues>

#include "icp/correspondence.hpp"

namespace vscan::icp {

PointCloud voxel_downsample(const PointCloud& cloud, float voxel) {
    if (!(voxel > 0)) return cloud;
    const bool normals = cloud.has_normals();
    struct Cell {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        Eigen::Vector3d normal = Eigen::Vector3d::Zero();
        int count = 0;
    };
    std::unordered_map<uint64_t, uint32_t> index;
    index.reserve(cloud.size());
    std::vector<Cell> cells;
    const float inv = 1.0f / voxel;
    for (size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3f& p = cloud.points[i];
        if (!p.allFinite()) continue;
        // 21 bits per axis, offset so that negative coordinates pack too.
        const auto key_of = [&](int a) {
            return uint64_t(int64_t(std::floor(p[a] * inv)) + (1 << 20)) & 0x1fffff;
        };
        const uint64_t key = key_of(0) | key_of(1) << 21 | key_of(2) << 42;
        const auto [it, inserted] = index.try_emplace(key, uint32_t(cells.size()));
        if (inserted) cells.emplace_back();
        Cell& c = cells[it->second];
        c.sum += p.cast<double>();
        if (normals) {
            Eigen::Vector3d n = cloud.normals[i].cast<double>();
            if (c.count > 0 && n.dot(c.normal) < 0) n = -n;
            c.normal += n;
        }
        ++c.count;
    }
    PointCloud out;
    out.points.reserve(cells.size());
    if (normals) out.normals.reserve(cells.size());
    for (const Cell& c : cells) {
        out.points.push_back((c.sum / c.count).cast<float>());
        if (normals) {
            const double len = c.normal.norm();
            out.normals.push_back(len > 0 ? Eigen::Vector3f((c.normal / len).cast<float>())
                                          : Eigen::Vector3f::UnitZ());
        }
    }
    return out;
}

void estimate_normals(PointCloud& cloud, int k) {
    cloud.normals.assign(cloud.size(), Eigen::Vector3f::UnitZ());
    if (cloud.size() < 3) return;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : cloud.points) centroid += p.cast<double>();
    centroid /= double(cloud.size());
    PointCloud positions;
    positions.points = cloud.points;
    const KdTreeSearch tree(std::move(positions));
    const size_t kk = size_t(std::max(3, k));
    tbb::parallel_for(
        tbb::blocked_range<size_t>(0, cloud.size(), 256), [&](const tbb::blocked_range<size_t>& r) {
            std::vector<unsigned> idx(kk);
            std::vector<float> d2(kk);
            for (size_t i = r.begin(); i != r.end(); ++i) {
                const size_t n = tree.knn(cloud.points[i], kk, idx.data(), d2.data());
                if (n < 3) continue;
                Eigen::Vector3d mean = Eigen::Vector3d::Zero();
                for (size_t j = 0; j < n; ++j) mean += cloud.points[idx[j]].cast<double>();
                mean /= double(n);
                Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
                for (size_t j = 0; j < n; ++j) {
                    const Eigen::Vector3d d = cloud.points[idx[j]].cast<double>() - mean;
                    C += d * d.transpose();
                }
                const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
                Eigen::Vector3d nrm = eig.eigenvectors().col(0);
                if (nrm.dot(cloud.points[i].cast<double>() - centroid) < 0) nrm = -nrm;
                cloud.normals[i] = nrm.cast<float>();
            }
        });
}

double bounding_diagonal(const PointCloud& cloud) {
    if (cloud.empty()) return 0.0;
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(INFINITY), hi = -lo;
    for (const auto& p : cloud.points) {
        if (!p.allFinite()) continue;
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
    }
    return (hi - lo).allFinite() ? double((hi - lo).norm()) : 0.0;
}

bool normals_usable(const PointCloud& cloud) {
    if (!cloud.has_normals()) return false;
    for (const auto& n : cloud.normals)
        if (!n.allFinite() || std::fabs(n.squaredNorm() - 1.0f) > 2e-3f) return false;
    return true;
}

}  // namespace vscan::icp
