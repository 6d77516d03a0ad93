#include "datasets/consistency.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <stdexcept>
#include <string>

#include <tbb/parallel_for.h>

namespace vscan::eval {
namespace {

/// |Δz| of the pixels of `dj` reprojected into frame i by T_ij = T_wi⁻¹ T_wj.
ConsistencyPair compare(const DepthImage& di, const DepthImage& dj, const Eigen::Isometry3f& T_ij,
                        const Intrinsics& K, const ConsistencyConfig& cfg, size_t& used) {
    ConsistencyPair pair;
    std::vector<float> dz;
    used = 0;
    const float max_depth = float(cfg.max_depth), overlap = float(cfg.overlap);
    for (int v = 0; v < dj.height; v += cfg.pixel_step) {
        for (int u = 0; u < dj.width; u += cfg.pixel_step) {
            const float z = dj(u, v);
            if (!(z > 0 && z <= max_depth)) continue;
            ++used;
            const Eigen::Vector3f q = T_ij * K.backproject(float(u), float(v), z);
            float x = 0, y = 0;
            if (!K.project(q, x, y)) continue;
            const int ui = int(std::lround(x)), vi = int(std::lround(y));
            if (!di.inside(ui, vi)) continue;
            const float d = di(ui, vi);
            if (!(d > 0 && d <= max_depth)) continue;
            const float e = std::abs(d - q.z());
            if (e < overlap) dz.push_back(e);
        }
    }
    pair.compared = dz.size();
    if (dz.empty()) return pair;
    size_t close = 0;
    for (float e : dz) close += e < 0.01f;
    pair.within_1cm = double(close) / double(dz.size());
    const size_t m = dz.size() / 2;
    std::nth_element(dz.begin(), dz.begin() + std::ptrdiff_t(m), dz.end());
    pair.median = dz[m];
    return pair;
}

}  // namespace

ConsistencyResult depth_consistency(const std::function<DepthImage(size_t)>& depth,
                                    const std::vector<std::optional<Eigen::Isometry3d>>& poses,
                                    const Intrinsics& K, const ConsistencyConfig& cfg) {
    if (cfg.stride < 1) {
        throw std::invalid_argument("depth consistency: stride must be >= 1, got " +
                                    std::to_string(cfg.stride));
    }
    if (cfg.pixel_step < 1) {
        throw std::invalid_argument("depth consistency: pixel step must be >= 1, got " +
                                    std::to_string(cfg.pixel_step));
    }
    if (!(cfg.overlap > 0)) {
        throw std::invalid_argument("depth consistency: overlap must be > 0, got " +
                                    std::to_string(cfg.overlap));
    }
    ConsistencyResult result;
    std::vector<ConsistencyPair> candidates;
    for (int gap : cfg.gaps) {
        if (gap < 1) {
            throw std::invalid_argument("depth consistency: a gap must be >= 1 frame, got " +
                                        std::to_string(gap));
        }
        for (size_t i = 0; i + size_t(gap) < poses.size(); i += size_t(cfg.stride)) {
            const size_t j = i + size_t(gap);
            if (!poses[i] || !poses[j]) {
                ++result.skipped;
                continue;
            }
            ConsistencyPair p;
            p.i = i;
            p.j = j;
            p.gap = gap;
            candidates.push_back(p);
        }
    }
    // Each frame is decoded once, in parallel.
    std::map<size_t, DepthImage> images;
    for (const auto& p : candidates) {
        images[p.i];
        images[p.j];
    }
    std::vector<std::map<size_t, DepthImage>::iterator> slots;
    for (auto it = images.begin(); it != images.end(); ++it) slots.push_back(it);
    tbb::parallel_for(size_t(0), slots.size(),
                      [&](size_t k) { slots[k]->second = depth(slots[k]->first); });

    std::vector<size_t> used(candidates.size(), 0);
    tbb::parallel_for(size_t(0), candidates.size(), [&](size_t k) {
        ConsistencyPair& p = candidates[k];
        const Eigen::Isometry3f T_ij = (poses[p.i]->inverse() * *poses[p.j]).cast<float>();
        const ConsistencyPair r = compare(images.at(p.i), images.at(p.j), T_ij, K, cfg, used[k]);
        p.compared = r.compared;
        p.median = r.median;
        p.within_1cm = r.within_1cm;
    });
    for (size_t k = 0; k < candidates.size(); ++k) {
        const ConsistencyPair& p = candidates[k];
        if (used[k] == 0 || double(p.compared) < cfg.min_overlap * double(used[k])) {
            ++result.skipped;
            continue;
        }
        result.pairs.push_back(p);
    }
    for (int gap : cfg.gaps) {
        ConsistencyGap g;
        g.gap = gap;
        for (const auto& p : result.pairs) {
            if (p.gap != gap) continue;
            ++g.pairs;
            g.mean_median += p.median;
            g.mean_within_1cm += p.within_1cm;
        }
        if (g.pairs == 0) continue;
        g.mean_median /= double(g.pairs);
        g.mean_within_1cm /= double(g.pairs);
        result.gaps.push_back(g);
    }
    for (const auto& p : result.pairs) {
        result.mean_median += p.median;
        result.mean_within_1cm += p.within_1cm;
    }
    if (!result.pairs.empty()) {
        result.mean_median /= double(result.pairs.size());
        result.mean_within_1cm /= double(result.pairs.size());
    }
    return result;
}

SequenceConsistency sequence_consistency(const TumSequence& sequence,
                                         const std::vector<const Trajectory*>& trajectories,
                                         const ConsistencyConfig& config, double max_difference) {
    SequenceConsistency out;
    if (trajectories.empty()) return out;
    std::vector<double> stamps;
    stamps.reserve(sequence.size());
    for (const auto& e : sequence.entries()) stamps.push_back(e.depth_timestamp);
    const auto first_poses = poses_at(stamps, *trajectories.front(), max_difference);
    size_t lo = 0, hi = first_poses.size();
    while (lo < hi && !first_poses[lo]) ++lo;
    while (hi > lo && !first_poses[hi - 1]) --hi;
    if (lo == hi) {
        throw std::invalid_argument("no pose at a depth stamp of '" + sequence.directory() +
                                    "' (within " + std::to_string(max_difference) + " s)");
    }
    out.first = lo;
    out.last = hi - 1;
    const auto depth = [&](size_t k) { return sequence.load(lo + k).depth; };
    for (const Trajectory* t : trajectories) {
        auto poses = poses_at(stamps, *t, max_difference);
        poses = {poses.begin() + std::ptrdiff_t(lo), poses.begin() + std::ptrdiff_t(hi)};
        ConsistencyResult r = depth_consistency(depth, poses, sequence.intrinsics(), config);
        for (auto& p : r.pairs) {
            p.i += lo;
            p.j += lo;
        }
        out.results.push_back(std::move(r));
    }
    return out;
}

std::vector<std::optional<Eigen::Isometry3d>> poses_at(const std::vector<double>& stamps,
                                                       const Trajectory& trajectory,
                                                       double max_difference) {
    std::vector<size_t> order(trajectory.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
        return trajectory[a].timestamp < trajectory[b].timestamp;
    });
    std::vector<std::optional<Eigen::Isometry3d>> out(stamps.size());
    for (size_t k = 0; k < stamps.size(); ++k) {
        const double t = stamps[k];
        // The first pose at or after t, and the one before it.
        const auto after = std::lower_bound(order.begin(), order.end(), t, [&](size_t i, double x) {
            return trajectory[i].timestamp < x;
        });
        const StampedPose* hi = after != order.end() ? &trajectory[*after] : nullptr;
        const StampedPose* lo = after != order.begin() ? &trajectory[*(after - 1)] : nullptr;
        const bool lo_ok = lo && t - lo->timestamp <= max_difference;
        const bool hi_ok = hi && hi->timestamp - t <= max_difference;
        if (lo_ok && hi_ok && hi->timestamp > lo->timestamp) {
            const double a = (t - lo->timestamp) / (hi->timestamp - lo->timestamp);
            const Eigen::Quaterniond q0(lo->T_world_camera.linear()),
                q1(hi->T_world_camera.linear());
            Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
            T.linear() = q0.slerp(a, q1).toRotationMatrix();
            T.translation() =
                (1 - a) * lo->T_world_camera.translation() + a * hi->T_world_camera.translation();
            out[k] = T;
        } else if (hi_ok && (!lo_ok || hi->timestamp - t <= t - lo->timestamp)) {
            out[k] = hi->T_world_camera;
        } else if (lo_ok) {
            out[k] = lo->T_world_camera;
        }
    }
    return out;
}

}  // namespace vscan::eval
