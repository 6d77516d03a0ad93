#include "icp/projective.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "icp/bilinear.hpp"
#include "icp/kernels.hpp"
#include "icp/linear_system.hpp"
#include "icp/se3.hpp"
#include "icp/simd.hpp"

namespace vscan::icp {
namespace {

/// A rigid motion as 12 floats, for loops the compiler can vectorise.
struct Rigid {
    float r[9], t[3];
    explicit Rigid(const Eigen::Isometry3d& T) {
        for (int i = 0; i < 3; ++i) {
            for (int j = 0; j < 3; ++j) r[3 * i + j] = float(T.linear()(i, j));
            t[i] = float(T.translation()(i));
        }
    }
};

/// What one iteration's inner loop needs, precomputed in float once per iteration.
struct Association {
    Rigid world_source;     ///< source camera -> world (the current estimate)
    Rigid model_source;     ///< source camera -> model camera, for the projection
    Eigen::Vector3f pivot;  ///< world point the twist rotates about (the camera centre)
    float fx = 0, fy = 0, cx = 0, cy = 0;  ///< model camera
    int width = 0, height = 0;             ///< model image
    float max_distance_sq = 0;
    float min_normal_cos = 0;
    float huber_delta = 0;
    float color_huber_delta = 0;
    float noise_weighting = 0;        ///< exponent of sigma(1) / sigma(z) on the residual
    float model_z[4] = {0, 0, 0, 0};  ///< third row of T_model_world: z of a model point
    Eigen::Matrix3f R_world_model = Eigen::Matrix3f::Identity();  ///< model camera -> world
    /// Rolling shutter: per source row, the motion that moves its points to the middle row's
    /// camera (null: a global shutter).
    const std::vector<Rigid>* row_motion = nullptr;
};

Association make_association(const Eigen::Isometry3d& T_world_source, const ProjectiveModel& model,
                             const ProjectiveIcpConfig& config, const Eigen::Vector3d& pivot) {
    Association a{Rigid(T_world_source), Rigid(model.T_world_camera.inverse() * T_world_source),
                  pivot.cast<float>()};
    a.fx = float(model.K.fx);
    a.fy = float(model.K.fy);
    a.cx = float(model.K.cx);
    a.cy = float(model.K.cy);
    a.width = model.vertices->width;
    a.height = model.vertices->height;
    a.max_distance_sq = config.max_distance * config.max_distance;
    a.min_normal_cos = std::cos(config.max_normal_angle_deg * float(M_PI / 180.0));
    a.huber_delta = config.huber_delta;
    a.color_huber_delta = config.color_huber_delta;
    a.noise_weighting = config.noise_weighting;
    const Eigen::Matrix4d T_mw = model.T_world_camera.inverse().matrix();
    for (int k = 0; k < 4; ++k) a.model_z[k] = float(T_mw(2, k));
    a.R_world_model = model.T_world_camera.linear().cast<float>();
    return a;
}

/// Model intensity with its central-difference gradient, for bilinear lookups: NaN where the
/// model pixel or a neighbour the difference needs is empty.
struct IntensityModel {
    int width = 0, height = 0;
    std::vector<Eigen::Vector3f> igrad;  ///< (I, dI/du, dI/dv) per model pixel

    /// `I` with its central differences, and no sample at the model's depth discontinuities
    /// (see ProjectiveIcpConfig::color_discontinuity): a pixel whose world-frame vertex is
    /// further from a horizontal or vertical neighbour's than `fraction` of its range from
    /// `camera` is emptied after the differences are taken (so the bilinear lookups that touch it
    /// are refused). Emptying it before would empty its neighbours' gradients too: measured
    /// worse (synthetic default 2.6 -> 2.9 mm ATE). `fraction` 0: no mask.
    IntensityModel(const Image<float>& I, const PointMap& vertices, const Eigen::Vector3f& camera,
                   float fraction)
        : width(I.width), height(I.height) {
        igrad.assign(size_t(width) * size_t(height), invalid_point());
        const bool mask = fraction > 0 && vertices.width == width && vertices.height == height;
        const float f2 = fraction * fraction;
        const auto jump = [&](const Eigen::Vector3f& p, const Eigen::Vector3f& q) {
            // False where either is empty (NaN compares false).
            return (p - q).squaredNorm() > f2 * (p - camera).squaredNorm();
        };
        tbb::parallel_for(
            tbb::blocked_range<int>(1, std::max(1, height - 1), 16),
            [&](const tbb::blocked_range<int>& rows) {
                for (int v = rows.begin(); v != rows.end(); ++v) {
                    for (int u = 1; u + 1 < width; ++u) {
                        if (mask) {
                            const Eigen::Vector3f& p = vertices(u, v);
                            if (jump(p, vertices(u + 1, v)) || jump(p, vertices(u, v + 1)) ||
                                jump(vertices(u - 1, v), p) || jump(vertices(u, v - 1), p))
                                continue;  // stays empty
                        }
                        const float c = I(u, v);
                        const float gu = 0.5f * (I(u + 1, v) - I(u - 1, v));
                        const float gv = 0.5f * (I(u, v + 1) - I(u, v - 1));
                        igrad[size_t(v) * width + u] = {c, gu, gv};  // NaN spreads
                    }
                }
            });
    }

    /// Bilinear (I, Iu, Iv) at continuous pixel (x, y); false where any of the 4 is empty.
    bool sample(float x, float y, Eigen::Vector3f& out) const {
        // x, y >= 0 first (false on NaN): then int() is the floor, where std::floor without
        // SSE4.1 (the x86-64 baseline) is a branchy call.
        if (!(x >= 0.0f && y >= 0.0f)) return false;
        const int u0 = int(x), v0 = int(y);
        if (u0 + 1 >= width || v0 + 1 >= height) return false;
        const float a = x - float(u0), b = y - float(v0);
        const Eigen::Vector3f* p = igrad.data() + size_t(v0) * width + u0;
        out = bilinear_blend(p[0], p[1], p[width], p[width + 1], a, b);
        return out.allFinite();
    }
};

constexpr int kChunk = 256;  // source pixels per block
using Accumulator = RowAccumulator<6, kChunk>;

/// The two terms' normal equations, kept apart so that their balance can be set from their
/// own residuals once the pass is done (see align_projective).
struct Systems {
    LinearSystem6 geometric;
    LinearSystem6 photometric;  ///< against the model's colour
    LinearSystem6 frame;        ///< against the previous frame's intensity
    Systems& operator+=(const Systems& o) {
        geometric += o.geometric;
        photometric += o.photometric;
        frame += o.frame;
        return *this;
    }
};

/// One block of source pixels in structure of arrays (SSE2 has no shuffle for the stride-3
/// loads of Vector3f), ~16 KB on the stack.
struct Block {
    float p[3][kChunk], ns[3][kChunk];  ///< source vertex and normal, camera frame
    float pw[3][kChunk];                ///< p in the world frame
    float q[3][kChunk], n[3][kChunk];   ///< model vertex and normal at the projection
    float pm[3][kChunk];                ///< p in the model camera frame
    float mu[kChunk], mv[kChunk];       ///< continuous model pixel of p
    int index[kChunk];                  ///< model pixel, -1 outside the model image
    float r[kChunk];                    ///< residual where an inlier, else 0
    int inlier[kChunk];
};

/// Pass A: p_m = T_model_source p, (u, v) = round(project(p_m)) -> model pixel index (-1 when
/// outside; NaN vertices fail every comparison), p_w = T_world_source p. Branch-free.
void project_block(const Association& a, int m, Block& __restrict b) {
    const Rigid ws = a.world_source;  // copies: no aliasing with the stores below
    const Rigid ms = a.model_source;
    const float fx = a.fx, fy = a.fy, cx = a.cx, cy = a.cy;
    const float u_max = float(a.width) - 0.5f, v_max = float(a.height) - 0.5f;
    const float width = float(a.width);
    for (int k = 0; k < m; ++k) {
        const float px = b.p[0][k], py = b.p[1][k], pz = b.p[2][k];
        const float mx = ms.r[0] * px + ms.r[1] * py + ms.r[2] * pz + ms.t[0];
        const float my = ms.r[3] * px + ms.r[4] * py + ms.r[5] * pz + ms.t[1];
        const float mz = ms.r[6] * px + ms.r[7] * py + ms.r[8] * pz + ms.t[2];
        const float inv_z = 1.0f / mz;
        const float x = fx * mx * inv_z + cx, y = fy * my * inv_z + cy;
        // Non-short-circuit &: no branches, so the loop vectorises.
        const bool inside = (mz > 0.0f) & (x >= -0.5f) & (x < u_max) & (y >= -0.5f) & (y < v_max);
        const float xs = inside ? x : 0.0f, ys = inside ? y : 0.0f;  // in range for int()
        b.pm[0][k] = mx;
        b.pm[1][k] = my;
        b.pm[2][k] = mz;
        b.mu[k] = xs;
        b.mv[k] = ys;
        const float flat = float(int(ys + 0.5f)) * width + float(int(xs + 0.5f));  // < 2^24
        b.index[k] = inside ? int(flat) : -1;
        b.pw[0][k] = ws.r[0] * px + ws.r[1] * py + ws.r[2] * pz + ws.t[0];
        b.pw[1][k] = ws.r[3] * px + ws.r[4] * py + ws.r[5] * pz + ws.t[1];
        b.pw[2][k] = ws.r[6] * px + ws.r[7] * py + ws.r[8] * pz + ws.t[2];
    }
}

/// Pass C: gates |p_w - q| < max_distance, angle(R n_src, n) < max_angle (when normal_gate);
/// residual r = n . (p_w - q); Jacobian for T <- exp(xi) T about the pivot c:
/// dr/dxi = [ ((p_w - c) x n)^T, n^T ]; Huber weight w; rows sqrt(w) [J r] into X, zeros where
/// rejected. Branch-free.
VSCAN_SIMD_CLONES void residual_block(const Association& a, int m, bool normal_gate,
                                      Block& __restrict b, Accumulator::Buffer& __restrict X) {
    const Rigid ws = a.world_source;  // copies: no aliasing with the stores below
    const float pivot_x = a.pivot.x(), pivot_y = a.pivot.y(), pivot_z = a.pivot.z();
    const float max_d2 = a.max_distance_sq, min_cos = a.min_normal_cos, delta = a.huber_delta;
    const bool no_gate = !normal_gate;  // then ns is 0 and only the distance gate counts
    const float noise = a.noise_weighting;
    constexpr float kSigma1 = 0.0012f + 0.0019f * 0.6f * 0.6f;  // sigma(1 m)
    const float zr0 = a.model_z[0], zr1 = a.model_z[1], zr2 = a.model_z[2], zr3 = a.model_z[3];
    float *x0 = X.col(0).data(), *x1 = X.col(1).data(), *x2 = X.col(2).data(),
          *x3 = X.col(3).data(), *x4 = X.col(4).data(), *x5 = X.col(5).data(),
          *x6 = X.col(6).data();
    for (int k = 0; k < m; ++k) {
        const float nx = b.n[0][k], ny = b.n[1][k], nz = b.n[2][k];
        const float dx = b.pw[0][k] - b.q[0][k], dy = b.pw[1][k] - b.q[1][k],
                    dz = b.pw[2][k] - b.q[2][k];
        const float sx = b.ns[0][k], sy = b.ns[1][k], sz = b.ns[2][k];
        const float rx = ws.r[0] * sx + ws.r[1] * sy + ws.r[2] * sz;
        const float ry = ws.r[3] * sx + ws.r[4] * sy + ws.r[5] * sz;
        const float rz = ws.r[6] * sx + ws.r[7] * sy + ws.r[8] * sz;
        const bool ok = (dx * dx + dy * dy + dz * dz <= max_d2) &
                        (no_gate | (rx * nx + ry * ny + rz * nz >= min_cos));
        const float r0 = nx * dx + ny * dy + nz * dz;
        // Noise weighting: r and its Jacobian scaled by c = (sigma(1) / sigma(z))^noise, z the
        // depth of the model point (the fused, denoised surface): the measured depth itself
        // would correlate the weight with the noise and bias the estimate towards the camera.
        const float zq = zr0 * b.q[0][k] + zr1 * b.q[1][k] + zr2 * b.q[2][k] + zr3;
        const float zs = zq - 0.4f;
        const float ratio = kSigma1 / (0.0012f + 0.0019f * zs * zs);
        const float c = noise == 0.0f ? 1.0f : noise == 1.0f ? ratio : std::pow(ratio, noise);
        const float r = c * r0;
        const float ax = b.pw[0][k] - pivot_x, ay = b.pw[1][k] - pivot_y, az = b.pw[2][k] - pivot_z;
        const float s = ok ? c * std::sqrt(RobustKernel::huber_weight(r, delta)) : 0.0f;
        // Selects, not products: a rejected row may hold NaN, and 0 * NaN is NaN.
        x0[k] = ok ? s * (ay * nz - az * ny) : 0.0f;
        x1[k] = ok ? s * (az * nx - ax * nz) : 0.0f;
        x2[k] = ok ? s * (ax * ny - ay * nx) : 0.0f;
        x3[k] = ok ? s * nx : 0.0f;
        x4[k] = ok ? s * ny : 0.0f;
        x5[k] = ok ? s * nz : 0.0f;
        x6[k] = ok ? s * r0 : 0.0f;
        b.r[k] = ok ? r0 : 0.0f;
        b.inlier[k] = ok ? 1 : 0;
    }
}

/// Pass D of the photometric rows: for each geometric inlier of a block, the model's bilinear
/// (I, dI/du, dI/dv) at its continuous model pixel and the source intensity, gathered once (the
/// one random access) so that the rows' arithmetic is a plain loop (photometric_rows). ok is 0
/// where there is no row: not an inlier, no source intensity, or a model pixel without one.
struct IntensitySamples {
    float i[kChunk], iu[kChunk], iv[kChunk], is[kChunk];
    int ok[kChunk];
};

int gather_intensity(int m, const float* source_intensity, const IntensityModel& model,
                     const Block& b, IntensitySamples& s) {
    int count = 0;
    for (int k = 0; k < m; ++k) {
        Eigen::Vector3f igrad = Eigen::Vector3f::Zero();
        const float is = source_intensity[k];
        const bool ok = b.inlier[k] && std::isfinite(is) && model.sample(b.mu[k], b.mv[k], igrad);
        s.ok[k] = ok ? 1 : 0;
        s.i[k] = ok ? igrad[0] : 0.0f;
        s.iu[k] = ok ? igrad[1] : 0.0f;
        s.iv[k] = ok ? igrad[2] : 0.0f;
        s.is[k] = ok ? is : 0.0f;
        count += ok ? 1 : 0;
    }
    return count;
}

/// Photometric rows for the geometric inliers of a block (see align_projective): r = I_model(x)
/// - I_source(p) at the continuous model pixel x of p, Jacobian [((p_w - c) x g)^T, g^T] with
/// g = R_world_model J_project(p_m)^T grad I_model(x). Rows sqrt(w) [J r] into X (w the Huber
/// weight alone: the balance against the geometric term is set per level, see
/// photometric_weight), zeros where there is no row. Branch-free, like residual_block.
VSCAN_SIMD_CLONES void photometric_rows(const Association& a, int m, const Block& __restrict b,
                                        const IntensitySamples& __restrict s,
                                        Accumulator::Buffer& __restrict X) {
    const float fx = a.fx, fy = a.fy, delta = a.color_huber_delta;
    const float cx = a.pivot.x(), cy = a.pivot.y(), cz = a.pivot.z();
    const Eigen::Matrix3f& R = a.R_world_model;
    const float r00 = R(0, 0), r01 = R(0, 1), r02 = R(0, 2), r10 = R(1, 0), r11 = R(1, 1),
                r12 = R(1, 2), r20 = R(2, 0), r21 = R(2, 1), r22 = R(2, 2);
    float *x0 = X.col(0).data(), *x1 = X.col(1).data(), *x2 = X.col(2).data(),
          *x3 = X.col(3).data(), *x4 = X.col(4).data(), *x5 = X.col(5).data(),
          *x6 = X.col(6).data();
    for (int k = 0; k < m; ++k) {
        const bool ok = s.ok[k] != 0;
        const float r = s.i[k] - s.is[k];
        const float inv_z = 1.0f / b.pm[2][k];
        // J_project^T grad I: d(u, v)/d p_m = [fx/z 0 -fx x/z^2; 0 fy/z -fy y/z^2].
        const float gu = fx * s.iu[k] * inv_z, gv = fy * s.iv[k] * inv_z;
        const float gz = -(gu * b.pm[0][k] + gv * b.pm[1][k]) * inv_z;
        const float g0 = r00 * gu + r01 * gv + r02 * gz;
        const float g1 = r10 * gu + r11 * gv + r12 * gz;
        const float g2 = r20 * gu + r21 * gv + r22 * gz;
        const float ax = b.pw[0][k] - cx, ay = b.pw[1][k] - cy, az = b.pw[2][k] - cz;
        const float w = std::sqrt(RobustKernel::huber_weight(r, delta));
        // Selects, not products: a lane without a row may hold NaN (1 / 0 depth).
        x0[k] = ok ? w * (ay * g2 - az * g1) : 0.0f;
        x1[k] = ok ? w * (az * g0 - ax * g2) : 0.0f;
        x2[k] = ok ? w * (ax * g1 - ay * g0) : 0.0f;
        x3[k] = ok ? w * g0 : 0.0f;
        x4[k] = ok ? w * g1 : 0.0f;
        x5[k] = ok ? w * g2 : 0.0f;
        x6[k] = ok ? w * r : 0.0f;
    }
}

/// KinectFusion's projective data association and point-to-plane linearisation (Newcombe et al.
/// 2011, sec. 3.5, eq. 16-17; Low 2004) for one source row, accumulated into `system`.
///
/// Per block of source pixels: copy to structure of arrays; pass A (project_block); pass B,
/// the one random access: gather the model vertex and normal at each index (NaN outside,
/// which every gate rejects); pass C (residual_block) straight into the accumulator's columns.
/// A and C are plain loops over arrays that the compiler vectorises. With `intensity`, the
/// photometric rows of the geometric inliers follow; without `geometric`, only they are added.
void accumulate_row(const Association& a, const SourceLevel& source, const ProjectiveModel& model,
                    const IntensityModel* intensity, const IntensityModel* previous, bool geometric,
                    int row, Systems& systems) {
    const float* vertices = source.vertices->row(row)->data();
    const float* normals = source.normals ? source.normals->row(row)->data() : nullptr;
    const Eigen::Vector3f* model_vertices = model.vertices->data.data();
    const Eigen::Vector3f* model_normals = model.normals->data.data();
    const Eigen::Vector3f nan3 = invalid_point();
    Block b;
    Accumulator acc;
    for (int u0 = 0; u0 < source.vertices->width; u0 += kChunk) {
        const int m = std::min(kChunk, source.vertices->width - u0);
        for (int k = 0; k < m; ++k) {
            for (int c = 0; c < 3; ++c) b.p[c][k] = vertices[3 * (u0 + k) + c];
            for (int c = 0; c < 3; ++c) b.ns[c][k] = normals ? normals[3 * (u0 + k) + c] : 0.0f;
        }
        if (a.row_motion) {
            const Rigid& D = (*a.row_motion)[size_t(row)];
            for (int k = 0; k < m; ++k) {
                const float p[3] = {b.p[0][k], b.p[1][k], b.p[2][k]};
                const float n[3] = {b.ns[0][k], b.ns[1][k], b.ns[2][k]};
                for (int c = 0; c < 3; ++c) {
                    b.p[c][k] =
                        D.r[3 * c] * p[0] + D.r[3 * c + 1] * p[1] + D.r[3 * c + 2] * p[2] + D.t[c];
                    b.ns[c][k] = D.r[3 * c] * n[0] + D.r[3 * c + 1] * n[1] + D.r[3 * c + 2] * n[2];
                }
            }
        }
        project_block(a, m, b);
        for (int k = 0; k < m; ++k) {
            const int i = b.index[k];
            const Eigen::Vector3f& q = i >= 0 ? model_vertices[i] : nan3;
            const Eigen::Vector3f& n = i >= 0 ? model_normals[i] : nan3;
            for (int c = 0; c < 3; ++c) {
                b.q[c][k] = q[c];
                b.n[c][k] = n[c];
            }
        }
        residual_block(a, m, normals != nullptr, b, acc.X);
        int inliers = 0;
        for (int k = 0; k < m; ++k) inliers += b.inlier[k];
        const double sum_r2 = Eigen::Map<const Eigen::VectorXf>(b.r, m).squaredNorm();
        if (geometric) acc.commit(m, size_t(inliers), sum_r2, systems.geometric);
        // The photometric rows, against each reference image there is.
        const std::pair<const IntensityModel*, LinearSystem6*> references[2] = {
            {intensity, &systems.photometric}, {previous, &systems.frame}};
        for (const auto& [reference, system] : references) {
            if (!reference) continue;
            IntensitySamples samples;
            const int rows =
                gather_intensity(m, source.intensity->row(row) + u0, *reference, b, samples);
            if (rows) {
                photometric_rows(a, m, b, samples, acc.X);
                acc.commit(m, size_t(rows), 0.0, *system);
            }
        }
    }
}

/// The photometric rows' weight against the geometric ones: lambda sigma_g^2 / sigma_p^2, each
/// sigma^2 the mean robust-weighted square residual of its own term in a linearisation
/// (sigma_g in metres, after the noise weighting; sigma_p in intensity units). Each term is so
/// weighted by its inverse variance, as a maximum-likelihood fit of both would be, and lambda
/// is the relative trust: where depth is precise and the fused colour blurred (the synthetic
/// scenes) the photometric term fades; where the geometric residuals are large (fast motion,
/// rolling shutter) it takes over.
double photometric_weight(const LinearSystem6& geometric, const LinearSystem6& photometric,
                          double lambda) {
    if (lambda <= 0 || photometric.count == 0 || geometric.count == 0) return 0.0;
    // Floors: no term is trusted beyond its measurement's resolution, 0.5 mm of depth (the
    // bilateral-filtered Kinect at 1 m is ~1 mm) and one 8-bit grey level; without them a
    // noise-free fit drives a variance to 0 and the other term's weight with it.
    constexpr double kMinVarGeometric = 0.0005 * 0.0005;
    constexpr double kMinVarPhotometric = (1.0 / 255) * (1.0 / 255);
    const double var_g = std::max(kMinVarGeometric, geometric.cost / double(geometric.count));
    const double var_p = std::max(kMinVarPhotometric, photometric.cost / double(photometric.count));
    const double w = lambda * var_g / var_p;
    return std::isfinite(w) ? w : 0.0;
}

/// The source level whose photometric rows pair with source level l: l itself, or, where l is
/// finer than the model's intensity image, the level of that image's resolution (the
/// prediction is often raycast at half resolution). A model pixel then meets a source pixel
/// of its own footprint (a 2x2 average of the finer intensities, not one sharp pixel of the
/// four), and the term costs a quarter per level of difference.
int photometric_level(const std::vector<SourceLevel>& levels, const ProjectiveModel& model, int l) {
    const Image<float>* reference = model.intensity ? model.intensity : model.previous_intensity;
    if (!reference) return l;
    for (int k = l; k < int(levels.size()); ++k) {
        if (levels[size_t(k)].vertices->width <= reference->width) return k;
    }
    return l;
}

size_t count_valid(const PointMap& vertices) {
    return tbb::parallel_reduce(
        tbb::blocked_range<int>(0, vertices.height, 16), size_t(0),
        [&](const tbb::blocked_range<int>& r, size_t n) {
            for (int v = r.begin(); v != r.end(); ++v) {
                const Eigen::Vector3f* row = vertices.row(v);
                for (int u = 0; u < vertices.width; ++u) n += valid(row[u]);
            }
            return n;
        },
        [](size_t a, size_t b) { return a + b; });
}

void check_inputs(const std::vector<SourceLevel>& levels, const ProjectiveModel& model) {
    const std::string where = "icp::align_projective: ";
    if (!model.vertices || !model.normals)
        throw std::invalid_argument(where + "model vertices or normals missing");
    if (model.vertices->width != model.normals->width ||
        model.vertices->height != model.normals->height)
        throw std::invalid_argument(where + "model vertex and normal maps differ in size");
    if (model.vertices->width != model.K.width || model.vertices->height != model.K.height)
        throw std::invalid_argument(
            where + "model maps are " + std::to_string(model.vertices->width) + "x" +
            std::to_string(model.vertices->height) + " but model.K is " +
            std::to_string(model.K.width) + "x" + std::to_string(model.K.height));
    if (model.intensity &&
        (model.intensity->width != model.K.width || model.intensity->height != model.K.height))
        throw std::invalid_argument(where + "model intensity image differs in size from model.K");
    if (model.previous_intensity && (model.previous_intensity->width != model.K.width ||
                                     model.previous_intensity->height != model.K.height))
        throw std::invalid_argument(
            where + "previous frame's intensity image differs in size from model.K");
    if (levels.empty()) throw std::invalid_argument(where + "no source levels");
    for (size_t l = 0; l < levels.size(); ++l) {
        const SourceLevel& s = levels[l];
        if (!s.vertices)
            throw std::invalid_argument(where + "source level " + std::to_string(l) +
                                        " has no vertices");
        if (s.normals &&
            (s.normals->width != s.vertices->width || s.normals->height != s.vertices->height))
            throw std::invalid_argument(where + "source level " + std::to_string(l) +
                                        ": vertex and normal maps differ in size");
        if (s.intensity &&
            (s.intensity->width != s.vertices->width || s.intensity->height != s.vertices->height))
            throw std::invalid_argument(where + "source level " + std::to_string(l) +
                                        ": intensity and vertex maps differ in size");
    }
}

}  // namespace

Result align_projective(const std::vector<SourceLevel>& levels, const ProjectiveModel& model,
                        const Eigen::Isometry3d& T_world_camera_init,
                        const ProjectiveIcpConfig& config, const RollingShutter& rolling_shutter) {
    check_inputs(levels, model);
    const int num_levels = int(std::min(levels.size(), config.iterations.size()));

    // The reference images' intensity gradients, once for all levels, when any level uses
    // them: the model's colour (masked at its depth discontinuities, where fused colour mixes
    // surfaces) and the previous frame's intensity (one exposure, sharp: not masked).
    std::optional<IntensityModel> intensity, previous;
    bool photometric_levels = false;
    for (int l = 0; l < num_levels; ++l) {
        const int pl = photometric_level(levels, model, l);
        photometric_levels |= levels[size_t(pl)].intensity && config.iterations[size_t(l)] > 0 &&
                              l <= config.color_max_level;
    }
    if (photometric_levels && config.color_weight > 0 && model.intensity)
        intensity.emplace(*model.intensity, *model.vertices,
                          model.T_world_camera.translation().cast<float>(),
                          config.color_discontinuity);
    if (photometric_levels && config.frame_color_weight > 0 && model.previous_intensity)
        previous.emplace(*model.previous_intensity, *model.vertices, Eigen::Vector3f::Zero(), 0.0f);

    Result result;
    Eigen::Isometry3d T = T_world_camera_init;
    for (int l = num_levels - 1; l >= 0; --l) {  // coarse to fine
        const SourceLevel& source = levels[size_t(l)];
        const int max_iterations = config.iterations[size_t(l)];
        if (max_iterations <= 0) continue;
        const size_t valid_points = count_valid(*source.vertices);
        bool level_converged = false;
        // The photometric rows come from the source level of the model image's resolution
        // when this level is finer (see photometric_level).
        const int pl = photometric_level(levels, model, l);
        const SourceLevel& photo_source = levels[size_t(pl)];
        const bool photometric_level_here = photo_source.intensity && l <= config.color_max_level;
        const IntensityModel* level_intensity =
            intensity && photometric_level_here ? &*intensity : nullptr;
        const IntensityModel* level_previous =
            previous && photometric_level_here ? &*previous : nullptr;
        double w = 0, w_previous = 0;  // the photometric terms' weights at this level
        for (int it = 0; it < max_iterations; ++it) {
            const Eigen::Vector3d pivot = T.translation();
            Association a = make_association(T, model, config, pivot);
            if (l > config.noise_max_level) a.noise_weighting = 0.0f;
            // Rolling shutter: this iteration's motion since the previous frame, per row.
            const auto row_motions = [&](int height) {
                const Eigen::Isometry3d M = rolling_shutter.T_world_previous.inverse() * T;
                const Eigen::AngleAxisd turn(M.rotation());
                std::vector<Rigid> d;
                d.reserve(size_t(height));
                for (int v = 0; v < height; ++v) {
                    const double tau = rolling_shutter.readout * ((v + 0.5) / height - 0.5);
                    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
                    D.linear() =
                        Eigen::AngleAxisd(tau * turn.angle(), turn.axis()).toRotationMatrix();
                    D.translation() = tau * M.translation();
                    d.emplace_back(D);
                }
                return d;
            };
            const auto pass = [&](const SourceLevel& src, const IntensityModel* I,
                                  const IntensityModel* F, bool geo) {
                std::vector<Rigid> motion;
                Association as = a;
                if (rolling_shutter.readout > 0) {
                    motion = row_motions(src.vertices->height);
                    as.row_motion = &motion;
                }
                const auto row_fn = [&](int row, Systems& s) {
                    accumulate_row(as, src, model, I, F, geo, row, s);
                };
                return reduce_rows<6, decltype(row_fn), Systems>(src.vertices->height, row_fn,
                                                                 config.deterministic);
            };
            Systems systems;
            if ((level_intensity || level_previous) && pl != l) {
                systems = pass(source, nullptr, nullptr, true);
                systems += pass(photo_source, level_intensity, level_previous, false);
            } else {
                systems = pass(source, level_intensity, level_previous, true);
            }
            LinearSystem6 system = systems.geometric;
            // The balance is set at a level's first linearisation and then held, so that the
            // level's iterations minimise one objective (re-estimated at every step, a term
            // that starts to win would gain weight as its own residuals fall).
            if (it == 0) {
                w = photometric_weight(systems.geometric, systems.photometric, config.color_weight);
                w_previous =
                    photometric_weight(systems.geometric, systems.frame, config.frame_color_weight);
            }
            if (w_previous > 0) {
                system.JtJ += w_previous * systems.frame.JtJ;
                system.Jtr += w_previous * systems.frame.Jtr;
            }
            if (w > 0) {
                system.JtJ += w * systems.photometric.JtJ;
                system.Jtr += w * systems.photometric.Jtr;
            }
            const Step<6> step = solve(system);
            ++result.iterations;

            // Diagnostics of this linearisation; the last one run (finest level) is reported.
            result.inliers = system.count;
            result.inlier_ratio = valid_points ? double(system.count) / double(valid_points) : 0;
            result.rmse = system.rmse();
            result.min_eigenvalue = system.count ? step.min_eigenvalue / double(system.count) : 0;
            result.condition = step.condition();

            if (system.count < 6 || !step.ok) break;  // nothing to align to at this level
            T = exp_se3_about(step.dx, pivot) * T;
            if (step.dx.norm() < config.tolerance) {
                level_converged = true;
                break;
            }
        }
        result.converged = level_converged;
    }
    result.transform = T;
    return result;
}

}  // namespace vscan::icp
