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

/// Median of a non-empty array (reordered): the mean of the middle two for an even count.
double median(std::vector<float>& v) {
    const size_t m = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(m), v.end());
    if (v.size() % 2) return v[m];
    const float lower = *std::max_element(v.begin(), v.begin() + std::ptrdiff_t(m));
    return 0.5 * (double(lower) + double(v[m]));
}

/// Scores `pair` (its compared, median, within_1cm): |Δz| of the pixels of `dj` reprojected
/// into frame i by T_ij = T_wi⁻¹ T_wj. `used` counts the valid pixels of dj looked at.
void compare(const DepthImage& di, const DepthImage& dj, const Eigen::Isometry3f& T_ij,
             const Intrinsics& K, const ConsistencyConfig& cfg, ConsistencyPair& pair,
             size_t& used) {
    std::vector<float> dz;
    used = 0;
    const float max_depth = float(cfg.max_depth), overlap = float(cfg.overlap);
    const float x_max = float(di.width) - 0.5f, y_max = float(di.height) - 0.5f;
    for (int v = 0; v < dj.height; v += cfg.pixel_step) {
        for (int u = 0; u < dj.width; u += cfg.pixel_step) {
            const float z = dj(u, v);
            if (!(z > 0 && z <= max_depth)) continue;
            ++used;
            const Eigen::Vector3f q = T_ij * K.backproject(float(u), float(v), z);
            float x = 0, y = 0;
            // In range before rounding: a point near the camera plane projects far outside.
            if (!K.project(q, x, y) || !(x >= -0.5f && x < x_max && y >= -0.5f && y < y_max)) {
                continue;
            }
            const int ui = std::min(di.width - 1, int(std::lround(x)));
            const int vi = std::min(di.height - 1, int(std::lround(y)));
            const float d = di(std::max(0, ui), std::max(0, vi));
            if (!(d > 0 && d <= max_depth)) continue;
            const float e = std::abs(d - q.z());
            if (e < overlap) dz.push_back(e);
        }
    }
    pair.compared = dz.size();
    if (dz.empty()) return;
    size_t close = 0;
    for (float e : dz) close += e < 0.01f;
    pair.within_1cm = double(close) / double(dz.size());
    pair.median = median(dz);
}

}  // namespace

ConsistencyResult depth_consistency(const std::function<DepthImage(size_t)>& depth,
                                    const std::vector<std::optional<Eigen::Isometry3d>>& poses,
                                    const Intrinsics& K, const ConsistencyConfig& cfg) {
    const auto refuse = [](const std::string& what) {
        throw std::invalid_argument("depth consistency: " + what);
    };
    if (cfg.stride < 1) refuse("stride must be >= 1, got " + std::to_string(cfg.stride));
    if (cfg.pixel_step < 1)
        refuse("pixel step must be >= 1, got " + std::to_string(cfg.pixel_step));
    if (!(cfg.overlap > 0)) refuse("overlap must be > 0, got " + std::to_string(cfg.overlap));
    if (!(cfg.min_overlap >= 0 && cfg.min_overlap <= 1))
        refuse("min overlap must be in [0, 1], got " + std::to_string(cfg.min_overlap));
    std::vector<int> gaps = cfg.gaps;
    for (int gap : gaps)
        if (gap < 1) refuse("a gap must be >= 1 frame, got " + std::to_string(gap));
    std::sort(gaps.begin(), gaps.end());
    gaps.erase(std::unique(gaps.begin(), gaps.end()), gaps.end());

    ConsistencyResult result;
    std::vector<ConsistencyPair> candidates;
    for (int gap : gaps) {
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
    // A batch of pairs at a time, in order of i: each batch decodes its frames once, in
    // parallel, and lets them go, so a long sequence never holds more than a batch's images.
    std::vector<size_t> order(candidates.size());
    std::iota(order.begin(), order.end(), size_t(0));
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return candidates[a].i < candidates[b].i; });
    constexpr size_t kBatch = 16;
    std::vector<size_t> used(candidates.size(), 0);
    for (size_t b0 = 0; b0 < order.size(); b0 += kBatch) {
        const size_t b1 = std::min(order.size(), b0 + kBatch);
        std::map<size_t, DepthImage> images;
        for (size_t b = b0; b < b1; ++b) {
            images[candidates[order[b]].i];
            images[candidates[order[b]].j];
        }
        std::vector<std::map<size_t, DepthImage>::iterator> slots;
        for (auto it = images.begin(); it != images.end(); ++it) slots.push_back(it);
        tbb::parallel_for(size_t(0), slots.size(),
                          [&](size_t k) { slots[k]->second = depth(slots[k]->first); });
        tbb::parallel_for(b0, b1, [&](size_t b) {
            const size_t k = order[b];
            ConsistencyPair& p = candidates[k];
            const Eigen::Isometry3f T_ij = (poses[p.i]->inverse() * *poses[p.j]).cast<float>();
            compare(images.at(p.i), images.at(p.j), T_ij, K, cfg, p, used[k]);
        });
    }
    for (size_t k = 0; k < candidates.size(); ++k) {
        const ConsistencyPair& p = candidates[k];
        if (p.compared == 0 || double(p.compared) < cfg.min_overlap * double(used[k])) {
            ++result.skipped;
            continue;
        }
        result.pairs.push_back(p);
    }
    for (int gap : gaps) {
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
        throw NoPoseAtDepthStamps("no pose at a depth stamp of '" + sequence.directory() +
                                  "' (within " + std::to_string(max_difference) + " s)");
    }
    out.first = lo;
    out.last = hi - 1;
    const auto depth = [&](size_t k) { return sequence.load_depth(lo + k); };
    for (const Trajectory* t : trajectories) {
        auto poses = poses_at(stamps, *t, max_difference);
        poses = {poses.begin() + std::ptrdiff_t(lo), poses.begin() + std::ptrdiff_t(hi)};
        // The depth is reprojected with the pipeline's (unmirrored) camera: poses in its frame.
        if (sequence.axis_signs() != Eigen::Vector3d::Ones())
            for (auto& p : poses)
                if (p) *p = conjugate_by_axes(*p, sequence.axis_signs());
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
        // The first pose at or after t (hi), and the one before it (lo): lo < t <= hi.
        const auto after = std::lower_bound(order.begin(), order.end(), t, [&](size_t i, double x) {
            return trajectory[i].timestamp < x;
        });
        const StampedPose* hi = after != order.end() ? &trajectory[*after] : nullptr;
        const StampedPose* lo = after != order.begin() ? &trajectory[*(after - 1)] : nullptr;
        const bool lo_ok = lo && t - lo->timestamp <= max_difference;
        const bool hi_ok = hi && hi->timestamp - t <= max_difference;
        if (lo_ok && hi_ok) {
            const double a = (t - lo->timestamp) / (hi->timestamp - lo->timestamp);
            const Eigen::Quaterniond q0(lo->T_world_camera.linear()),
                q1(hi->T_world_camera.linear());
            Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
            T.linear() = q0.slerp(a, q1).toRotationMatrix();
            T.translation() =
                (1 - a) * lo->T_world_camera.translation() + a * hi->T_world_camera.translation();
            out[k] = T;
        } else if (hi_ok) {
            out[k] = hi->T_world_camera;
        } else if (lo_ok) {
            out[k] = lo->T_world_camera;
        }
    }
    return out;
}

}  // namespace vscan::eval
