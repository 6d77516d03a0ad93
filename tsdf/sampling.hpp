#pragma once
/// @brief Fast read-only sampling of the TSDF grids in index space: voxel and trilinear lookups
/// with the observed-voxel check. Shared by Volume::sample, marching cubes and the raycaster, so
/// the interpolation formula lives in one place.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include <openvdb/openvdb.h>
#include <Eigen/Core>

#include "tsdf/color.hpp"

namespace vscan::tsdf {

using FloatAccessor = openvdb::FloatGrid::ConstUnsafeAccessor;

/// Integer cell (min corner) and fractional position of an index-space point.
struct Cell {
    openvdb::Coord ijk;
    float fx = 0, fy = 0, fz = 0;
};

/// floor() as an int for |x| < 2^31: a truncation and a fix-up, where std::floor without
/// SSE4.1 (the x86-64 baseline) is a long branchy sequence that dominated the ray marcher.
[[nodiscard]] inline int ifloor(float x) {
    const int i = int(x);
    return i - int(x < float(i));
}

[[nodiscard]] inline Cell cell_of(const Eigen::Vector3f& q) {
    const int x = ifloor(q.x()), y = ifloor(q.y()), z = ifloor(q.z());
    return {openvdb::Coord(x, y, z), q.x() - float(x), q.y() - float(y), q.z() - float(z)};
}

/// The voxel whose centre is nearest to index-space point q.
[[nodiscard]] inline openvdb::Coord nearest_voxel(const Eigen::Vector3f& q) {
    return {ifloor(q.x() + 0.5f), ifloor(q.y() + 0.5f), ifloor(q.z() + 0.5f)};
}

/// Trilinear blend of 8 corner values (corner c at offset (c & 1, (c >> 1) & 1, (c >> 2) & 1)).
template <class T>
[[nodiscard]] inline T blend(const T v[8], float fx, float fy, float fz) {
    const T x00 = v[0] + (v[1] - v[0]) * fx, x10 = v[2] + (v[3] - v[2]) * fx;
    const T x01 = v[4] + (v[5] - v[4]) * fx, x11 = v[6] + (v[7] - v[6]) * fx;
    const T y0 = x00 + (x10 - x00) * fy, y1 = x01 + (x11 - x01) * fy;
    return y0 + (y1 - y0) * fz;
}

/// Gradient (per voxel) of the trilinear blend at (fx, fy, fz): its exact partial derivatives.
[[nodiscard]] inline Eigen::Vector3f blend_gradient(const float v[8], float fx, float fy,
                                                    float fz) {
    auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
    const float dx =
        lerp(lerp(v[1] - v[0], v[3] - v[2], fy), lerp(v[5] - v[4], v[7] - v[6], fy), fz);
    const float dy =
        lerp(lerp(v[2] - v[0], v[3] - v[1], fx), lerp(v[6] - v[4], v[7] - v[5], fx), fz);
    const float dz =
        lerp(lerp(v[4] - v[0], v[5] - v[1], fx), lerp(v[6] - v[2], v[7] - v[3], fx), fy);
    return {dx, dy, dz};
}

/// Read-only sampler of one grid: a 64-leaf direct-mapped cache and a cached 128^3 node in
/// front of an OpenVDB accessor (a 2x2x2 stencil straddles leaves a third of the time, a 4x4x4
/// one most of the time). Stencils are read as runs along z, the leaves' contiguous axis.
/// One per thread; the grid must not change while it is in use.
template <class GridT>
class Sampler {
  public:
    using Tree = typename GridT::TreeType;
    using Leaf = typename Tree::LeafNodeType;
    using Value = typename GridT::ValueType;
    /// The internal node right above the leaves (16^3 leaves, 128^3 voxels).
    using Node1 = typename Tree::RootNodeType::ChildNodeType::ChildNodeType;

    explicit Sampler(const GridT& grid) : acc_(grid.tree()), background_(grid.background()) {}

    /// The leaf holding voxel (x, y, z), or nullptr where none is allocated.
    const Leaf* leaf(int x, int y, int z) { return slot(x, y, z).leaf; }
    const Leaf* leaf(const openvdb::Coord& ijk) { return leaf(ijk.x(), ijk.y(), ijk.z()); }

    /// Side (in voxels) of the empty, aligned cube around voxel ijk, which has no leaf: 8, 16
    /// or 32 inside a 128^3 node (a tile, or an aligned 2^3 / 4^3 block of tiles without
    /// leaves), 128 (a tile of a 4096^3 node) or 4096 (nothing at the root).
    int empty_size(const openvdb::Coord& ijk) {
        if (const Node1* node = node1(ijk)) {
            // The node's child mask: child (x, y, z) (16^3 of them) is bit 256 x + 16 y + z, so
            // word 4 x + y / 4 holds the 4 y and 16 z of one x, and a block's mask is a few words.
            const auto& mask = node->getChildMask();
            const int x = (ijk.x() & int(Node1::DIM - 1)) >> 3,
                      y = (ijk.y() & int(Node1::DIM - 1)) >> 3,
                      z = (ijk.z() & int(Node1::DIM - 1)) >> 3;
            const openvdb::Index w = openvdb::Index(y >> 2);
            const int x4 = x & ~3;
            const uint64_t bits4 = uint64_t(0x000F000F000F000Full) << (z & ~3);
            uint64_t any4 = 0;
            for (int i = 0; i < 4; ++i) {
                any4 |= mask.template getWord<uint64_t>(openvdb::Index(4 * (x4 + i)) + w) & bits4;
            }
            if (!any4) return 32;
            const int x2 = x & ~1;
            const uint64_t block2 = (uint64_t(0x3) | (uint64_t(0x3) << 16))
                                    << (((y & 2) << 4) + (z & ~1));
            const uint64_t any2 =
                (mask.template getWord<uint64_t>(openvdb::Index(4 * x2) + w) |
                 mask.template getWord<uint64_t>(openvdb::Index(4 * (x2 + 1)) + w)) &
                block2;
            return any2 ? 8 : 16;
        }
        return acc_.getValueDepth(ijk) >= 1 ? 128 : 4096;
    }

    /// Value of voxel ijk; false where it is inactive (unobserved).
    bool value(const openvdb::Coord& ijk, Value& v) {
        return column<true>(ijk.x(), ijk.y(), ijk.z(), 1, &v);
    }

    /// The n voxels (x, y, z) ... (x, y, z + n - 1). With Check, false as soon as one is
    /// inactive; without, inactive voxels read their stored value (background where no leaf).
    template <bool Check>
    bool column(int x, int y, int z, int n, Value* out) {
        while (n > 0) {
            const int run = std::min(n, 8 - (z & 7));  // the part inside this leaf
            const Slot& l = slot(x, y, z);
            if (!l.leaf) {
                if (Check) return false;
                for (int k = 0; k < run; ++k) out[k] = background_;
            } else {
                const openvdb::Index base =
                    openvdb::Index(((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
                for (int k = 0; k < run; ++k) {
                    if (Check && !l.mask->isOn(base + openvdb::Index(k))) return false;
                    out[k] = l.data[base + openvdb::Index(k)];
                }
            }
            out += run;
            z += run;
            n -= run;
        }
        return true;
    }

    /// The N^3 block of voxels from (x0, y0, z0), indexed [x][y][z], with their active states;
    /// one leaf lookup per leaf the block overlaps (background where no leaf).
    template <int N>
    void block(int x0, int y0, int z0, Value v[N][N][N], bool on[N][N][N]) {
        for (int xs = x0; xs < x0 + N;) {
            const int xe = std::min(x0 + N, (xs & ~7) + 8);
            for (int ys = y0; ys < y0 + N;) {
                const int ye = std::min(y0 + N, (ys & ~7) + 8);
                for (int zs = z0; zs < z0 + N;) {
                    const int ze = std::min(z0 + N, (zs & ~7) + 8);
                    const Slot& l = slot(xs, ys, zs);
                    for (int x = xs; x < xe; ++x) {
                        for (int y = ys; y < ye; ++y) {
                            const openvdb::Index base =
                                openvdb::Index(((x & 7) << 6) | ((y & 7) << 3) | (zs & 7));
                            for (int z = zs; z < ze; ++z) {
                                const openvdb::Index n = base + openvdb::Index(z - zs);
                                v[x - x0][y - y0][z - z0] = l.leaf ? l.data[n] : background_;
                                on[x - x0][y - y0][z - z0] = l.leaf && l.mask->isOn(n);
                            }
                        }
                    }
                    zs = ze;
                }
                ys = ye;
            }
            xs = xe;
        }
    }

    /// column() for a compile-time length, with a fast path (one leaf lookup, one mask word)
    /// when the run does not cross a leaf boundary.
    template <bool Check, int N>
    bool run(int x, int y, int z, Value* out) {
        static_assert(N >= 1 && N <= 8);
        if ((z & 7) + N > 8) return column<Check>(x, y, z, N, out);
        const Slot& l = slot(x, y, z);
        if (!l.leaf) {
            if (Check) return false;
            for (int k = 0; k < N; ++k) out[k] = background_;
            return true;
        }
        const openvdb::Index base = openvdb::Index(((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
        if (Check) {
            constexpr uint64_t kBits = (uint64_t(1) << N) - 1;  // a z run stays in one word
            const uint64_t word = l.mask->template getWord<uint64_t>(base >> 6);
            if (((word >> (base & 63)) & kBits) != kBits) return false;
        }
        for (int k = 0; k < N; ++k) out[k] = l.data[base + openvdb::Index(k)];
        return true;
    }

    /// The 8 corners of the cell with min corner ijk (corner c at offset (c & 1, (c >> 1) & 1,
    /// (c >> 2) & 1)); with Check, false when any is inactive.
    template <bool Check = true>
    bool corners(const openvdb::Coord& ijk, Value v[8]) {
        const int x = ijk.x(), y = ijk.y(), z = ijk.z();
        if ((x & 7) < 7 && (y & 7) < 7 && (z & 7) < 7) {  // the whole stencil in one leaf
            const Slot& l = slot(x, y, z);
            if (!l.leaf) {
                if (Check) return false;
                for (int c = 0; c < 8; ++c) v[c] = background_;
                return true;
            }
            const openvdb::Index n = openvdb::Index(((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
            if (Check) {
                // Corners n + {0, 1, 8, 9} lie in mask word n / 64, n + 64 + {...} in the next.
                constexpr uint64_t kBits = 0x303;
                const openvdb::Index w = n >> 6, b = n & 63;
                if (((l.mask->template getWord<uint64_t>(w) >> b) & kBits) != kBits ||
                    ((l.mask->template getWord<uint64_t>(w + 1) >> b) & kBits) != kBits) {
                    return false;
                }
            }
            for (int c = 0; c < 8; ++c) v[c] = l.data[n + kOffset[c]];
            return true;
        }
        Value col[2];
        for (int c = 0; c < 4; ++c) {
            if (!run<Check, 2>(x + (c & 1), y + (c >> 1), z, col)) return false;
            v[c] = col[0];
            v[c + 4] = col[1];
        }
        return true;
    }

    /// Starts loading the cell of index-space point q into the cache (its leaf is looked up now),
    /// for a trilinear read a little later: the raycaster asks for a hit's colour before it
    /// computes the normal, so that the colour's cache misses overlap with that work.
    void prefetch(const Eigen::Vector3f& q) {
        const Cell c = cell_of(q);
        const int x = c.ijk.x(), y = c.ijk.y(), z = c.ijk.z();
        const Slot& l = slot(x, y, z);
        if (!l.leaf) return;
        const openvdb::Index n = openvdb::Index(((x & 7) << 6) | ((y & 7) << 3) | (z & 7));
        for (const openvdb::Index k : {openvdb::Index(0), kOffset[3], kOffset[5], kOffset[7]}) {
            if (n + k < Leaf::SIZE) __builtin_prefetch(l.data + n + k);
        }
    }

    /// Trilinear value at index-space point q; false where any corner is unobserved.
    bool trilinear(const Eigen::Vector3f& q, Value& out) {
        const Cell c = cell_of(q);
        Value v[8];
        if (!corners(c.ijk, v)) return false;
        out = blend(v, c.fx, c.fy, c.fz);
        return true;
    }

  private:
    using Mask = typename Leaf::NodeMaskType;
    struct Slot {
        int x = 1, y = 1, z = 1;  // leaf origin; never a multiple of 8 at first: matches nothing
        const Leaf* leaf = nullptr;
        const Value* data = nullptr;
        const Mask* mask = nullptr;
    };

    // Direct-mapped on the low 2 bits of the leaf coordinates: any 4x4x4 block of leaves has
    // distinct slots, so stencils never thrash, and a lookup is one compare.
#if defined(__GNUC__)
    __attribute__((always_inline))
#endif
    inline const Slot&
    slot(int x, int y, int z) {
        const int ox = x & ~7, oy = y & ~7, oz = z & ~7;
        Slot& s = slots_[((ox >> 3) & 3) | ((oy >> 1) & 12) | ((oz << 1) & 48)];
        if (s.x == ox && s.y == oy && s.z == oz) return s;
        return fill(s, x, y, z);
    }

    const Slot& fill(Slot& s, int x, int y, int z) {
        s.x = x & ~7;
        s.y = y & ~7;
        s.z = z & ~7;
        const openvdb::Coord ijk(x, y, z);
        const Node1* node = node1(ijk);
        s.leaf = node ? node->probeConstLeaf(ijk) : nullptr;
        s.data = s.leaf ? s.leaf->buffer().data() : nullptr;
        s.mask = s.leaf ? &s.leaf->getValueMask() : nullptr;
        return s;
    }

    const Node1* node1(const openvdb::Coord& ijk) {
        constexpr int kMask = ~int(Node1::DIM - 1);
        const openvdb::Coord o(ijk.x() & kMask, ijk.y() & kMask, ijk.z() & kMask);
        if (o != node1_origin_) {
            node1_origin_ = o;
            node1_ = acc_.template probeConstNode<Node1>(ijk);
        }
        return node1_;
    }

    static constexpr int kSlots = 64;
    // Offsets of the cell corners in a leaf's buffer (x major: offset = 64 x + 8 y + z).
    static constexpr openvdb::Index kOffset[8] = {0, 64, 8, 72, 1, 65, 9, 73};
    openvdb::tree::ValueAccessor<const Tree, false> acc_;
    Value background_;
    Slot slots_[kSlots];
    openvdb::Coord node1_origin_ = openvdb::Coord::max();
    const Node1* node1_ = nullptr;
};

using FloatSampler = Sampler<openvdb::FloatGrid>;
using ColorSampler = Sampler<ColorGrid>;

/// Trilinear colour at index-space point q whatever the voxels' states (unobserved voxels are
/// black), in grey levels.
[[nodiscard]] inline Eigen::Vector3f trilinear_color(ColorSampler& s, const Eigen::Vector3f& q) {
    const Cell c = cell_of(q);
    int32_t code[8];
    s.corners<false>(c.ijk, code);
    Eigen::Vector3f v[8];
    for (int k = 0; k < 8; ++k) v[k] = unpack_color(code[k]);
    return blend(v, c.fx, c.fy, c.fz);
}

/// TSDF gradient (per voxel) at index-space point q: central differences of trilinear samples
/// at +-1 voxel, i.e. the trilinear blend of the voxels' central differences, read as 12 runs
/// along z from the 4x4x4 neighbourhood. False where a voxel it needs is unobserved.
inline bool central_gradient(FloatSampler& s, const Eigen::Vector3f& q, Eigen::Vector3f& g) {
    const Cell c = cell_of(q);
    const int i = c.ijk.x(), j = c.ijk.y(), k = c.ijk.z();
    // Runs along z: x-outer {i-1, i+2} and y-outer {j-1, j+2} at the cell's z, and the cell's
    // four columns extended by one voxel at each end.
    float xm[2][2], xp[2][2], ym[2][2], yp[2][2], zc[2][2][4];
    for (int b = 0; b < 2; ++b) {
        if (!s.run<true, 2>(i - 1, j + b, k, xm[b]) || !s.run<true, 2>(i + 2, j + b, k, xp[b]) ||
            !s.run<true, 2>(i + b, j - 1, k, ym[b]) || !s.run<true, 2>(i + b, j + 2, k, yp[b])) {
            return false;
        }
        for (int a = 0; a < 2; ++a) {
            if (!s.run<true, 4>(i + a, j + b, k - 1, zc[a][b])) return false;
        }
    }
    // Central differences at the 8 cell corners (corner index x + 2y + 4z), then blended.
    float dx[8], dy[8], dz[8];
    for (int n = 0; n < 8; ++n) {
        const int a = n & 1, b = (n >> 1) & 1, z = n >> 2;
        const float x_lo = a ? zc[0][b][z + 1] : xm[b][z], x_hi = a ? xp[b][z] : zc[1][b][z + 1];
        const float y_lo = b ? zc[a][0][z + 1] : ym[a][z], y_hi = b ? yp[a][z] : zc[a][1][z + 1];
        dx[n] = 0.5f * (x_hi - x_lo);
        dy[n] = 0.5f * (y_hi - y_lo);
        dz[n] = 0.5f * (zc[a][b][z + 2] - zc[a][b][z]);
    }
    g = {blend(dx, c.fx, c.fy, c.fz), blend(dy, c.fx, c.fy, c.fz), blend(dz, c.fx, c.fy, c.fz)};
    return true;
}

}  // namespace vscan::tsdf
