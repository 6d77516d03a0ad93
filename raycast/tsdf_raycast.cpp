// TSDF raycasting into the model prediction (Newcombe et al., "KinectFusion", ISMAR 2011,
// Sec. 3.5): march each pixel's ray to the first + to - zero crossing, skipping empty space by
// OpenVDB tree node and stepping inside leaves by the (truncated) distance value.
#include "raycast/tsdf_raycast.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/blocked_range2d.h>
#include <tbb/combinable.h>
#include <tbb/parallel_for.h>

#include "tsdf/sampling.hpp"

namespace vscan::raycast {
namespace {

using FloatLeaf = openvdb::FloatTree::LeafNodeType;

constexpr int kTile = 8;  // pixels per side of a range tile

/// Per-tile depth interval [near, far] that contains every allocated leaf projecting into the
/// tile: "the projected bounds of the active leaves", the ray range when no prediction is given.
struct RangeTiles {
    int width = 0, height = 0;
    std::vector<float> near, far;

    RangeTiles(int w, int h)
        : width(w),
          height(h),
          near(size_t(w) * h, std::numeric_limits<float>::infinity()),
          far(size_t(w) * h, -std::numeric_limits<float>::infinity()) {}
    void merge(const RangeTiles& o) {
        for (size_t i = 0; i < near.size(); ++i) {
            near[i] = std::min(near[i], o.near[i]);
            far[i] = std::max(far[i], o.far[i]);
        }
    }
};

/// The tiles that a sphere (camera frame) may project into: false when it lies outside the
/// depth range or the image. A sphere reaching the camera plane may cover every tile. Monotone:
/// a sphere inside another is never given more tiles, so a node whose sphere is refused holds
/// no leaf that would be given any.
struct TileSpan {
    int tx0, tx1, ty0, ty1;
    float z_lo, z_hi;
};
bool project_sphere(const Eigen::Vector3f& centre, float radius, const Intrinsics& K, int tw,
                    int th, const RaycastConfig& cfg, TileSpan& span) {
    span.z_lo = centre.z() - radius;
    span.z_hi = centre.z() + radius;
    if (span.z_hi < cfg.min_depth || span.z_lo > cfg.max_depth) return false;
    span.tx0 = 0, span.tx1 = tw - 1, span.ty0 = 0, span.ty1 = th - 1;
    if (span.z_lo > 1e-3f) {
        const float fx = float(K.fx), fy = float(K.fy), cx = float(K.cx), cy = float(K.cy);
        // Extremes of (x -+ r) / z over z in [z_lo, z_hi] bound the projected sphere.
        const float xl = centre.x() - radius, xh = centre.x() + radius;
        const float yl = centre.y() - radius, yh = centre.y() + radius;
        const float u_lo = fx * xl / (xl >= 0 ? span.z_hi : span.z_lo) + cx;
        const float u_hi = fx * xh / (xh >= 0 ? span.z_lo : span.z_hi) + cx;
        const float v_lo = fy * yl / (yl >= 0 ? span.z_hi : span.z_lo) + cy;
        const float v_hi = fy * yh / (yh >= 0 ? span.z_lo : span.z_hi) + cy;
        if (u_hi < 0 || v_hi < 0 || u_lo > float(K.width - 1) || v_lo > float(K.height - 1)) {
            return false;
        }
        span.tx0 = std::max(0, int(std::floor(u_lo)) / kTile);
        span.tx1 = std::min(tw - 1, int(std::ceil(u_hi)) / kTile);
        span.ty0 = std::max(0, int(std::floor(v_lo)) / kTile);
        span.ty1 = std::min(th - 1, int(std::ceil(v_hi)) / kTile);
    }
    return true;
}

RangeTiles project_leaves(const tsdf::Volume& volume, const Intrinsics& K,
                          const Eigen::Isometry3f& T_cw, const RaycastConfig& cfg) {
    const int tw = (K.width + kTile - 1) / kTile, th = (K.height + kTile - 1) / kTile;
    const float vs = volume.config().voxel_size;
    // The leaves of the level-1 nodes (128^3 voxels) that can be in view: a node whose bounding
    // sphere misses the view holds no leaf that could be in it, so per frame the work follows
    // what is seen, not the whole map.
    std::vector<const tsdf::FloatSampler::Node1*> nodes;
    volume.tsdf->tree().getNodes(nodes);
    constexpr float kNodeDim = float(tsdf::FloatSampler::Node1::DIM);
    // The farthest leaf sphere's reach from the node's centre, and a voxel against rounding.
    const float node_radius =
        (0.5f * (kNodeDim - 8.0f) * std::sqrt(3.0f) + 4.0f * std::sqrt(3.0f) + 1.5f) * vs;
    std::vector<const FloatLeaf*> leaves;
    for (const auto* node : nodes) {
        const openvdb::Coord o = node->origin();
        const Eigen::Vector3f centre_index(float(o.x()) + 0.5f * kNodeDim,
                                           float(o.y()) + 0.5f * kNodeDim,
                                           float(o.z()) + 0.5f * kNodeDim);
        TileSpan span;
        if (!project_sphere(T_cw * (centre_index * vs), node_radius, K, tw, th, cfg, span)) {
            continue;
        }
        for (auto it = node->cbeginChildOn(); it; ++it) leaves.push_back(&*it);
    }
    // Bounding sphere of the points whose trilinear cell has its min corner in the leaf: the
    // cube [o, o + 8]^3 in index space, around o + 4, half a voxel to spare.
    const float radius = (4.0f * std::sqrt(3.0f) + 0.5f) * vs;
    tbb::combinable<RangeTiles> partial([&] { return RangeTiles(tw, th); });
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.size(), 256), [&](const auto& r) {
        RangeTiles& tiles = partial.local();
        for (size_t i = r.begin(); i != r.end(); ++i) {
            if (leaves[i]->isEmpty()) continue;
            const openvdb::Coord o = leaves[i]->origin();
            const Eigen::Vector3f centre_index(float(o.x()) + 4.0f, float(o.y()) + 4.0f,
                                               float(o.z()) + 4.0f);
            TileSpan span;
            if (!project_sphere(T_cw * (centre_index * vs), radius, K, tw, th, cfg, span)) {
                continue;
            }
            for (int ty = span.ty0; ty <= span.ty1; ++ty) {
                for (int tx = span.tx0; tx <= span.tx1; ++tx) {
                    const size_t k = size_t(ty) * tw + tx;
                    tiles.near[k] = std::min(tiles.near[k], span.z_lo);
                    tiles.far[k] = std::max(tiles.far[k], span.z_hi);
                }
            }
        }
    });
    RangeTiles tiles(tw, th);
    partial.combine_each([&](const RangeTiles& p) { tiles.merge(p); });
    return tiles;
}

enum class March { kHit, kMiss, kInside };

/// One ray o + t * dir in index space, t = camera depth. Returns the refined crossing in t_hit.
struct Ray {
    Eigen::Vector3f o, dir;
    float length_per_t;  ///< metres travelled per unit of t
};

/// Crossing between a positive sample (ta, fa) and a non-positive one (tb, fb): linear
/// interpolation, then one secant step on a fresh sample.
float refine(tsdf::FloatSampler& sampler, const Ray& ray, float ta, float fa, float tb, float fb) {
    float tc = ta + (tb - ta) * fa / (fa - fb);
    float fc = 0;
    if (sampler.trilinear(ray.o + tc * ray.dir, fc) && fc != 0) {
        if (fc > 0) {
            ta = tc;
            fa = fc;
        } else {
            tb = tc;
            fb = fc;
        }
        tc = ta + (tb - ta) * fa / (fa - fb);
    }
    return tc;
}

/// Half-voxel trilinear steps over [ta, tb] looking for a + to - crossing.
bool fine_scan(tsdf::FloatSampler& sampler, const Ray& ray, float ta, float tb, float step,
               float& t_hit) {
    bool have_prev = false;
    float t_prev = 0, f_prev = 0;
    for (float t = ta; t <= tb; t += step) {
        float f = 0;
        if (!sampler.trilinear(ray.o + t * ray.dir, f)) {
            have_prev = false;
            continue;
        }
        if (have_prev && f_prev > 0 && f <= 0) {
            t_hit = refine(sampler, ray, t_prev, f_prev, t, f);
            return true;
        }
        have_prev = true;
        t_prev = t;
        f_prev = f;
    }
    return false;
}

/// Marches o + t dir over [t0, t1] to the first + to - crossing. Empty tree nodes are jumped
/// over; inside leaves the step is 0.8 |f| (the TSDF is at most the distance to the surface),
/// at least half a voxel; unobserved voxels (weight 0) are crossed in steps of 2 voxels, and a
/// surface entered from its back after such a gap is looked for again in the gap, finely.
March march(tsdf::FloatSampler& sampler, const Ray& ray, float t0, float t1, float voxel_size,
            float& t_hit) {
    using Leaf = tsdf::FloatSampler::Leaf;
    const float per_metre = 1.0f / ray.length_per_t;  // t per metre along the ray
    const float half_voxel_t = 0.5f * voxel_size * per_metre;
    const float gap_t = 2.0f * voxel_size * per_metre;
    const float eps_t = 1e-3f * half_voxel_t;
    const float far = 2.0f * voxel_size;
    float t = t0, t_prev = 0, f_prev = 0;
    float t_gap = -1;  // start of the unobserved stretch just crossed, if any
    bool have_prev = false, approximate_prev = false, first = true;
    for (int guard = 0; t <= t1 && guard < 100000; ++guard) {
        const Eigen::Vector3f q = ray.o + t * ray.dir;
        const tsdf::Cell cell = tsdf::cell_of(q);
        const Leaf* leaf = sampler.leaf(cell.ijk);
        if (!leaf) {
            // Empty node: jump to where the ray leaves it (a tile of a 128^3 or 8^3 node, or an
            // empty 4096^3 root region). Nothing is observed there, so no crossing is lost.
            const int dim = sampler.empty_size(cell.ijk);
            float t_exit = std::numeric_limits<float>::infinity();
            for (int a = 0; a < 3; ++a) {
                if (ray.dir[a] == 0) continue;
                const int lo = cell.ijk[a] & ~(dim - 1);
                const float face = float(ray.dir[a] > 0 ? lo + dim : lo);
                t_exit = std::min(t_exit, (face - ray.o[a]) / ray.dir[a]);
            }
            t = std::max(t_exit, t) + eps_t;
            have_prev = false;
            t_gap = -1;
            continue;
        }
        // Far from the surface the nearest voxel alone bounds the distance (it is within
        // sqrt(3)/2 voxel of q): step on it and skip the trilinear blend.
        const openvdb::Coord nearest = tsdf::nearest_voxel(q);
        if ((nearest & ~7) == leaf->origin()) {
            const openvdb::Index n = Leaf::coordToOffset(nearest);
            const float f_near = leaf->getValue(n);
            if (f_near > far && leaf->isValueOn(n)) {
                first = false;
                have_prev = true;
                approximate_prev = true;
                t_prev = t;
                f_prev = f_near;
                t_gap = -1;
                t += (0.8f * f_near - voxel_size) * per_metre;
                continue;
            }
        }
        float v[8];
        if (!sampler.corners(cell.ijk, v)) {
            have_prev = false;
            if (t_gap < 0) t_gap = t;
            t += gap_t;
            continue;
        }
        const float f = tsdf::blend(v, cell.fx, cell.fy, cell.fz);
        if (!have_prev && f <= 0 && t_gap >= 0 &&
            fine_scan(sampler, ray, t_gap, t, half_voxel_t, t_hit)) {
            return March::kHit;
        }
        t_gap = -1;
        if (first && f < 0) return March::kInside;
        first = false;
        if (have_prev && f_prev > 0 && f <= 0) {
            if (approximate_prev && !sampler.trilinear(ray.o + t_prev * ray.dir, f_prev)) {
                f_prev = 0.5f * voxel_size;  // unobserved corner there: any positive value
            }
            t_hit = refine(sampler, ray, t_prev, f_prev, t, f);
            return March::kHit;
        }
        if (have_prev && f_prev < 0 && f >= 0) return March::kMiss;  // left a surface's back
        have_prev = true;
        approximate_prev = false;
        t_prev = t;
        f_prev = f;
        t += std::max(0.8f * std::abs(f) * per_metre, half_voxel_t);
    }
    return March::kMiss;
}

/// The crossing near t0 (a range estimate): forwards from t0 when the TSDF is positive there,
/// else backwards in steps of |f| (a distance bound) until it turns positive. kMiss when t0 is
/// unobserved or the crossing is not within a truncation band behind t0.
March search_near(tsdf::FloatSampler& sampler, const Ray& ray, float t0, float t_near, float t_far,
                  float voxel_size, float truncation, float& t_hit) {
    float f = 0;
    if (!sampler.trilinear(ray.o + t0 * ray.dir, f)) return March::kMiss;
    if (f > 0) return march(sampler, ray, t0, t_far, voxel_size, t_hit);
    const float per_metre = 1.0f / ray.length_per_t;
    const float t_limit = std::max(t0 - truncation * per_metre, t_near);
    float t = t0;
    while (t > t_limit) {
        const float t_back = t - std::max(0.8f * -f, 0.5f * voxel_size) * per_metre;
        float f_back = 0;
        if (!sampler.trilinear(ray.o + t_back * ray.dir, f_back)) return March::kMiss;
        if (f_back > 0) {
            t_hit = refine(sampler, ray, t_back, f_back, t, f);
            return March::kHit;
        }
        t = t_back;
        f = f_back;
    }
    return March::kMiss;
}

Rgb8 to_rgb8(const Eigen::Vector3f& c) {
    Rgb8 r;
    for (int k = 0; k < 3; ++k) r[k] = uint8_t(std::clamp(c[k], 0.0f, 255.0f) + 0.5f);
    return r;
}

}  // namespace

void raycast_into(const tsdf::Volume& volume, const Intrinsics& K_full,
                  const Eigen::Isometry3d& T_world_camera, const RaycastConfig& config,
                  const Prediction* previous, Prediction& out, const Image<float>* fused_depth) {
    if (config.level < 0 || config.level > 4) {
        throw std::invalid_argument("raycast: level must be in [0, 4], got " +
                                    std::to_string(config.level));
    }
    const Intrinsics K = K_full.level(config.level);
    // Checked before `out` changes: it may be *previous.
    const bool use_previous =
        previous && previous->depth.width == K.width && previous->depth.height == K.height;
    if (fused_depth && (fused_depth->width != K.width || fused_depth->height != K.height)) {
        throw std::invalid_argument("raycast: the fused depth is " +
                                    std::to_string(fused_depth->width) + "x" +
                                    std::to_string(fused_depth->height) + ", the prediction " +
                                    std::to_string(K.width) + "x" + std::to_string(K.height));
    }
    // The range estimate: the previous prediction's surface seen from the new pose (nearest
    // point per pixel), and where none lands, the previous depth of the same pixel. Warped, the
    // estimate follows depth edges and fast rotations, where the same pixel's previous depth
    // would send many rays past the surface to march their whole range again (the figures:
    // docs/BENCHMARKS.md, the range estimate warped into the new pose).
    std::vector<float> range;  // one float per ray (0.3 MB at level 1)
    if (use_previous) {
        range.assign(size_t(K.width) * size_t(K.height), std::numeric_limits<float>::infinity());
        const Eigen::Isometry3f T_cw = T_world_camera.cast<float>().inverse();
        const float* d_prev = previous->depth.data.data();
        const Eigen::Vector3f* p_prev = previous->vertices.data.data();
        for (size_t i = 0; i < range.size(); ++i) {
            if (!(d_prev[i] > 0)) continue;
            const Eigen::Vector3f p = T_cw * p_prev[i];
            float x = 0, y = 0;
            if (!K.project(p, x, y)) continue;
            const int u = int(std::lround(x)), v = int(std::lround(y));
            if (u < 0 || v < 0 || u >= K.width || v >= K.height) continue;
            float& r = range[size_t(v) * size_t(K.width) + size_t(u)];
            r = std::min(r, p.z());
        }
        for (size_t i = 0; i < range.size(); ++i)
            if (range[i] == std::numeric_limits<float>::infinity()) range[i] = d_prev[i];
    }
    out.reset(K, T_world_camera);
    if (!K.is_valid() || volume.tsdf->tree().empty()) {
        std::fill(out.vertices.data.begin(), out.vertices.data.end(), invalid_point());
        std::fill(out.normals.data.begin(), out.normals.data.end(), invalid_point());
        std::fill(out.color.data.begin(), out.color.data.end(), Rgb8(0, 0, 0));
        std::fill(out.depth.data.begin(), out.depth.data.end(), 0.0f);
        return;
    }

    const Eigen::Isometry3f T_wc = T_world_camera.cast<float>();
    const RangeTiles tiles = project_leaves(volume, K, T_wc.inverse(), config);
    const float vs = volume.config().voxel_size, inv_vs = 1.0f / vs;
    const float trunc = volume.config().truncation;
    const Eigen::Matrix3f R = T_wc.linear();
    const Eigen::Vector3f centre = T_wc.translation();
    const Eigen::Vector3f o = centre * inv_vs;
    const float cx = float(K.cx), cy = float(K.cy), inv_fx = float(1 / K.fx),
                inv_fy = float(1 / K.fy);

    // Square blocks of pixels: their rays share few leaves, which then stay in cache.
    using Block = tbb::blocked_range2d<int>;
    tbb::parallel_for(Block(0, K.height, 16, 0, K.width, 16), [&](const Block& block) {
        tsdf::FloatSampler sampler(*volume.tsdf);
        tsdf::ColorSampler color_sampler(*volume.color);
        for (int v = block.rows().begin(); v != block.rows().end(); ++v) {
            for (int u = block.cols().begin(); u != block.cols().end(); ++u) {
                // Every pixel is written exactly once, hit or miss: `out` may hold old data.
                const float d_prev =
                    use_previous ? range[size_t(v) * size_t(K.width) + size_t(u)] : 0.0f;
                const float d_fused = fused_depth ? (*fused_depth)(u, v) : 0.0f;
                out.vertices(u, v) = invalid_point();
                out.normals(u, v) = invalid_point();
                out.color(u, v) = Rgb8(0, 0, 0);
                out.depth(u, v) = 0.0f;
                const size_t tile = size_t(v / kTile) * tiles.width + size_t(u / kTile);
                const float t_near = std::max(tiles.near[tile], config.min_depth);
                const float t_far = std::min(tiles.far[tile], config.max_depth);
                if (!(t_near <= t_far)) continue;
                const Eigen::Vector3f r_cam((float(u) - cx) * inv_fx, (float(v) - cy) * inv_fy,
                                            1.0f);
                const Eigen::Vector3f r_world = R * r_cam;
                const Ray ray{o, r_world * inv_vs, r_cam.norm()};
                float t_hit = 0;
                March result = March::kMiss;
                // The range estimates: the last prediction's surface and the depth just fused.
                // Either moved a little at most, so the surface is looked for from there,
                // forwards or backwards; failing that, the ray is marched from a truncation
                // band before the estimate, then over the rest of its range.
                const bool fused_apart = d_fused > 0 && !(std::abs(d_fused - d_prev) <= trunc);
                if (d_prev > 0) {
                    result = search_near(sampler, ray, std::clamp(d_prev, t_near, t_far), t_near,
                                         t_far, vs, trunc, t_hit);
                }
                if (result != March::kHit && fused_apart) {
                    result = search_near(sampler, ray, std::clamp(d_fused, t_near, t_far), t_near,
                                         t_far, vs, trunc, t_hit);
                }
                const float d_start = d_prev > 0 ? d_prev : d_fused;
                if (result != March::kHit && d_start > 0) {
                    const float t_start = std::max(d_start - trunc, t_near);
                    result = march(sampler, ray, t_start, t_far, vs, t_hit);
                    if (result != March::kHit && t_start > t_near) {
                        result = march(sampler, ray, t_near, std::min(t_start + trunc, t_far), vs,
                                       t_hit);
                    }
                } else if (result != March::kHit && !fused_depth) {
                    result = march(sampler, ray, t_near, t_far, vs, t_hit);
                }
                if (result != March::kHit) continue;
                const Eigen::Vector3f q_hit = ray.o + t_hit * ray.dir;
                if (config.compute_color) color_sampler.prefetch(q_hit);
                // Normal: central differences of trilinear samples (the analytic gradient of
                // the trilinear cell alone is visibly faceted: 1.7 vs 0.6 degrees median), or
                // that cell gradient next to unobserved voxels.
                Eigen::Vector3f g;
                if (!tsdf::central_gradient(sampler, q_hit, g)) {
                    const tsdf::Cell cell = tsdf::cell_of(q_hit);
                    float corner[8];
                    if (!sampler.corners(cell.ijk, corner)) continue;
                    g = tsdf::blend_gradient(corner, cell.fx, cell.fy, cell.fz);
                }
                const float norm = g.norm();
                if (!(norm > 0)) continue;
                Eigen::Vector3f n = g / norm;
                if (n.dot(r_world) > 0) n = -n;
                out.vertices(u, v) = centre + t_hit * r_world;
                out.normals(u, v) = n;
                out.depth(u, v) = t_hit;
                if (config.compute_color) {
                    out.color(u, v) = to_rgb8(tsdf::trilinear_color(color_sampler, q_hit));
                }
            }
        }
    });
}

Prediction raycast(const tsdf::Volume& volume, const Intrinsics& K,
                   const Eigen::Isometry3d& T_world_camera, const RaycastConfig& config,
                   const Prediction* previous) {
    Prediction out;
    raycast_into(volume, K, T_world_camera, config, previous, out);
    return out;
}

}  // namespace vscan::raycast
