#include "trackers/articulate/motions.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <random>

#include <tbb/parallel_for.h>
#include <nanoflann.hpp>

#include "icp/kdtree.hpp"
#include "icp/se3.hpp"

namespace vscan::articulate {

Vector6d MotionSpace::encode(const Eigen::Isometry3d& T) const {
    const Eigen::AngleAxisd aa(T.linear());
    Vector6d v;
    v.head<3>() = aa.axis() * aa.angle() * (lever / bandwidth);
    v.tail<3>() = (T * centroid - centroid) / bandwidth;
    return v;
}

Eigen::Isometry3d MotionSpace::decode(const Vector6d& v) const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = icp::exp_so3(v.head<3>() * (bandwidth / lever));
    // T c = c + v_t h  =>  t = c + v_t h - R c.
    T.translation() = centroid + v.tail<3>() * bandwidth - T.linear() * centroid;
    return T;
}

std::vector<Eigen::Isometry3d> sample_motions(const Shape& source, const Shape& target,
                                              const std::vector<std::vector<int>>& matches,
                                              const MotionSamplingConfig& config) {
    std::vector<Eigen::Isometry3d> out;
    const Eigen::Matrix3d flip = Eigen::Vector3d(-1, -1, 1).asDiagonal();  // d -> -d, b -> -b
    for (size_t i = 0; i < matches.size(); ++i) {
        if (source.frame_quality[i] < config.min_frame_quality) continue;
        const Eigen::Vector3d p = source.point(int(i));
        const int k = std::min<int>(config.matches_per_point, int(matches[i].size()));
        for (int r = 0; r < k; ++r) {
            const int j = matches[i][size_t(r)];
            if (target.frame_quality[size_t(j)] < config.min_frame_quality) continue;
            const Eigen::Vector3d q = target.point(j);
            for (int s = 0; s < 2; ++s) {
                Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
                const Eigen::Matrix3d Ft =
                    s ? Eigen::Matrix3d(target.frames[size_t(j)] * flip) : target.frames[size_t(j)];
                T.linear() = Ft * source.frames[i].transpose();
                T.translation() = q - T.linear() * p;
                out.push_back(T);
            }
        }
    }
    return out;
}

namespace {

using Points6Adaptor = icp::VectorAdaptor<Vector6d>;
using Tree6 = icp::KdTree<Vector6d>;

}  // namespace

std::vector<Mode> mean_shift(const std::vector<Vector6d>& points, const MeanShiftConfig& config) {
    std::vector<Mode> modes;
    if (points.empty()) return modes;
    Points6Adaptor adaptor{&points};
    Tree6 tree(6, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16));
    tree.buildIndex();
    std::vector<size_t> seeds(points.size());
    std::iota(seeds.begin(), seeds.end(), size_t(0));
    if (config.max_seeds > 0 && seeds.size() > size_t(config.max_seeds)) {
        std::mt19937_64 rng(config.seed);
        std::shuffle(seeds.begin(), seeds.end(), rng);
        seeds.resize(size_t(config.max_seeds));
        std::sort(seeds.begin(), seeds.end());
    }
    const double cut2 = 9.0;  // kernel cut at 3 bandwidths (squared)
    std::vector<Vector6d> end(seeds.size());
    std::vector<double> density(seeds.size(), 0);
    tbb::parallel_for(size_t(0), seeds.size(), [&](size_t s) {
        Vector6d x = points[seeds[s]];
        std::vector<std::pair<unsigned, double>> found;
        nanoflann::SearchParams params;
        params.sorted = false;
        for (int it = 0; it < config.max_iterations; ++it) {
            found.clear();
            tree.radiusSearch(x.data(), cut2, found, params);
            Vector6d sum = Vector6d::Zero();
            double wsum = 0;
            for (const auto& [k, d2] : found) {
                const double w = std::exp(-0.5 * d2);
                sum += w * points[k];
                wsum += w;
            }
            density[s] = wsum;
            if (wsum <= 0) break;
            const Vector6d next = sum / wsum;
            const double shift = (next - x).norm();
            x = next;
            if (shift < config.tolerance) break;
        }
        end[s] = x;
    });
    // Merge converged seeds, densest first, so that each mode sits on its densest seed.
    std::vector<size_t> order(seeds.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return density[a] > density[b]; });
    const double scale = double(points.size()) / double(seeds.size());
    for (size_t s : order) {
        bool merged = false;
        for (auto& m : modes)
            if ((m.centre - end[s]).norm() < config.merge) {
                m.support += scale;
                merged = true;
                break;
            }
        if (!merged) modes.push_back({end[s], scale});
    }
    std::stable_sort(modes.begin(), modes.end(),
                     [](const Mode& a, const Mode& b) { return a.support > b.support; });
    return modes;
}

}  // namespace vscan::articulate
