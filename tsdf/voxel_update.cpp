// Phase 2 of Volume::integrate: the update of one 8^3 leaf by one frame. update_leaf_scalar is
// the reference; update_leaf_avx2 runs each row of 8 voxels as one vector and gives the same bits.
#include "tsdf/voxel_update.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>

#include "tsdf/sampling.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define VSCAN_TSDF_AVX2 1  // the AVX2 voxel update, chosen at run time (update_leaf)
#include <immintrin.h>
#else
#define VSCAN_TSDF_AVX2 0
#endif

namespace vscan::tsdf {
namespace {

/// Depth at the sub-pixel position (fu, fv) whose nearest pixel is (u, v): bilinear where the
/// four pixels around it are valid and within max_jump of each other, else the nearest pixel's.
/// Bilinear depth removes the staircase that nearest-pixel lookup leaves in the distance field on
/// slanted surfaces (single view of a sphere: normal error 0.9 -> 0.1 degrees median); the jump
/// test keeps depth edges from being blended into phantom surfaces.
float interpolate_depth(const DepthImage& depth, float fu, float fv, int u, int v, float max_jump) {
    const int u0 = std::clamp(ifloor(fu), 0, depth.width - 2);
    const int v0 = std::clamp(ifloor(fv), 0, depth.height - 2);
    const float* r0 = depth.row(v0) + u0;
    const float* r1 = depth.row(v0 + 1) + u0;
    const float d00 = r0[0], d10 = r0[1], d01 = r1[0], d11 = r1[1];
    const float lo = std::min(std::min(d00, d10), std::min(d01, d11));
    const float hi = std::max(std::max(d00, d10), std::max(d01, d11));
    if (!(lo > 0) || !(hi - lo <= max_jump)) return depth(u, v);  // also catches NaN
    const float a = std::clamp(fu - float(u0), 0.0f, 1.0f),
                b = std::clamp(fv - float(v0), 0.0f, 1.0f);
    return (d00 + (d10 - d00) * a) * (1.0f - b) + (d01 + (d11 - d01) * a) * b;
}

/// What the scalar and the AVX2 voxel update of one leaf share: the leaf's first voxel centre
/// and axis steps in the camera frame, the thresholds and the leaf's buffers. Both loops read
/// the same values, so that they compute the same floats.
struct LeafUpdate {
    Eigen::Vector3f p0, ax, ay, az;  // camera frame, metres
    float trunc = 0, max_jump = 0, occluded = 0, eps = 0, falloff = 0, max_weight = 0;
    float color_band = 0;  // metres: |sdf| up to which the colour is updated
    float u_max = 0, v_max = 0;
    float* tv = nullptr;
    float* wv = nullptr;
    int32_t* cv = nullptr;  // packed colour (tsdf/color.hpp); null without a colour image
};

LeafUpdate prepare_leaf(const LeafTriple& leaf, const FrameData& f, const VolumeConfig& cfg) {
    LeafUpdate L;
    const openvdb::Coord o = leaf.tsdf->origin();
    const float vs = cfg.voxel_size;
    const Eigen::Matrix3f& R_cw = f.R_cw;
    L.p0 = R_cw * (Eigen::Vector3f(float(o.x()), float(o.y()), float(o.z())) * vs) + f.t_cw;
    L.ax = R_cw.col(0) * vs;
    L.ay = R_cw.col(1) * vs;
    L.az = R_cw.col(2) * vs;
    L.trunc = cfg.truncation;
    L.max_jump = 0.5f * L.trunc;
    // Voxels with sdf < -trunc - max_jump at their nearest pixel are skipped (occluded).
    L.occluded = -L.trunc - L.max_jump;
    // Weight falloff behind the surface (Bylow et al., RSS 2013, linear weight): 1 up to one voxel
    // behind, then linear to 0 at -trunc. Projective distances behind a convex surface seen at
    // a slant are too long, and only the inside voxels get them: down-weighting them removes
    // the outward bias of the zero crossing.
    L.eps = cfg.voxel_size;
    L.falloff = cfg.weight_falloff ? 1.0f / (L.trunc - L.eps) : 0.0f;
    L.max_weight = cfg.max_weight;
    L.color_band = cfg.color_band * vs;
    L.u_max = float(f.depth->width) - 0.5f;
    L.v_max = float(f.depth->height) - 0.5f;
    L.tv = leaf.tsdf->buffer().data();
    L.wv = leaf.weight->buffer().data();
    L.cv = f.color->empty() ? nullptr : leaf.color->buffer().data();
    return L;
}

/// Marks the voxels of one x slice (one 64-bit mask word) observed, in all three grids.
void set_active(const LeafTriple& leaf, int x, uint64_t updated) {
    if (!updated) return;
    leaf.tsdf->getValueMask().template getWord<uint64_t>(openvdb::Index(x)) |= updated;
    leaf.weight->getValueMask().template getWord<uint64_t>(openvdb::Index(x)) |= updated;
    leaf.color->getValueMask().template getWord<uint64_t>(openvdb::Index(x)) |= updated;
}

/// Phase 2 for one leaf: every voxel centre is projected into the depth image and fused with the
/// projective distance sdf = d - z (KinectFusion Eq. 6-7 with the distance along the optical
/// axis), truncated to +trunc in front and skipped beyond -trunc behind (occluded). Running
/// weighted average with weight 1 per measurement, capped at max_weight (Eq. 11-12). Colour comes
/// from the nearest pixel. The reference for update_leaf_avx2, which must give the same bits.
void update_leaf_scalar(const LeafTriple& leaf, const FrameData& f, const VolumeConfig& cfg) {
    const LeafUpdate L = prepare_leaf(leaf, f, cfg);
    const float fx = f.fx, fy = f.fy, cx = f.cx, cy = f.cy;
    const float trunc = L.trunc, max_jump = L.max_jump, occluded = L.occluded, eps = L.eps;
    const DepthImage& depth = *f.depth;
    const float* raw = depth.data.data();
    const int width = depth.width;
    const float u_max = L.u_max, v_max = L.v_max;
    float* tv = L.tv;
    float* wv = L.wv;
    int32_t* cv = L.cv;
    for (int x = 0; x < kLeafDim; ++x) {
        // The 64 voxels of one x make one mask word: their active bits are set in one go.
        uint64_t updated = 0;
        for (int y = 0; y < kLeafDim; ++y) {
            const Eigen::Vector3f p_row = L.p0 + L.ax * float(x) + L.ay * float(y);
            const int base = (x << 6) | (y << 3);
            // Project the row's 8 voxel centres first: plain arithmetic the compiler can
            // vectorise, separate from the gathers and branches of the update.
            float pz[kLeafDim], pu[kLeafDim], pv[kLeafDim];
            for (int z = 0; z < kLeafDim; ++z) {
                const float px = p_row.x() + L.az.x() * float(z),
                            py = p_row.y() + L.az.y() * float(z);
                pz[z] = p_row.z() + L.az.z() * float(z);
                const float inv_z = 1.0f / pz[z];
                pu[z] = fx * px * inv_z + cx;
                pv[z] = fy * py * inv_z + cy;
            }
            for (int z = 0; z < kLeafDim; ++z) {
                const float fu = pu[z], fv = pv[z];
                if (!(pz[z] > 0 && fu >= -0.5f && fu < u_max && fv >= -0.5f && fv < v_max))
                    continue;
                const int u = int(fu + 0.5f), v = int(fv + 0.5f);
                const size_t pixel = size_t(v) * size_t(width) + size_t(u);
                const float d_nearest = raw[pixel];
                if (!depth_in_range(d_nearest, cfg)) continue;
                float sdf = d_nearest - pz[z];
                if (sdf < occluded) continue;
                // Bilinear depth differs from the nearest pixel's by at most max_jump: only
                // inside the band does it change the update.
                if (sdf <= trunc + max_jump) {
                    sdf = interpolate_depth(depth, fu, fv, u, v, max_jump) - pz[z];
                    if (sdf < -trunc) continue;
                }
                const float obs = std::min(sdf, trunc);
                const int n = base | z;
                const float wm = sdf >= -eps ? 1.0f : 1.0f - (-eps - sdf) * L.falloff;
                if (!(wm > 0)) continue;
                const float w = wv[n], w_new = w + wm, inv = 1.0f / w_new;
                tv[n] = (tv[n] * w + obs * wm) * inv;
                if (cv && (std::abs(sdf) <= L.color_band || w == 0)) {
                    const Rgb8& c = f.color->data[pixel];
                    float fused[3];
                    for (int k = 0; k < 3; ++k) {
                        fused[k] = (color_channel(cv[n], k) * w + float(c[k]) * wm) * inv;
                    }
                    cv[n] = pack_color(fused[0], fused[1], fused[2]);
                }
                wv[n] = std::min(w_new, L.max_weight);
                updated |= uint64_t(1) << (n & 63);
            }
        }
        set_active(leaf, x, updated);
    }
}

#if VSCAN_TSDF_AVX2
// The AVX2 voxel update: one row of 8 voxels along z (contiguous in the leaf) per 8-lane vector.
// It repeats update_leaf_scalar's float operations in the same order (no FMA: target "avx2"
// only, and tsdf/CMakeLists.txt sets -ffp-contract=off), so the grids come out bit for bit the
// same; a lane that the scalar loop would `continue` on is cleared from the lane mask instead.

/// std::min(a, b) is (b < a) ? b : a and vminps(x, y) is (x < y) ? x : y: with the operands
/// swapped they agree on NaN and on signed zeros too. The same holds for max.
__attribute__((target("avx2"))) inline __m256 std_min(__m256 a, __m256 b) {
    return _mm256_min_ps(b, a);
}
__attribute__((target("avx2"))) inline __m256 std_max(__m256 a, __m256 b) {
    return _mm256_max_ps(b, a);
}
/// std::clamp(t, 0.0f, 1.0f): t < 0 ? 0 : (1 < t ? 1 : t).
__attribute__((target("avx2"))) inline __m256 clamp01(__m256 t) {
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
    const __m256 upper = _mm256_blendv_ps(t, one, _mm256_cmp_ps(one, t, _CMP_LT_OQ));
    return _mm256_blendv_ps(upper, zero, _mm256_cmp_ps(t, zero, _CMP_LT_OQ));
}
/// ifloor (sampling.hpp): int(x) - int(x < float(int(x))).
__attribute__((target("avx2"))) inline __m256i ifloor8(__m256 x) {
    const __m256i i = _mm256_cvttps_epi32(x);
    const __m256 below = _mm256_cmp_ps(x, _mm256_cvtepi32_ps(i), _CMP_LT_OQ);
    return _mm256_add_epi32(i, _mm256_castps_si256(below));  // all-ones is -1
}
__attribute__((target("avx2"))) inline __m256 gather(const float* base, __m256i index,
                                                     __m256 mask) {
    return _mm256_mask_i32gather_ps(_mm256_setzero_ps(), base, index, mask, 4);
}

/// One colour channel of update_colour8: the channel's code in each lane's packed `old` and
/// its byte of the lane's pixel, fused as the scalar loop does and rounded as
/// color_channel_code does (min(max(int(4 c + 0.5), 0), 1020)). Lanes that are not live
/// compute garbage too; the caller keeps their old code.
template <int Channel>
__attribute__((target("avx2"))) inline __m256i fuse_channel(__m256i old, __m256i bytes, __m256 w,
                                                            __m256 wm, __m256 inv) {
    const __m256 previous =
        _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32(old, 10 * Channel),
                                                          _mm256_set1_epi32(1023))),
                      _mm256_set1_ps(1.0f / kColorSteps));
    const __m256 value = _mm256_cvtepi32_ps(
        _mm256_and_si256(_mm256_srli_epi32(bytes, 8 * Channel), _mm256_set1_epi32(0xff)));
    const __m256 fused =
        _mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(previous, w), _mm256_mul_ps(value, wm)), inv);
    const __m256i code = _mm256_cvttps_epi32(
        _mm256_add_ps(_mm256_mul_ps(fused, _mm256_set1_ps(kColorSteps)), _mm256_set1_ps(0.5f)));
    return _mm256_min_epi32(_mm256_max_epi32(code, _mm256_setzero_si256()),
                            _mm256_set1_epi32(kColorMax));
}

/// The colour update of one row of 8 packed colours: each channel gets the scalar loop's
/// (c * w + rgb * wm) * inv, and the lanes that are not live keep their code.
__attribute__((target("avx2"))) inline void update_colour8(int32_t* row, const uint8_t* rgb,
                                                           __m256i pixel, __m256 live, __m256 w,
                                                           __m256 wm, __m256 inv) {
    static_assert(sizeof(Rgb8) == 3);
    const __m256i old = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row));
    // The 3 bytes of pixel p, read as 4 bytes ending at byte 3p + 2 (starting at 0 for p = 0),
    // so that no read passes either end of the image.
    const __m256i at = _mm256_add_epi32(_mm256_add_epi32(pixel, pixel), pixel);
    const __m256i from =
        _mm256_max_epi32(_mm256_sub_epi32(at, _mm256_set1_epi32(1)), _mm256_setzero_si256());
    const __m256i bytes = _mm256_srlv_epi32(
        _mm256_mask_i32gather_epi32(_mm256_setzero_si256(), reinterpret_cast<const int*>(rgb), from,
                                    _mm256_castps_si256(live), 1),
        _mm256_slli_epi32(_mm256_sub_epi32(at, from), 3));
    const __m256i packed = _mm256_or_si256(
        _mm256_or_si256(fuse_channel<0>(old, bytes, w, wm, inv),
                        _mm256_slli_epi32(fuse_channel<1>(old, bytes, w, wm, inv), 10)),
        _mm256_slli_epi32(fuse_channel<2>(old, bytes, w, wm, inv), 20));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(row),
                        _mm256_blendv_epi8(old, packed, _mm256_castps_si256(live)));
}

__attribute__((target("avx2"))) void update_leaf_avx2(const LeafTriple& leaf, const FrameData& f,
                                                      const VolumeConfig& cfg) {
    const LeafUpdate L = prepare_leaf(leaf, f, cfg);
    const DepthImage& depth = *f.depth;
    const float* raw = depth.data.data();
    const int width = depth.width;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f),
                 half = _mm256_set1_ps(0.5f), minus_half = _mm256_set1_ps(-0.5f);
    const __m256 zs = _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256 az_x = _mm256_set1_ps(L.az.x()), az_y = _mm256_set1_ps(L.az.y()),
                 az_z = _mm256_set1_ps(L.az.z());
    const __m256 fx = _mm256_set1_ps(f.fx), fy = _mm256_set1_ps(f.fy), cx = _mm256_set1_ps(f.cx),
                 cy = _mm256_set1_ps(f.cy);
    const __m256 u_max = _mm256_set1_ps(L.u_max), v_max = _mm256_set1_ps(L.v_max);
    const __m256 min_depth = _mm256_set1_ps(cfg.min_depth),
                 max_depth = _mm256_set1_ps(cfg.max_depth);
    const __m256 trunc = _mm256_set1_ps(L.trunc), minus_trunc = _mm256_set1_ps(-L.trunc),
                 band_end = _mm256_set1_ps(L.trunc + L.max_jump),
                 max_jump = _mm256_set1_ps(L.max_jump), occluded = _mm256_set1_ps(L.occluded),
                 minus_eps = _mm256_set1_ps(-L.eps), falloff = _mm256_set1_ps(L.falloff),
                 max_weight = _mm256_set1_ps(L.max_weight),
                 color_band = _mm256_set1_ps(L.color_band);
    const __m256i width_i = _mm256_set1_epi32(width), zero_i = _mm256_setzero_si256(),
                  u0_max = _mm256_set1_epi32(width - 2),
                  v0_max = _mm256_set1_epi32(depth.height - 2);
    const uint8_t* rgb = L.cv ? f.color->data.data()->data() : nullptr;
    const float* raw_below = raw + width;
    for (int x = 0; x < kLeafDim; ++x) {
        uint64_t updated = 0;
        for (int y = 0; y < kLeafDim; ++y) {
            const Eigen::Vector3f p_row = L.p0 + L.ax * float(x) + L.ay * float(y);
            const __m256 px = _mm256_add_ps(_mm256_set1_ps(p_row.x()), _mm256_mul_ps(az_x, zs));
            const __m256 py = _mm256_add_ps(_mm256_set1_ps(p_row.y()), _mm256_mul_ps(az_y, zs));
            const __m256 pz = _mm256_add_ps(_mm256_set1_ps(p_row.z()), _mm256_mul_ps(az_z, zs));
            const __m256 inv_z = _mm256_div_ps(one, pz);
            const __m256 fu = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(fx, px), inv_z), cx);
            const __m256 fv = _mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(fy, py), inv_z), cy);
            // Ordered compares are false on NaN, as the scalar test's are.
            __m256 live = _mm256_and_ps(
                _mm256_and_ps(_mm256_cmp_ps(pz, zero, _CMP_GT_OQ),
                              _mm256_cmp_ps(fu, minus_half, _CMP_GE_OQ)),
                _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(fu, u_max, _CMP_LT_OQ),
                                            _mm256_cmp_ps(fv, minus_half, _CMP_GE_OQ)),
                              _mm256_cmp_ps(fv, v_max, _CMP_LT_OQ)));
            if (_mm256_movemask_ps(live) == 0) continue;
            // Live lanes have fu + 0.5 >= 0: truncation is the scalar int().
            const __m256i u = _mm256_cvttps_epi32(_mm256_add_ps(fu, half));
            const __m256i v = _mm256_cvttps_epi32(_mm256_add_ps(fv, half));
            const __m256i pixel = _mm256_add_epi32(_mm256_mullo_epi32(v, width_i), u);
            const __m256 d_nearest = gather(raw, pixel, live);
            live =
                _mm256_and_ps(live, _mm256_and_ps(_mm256_cmp_ps(d_nearest, min_depth, _CMP_GE_OQ),
                                                  _mm256_cmp_ps(d_nearest, max_depth, _CMP_LE_OQ)));
            __m256 sdf = _mm256_sub_ps(d_nearest, pz);
            live = _mm256_and_ps(live, _mm256_cmp_ps(sdf, occluded, _CMP_NLT_UQ));
            if (_mm256_movemask_ps(live) == 0) continue;
            const __m256 band = _mm256_and_ps(live, _mm256_cmp_ps(sdf, band_end, _CMP_LE_OQ));
            if (_mm256_movemask_ps(band) != 0) {
                // interpolate_depth on the band's lanes.
                const __m256i u0 = _mm256_min_epi32(_mm256_max_epi32(ifloor8(fu), zero_i), u0_max);
                const __m256i v0 = _mm256_min_epi32(_mm256_max_epi32(ifloor8(fv), zero_i), v0_max);
                const __m256i i00 = _mm256_add_epi32(_mm256_mullo_epi32(v0, width_i), u0);
                // The clamp keeps every lane's 2 x 2 pixels inside the image, so the gathers
                // need no mask; each reads a pixel and its right neighbour as one 64-bit pair,
                // lanes in the order 0 1 4 5 | 2 3 6 7 that the pair shuffles put back in place.
                const __m256i pairs =
                    _mm256_permutevar8x32_epi32(i00, _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7));
                const __m128i pa = _mm256_castsi256_si128(pairs),
                              pb = _mm256_extracti128_si256(pairs, 1);
                const auto* row0 = reinterpret_cast<const long long*>(raw);
                const auto* row1 = reinterpret_cast<const long long*>(raw_below);
                const __m256 ta = _mm256_castsi256_ps(_mm256_i32gather_epi64(row0, pa, 4)),
                             tb = _mm256_castsi256_ps(_mm256_i32gather_epi64(row0, pb, 4)),
                             ba = _mm256_castsi256_ps(_mm256_i32gather_epi64(row1, pa, 4)),
                             bb = _mm256_castsi256_ps(_mm256_i32gather_epi64(row1, pb, 4));
                const __m256 d00 = _mm256_shuffle_ps(ta, tb, _MM_SHUFFLE(2, 0, 2, 0)),
                             d10 = _mm256_shuffle_ps(ta, tb, _MM_SHUFFLE(3, 1, 3, 1)),
                             d01 = _mm256_shuffle_ps(ba, bb, _MM_SHUFFLE(2, 0, 2, 0)),
                             d11 = _mm256_shuffle_ps(ba, bb, _MM_SHUFFLE(3, 1, 3, 1));
                const __m256 lo = std_min(std_min(d00, d10), std_min(d01, d11));
                const __m256 hi = std_max(std_max(d00, d10), std_max(d01, d11));
                const __m256 smooth =
                    _mm256_and_ps(_mm256_cmp_ps(lo, zero, _CMP_GT_OQ),
                                  _mm256_cmp_ps(_mm256_sub_ps(hi, lo), max_jump, _CMP_LE_OQ));
                const __m256 a = clamp01(_mm256_sub_ps(fu, _mm256_cvtepi32_ps(u0)));
                const __m256 b = clamp01(_mm256_sub_ps(fv, _mm256_cvtepi32_ps(v0)));
                const __m256 top = _mm256_add_ps(d00, _mm256_mul_ps(_mm256_sub_ps(d10, d00), a));
                const __m256 bottom = _mm256_add_ps(d01, _mm256_mul_ps(_mm256_sub_ps(d11, d01), a));
                const __m256 bilinear = _mm256_add_ps(_mm256_mul_ps(top, _mm256_sub_ps(one, b)),
                                                      _mm256_mul_ps(bottom, b));
                const __m256 sdf_band =
                    _mm256_sub_ps(_mm256_blendv_ps(d_nearest, bilinear, smooth), pz);
                sdf = _mm256_blendv_ps(sdf, sdf_band, band);
                live = _mm256_andnot_ps(
                    _mm256_and_ps(band, _mm256_cmp_ps(sdf_band, minus_trunc, _CMP_LT_OQ)), live);
            }
            const __m256 obs = std_min(sdf, trunc);
            const __m256 wm = _mm256_blendv_ps(
                _mm256_sub_ps(one, _mm256_mul_ps(_mm256_sub_ps(minus_eps, sdf), falloff)), one,
                _mm256_cmp_ps(sdf, minus_eps, _CMP_GE_OQ));
            live = _mm256_and_ps(live, _mm256_cmp_ps(wm, zero, _CMP_GT_OQ));
            const int lanes = _mm256_movemask_ps(live);
            if (lanes == 0) continue;
            // Lanes outside `live` compute garbage (no trap: FP exceptions are masked) and keep
            // their old values through the blends.
            const int base = (x << 6) | (y << 3);
            const __m256 w = _mm256_loadu_ps(L.wv + base), t = _mm256_loadu_ps(L.tv + base);
            const __m256 w_new = _mm256_add_ps(w, wm), inv = _mm256_div_ps(one, w_new);
            const __m256 t_new =
                _mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(t, w), _mm256_mul_ps(obs, wm)), inv);
            _mm256_storeu_ps(L.tv + base, _mm256_blendv_ps(t, t_new, live));
            _mm256_storeu_ps(L.wv + base, _mm256_blendv_ps(w, std_min(w_new, max_weight), live));
            if (L.cv) {
                // As the scalar loop: within the colour band, or the voxel's first observation.
                const __m256 near =
                    _mm256_or_ps(_mm256_cmp_ps(_mm256_andnot_ps(_mm256_set1_ps(-0.0f), sdf),
                                               color_band, _CMP_LE_OQ),
                                 _mm256_cmp_ps(w, zero, _CMP_EQ_OQ));
                update_colour8(L.cv + base, rgb, pixel, _mm256_and_ps(live, near), w, wm, inv);
            }
            updated |= uint64_t(lanes) << (y << 3);
        }
        set_active(leaf, x, updated);
    }
}
#endif

}  // namespace

bool use_avx2(const VolumeConfig& cfg, const DepthImage& d) {
    return cfg.vectorised && avx2_update_available() && d.width >= 2 && d.height >= 2 &&
           size_t(d.width) * size_t(d.height) < size_t(INT_MAX) - size_t(d.width);
}

void update_leaf(const LeafTriple& leaf, const FrameData& f, const VolumeConfig& cfg, bool avx2) {
#if VSCAN_TSDF_AVX2
    if (avx2) {
        update_leaf_avx2(leaf, f, cfg);
        return;
    }
#else
    (void)avx2;
#endif
    update_leaf_scalar(leaf, f, cfg);
}

bool avx2_update_available() {
#if VSCAN_TSDF_AVX2
    static const bool has_avx2 = __builtin_cpu_supports("avx2");
    return has_avx2;
#else
    return false;
#endif
}

}  // namespace vscan::tsdf
