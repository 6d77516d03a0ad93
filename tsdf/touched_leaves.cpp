// Phase 1 of Volume::integrate: the leaves one frame's truncation band touches. Each valid
// pixel's band is a segment of its ray in the leaf grid; every cell it crosses is marked in a
// per-thread bitmap over the frame's box of cells, and the union of the bitmaps, read out in
// order, is the sorted set.
#include "tsdf/touched_leaves.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <climits>
#include <cstdint>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include "tsdf/grids.hpp"
#include "tsdf/sampling.hpp"

namespace vscan::tsdf {
namespace {

/// Leaf origins seen by the last few pixels: neighbouring pixels touch the same leaves, so this
/// direct-mapped cache removes most duplicates before the global sort.
class RecentLeaves {
  public:
    RecentLeaves() { slots_.fill(openvdb::Coord::max()); }
    bool insert(const openvdb::Coord& c) {
        const size_t h =
            (size_t(c.x()) * 73856093u ^ size_t(c.y()) * 19349663u ^ size_t(c.z()) * 83492791u) &
            (kSlots - 1);
        if (slots_[h] == c) return false;
        slots_[h] = c;
        return true;
    }

  private:
    static constexpr size_t kSlots = 256;
    std::array<openvdb::Coord, kSlots> slots_;
};

/// Visits every leaf-grid cell crossed by the segment a -> b (leaf-grid units), by 3D DDA
/// (Amanatides & Woo 1987). Exact, so no leaf the truncation band touches is missed.
template <class Visit>
void leaf_dda(const Eigen::Vector3f& a, const Eigen::Vector3f& b, Visit&& visit) {
    Eigen::Vector3i cell(ifloor(a.x()), ifloor(a.y()), ifloor(a.z()));
    const Eigen::Vector3i last(ifloor(b.x()), ifloor(b.y()), ifloor(b.z()));
    const Eigen::Vector3f dir = b - a;
    Eigen::Vector3i step;
    Eigen::Vector3f t_max, t_delta;
    for (int k = 0; k < 3; ++k) {
        step[k] = dir[k] >= 0 ? 1 : -1;
        if (dir[k] != 0) {
            const float boundary = float(cell[k] + (step[k] > 0 ? 1 : 0));
            t_max[k] = (boundary - a[k]) / dir[k];
            t_delta[k] = float(step[k]) / dir[k];
        } else {
            t_max[k] = t_delta[k] = std::numeric_limits<float>::infinity();
        }
    }
    visit(cell);
    for (int guard = 0; cell != last && guard < 64; ++guard) {
        int k = 0;
        if (t_max[1] < t_max[k]) k = 1;
        if (t_max[2] < t_max[k]) k = 2;
        if (t_max[k] > 1.0f) break;
        cell[k] += step[k];
        t_max[k] += t_delta[k];
        visit(cell);
    }
}

/// The camera in the continuous leaf grid: a pixel's band point at depth s (metres) is
/// base + ray * s, with ray = (row ray of v) + u * ray_du.
struct LeafRays {
    Eigen::Matrix3f R;       // world from camera
    float to_leaf = 0;       // leaf cells per metre
    Eigen::Vector3f base;    // the camera centre, half a voxel shifted
    Eigen::Vector3f ray_du;  // ray change per pixel along u
};

LeafRays leaf_rays(const Intrinsics& K, const Eigen::Isometry3f& T_wc, const VolumeConfig& cfg) {
    LeafRays r;
    r.R = T_wc.linear();
    const Eigen::Vector3f t = T_wc.translation();
    // World point -> continuous leaf-grid coordinate: voxel i covers [i - 0.5, i + 0.5) in index
    // units, and leaf l holds voxels 8l .. 8l + 7.
    r.to_leaf = 1.0f / (cfg.voxel_size * kLeafDim);
    const float half_voxel = 0.5f / kLeafDim;
    r.base = t * r.to_leaf + Eigen::Vector3f::Constant(half_voxel);
    r.ray_du = r.R.col(0) * float(r.to_leaf / K.fx);
    return r;
}

/// The box of leaf cells [lo, lo + size) one frame can touch, x-major bit index.
struct LeafBox {
    Eigen::Vector3i lo = Eigen::Vector3i::Zero(), size = Eigen::Vector3i::Zero();
    [[nodiscard]] size_t bits() const { return size_t(size.x()) * size.y() * size.z(); }
    /// Bit of the cell lo + (x, y, z).
    [[nodiscard]] size_t bit(int x, int y, int z) const {
        return (size_t(x) * size_t(size.y()) + size_t(y)) * size_t(size.z()) + size_t(z);
    }
};

/// Every band point is base + ray * s with s in [0, max_depth + trunc] and the ray an affine
/// function of the pixel: inside the hull of the camera and the 4 image corners' rays at the
/// far end. Its box of cells, 2 cells wider against rounding, holds a dense bitmap (a set
/// insertion is a bit, and the set comes out sorted); a box too large for one is empty, and
/// every cell goes to the lists.
LeafBox frame_box(const DepthImage& depth, const Intrinsics& K, const LeafRays& rays,
                  const VolumeConfig& cfg) {
    LeafBox box;
    const float s_max = cfg.max_depth + cfg.truncation;
    Eigen::Vector3f lo = rays.base, hi = rays.base;
    for (int c = 0; c < 4; ++c) {
        const float u = c & 1 ? float(depth.width - 1) : 0.0f;
        const float v = c & 2 ? float(depth.height - 1) : 0.0f;
        const Eigen::Vector3f ray =
            rays.R * Eigen::Vector3f(float((u - K.cx) / K.fx), float((v - K.cy) / K.fy), 1.0f) *
            rays.to_leaf;
        lo = lo.cwiseMin(rays.base + ray * s_max);
        hi = hi.cwiseMax(rays.base + ray * s_max);
    }
    constexpr float kLimit = 1 << 20;  // leaf cells; beyond, int arithmetic could overflow
    if ((lo.array() > -kLimit).all() && (hi.array() < kLimit).all()) {
        for (int k = 0; k < 3; ++k) {
            box.lo[k] = ifloor(lo[k]) - 2;
            box.size[k] = ifloor(hi[k]) + 3 - box.lo[k];
        }
    }
    if (box.bits() > (size_t(1) << 25)) box.size.setZero();  // 4 MB a thread: use lists
    return box;
}

/// One thread's set of touched leaves: a bitmap over the frame's box of leaf cells (the frustum
/// cut at max_depth + truncation), and the rare cell outside it (rounding) in a list. Kept from
/// frame to frame (a fresh bitmap a frame would cost page faults): `frame` says which call the
/// contents belong to. 1 cm voxels, 4 m depth: about 1 M bits (128 KiB) a thread.
struct LeafBits {
    uint64_t frame = 0;
    std::vector<uint64_t> words;
    std::vector<openvdb::Coord> outside;

    /// Empties the set when it holds an earlier frame's cells.
    void start(uint64_t this_frame, size_t n_words) {
        if (frame == this_frame) return;
        frame = this_frame;
        words.assign(n_words, 0);
        outside.clear();
    }
};

/// Marks one thread's cells, for a run of rows: the cells of each band segment, in the bitmap
/// where they fall in the box, else on the list.
class BandMarker {
  public:
    BandMarker(LeafBits& bits, const LeafBox& box)
        : bits_(bits), words_(bits.words.data()), box_(box) {}

    /// End cells ca, cb that differ along one axis at most: every segment between them crosses
    /// exactly the cells in between.
    void mark_line(const Eigen::Vector3i& ca, const Eigen::Vector3i& cb) {
        int k = 0;
        while (k < 2 && ca[k] == cb[k]) ++k;
        const int step = cb[k] >= ca[k] ? 1 : -1;
        Eigen::Vector3i c = ca;
        for (;; c[k] += step) {
            visit(c);
            if (c[k] == cb[k]) break;
        }
    }

    /// The segment a -> b (leaf-grid units) with end cells ca, cb that differ along two axes or
    /// three, by DDA, unless its end cells' box is all marked already.
    void mark_segment(const Eigen::Vector3f& a, const Eigen::Vector3f& b, const Eigen::Vector3i& ca,
                      const Eigen::Vector3i& cb) {
        const Eigen::Vector3i lo = ca.cwiseMin(cb), hi = ca.cwiseMax(cb);
        if (lo == marked_lo_ && hi == marked_hi_) return;
        if (all_marked(lo, hi)) {
            marked_lo_ = lo;
            marked_hi_ = hi;
            return;
        }
        leaf_dda(a, b, [this](const Eigen::Vector3i& c) { visit(c); });
    }

  private:
    /// Marks cell c: its bit in the box, else its origin on the list outside.
    void visit(const Eigen::Vector3i& c) {
        const Eigen::Vector3i r = c - box_.lo;
        if (uint32_t(r.x()) < uint32_t(box_.size.x()) &&
            uint32_t(r.y()) < uint32_t(box_.size.y()) &&
            uint32_t(r.z()) < uint32_t(box_.size.z())) {
            const size_t i = box_.bit(r.x(), r.y(), r.z());
            words_[i >> 6] |= uint64_t(1) << (i & 63);
        } else {
            const openvdb::Coord origin(c.x() * kLeafDim, c.y() * kLeafDim, c.z() * kLeafDim);
            if (recent_.insert(origin)) bits_.outside.push_back(origin);
        }
    }

    /// Whether every cell of the box [lo, hi] is marked already. The DDA only visits cells of
    /// its segment's end-cell box: when all are marked it would add nothing, and neighbouring
    /// pixels mostly cross the same cells.
    [[nodiscard]] bool all_marked(const Eigen::Vector3i& lo, const Eigen::Vector3i& hi) const {
        const Eigen::Vector3i r0 = lo - box_.lo, r1 = hi - box_.lo;
        if ((r0.array() < 0).any() || (r1.array() >= box_.size.array()).any() ||
            (r1 - r0 + Eigen::Vector3i::Ones()).prod() > 27) {
            return false;
        }
        for (int x = r0.x(); x <= r1.x(); ++x) {
            for (int y = r0.y(); y <= r1.y(); ++y) {
                for (int z = r0.z(); z <= r1.z(); ++z) {
                    const size_t i = box_.bit(x, y, z);
                    if (!(words_[i >> 6] >> (i & 63) & 1)) return false;
                }
            }
        }
        return true;
    }

    LeafBits& bits_;
    uint64_t* words_;
    const LeafBox& box_;
    RecentLeaves recent_;  // removes most duplicates of the list
    // The last box found all marked: a repeat skips the check.
    Eigen::Vector3i marked_lo_ = Eigen::Vector3i(INT_MIN, 0, 0), marked_hi_ = marked_lo_;
};

/// Marks the band segments of the valid pixels of image row v.
void mark_row(const DepthImage& depth, int v, const Intrinsics& K, const LeafRays& rays,
              const VolumeConfig& cfg, BandMarker& marker) {
    const float* drow = depth.row(v);
    // Ray (leaf units per metre of depth) of pixel u: ray0 + u * ray_du.
    const Eigen::Vector3f ray0 =
        rays.R * Eigen::Vector3f(float(-K.cx / K.fx), float((v - K.cy) / K.fy), 1.0f) *
        rays.to_leaf;
    // The end cells of the last line marked: a pixel with the same ones crosses the same cells.
    Eigen::Vector3i last_a(INT_MIN, 0, 0), last_b(INT_MIN, 0, 0);
    for (int u = 0; u < depth.width; ++u) {
        const float d = drow[u];
        if (!depth_in_range(d, cfg)) continue;
        const Eigen::Vector3f ray = ray0 + float(u) * rays.ray_du;
        const Eigen::Vector3f a = rays.base + ray * std::max(d - cfg.truncation, 0.0f);
        const Eigen::Vector3f b = rays.base + ray * (d + cfg.truncation);
        const Eigen::Vector3i ca(ifloor(a.x()), ifloor(a.y()), ifloor(a.z()));
        const Eigen::Vector3i cb(ifloor(b.x()), ifloor(b.y()), ifloor(b.z()));
        const int axes = int(ca.x() != cb.x()) + int(ca.y() != cb.y()) + int(ca.z() != cb.z());
        if (axes <= 1) {
            if (ca == last_a && cb == last_b) continue;
            last_a = ca;
            last_b = cb;
            marker.mark_line(ca, cb);
        } else {
            last_a.x() = INT_MIN;
            marker.mark_segment(a, b, ca, cb);
        }
    }
}

/// The union of the threads' sets of this frame, read out in x-major order: sorted as Coord's
/// operator<. Only cells outside the box need a sort.
std::vector<openvdb::Coord> merge(tbb::enumerable_thread_specific<LeafBits>& bits, uint64_t frame,
                                  const LeafBox& box, size_t n_words) {
    std::vector<uint64_t>* merged = nullptr;
    std::vector<openvdb::Coord> all;
    for (LeafBits& part : bits) {
        if (part.frame != frame) continue;
        if (!merged) {
            merged = &part.words;
        } else {
            for (size_t w = 0; w < n_words; ++w) (*merged)[w] |= part.words[w];
        }
        all.insert(all.end(), part.outside.begin(), part.outside.end());
    }
    const bool any_outside = !all.empty();
    if (merged) {
        const size_t yz = size_t(box.size.y()) * size_t(box.size.z());
        for (size_t w = 0; w < n_words; ++w) {
            for (uint64_t word = (*merged)[w]; word; word &= word - 1) {
                const size_t i = w * 64 + size_t(__builtin_ctzll(word));
                const int x = int(i / yz), y = int(i % yz / size_t(box.size.z())),
                          z = int(i % size_t(box.size.z()));
                all.emplace_back((box.lo.x() + x) * kLeafDim, (box.lo.y() + y) * kLeafDim,
                                 (box.lo.z() + z) * kLeafDim);
            }
        }
    }
    if (any_outside) {
        tbb::parallel_sort(all.begin(), all.end());
        all.erase(std::unique(all.begin(), all.end()), all.end());
    }
    return all;
}

}  // namespace

std::vector<openvdb::Coord> touched_leaves(const DepthImage& depth, const Intrinsics& K,
                                           const Eigen::Isometry3f& T_wc, const VolumeConfig& cfg) {
    const LeafRays rays = leaf_rays(K, T_wc, cfg);
    const LeafBox box = frame_box(depth, K, rays, cfg);
    const size_t n_words = (box.bits() + 63) / 64;
    static std::atomic<uint64_t> frame_counter{0};
    const uint64_t frame = ++frame_counter;
    thread_local tbb::enumerable_thread_specific<LeafBits> bits_of_thread;
    tbb::enumerable_thread_specific<LeafBits>& bits = bits_of_thread;
    tbb::parallel_for(tbb::blocked_range<int>(0, depth.height, 8), [&](const auto& rows) {
        LeafBits& mine = bits.local();
        mine.start(frame, n_words);
        BandMarker marker(mine, box);
        for (int v = rows.begin(); v != rows.end(); ++v) mark_row(depth, v, K, rays, cfg, marker);
    });
    return merge(bits, frame, box, n_words);
}

}  // namespace vscan::tsdf
