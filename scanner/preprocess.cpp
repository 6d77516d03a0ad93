#include "scanner/preprocess.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>

#include <Eigen/Geometry>
#include "icp/intensity.hpp"
#include "icp/simd.hpp"

namespace vscan::scanner {
namespace {

/// Runs fn(v) for every row v in [0, rows), in parallel.
template <class Fn>
void for_rows(int rows, const Fn& fn) {
    if (rows <= 0) return;
    tbb::parallel_for(tbb::blocked_range<int>(0, rows, 4), [&](const tbb::blocked_range<int>& r) {
        for (int v = r.begin(); v != r.end(); ++v) fn(v);
    });
}

/// Makes `image` w x h, keeping its memory when the size is unchanged: a frame loop then
/// allocates (and page-faults) only on its first frame. Contents are left to the caller.
template <class T>
void reshape(Image<T>& image, int w, int h, const T& fill) {
    if (image.width == w && image.height == h && image.data.size() == size_t(w) * size_t(h)) return;
    image = Image<T>(w, h, fill);
}

// The per-pixel loops below stay vectorisable under GCC's default -ftrapping-math by testing
// floats in the integer domain: a non-negative float orders like its bit pattern, NaN and +inf
// sort above every finite value and negative floats below zero.

inline int32_t bits(float f) { return std::bit_cast<int32_t>(f); }

/// Valid depth is lo <= bits(z) <= hi: 0, NaN, +-inf and depth out of range are not.
struct DepthBounds {
    int32_t lo, hi;
    DepthBounds(float min_depth, float max_depth)
        : lo(std::max<int32_t>(1, bits(std::max(min_depth, 0.0f)))), hi(bits(max_depth)) {}
    /// z where valid, else 0, branch-free.
    [[nodiscard]] float clean(float z) const {
        const int32_t b = bits(z);
        return std::bit_cast<float>(b & -int32_t((b >= lo) & (b <= hi)));
    }
};

/// value where depth > 0, else 0, for cleaned depth (>= 0, never NaN).
inline float where_positive(float depth, float value) {
    const int32_t mask = -int32_t(std::bit_cast<int32_t>(depth) > 0);
    return std::bit_cast<float>(std::bit_cast<int32_t>(value) & mask);
}

/// exp(-x) for x >= 0 to ~6e-5 relative, in plain float and integer operations so that the
/// filter's inner loop vectorises (std::exp does not): exp(-x) = 2^-i 2^-f with i = round(x
/// log2 e) and |f| <= 1/2, 2^-f by its degree-4 Taylor series, 2^-i by the exponent bits.
/// x is clamped at 80 (the weight is 0 to float precision), in the integer domain.
inline float exp_neg(float x) {
    constexpr int32_t kMaxBits = 0x42a00000;  // 80.0f
    const int32_t bits = std::bit_cast<int32_t>(x);
    const float y = std::bit_cast<float>(bits < kMaxBits ? bits : kMaxBits) * 1.44269504f;
    const int i = int(y + 0.5f);
    const float g = (float(i) - y) * 0.693147181f;  // ln 2^-f, in [-ln2 / 2, ln2 / 2]
    const float p = 1.0f + g * (1.0f + g * (0.5f + g * (1.0f / 6 + g * (1.0f / 24))));
    return std::bit_cast<float>(std::bit_cast<int32_t>(p) - (i << 23));
}

/// Bilateral weights of the pixel pairs (ca[u], cb[u]), u in [begin, end): spatial weight ws
/// times the range Gaussian, 0 where either depth is invalid (0).
VSCAN_SIMD_CLONES void pair_weights(const float* __restrict ca, const float* __restrict cb,
                                    int begin, int end, float ws, float range_k,
                                    float* __restrict weight) {
    for (int u = begin; u < end; ++u) {
        const float e = ca[u] - cb[u];
        weight[u] = where_positive(ca[u], where_positive(cb[u], ws * exp_neg(e * e * range_k)));
    }
}

/// num += weight q, den += weight over [begin, end).
VSCAN_SIMD_CLONES void accumulate(const float* __restrict weight, const float* __restrict q,
                                  int begin, int end, float* __restrict num,
                                  float* __restrict den) {
    for (int u = begin; u < end; ++u) {
        num[u] += weight[u] * q[u];
        den[u] += weight[u];
    }
}

/// Steps 1 and 2: KinectFusion's bilateral filter (Newcombe et al. 2011, eq. 2; Tomasi &
/// Manduchi 1998) of the valid depths, into `out`; invalid input becomes 0.
///
/// The window is clipped symmetrically near the image border (radius min(r, distance to the
/// border)): a one-sided window would bias depth on any slanted surface there, by the slope
/// times the window's off-centre mean. The interior loops run over taps outside and pixels
/// inside, a whole row at a time, so the innermost loops are plain vectorisable passes over
/// contiguous floats.
void bilateral(const DepthImage& depth, const PreprocessConfig& c, DepthImage& out) {
    const int w = depth.width, h = depth.height;
    const DepthBounds bounds(c.min_depth, c.max_depth);
    reshape(out, w, h, 0.0f);
    const int r = std::max(0, c.bilateral_radius);
    if (r == 0) {
        for_rows(h, [&](int v) {
            const float* in = depth.row(v);
            float* o = out.row(v);
            for (int u = 0; u < w; ++u) o[u] = bounds.clean(in[u]);
        });
        return;
    }
    const int side = 2 * r + 1;
    std::vector<float> spatial(size_t(side) * size_t(side));
    for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
            spatial[size_t((dy + r) * side + dx + r)] =
                std::exp(-float(dx * dx + dy * dy) /
                         (2.0f * c.bilateral_sigma_space * c.bilateral_sigma_space));
    const float range_k = 1.0f / (2.0f * c.bilateral_sigma_depth * c.bilateral_sigma_depth);

    // One pixel with its own (clipped) radius: the border, and images narrower than a window.
    const auto filter_pixel = [&](int u, int v) {
        const float zc = bounds.clean(depth(u, v));
        if (!(zc > 0.0f)) return 0.0f;
        const int re = std::min({r, u, v, w - 1 - u, h - 1 - v});
        float num = 0.0f, den = 0.0f;
        for (int dy = -re; dy <= re; ++dy)
            for (int dx = -re; dx <= re; ++dx) {
                const float q = bounds.clean(depth(u + dx, v + dy)), e = zc - q;
                const float wq = where_positive(
                    q, spatial[size_t((dy + r) * side + dx + r)] * exp_neg(e * e * range_k));
                num += wq * q;
                den += wq;
            }
        return num / den;
    };

    // Interior pixels, in bands of rows: each pair of pixels (a, b = a + delta) gets its weight
    // once, for both (the weight is symmetric), halving the exponentials. Half of the offsets
    // delta suffice: dy > 0, or dy = 0 and dx > 0; the centre tap has weight 1.
    const int u0 = r, u1 = w - r;          // interior columns
    const int f_begin = r, f_end = h - r;  // interior rows
    if (u1 > u0 && f_end > f_begin) {
        constexpr int kBand = 16;
        tbb::parallel_for(
            tbb::blocked_range<int>(f_begin, f_end, kBand),
            [&](const tbb::blocked_range<int>& band) {
                const int f0 = band.begin(), f1 = band.end();  // this task's output rows
                const int c0 = f0 - r, rows = f1 + r - c0;     // the rows it reads
                std::vector<float> clean(size_t(rows) * size_t(w));
                std::vector<float> num(size_t(f1 - f0) * size_t(w), 0.0f);
                std::vector<float> den(size_t(f1 - f0) * size_t(w), 0.0f);
                std::vector<float> weight(static_cast<size_t>(w));
                for (int y = 0; y < rows; ++y) {
                    const float* in = depth.row(c0 + y);
                    float* cl = clean.data() + size_t(y) * size_t(w);
                    for (int u = 0; u < w; ++u) cl[u] = bounds.clean(in[u]);
                }
                const auto C = [&](int v) { return clean.data() + size_t(v - c0) * size_t(w); };
                const auto N = [&](int v) { return num.data() + size_t(v - f0) * size_t(w); };
                const auto D = [&](int v) { return den.data() + size_t(v - f0) * size_t(w); };
                for (int v = f0; v < f1; ++v) {  // the centre tap
                    const float* c = C(v);
                    float* __restrict n = N(v);
                    float* __restrict d = D(v);
                    for (int u = u0; u < u1; ++u) {
                        n[u] = c[u];
                        d[u] = where_positive(c[u], 1.0f);
                    }
                }
                for (int dy = 0; dy <= r; ++dy) {
                    for (int dx = dy == 0 ? 1 : -r; dx <= r; ++dx) {
                        const float ws = spatial[size_t((dy + r) * side + dx + r)];
                        // Pairs (a, b) = ((u, va), (u + dx, va + dy)) with a or b an output.
                        const int ua0 = std::min(u0, u0 - dx), ua1 = std::max(u1, u1 - dx);
                        for (int va = f0 - dy; va < f1; ++va) {
                            const float* ca = C(va);
                            const float* cb = C(va + dy) + dx;  // cb[u] = b's depth for a = u
                            float* wt = weight.data();
                            pair_weights(ca, cb, ua0, ua1, ws, range_k, wt);
                            if (va >= f0)  // into a, from b
                                accumulate(wt, cb, u0, u1, N(va), D(va));
                            if (va + dy < f1)  // into b, from a
                                accumulate(wt, ca, u0 - dx, u1 - dx, N(va + dy) + dx,
                                           D(va + dy) + dx);
                        }
                    }
                }
                for (int v = f0; v < f1; ++v) {  // an invalid centre stays invalid
                    const float* c = C(v);
                    const float* n = N(v);
                    const float* d = D(v);
                    float* o = out.row(v);
                    for (int u = u0; u < u1; ++u)
                        o[u] = where_positive(c[u], n[u] / std::max(d[u], 1e-30f));
                }
            },
            tbb::simple_partitioner());
    }
    // The border: rows and columns within r of the edge, each pixel with its own radius.
    for_rows(h, [&](int v) {
        float* o = out.row(v);
        if (v < f_begin || v >= f_end || u1 <= u0) {
            for (int u = 0; u < w; ++u) o[u] = filter_pixel(u, v);
            return;
        }
        for (int u = 0; u < u0; ++u) o[u] = filter_pixel(u, v);
        for (int u = u1; u < w; ++u) o[u] = filter_pixel(u, v);
    });
}

/// Step 3: one pyramid level down: each 2x2 block averages its valid depths within `gate` of
/// the block's nearest valid depth (KinectFusion's half sampling with a depth gate).
void half_sample(const DepthImage& depth, float gate, DepthImage& out) {
    reshape(out, depth.width / 2, depth.height / 2, 0.0f);
    for_rows(out.height, [&](int v) {
        const float* a = depth.row(2 * v);
        const float* b = depth.row(2 * v + 1);
        float* o = out.row(v);
        for (int u = 0; u < out.width; ++u) {
            const float z[4] = {a[2 * u], a[2 * u + 1], b[2 * u], b[2 * u + 1]};
            float nearest = 1e30f;
            for (float zi : z)
                if (zi > 0.0f) nearest = std::min(nearest, zi);
            float sum = 0.0f;
            int count = 0;
            for (float zi : z)
                if (zi > 0.0f && zi - nearest <= gate) {
                    sum += zi;
                    ++count;
                }
            o[u] = count ? sum / float(count) : 0.0f;
        }
    });
}

/// Ray directions: V(u, v) = z (ray_x[u], ray_y[v], 1), rounded exactly as
/// Intrinsics::backproject rounds them.
struct Rays {
    std::vector<float> x, y;
    explicit Rays(const Intrinsics& K) : x(size_t(K.width)), y(size_t(K.height)) {
        for (int u = 0; u < K.width; ++u) x[size_t(u)] = float((u - K.cx) / K.fx);
        for (int v = 0; v < K.height; ++v) y[size_t(v)] = float((v - K.cy) / K.fy);
    }
};

/// Step 4a: V(u) = K^-1 (u, v, 1) D(u) (eq. 3).
void vertex_map(const DepthImage& depth, const Rays& rays, PointMap& out) {
    const Eigen::Vector3f nan3 = invalid_point();
    reshape(out, depth.width, depth.height, nan3);
    for_rows(depth.height, [&](int v) {
        const float* d = depth.row(v);
        const float y = rays.y[size_t(v)];
        Eigen::Vector3f* o = out.row(v);
        for (int u = 0; u < depth.width; ++u)
            o[u] = d[u] > 0.0f ? Eigen::Vector3f(rays.x[size_t(u)] * d[u], y * d[u], d[u]) : nan3;
    });
}

/// One row of unnormalised normals for normal_map (restrict parameters: no aliasing, so GCC
/// vectorises the loop without run-time checks). Depth rows above, at and below; ray tables.
void normal_row(const float* __restrict zt, const float* __restrict zc, const float* __restrict zb,
                const float* __restrict X, float yt, float yc, float yb, float step_per_metre,
                int w, float* __restrict nx, float* __restrict ny, float* __restrict nz,
                float* __restrict nn, int32_t* __restrict ok) {
    for (int u = 1; u < w - 1; ++u) {
        const float z = zc[u], zl = zc[u - 1], zr = zc[u + 1], zu = zt[u], zd = zb[u];
        // a = V(u+1, v) - V(u-1, v), b = V(u, v+1) - V(u, v-1), c = a x b.
        const float ax = zr * X[u + 1] - zl * X[u - 1], ay = (zr - zl) * yc, az = zr - zl;
        const float bx = (zd - zu) * X[u], by = zd * yb - zu * yt, bz = zd - zu;
        const float cx = ay * bz - az * by, cy = az * bx - ax * bz, cz = ax * by - ay * bx;
        // Branch-free tests in the integer domain (bits of non-negative floats order like the
        // floats; depth is >= 0, never NaN): all five depths valid, no step to a neighbour.
        const int32_t max_step = bits(step_per_metre * z);
        // Bitwise & on 0/1 ints, not &&: no branches.
        const auto i = [](bool b) { return int32_t(b); };
        ok[u] = i(bits(z) > 0) & i(bits(zl) > 0) & i(bits(zr) > 0) & i(bits(zu) > 0) &
                i(bits(zd) > 0) & i(bits(std::fabs(zl - z)) <= max_step) &
                i(bits(std::fabs(zr - z)) <= max_step) & i(bits(std::fabs(zu - z)) <= max_step) &
                i(bits(std::fabs(zd - z)) <= max_step);
        // Towards the camera, n . V < 0 with V = z (x, y, 1); bits > 0 means c . V > 0.
        const float sign = bits(cx * X[u] + cy * yc + cz) > 0 ? -1.0f : 1.0f;
        nx[u] = sign * cx;
        ny[u] = sign * cy;
        nz[u] = sign * cz;
        nn[u] = cx * cx + cy * cy + cz * cz;
    }
}

/// Step 4b: normals by central differences (eq. 4, made symmetric), oriented towards the
/// camera: (V(u+1,v) - V(u-1,v)) x (V(u,v+1) - V(u,v-1)), with V written out from depth and
/// the ray tables so that the per-pixel loop runs on contiguous floats and vectorises; the
/// normalisation uses Eigen's vectorised sqrt. Invalid (NaN) on the border, next to invalid
/// depth, and across depth steps.
void normal_map(const DepthImage& depth, const Rays& rays, const Intrinsics& K, float max_slope_deg,
                PointMap& out) {
    const int w = depth.width, h = depth.height;
    const Eigen::Vector3f nan3 = invalid_point();
    reshape(out, w, h, nan3);
    // A neighbour one pixel away sits z / f to the side; more than tan(max_slope) times that
    // in depth is a step, not a surface.
    const float step_per_metre =
        float(std::tan(double(max_slope_deg) * M_PI / 180.0) / std::min(K.fx, K.fy));
    tbb::parallel_for(tbb::blocked_range<int>(0, h, 4), [&](const tbb::blocked_range<int>& rows) {
        std::vector<float> buffer(4 * size_t(w));
        std::vector<int32_t> ok(static_cast<size_t>(w));
        float* nx = buffer.data();
        float* ny = nx + w;
        float* nz = ny + w;
        float* nn = nz + w;
        for (int v = rows.begin(); v != rows.end(); ++v) {
            Eigen::Vector3f* o = out.row(v);
            if (v == 0 || v == h - 1 || w < 3) {
                std::fill(o, o + w, nan3);
                continue;
            }
            normal_row(depth.row(v - 1), depth.row(v), depth.row(v + 1), rays.x.data(),
                       rays.y[size_t(v - 1)], rays.y[size_t(v)], rays.y[size_t(v + 1)],
                       step_per_metre, w, nx, ny, nz, nn, ok.data());
            Eigen::Map<Eigen::ArrayXf> norm(nn + 1, w - 2);
            norm = norm.sqrt();
            o[0] = nan3;
            o[w - 1] = nan3;
            for (int u = 1; u < w - 1; ++u)
                o[u] = ok[size_t(u)] && nn[u] > 0.0f
                           ? Eigen::Vector3f(nx[u] / nn[u], ny[u] / nn[u], nz[u] / nn[u])
                           : nan3;
        }
    });
}

}  // namespace

void preprocess(const DepthImage& depth, const Intrinsics& K, const PreprocessConfig& config,
                FramePyramid& pyramid) {
    if (depth.width != K.width || depth.height != K.height)
        throw std::invalid_argument("scanner::preprocess: depth is " + std::to_string(depth.width) +
                                    "x" + std::to_string(depth.height) +
                                    " but the intrinsics are " + std::to_string(K.width) + "x" +
                                    std::to_string(K.height));
    if (config.levels < 1)
        throw std::invalid_argument("scanner::preprocess: levels must be >= 1, got " +
                                    std::to_string(config.levels));
    if (depth.data.size() != size_t(depth.width) * size_t(depth.height))
        throw std::invalid_argument("scanner::preprocess: depth image data does not match " +
                                    std::to_string(depth.width) + "x" +
                                    std::to_string(depth.height));

    pyramid.levels.resize(size_t(config.levels));
    bilateral(depth, config, pyramid.levels[0].depth);
    for (int l = 0; l < config.levels; ++l) {
        PyramidLevel& level = pyramid.levels[size_t(l)];
        if (l > 0)
            half_sample(pyramid.levels[size_t(l - 1)].depth, config.pyramid_depth_gate,
                        level.depth);
        level.K = K.level(l);
        const Rays rays(level.K);
        vertex_map(level.depth, rays, level.vertices);
        normal_map(level.depth, rays, level.K, config.normal_max_slope_deg, level.normals);
    }
}

FramePyramid preprocess(const DepthImage& depth, const Intrinsics& K,
                        const PreprocessConfig& config) {
    FramePyramid pyramid;
    preprocess(depth, K, config, pyramid);
    return pyramid;
}

void intensity_pyramid(const ColorImage& color, FramePyramid& pyramid) {
    if (pyramid.levels.empty()) return;
    const Intrinsics& K0 = pyramid.levels[0].K;
    if (color.width != K0.width || color.height != K0.height) {
        throw std::invalid_argument("scanner::intensity_pyramid: colour image is " +
                                    std::to_string(color.width) + "x" +
                                    std::to_string(color.height) + ", depth is " +
                                    std::to_string(K0.width) + "x" + std::to_string(K0.height));
    }
    for (size_t l = 0; l < pyramid.levels.size(); ++l) {
        PyramidLevel& level = pyramid.levels[l];
        Image<float>& out = level.intensity;
        out.width = level.K.width;
        out.height = level.K.height;
        out.data.resize(size_t(out.width) * size_t(out.height));
        tbb::parallel_for(tbb::blocked_range<int>(0, out.height, 16), [&](const auto& rows) {
            for (int v = rows.begin(); v != rows.end(); ++v) {
                float* dst = out.row(v);
                if (l == 0) {
                    const Rgb8* src = color.row(v);
                    for (int u = 0; u < out.width; ++u) dst[u] = icp::luma(src[u]);
                } else {
                    const Image<float>& fine = pyramid.levels[l - 1].intensity;
                    const float* a = fine.row(2 * v);
                    const float* b = fine.row(2 * v + 1);
                    for (int u = 0; u < out.width; ++u) {
                        dst[u] = 0.25f * (a[2 * u] + a[2 * u + 1] + b[2 * u] + b[2 * u + 1]);
                    }
                }
            }
        });
    }
}

void masked_intensity(const ColorImage& color, const PointMap& vertices, Image<float>& out) {
    out.width = vertices.width;
    out.height = vertices.height;
    out.data.resize(size_t(out.width) * size_t(out.height));
    if (color.width != vertices.width || color.height != vertices.height) {
        throw std::invalid_argument("scanner::masked_intensity: colour and vertex maps differ");
    }
    tbb::parallel_for(tbb::blocked_range<int>(0, out.height, 16), [&](const auto& rows) {
        for (int v = rows.begin(); v != rows.end(); ++v) {
            for (int u = 0; u < out.width; ++u) {
                out(u, v) = valid(vertices(u, v)) ? icp::luma(color(u, v))
                                                  : std::numeric_limits<float>::quiet_NaN();
            }
        }
    });
}

}  // namespace vscan::scanner
