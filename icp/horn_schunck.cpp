// Horn–Schunck optical flow (icp/horn_schunck.hpp): the data term linearised per warp and
// the over-relaxed update swept by colour class.
#include "icp/horn_schunck.hpp"

#include <algorithm>
#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "icp/flow_pyramid.hpp"

namespace vscan::icp {
namespace {

using namespace flow_detail;
using V2 = Eigen::Vector2f;

/// Horn–Schunck's unknowns and data term split by colour class (x mod 2, y mod 2) into
/// contiguous planes. No two 8-neighbours share a colour, so the in-place update of one class
/// is parallel, deterministic and, laid out like this, a unit-stride loop the compiler
/// vectorises (the interleaved stride-2 sweep measured 2-3x slower). Each plane has a one-pixel
/// pad that holds copies of the replicated border, refreshed before each sweep.
struct ColourPlanes {
    struct Plane {
        int cx = 0, cy = 0, wc = 0, hc = 0, stride = 0;
        std::vector<float> u, v;            ///< the flow, padded
        std::vector<float> ix, iy, c, inv;  ///< data term, padded like u (pad unused)
        [[nodiscard]] size_t at(int i, int j) const { return size_t(j + 1) * stride + i + 1; }
    };
    int w = 0, h = 0;
    std::array<Plane, 4> planes;  ///< index cx + 2 cy

    void reset(int width, int height) {
        w = width, h = height;
        for (int k = 0; k < 4; ++k) {
            Plane& p = planes[k];
            p.cx = k & 1, p.cy = k >> 1;
            p.wc = (w - p.cx + 1) / 2, p.hc = (h - p.cy + 1) / 2, p.stride = p.wc + 2;
            const size_t n = size_t(p.stride) * (p.hc + 2);
            for (auto* v : {&p.u, &p.v, &p.ix, &p.iy, &p.c, &p.inv}) v->assign(n, 0.0f);
        }
    }
    [[nodiscard]] const Plane& of(int x, int y) const { return planes[(x & 1) + 2 * (y & 1)]; }
    [[nodiscard]] V2 flow(int x, int y) const {
        const Plane& p = of(x, y);
        const size_t k = p.at(x >> 1, y >> 1);
        return {p.u[k], p.v[k]};
    }
    void scatter(const FlowField& d) {
        parallel_rows(h, [&](int y0, int y1) {
            for (int y = y0; y < y1; ++y)
                for (int x = 0; x < w; ++x) {
                    Plane& p = planes[(x & 1) + 2 * (y & 1)];
                    const size_t k = p.at(x >> 1, y >> 1);
                    p.u[k] = d(x, y).x(), p.v[k] = d(x, y).y();
                }
        });
    }
    void gather(FlowField& d) const {
        parallel_rows(h, [&](int y0, int y1) {
            for (int y = y0; y < y1; ++y)
                for (int x = 0; x < w; ++x) d(x, y) = flow(x, y);
        });
    }
    /// Pad cells take the flow of the pixel their full-image position clamps to.
    void refresh_pads() {
        for (Plane& p : planes) {
            const auto copy = [&](int i, int j) {
                const int x = std::clamp(2 * i + p.cx, 0, w - 1);
                const int y = std::clamp(2 * j + p.cy, 0, h - 1);
                const V2 f = flow(x, y);
                p.u[p.at(i, j)] = f.x(), p.v[p.at(i, j)] = f.y();
            };
            for (int i = -1; i <= p.wc; ++i) copy(i, -1), copy(i, p.hc);
            for (int j = 0; j < p.hc; ++j) copy(-1, j), copy(p.wc, j);
        }
    }
};

/// One over-relaxed sweep of Horn–Schunck's iterative update over the colour class `colour`:
/// ū = (4 edge neighbours) / 6 + (4 corner neighbours) / 12, then
/// u = ū - Ix (Ix ū + Iy v̄ + c) / (α² + Ix² + Iy²), the same for v, relaxed by ω. The planes
/// never alias, and the loop says so, so that it vectorises without runtime alias checks.
void relax_colour(ColourPlanes& P, int colour, float omega, int grain) {
    ColourPlanes::Plane& p = P.planes[colour];
    const auto& hz = P.planes[colour ^ 1];  // x ± 1
    const auto& vt = P.planes[colour ^ 2];  // y ± 1
    const auto& dg = P.planes[colour ^ 3];  // corners
    // Plane offsets of the neighbours of pixel (i, j): the other class's index of x - 1 is
    // i - 1 + cx, of x + 1 it is i + cx; the same for y.
    const int dl = p.cx - 1, dr = p.cx, du = p.cy - 1, dd = p.cy, n = p.wc;
    parallel_rows(
        p.hc,
        [&](int j0, int j1) {
            for (int j = j0; j < j1; ++j) {
                float* __restrict u = p.u.data() + p.at(0, j);
                float* __restrict v = p.v.data() + p.at(0, j);
                const float* __restrict ix = p.ix.data() + p.at(0, j);
                const float* __restrict iy = p.iy.data() + p.at(0, j);
                const float* __restrict c = p.c.data() + p.at(0, j);
                const float* __restrict inv = p.inv.data() + p.at(0, j);
                // Neighbour rows, shifted so that index i addresses pixel i's neighbour.
                const float* hul = hz.u.data() + hz.at(dl, j);
                const float* hur = hz.u.data() + hz.at(dr, j);
                const float* hvl = hz.v.data() + hz.at(dl, j);
                const float* hvr = hz.v.data() + hz.at(dr, j);
                const float* vuu = vt.u.data() + vt.at(0, j + du);
                const float* vud = vt.u.data() + vt.at(0, j + dd);
                const float* vvu = vt.v.data() + vt.at(0, j + du);
                const float* vvd = vt.v.data() + vt.at(0, j + dd);
                const float* dul = dg.u.data() + dg.at(dl, j + du);
                const float* dur = dg.u.data() + dg.at(dr, j + du);
                const float* ddl = dg.u.data() + dg.at(dl, j + dd);
                const float* ddr = dg.u.data() + dg.at(dr, j + dd);
                const float* eul = dg.v.data() + dg.at(dl, j + du);
                const float* eur = dg.v.data() + dg.at(dr, j + du);
                const float* edl = dg.v.data() + dg.at(dl, j + dd);
                const float* edr = dg.v.data() + dg.at(dr, j + dd);
#if defined(__clang__)
#pragma clang loop vectorize(assume_safety)
#elif defined(__GNUC__)
#pragma GCC ivdep
#endif
                for (int i = 0; i < n; ++i) {
                    const float au = (hul[i] + hur[i] + vuu[i] + vud[i]) * (1.0f / 6.0f) +
                                     (dul[i] + dur[i] + ddl[i] + ddr[i]) * (1.0f / 12.0f);
                    const float av = (hvl[i] + hvr[i] + vvu[i] + vvd[i]) * (1.0f / 6.0f) +
                                     (eul[i] + eur[i] + edl[i] + edr[i]) * (1.0f / 12.0f);
                    const float k = (ix[i] * au + iy[i] * av + c[i]) * inv[i];
                    u[i] += omega * (au - ix[i] * k - u[i]);
                    v[i] += omega * (av - iy[i] * k - v[i]);
                }
            }
        },
        grain);
}

}  // namespace

FlowField horn_schunck(const GrayImage& I, const GrayImage& J, const HornSchunckConfig& cfg) {
    check_pair(I, J, "horn_schunck");
    if (cfg.levels < 1 || cfg.warps < 1 || cfg.iterations < 1 || !(cfg.alpha > 0.0f))
        throw std::invalid_argument(
            "horn_schunck: levels, warps and iterations must be >= 1 and alpha > 0, got alpha " +
            std::to_string(cfg.alpha));
    if (!(cfg.omega > 0.0f && cfg.omega < 2.0f))
        throw std::invalid_argument("horn_schunck: omega must be in (0, 2), got " +
                                    std::to_string(cfg.omega));
    const Pyramid pI(I, cfg.levels, kMinLevelSize), pJ(J, pI.levels(), kMinLevelSize);
    const float alpha2 = cfg.alpha * cfg.alpha;
    FlowField d, coarse;
    GrayImage ix, iy, jx, jy;
    ColourPlanes P;
    P.reset(I.width, I.height);  // allocate once, at the finest size
    const size_t n = I.size();
    reserve(d, n), reserve(coarse, n), reserve(ix, n), reserve(iy, n), reserve(jx, n);
    reserve(jy, n);
    for (int l = pI.levels() - 1; l >= 0; --l) {
        const GrayImage& Il = pI[l];
        const GrayImage& Jl = pJ[l];
        const int w = Il.width, h = Il.height;
        start_level(d, coarse, w, h);
        P.reset(w, h);
        P.scatter(d);
        scharr_gradient(Il, ix, iy);
        scharr_gradient(Jl, jx, jy);
        for (int warp = 0; warp < cfg.warps; ++warp) {
            // Linearise J(x + d) ≈ J(x + d0) + ∇J (d - d0) around the current flow d0: per pixel
            // (Ix, Iy, c = It - ∇I · d0, 1 / (α² + Ix² + Iy²)).
            parallel_rows(h, [&](int y0, int y1) {
                for (int y = y0; y < y1; ++y)
                    for (int x = 0; x < w; ++x) {
                        auto& p = P.planes[(x & 1) + 2 * (y & 1)];
                        const size_t k = p.at(x >> 1, y >> 1);
                        const V2 d0(p.u[k], p.v[k]);
                        const float qx = x + d0.x(), qy = y + d0.y();
                        if (!(qx >= 0 && qy >= 0 && qx <= w - 1 && qy <= h - 1)) {
                            // Out of J: no data term, the smoothness alone fills it in.
                            p.ix[k] = p.iy[k] = p.c[k] = 0.0f;
                            p.inv[k] = 1.0f / alpha2;
                            continue;
                        }
                        const float gx = 0.5f * (ix(x, y) + bilinear_clamped(jx, qx, qy));
                        const float gy = 0.5f * (iy(x, y) + bilinear_clamped(jy, qx, qy));
                        const float It = bilinear_clamped(Jl, qx, qy) - Il(x, y);
                        p.ix[k] = gx, p.iy[k] = gy;
                        p.c[k] = It - gx * d0.x() - gy * d0.y();
                        p.inv[k] = 1.0f / (alpha2 + gx * gx + gy * gy);
                    }
            });
            // The classic update solves each pixel's 2x2 system given its neighbours; applied in
            // place (Gauss-Seidel) with over-relaxation it converges in O(n) sweeps instead of
            // Jacobi's O(n²) (n: the extent of a textureless region the prior must fill). One
            // colour class at a time: its pixels are independent (a lexicographic sweep has a
            // serial dependency and measured 5x slower), and the result does not depend on the
            // thread count.
            const int grain = std::max(4, 16384 / w);  // rows of ~8k pixels per task
            for (int it = 0; it < cfg.iterations; ++it)
                for (int colour = 0; colour < 4; ++colour) {
                    P.refresh_pads();
                    relax_colour(P, colour, cfg.omega, grain);
                }
        }
        P.gather(d);
    }
    return d;
}

}  // namespace vscan::icp
