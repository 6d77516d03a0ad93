// Pyramidal Lucas–Kanade (icp/lucas_kanade.hpp): the dense solver over box-filtered
// windows and the sparse point tracker.
#include "icp/lucas_kanade.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "icp/flow_pyramid.hpp"

namespace vscan::icp {
namespace {

using namespace flow_detail;
using V2 = Eigen::Vector2f;
using V3 = Eigen::Vector3f;

/// Window sums over the (2r + 1)² window centred on each pixel, clipped to the w x h image.
/// fill(y, row) writes the values of row y; two sliding passes (along rows, then down) make
/// the cost independent of the window, `rows` holding the horizontal sums. The sums are not
/// stored: consume(y, sums) receives those of row y and returns a number, totalled over the
/// image. Fusing the consumer into the vertical pass saves
/// an image of memory traffic per call (these loops are bandwidth-bound). Sums accumulate in
/// double so that the running sums do not drift.
template <class V, class Fill, class Consume>
double box_filter(int w, int h, int r, Fill&& fill, Image<V>& rows, Consume&& consume) {
    using Acc = Eigen::Matrix<double, V::RowsAtCompileTime, 1>;
    reshape(rows, w, h);
    parallel_rows(h, [&](int y0, int y1) {
        std::vector<V> row(size_t(w), V::Zero());
        for (int y = y0; y < y1; ++y) {
            fill(y, row.data());
            V* dst = rows.row(y);
            Acc acc = Acc::Zero();
            for (int x = 0; x <= std::min(r, w - 1); ++x) acc += row[x].template cast<double>();
            dst[0] = acc.template cast<float>();
            int x = 1;
            for (; x <= r && x + r < w; ++x) {
                acc += row[x + r].template cast<double>();
                dst[x] = acc.template cast<float>();
            }
            for (; x + r < w; ++x) {
                acc +=
                    (row[x + r].template cast<double>() - row[x - r - 1].template cast<double>());
                dst[x] = acc.template cast<float>();
            }
            for (; x < w; ++x) {
                if (x - r - 1 >= 0) acc -= row[x - r - 1].template cast<double>();
                dst[x] = acc.template cast<float>();
            }
        }
    });
    // Vertical pass over blocks of full rows (long contiguous streams for the prefetcher; column
    // strips measured 25 % slower here), each block starting its own running sums.
    // Deterministic reduction: the same blocks and sums whatever the thread count.
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<int>(0, h, 96), 0.0,
        [&](const tbb::blocked_range<int>& block, double total) {
            const int y0 = block.begin();
            std::vector<Acc> acc(size_t(w), Acc::Zero());
            for (int y = std::max(0, y0 - r); y <= std::min(h - 1, y0 + r); ++y) {
                const V* add = rows.row(y);
                for (int x = 0; x < w; ++x) acc[x] += add[x].template cast<double>();
            }
            for (int y = y0; y < block.end(); ++y) {
                if (y > y0 && y + r < h) {
                    const V* add = rows.row(y + r);
                    for (int x = 0; x < w; ++x) acc[x] += add[x].template cast<double>();
                }
                if (y > y0 && y - r - 1 >= 0) {
                    const V* sub = rows.row(y - r - 1);
                    for (int x = 0; x < w; ++x) acc[x] -= sub[x].template cast<double>();
                }
                total += consume(y, acc.data());
            }
            return total;
        },
        std::plus<>());
}

/// Pixels of the clipped (2r + 1)-window centred on i in [0, n).
inline int clipped_extent(int i, int r, int n) {
    return std::min(i + r, n - 1) - std::max(i - r, 0) + 1;
}

/// Smallest eigenvalue and inverse of the symmetric 2x2 [a b; b c].
struct Tensor2 {
    float min_eigenvalue = 0.0f;
    V3 inverse = V3::Zero();  ///< (a', b', c') of the inverse
};
inline Tensor2 analyse(float a, float b, float c) {
    Tensor2 t;
    t.min_eigenvalue = 0.5f * (a + c - std::sqrt((a - c) * (a - c) + 4.0f * b * b));
    const float det = a * c - b * b;
    if (det > 0.0f) t.inverse = V3(c, -b, a) / det;
    return t;
}

void check_lk(const LucasKanadeConfig& c) {
    if (c.window < 3 || c.window % 2 == 0)
        throw std::invalid_argument("lucas_kanade: window must be odd and >= 3, got " +
                                    std::to_string(c.window));
    if (c.levels < 1 || c.iterations < 1)
        throw std::invalid_argument("lucas_kanade: levels and iterations must be >= 1");
}

/// The (2r + 1)² window of im centred on the subpixel point c (|c| < 1e6), row-major into out:
/// bilinear, with one set of weights for all its pixels (they share the fractional offset),
/// replicated border.
void sample_window(const GrayImage& im, const Eigen::Vector2f& c, int r, float* out) {
    const float bx = std::floor(c.x()), by = std::floor(c.y());
    const float fx = c.x() - bx, fy = c.y() - by;
    const float w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
    const int x0 = int(bx) - r, y0 = int(by) - r, side = 2 * r + 1;
    if (x0 >= 0 && y0 >= 0 && x0 + side < im.width && y0 + side < im.height) {
        for (int j = 0; j < side; ++j) {
            const float* a = im.row(y0 + j) + x0;
            const float* b = a + im.width;
            for (int i = 0; i < side; ++i)
                *out++ = w00 * a[i] + w10 * a[i + 1] + w01 * b[i] + w11 * b[i + 1];
        }
        return;
    }
    for (int j = 0; j < side; ++j) {
        const float* a = im.row(std::clamp(y0 + j, 0, im.height - 1));
        const float* b = im.row(std::clamp(y0 + j + 1, 0, im.height - 1));
        for (int i = 0; i < side; ++i) {
            const int xa = std::clamp(x0 + i, 0, im.width - 1);
            const int xb = std::clamp(x0 + i + 1, 0, im.width - 1);
            *out++ = w00 * a[xa] + w10 * a[xb] + w01 * b[xa] + w11 * b[xb];
        }
    }
}

/// One point of the sparse tracker (Bouguet 2000): per level the spatial gradient matrix G
/// over the window of I and the iterative update δ = G⁻¹ b̄, the guess carried down the pyramid.
TrackedPoint track_point(const Pyramid& pI, const Pyramid& pJ, const std::vector<GrayImage>& gx,
                         const std::vector<GrayImage>& gy, const Eigen::Vector2f& p,
                         const LucasKanadeConfig& cfg) {
    TrackedPoint out;
    const int r = cfg.window / 2, n = cfg.window * cfg.window;
    std::vector<float> wi(static_cast<size_t>(n)), wx(wi), wy(wi), wj(wi);
    Eigen::Vector2f g = Eigen::Vector2f::Zero();  // guess carried from the coarser level
    for (int l = pI.levels() - 1; l >= 0; --l) {
        const GrayImage& I = pI[l];
        const GrayImage& J = pJ[l];
        const Eigen::Vector2f pl = p / float(1 << l);
        if (pl.x() < -r || pl.y() < -r || pl.x() > I.width - 1 + r || pl.y() > I.height - 1 + r)
            return out;  // the window lies entirely outside the image
        sample_window(I, pl, r, wi.data());
        sample_window(gx[l], pl, r, wx.data());
        sample_window(gy[l], pl, r, wy.data());
        double a = 0, b = 0, c = 0;
        for (int k = 0; k < n; ++k) {
            a += double(wx[k]) * wx[k];
            b += double(wx[k]) * wy[k];
            c += double(wy[k]) * wy[k];
        }
        const Tensor2 t = analyse(float(a), float(b), float(c));
        if (t.min_eigenvalue / float(n) < cfg.min_eigenvalue) return out;  // as OpenCV: lost
        Eigen::Vector2f d = Eigen::Vector2f::Zero();
        for (int it = 0; it < cfg.iterations; ++it) {
            const Eigen::Vector2f q = pl + g + d;
            if (!(std::abs(q.x()) < 1e6f && std::abs(q.y()) < 1e6f)) return out;  // diverged
            sample_window(J, q, r, wj.data());
            double ex = 0, ey = 0;
            for (int k = 0; k < n; ++k) {
                const float e = wj[k] - wi[k];
                ex += double(wx[k]) * e;
                ey += double(wy[k]) * e;
            }
            const Eigen::Vector2f delta(-(t.inverse[0] * ex + t.inverse[1] * ey),
                                        -(t.inverse[1] * ex + t.inverse[2] * ey));
            d += delta;
            if (delta.norm() < cfg.epsilon) break;
        }
        if (l > 0) {
            g = 2.0f * (g + d);  // Bouguet: g^{L-1} = 2 (g^L + d^L)
            continue;
        }
        out.position = pl + g + d;
        if (!out.position.allFinite()) return out;
        sample_window(J, out.position, r, wj.data());
        double err = 0;
        for (int k = 0; k < n; ++k) err += std::abs(wj[k] - wi[k]);
        out.error = float(err / n);
        out.found = out.position.x() >= 0 && out.position.y() >= 0 &&
                    out.position.x() <= float(J.width - 1) &&
                    out.position.y() <= float(J.height - 1);
    }
    return out;
}

}  // namespace

FlowField lucas_kanade_dense(const GrayImage& I, const GrayImage& J, const LucasKanadeConfig& cfg) {
    check_pair(I, J, "lucas_kanade_dense");
    check_lk(cfg);
    using Acc2 = Eigen::Vector2d;
    using Acc3 = Eigen::Vector3d;
    const int r = cfg.window / 2;
    const Pyramid pI(I, cfg.levels, kMinLevelSize), pJ(J, pI.levels(), kMinLevelSize);
    FlowField d, coarse, start;  // start: the estimate this level began with
    GrayImage gx, gy;
    // G⁻¹ per pixel as (a, b, c) of [a b; b c]; a = 0 marks an invalid pixel (a valid inverse
    // has a > 0), which keeps byte stores (that alias everything) out of the loops.
    Image<V3> Ginv, rows3;
    Image<V2> rows2;
    const size_t n = I.size();
    reserve(d, n), reserve(coarse, n), reserve(start, n), reserve(gx, n), reserve(gy, n);
    reserve(Ginv, n), reserve(rows3, n), reserve(rows2, n);
    const double max_move2 = double(r * r);
    for (int l = pI.levels() - 1; l >= 0; --l) {
        const GrayImage& Il = pI[l];
        const GrayImage& Jl = pJ[l];
        const int w = Il.width, h = Il.height;
        start_level(d, coarse, w, h);
        start.data.assign(d.data.begin(), d.data.end());
        reshape(start, w, h);
        // Structure tensor per window (Bouguet's G), fixed for the level: its inverse where
        // its smallest eigenvalue per window pixel passes the threshold.
        scharr_gradient(Il, gx, gy);
        reshape(Ginv, w, h);
        const double n_valid = box_filter(
            w, h, r,
            [&](int y, V3* row) {
                const float* ix = gx.row(y);
                const float* iy = gy.row(y);
                for (int x = 0; x < w; ++x)
                    row[x] = V3(ix[x] * ix[x], ix[x] * iy[x], iy[x] * iy[x]);
            },
            rows3,
            [&](int y, const Acc3* G) {
                V3* gi = Ginv.row(y);
                const int ny = clipped_extent(y, r, h);
                double ok = 0;
                for (int i = 0; i < w; ++i) {
                    const Tensor2 t = analyse(float(G[i][0]), float(G[i][1]), float(G[i][2]));
                    const float area = float(ny * clipped_extent(i, r, w));
                    const bool good = t.min_eigenvalue / area >= cfg.min_eigenvalue;
                    gi[i] = good ? t.inverse : V3::Zero();
                    ok += good;
                }
                return ok;
            });
        for (int it = 0; it < cfg.iterations; ++it) {
            // The window of x holds pixels x' with their own estimates d(x'); linearising
            // J(x' + d(x)) ≈ J(x' + d(x')) + ∇I(x')ᵀ (d(x) - d(x')) makes the window's
            // Gauss-Newton step d(x) <- G⁻¹ Σ_w ∇I (∇Iᵀ d(x') - It(x')), It = J(x' + d(x')) -
            // I(x'): Le Besnerais & Champagnat (2005, FOLKI). For a constant d it is
            // Bouguet's step; unlike d += -G⁻¹ Σ_w ∇I It it does not amplify the pixel-to-pixel
            // differences of d (the box window's negative frequency lobes would).
            const double moved = box_filter(
                w, h, r,
                [&](int y, V2* row) {
                    const V2* dy = d.row(y);
                    const float* ix = gx.row(y);
                    const float* iy = gy.row(y);
                    const float* i0 = Il.row(y);
                    for (int x = 0; x < w; ++x) {
                        const float It =
                            bilinear_clamped(Jl, float(x) + dy[x].x(), float(y) + dy[x].y()) -
                            i0[x];
                        const float proj = ix[x] * dy[x].x() + iy[x] * dy[x].y() - It;
                        row[x] = V2(ix[x] * proj, iy[x] * proj);
                    }
                },
                rows2,
                [&](int y, const Acc2* b) {
                    V2* dy = d.row(y);
                    V3* gi = Ginv.row(y);
                    const V2* sy = start.row(y);
                    double steps = 0;
                    for (int i = 0; i < w; ++i) {
                        if (!(gi[i][0] > 0.0f)) continue;
                        const V2 next(float(gi[i][0] * b[i].x() + gi[i][1] * b[i].y()),
                                      float(gi[i][1] * b[i].x() + gi[i][2] * b[i].y()));
                        const double step2 = (next - dy[i]).cast<double>().squaredNorm();
                        if ((next - sy[i]).cast<double>().squaredNorm() > max_move2) {
                            // Ran off by more than the window: beyond the linearisation, like a
                            // sparse point lost. Keep the coarser estimate; invalid.
                            gi[i] = V3::Zero();
                            dy[i] = sy[i];
                            continue;
                        }
                        dy[i] = next;
                        steps += std::sqrt(step2);
                    }
                    return steps;
                });
            // Converged when the mean update is below epsilon: the largest never settles on
            // real images (occlusions, aperture-problem edges) and would keep all iterating.
            if (moved <= cfg.epsilon * n_valid) break;
        }
    }
    parallel_rows(d.height, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
            V2* dy = d.row(y);
            const V3* gi = Ginv.row(y);
            for (int x = 0; x < d.width; ++x)
                if (!(gi[x][0] > 0.0f)) dy[x] = V2::Constant(kNaN);
        }
    });
    return d;
}

std::vector<TrackedPoint> lucas_kanade_track(const GrayImage& I, const GrayImage& J,
                                             const std::vector<Eigen::Vector2f>& points,
                                             const LucasKanadeConfig& cfg) {
    check_pair(I, J, "lucas_kanade_track");
    check_lk(cfg);
    const Pyramid pI(I, cfg.levels, kMinLevelSize), pJ(J, pI.levels(), kMinLevelSize);
    std::vector<GrayImage> gx(size_t(pI.levels())), gy(size_t(pI.levels()));
    for (int l = 0; l < pI.levels(); ++l) scharr_gradient(pI[l], gx[l], gy[l]);
    std::vector<TrackedPoint> out(points.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, points.size(), 16),
                      [&](const tbb::blocked_range<size_t>& range) {
                          for (size_t i = range.begin(); i < range.end(); ++i)
                              if (points[i].allFinite())
                                  out[i] = track_point(pI, pJ, gx, gy, points[i], cfg);
                      });
    return out;
}
}  // namespace vscan::icp
