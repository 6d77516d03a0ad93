#include "scanner/surfel_map.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <limits>
#include <ostream>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "io/binary.hpp"
#include "io/file_util.hpp"
#include "io/mesh_io.hpp"
#include "scanner/mesh_export.hpp"

namespace vscan::scanner {
namespace {

constexpr uint64_t kEmpty = std::numeric_limits<uint64_t>::max();
constexpr int32_t kNothing = -1;
constexpr int32_t kAdd = -2;
constexpr size_t kGrain = 4096;

/// A z-buffer key: positive float depths order like their bit patterns, so the smallest key is
/// the nearest surfel, ties broken by the lower slot (deterministic under any thread count).
uint64_t make_key(float z, uint32_t slot) {
    return (uint64_t(std::bit_cast<uint32_t>(z)) << 32) | slot;
}
uint32_t key_slot(uint64_t key) { return uint32_t(key & 0xffffffffu); }
float key_depth(uint64_t key) { return std::bit_cast<float>(uint32_t(key >> 32)); }

void atomic_min(uint64_t& target, uint64_t value) {
    std::atomic_ref<uint64_t> a(target);
    uint64_t cur = a.load(std::memory_order_relaxed);
    while (value < cur && !a.compare_exchange_weak(cur, value, std::memory_order_relaxed)) {
    }
}

template <class T>
void resize_image(Image<T>& image, const Intrinsics& K) {
    image.width = K.width;
    image.height = K.height;
    image.data.resize(size_t(K.width) * size_t(K.height));
}

void fill_empty(std::vector<uint64_t>& buffer, size_t n) {
    buffer.resize(n);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1 << 14), [&](const auto& r) {
        std::fill(buffer.begin() + std::ptrdiff_t(r.begin()),
                  buffer.begin() + std::ptrdiff_t(r.end()), kEmpty);
    });
}

/// Keller et al. 2013, eq. 2: measurement confidence from the normalised radial distance.
float radial_weight(float u, float v, const Intrinsics& K, float sigma) {
    if (sigma <= 0) return 1.0f;
    const float du = u - float(K.cx), dv = v - float(K.cy);
    const float norm2 = float(K.cx * K.cx + K.cy * K.cy);
    const float gamma2 = (du * du + dv * dv) / norm2;
    return std::exp(-gamma2 / (2.0f * sigma * sigma));
}

/// sqrt(2) x the footprint of a pixel on the surface, (z / f) / |cos(viewing angle)| with the
/// angle clamped (as ElasticFusion): the disks of one frame's surfels overlap, so a later
/// measurement almost always falls inside one of them (no holes, no duplicate layer).
float surfel_radius(const Eigen::Vector3f& p_cam, const Eigen::Vector3f& n_cam, float f,
                    float min_cos) {
    const float cos_view = std::abs(n_cam.dot(p_cam)) / p_cam.norm();
    return float(M_SQRT2) * p_cam.z() / f / std::max(cos_view, min_cos);
}

/// Axial depth noise of a Kinect-type sensor at depth z (Nguyen, Izadi, Lovell, 3DIMPVT 2012,
/// eq. 8, at small angles): the gates widen with it, or far surfaces would be duplicated.
float axial_sigma(float z) { return 0.0012f + 0.0019f * (z - 0.4f) * (z - 0.4f); }

}  // namespace

void SurfelArrays::resize(size_t n) {
    position.resize(n);
    normal.resize(n);
    radius.resize(n);
    confidence.resize(n);
    color.resize(n);
    created.resize(n);
    last_seen.resize(n);
}

size_t SurfelArrays::memory_bytes() const {
    return position.capacity() * sizeof(Eigen::Vector3f) +
           normal.capacity() * sizeof(Eigen::Vector3f) + radius.capacity() * sizeof(float) +
           confidence.capacity() * sizeof(float) + color.capacity() * sizeof(Rgb8) +
           created.capacity() * sizeof(int32_t) + last_seen.capacity() * sizeof(int32_t);
}

SurfelMap::SurfelMap(const SurfelConfig& config, const tsdf::VolumeConfig& mesh_volume)
    : config_(config), mesh_volume_(mesh_volume) {
    if (!(config.max_distance > 0) || !(config.stable_confidence > 0) ||
        !(config.max_confidence >= config.stable_confidence) || config.unstable_window < 0 ||
        !(config.min_cos_view > 0 && config.min_cos_view <= 1) || config.mesh_views < 1 ||
        config.integrate_level < 0 || config.integrate_level > 3 || config.predict_level < 0 ||
        config.predict_level > 3)
        throw std::invalid_argument(
            "SurfelConfig: need max_distance > 0, 0 < stable_confidence <= max_confidence, "
            "unstable_window >= 0, min_cos_view in (0, 1], mesh_views >= 1, integrate_level "
            "and predict_level in [0, 3]");
}

float SurfelMap::stable_threshold() const {
    return std::min(config_.stable_confidence, 0.5f * float(std::max(time_, 1)));
}

size_t SurfelMap::stable_count() const {
    const float c = config_.stable_confidence;
    return tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, s_.size(), kGrain), size_t(0),
        [&](const auto& r, size_t n) {
            for (size_t i = r.begin(); i != r.end(); ++i) n += s_.confidence[i] >= c;
            return n;
        },
        std::plus<>());
}

size_t SurfelMap::add_surfel(const Eigen::Vector3f& position, const Eigen::Vector3f& normal,
                             float radius, float confidence, const Rgb8& color) {
    if (!(confidence > 0)) throw std::invalid_argument("add_surfel: confidence must be > 0");
    size_t i;
    if (!free_.empty()) {
        i = free_.back();
        free_.pop_back();
    } else {
        i = s_.size();
        s_.resize(i + 1);
    }
    s_.position[i] = position;
    s_.normal[i] = normal.normalized();
    s_.radius[i] = radius;
    s_.confidence[i] = confidence;
    s_.color[i] = color;
    s_.created[i] = s_.last_seen[i] = time_;
    return i;
}

/// integrate()'s view of one frame at integrate_level: the level's maps and camera, the pose,
/// and the frame's colour averaged over each level pixel's block.
struct SurfelMap::LevelFrame {
    LevelFrame(const Frame& frame_in, const FramePyramid& pyramid, const Intrinsics& K_frame,
               const Eigen::Isometry3d& T_world_camera, int level_in)
        : frame(frame_in),
          level(level_in),
          L(checked_level(pyramid, level_in)),
          K(K_frame.level(level_in)),
          W(K.width),
          H(K.height),
          npix(size_t(W) * size_t(H)),
          block(1 << level_in),
          has_color(frame_in.color.width == K_frame.width &&
                    frame_in.color.height == K_frame.height),
          T_wc(T_world_camera.cast<float>()),
          T_cw(T_wc.inverse()),
          R_wc(T_wc.linear()),
          fx(float(K.fx)),
          fy(float(K.fy)),
          cx(float(K.cx)),
          cy(float(K.cy)),
          focal(0.5f * (fx + fy)) {
        if (L.vertices.width != K.width || L.vertices.height != K.height)
            throw std::invalid_argument(
                "SurfelMap::integrate: pyramid level " + std::to_string(level) + " is " +
                std::to_string(L.vertices.width) + "x" + std::to_string(L.vertices.height) +
                ", camera " + std::to_string(K.width) + "x" + std::to_string(K.height));
    }

    /// The colour of a level pixel: the mean of its 2^level x 2^level block of the frame.
    [[nodiscard]] Eigen::Vector3f color_at(int u, int v) const {
        Eigen::Vector3f sum = Eigen::Vector3f::Zero();
        for (int y = v * block; y < (v + 1) * block; ++y)
            for (int x = u * block; x < (u + 1) * block; ++x)
                sum += frame.color(x, y).cast<float>();
        return sum / float(block * block);
    }

    const Frame& frame;
    const int level;
    const PyramidLevel& L;
    const Intrinsics K;  ///< at the level
    const int W, H;
    const size_t npix;
    const int block;  ///< frame pixels per level pixel along each axis
    const bool has_color;
    const Eigen::Isometry3f T_wc, T_cw;
    const Eigen::Matrix3f R_wc;
    const float fx, fy, cx, cy;
    const float focal;  ///< the mean focal length, for the surfel radius

  private:
    static const PyramidLevel& checked_level(const FramePyramid& pyramid, int level) {
        if (size_t(level) >= pyramid.levels.size())
            throw std::invalid_argument("SurfelMap::integrate: integrate_level " +
                                        std::to_string(level) + " but the pyramid has " +
                                        std::to_string(pyramid.levels.size()) + " level(s)");
        return pyramid.levels[size_t(level)];
    }
};

void SurfelMap::integrate(const Frame& frame, const FramePyramid& pyramid,
                          const Intrinsics& K_frame, const Eigen::Isometry3d& T_world_camera) {
    const LevelFrame lf(frame, pyramid, K_frame, T_world_camera, config_.integrate_level);
    ++time_;
    poses_.push_back(T_world_camera);
    K_last_ = K_frame;
    last_ = {};
    remove_and_index(lf);
    cache_index_surfels(lf.npix);
    associate(lf);
    update_surfels(lf);
    add_surfels(lf);
}

// 1. Removal, and the association index map (Keller sec. 4.1-4.3). Per surfel: unstable past the
// window -> removed; in front of the measured surface at its pixel and all 8 neighbours (free
// space) -> removed; else, when facing the camera, its centre's pixel keeps the nearest surfel.
// The removed slots join the free list.
void SurfelMap::remove_and_index(const LevelFrame& lf) {
    const int W = lf.W, H = lf.H;
    const DepthImage& D = lf.L.depth;
    fill_empty(index_, lf.npix);
    for (auto& v : removed_) v.clear();
    std::atomic<size_t> n_unstable{0}, n_free{0};
    tbb::parallel_for(tbb::blocked_range<size_t>(0, s_.size(), kGrain), [&](const auto& r) {
        auto& removed = removed_.local();
        size_t unstable_here = 0, free_here = 0;
        for (size_t i = r.begin(); i != r.end(); ++i) {
            float& c = s_.confidence[i];
            if (c <= 0) continue;
            if (c < config_.stable_confidence && time_ - s_.created[i] > config_.unstable_window) {
                c = 0;
                removed.push_back(uint32_t(i));
                ++unstable_here;
                continue;
            }
            const Eigen::Vector3f p = lf.T_cw * s_.position[i];
            if (p.z() < config_.min_depth) continue;
            const int u = int(std::lround(lf.fx * p.x() / p.z() + lf.cx));
            const int v = int(std::lround(lf.fy * p.y() / p.z() + lf.cy));
            if (u < 0 || v < 0 || u >= W || v >= H) continue;
            const float dz = D(u, v);
            const float margin = config_.free_space_margin + 3.0f * axial_sigma(p.z());
            if (dz > 0 && dz > p.z() + margin) {
                float dmin = dz;
                for (int y = std::max(v - 1, 0); y <= std::min(v + 1, H - 1); ++y)
                    for (int x = std::max(u - 1, 0); x <= std::min(u + 1, W - 1); ++x)
                        if (D(x, y) > 0) dmin = std::min(dmin, D(x, y));
                if (dmin > p.z() + margin) {
                    c = 0;
                    removed.push_back(uint32_t(i));
                    ++free_here;
                    continue;
                }
            }
            const Eigen::Vector3f n = lf.R_wc.transpose() * s_.normal[i];
            if (n.dot(p) >= 0) continue;  // seen from behind: not this view's surface
            atomic_min(index_[size_t(v) * W + u], make_key(p.z(), uint32_t(i)));
        }
        n_unstable += unstable_here;
        n_free += free_here;
    });
    last_.removed_unstable = n_unstable;
    last_.removed_free_space = n_free;
    const size_t before = free_.size();
    // Grown here, in one step, to a capacity that depends on the total only: how the threads
    // split the removals would otherwise show in the capacity, and so in memory_bytes (the
    // report's figure, and what --max-memory compares).
    size_t removed = 0;
    for (const auto& v : removed_) removed += v.size();
    if (free_.capacity() < before + removed)
        free_.reserve(std::max(before + removed, 2 * free_.capacity()));
    for (auto& v : removed_) free_.insert(free_.end(), v.begin(), v.end());
    // Sorted, so slot reuse does not depend on the thread schedule.
    std::sort(free_.begin() + std::ptrdiff_t(before), free_.end(), std::greater<>());
}

// The index map's surfels, gathered into pixel order once: the association reads each 9 times,
// and from here its reads are sequential instead of scattered over the map.
void SurfelMap::cache_index_surfels(size_t npix) {
    cache_.resize(npix);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, npix, 1 << 13), [&](const auto& r) {
        for (size_t k = r.begin(); k != r.end(); ++k) {
            const uint64_t key = index_[k];
            if (key == kEmpty) continue;
            const uint32_t j = key_slot(key);
            cache_[k] = {s_.position[j], s_.normal[j], s_.radius[j]};
        }
    });
}

// 2. Association, reading only. A valid measurement's candidates are the surfels held by its 3x3
// neighbourhood of the index map that lie close along their normal (max_distance + 3 sigma of
// the depth noise), face the same way, and hold it inside their disk (lateral distance <
// radius). The laterally nearest is its surfel; with none it is added.
void SurfelMap::associate(const LevelFrame& lf) {
    const int W = lf.W, H = lf.H;
    action_.resize(lf.npix);
    tbb::parallel_for(tbb::blocked_range<int>(0, H, 4), [&](const tbb::blocked_range<int>& rows) {
        for (int v = rows.begin(); v != rows.end(); ++v) {
            for (int u = 0; u < W; ++u) {
                const size_t pix = size_t(v) * W + u;
                action_[pix] = kNothing;
                const Eigen::Vector3f& pc = lf.L.vertices(u, v);
                const Eigen::Vector3f& nc = lf.L.normals(u, v);
                if (!valid(pc) || !valid(nc) || pc.z() < config_.min_depth ||
                    pc.z() > config_.max_depth)
                    continue;
                const Eigen::Vector3f p = lf.T_wc * pc;
                const Eigen::Vector3f n = lf.R_wc * nc;
                const float gate = config_.max_distance + 3.0f * axial_sigma(pc.z());
                float best_lateral2 = std::numeric_limits<float>::infinity();
                int32_t best = kAdd;
                for (int y = std::max(v - 1, 0); y <= std::min(v + 1, H - 1); ++y) {
                    for (int x = std::max(u - 1, 0); x <= std::min(u + 1, W - 1); ++x) {
                        const uint64_t key = index_[size_t(y) * W + x];
                        if (key == kEmpty) continue;
                        const uint32_t j = key_slot(key);
                        const CachedSurfel& c = cache_[size_t(y) * W + x];
                        const Eigen::Vector3f d = p - c.position;
                        const float along = c.normal.dot(d);
                        const float lateral2 = d.squaredNorm() - along * along;
                        const float r = c.radius;
                        // Normals only need to face the same way for coverage (noisy
                        // normals of a far surface must not duplicate it); the update
                        // below also needs the normal gate.
                        if (std::abs(along) < gate && lateral2 < r * r &&
                            lateral2 < best_lateral2 && c.normal.dot(n) > 0) {
                            best_lateral2 = lateral2;
                            best = int32_t(j);
                        }
                    }
                }
                action_[pix] = best;
            }
        }
    });
}

// 3. Update (Keller eq. 5-6, with the frame's measurements of a surfel summed): p <- (c p + sum
// a_k p_k) / (c + sum a_k), the same for the normal (renormalised) and colour, c <- c + sum a_k;
// the radius shrinks to the finest measurement's. A surfel's measurements are the pixels that
// chose it, all within the 3x3 window around its index pixel, so each surfel is updated from its
// own index pixel: no conflicts, no atomics, deterministic.
void SurfelMap::update_surfels(const LevelFrame& lf) {
    const int W = lf.W, H = lf.H;
    const float cos_normal = std::cos(config_.max_normal_angle_deg * float(M_PI) / 180.0f);
    std::atomic<size_t> n_updated{0};
    tbb::parallel_for(tbb::blocked_range<int>(0, H, 4), [&](const tbb::blocked_range<int>& rows) {
        size_t here = 0;
        for (int v = rows.begin(); v != rows.end(); ++v) {
            for (int u = 0; u < W; ++u) {
                const uint64_t key = index_[size_t(v) * W + u];
                if (key == kEmpty) continue;
                const uint32_t i = key_slot(key);
                float wsum = 0, rmin = s_.radius[i];
                Eigen::Vector3f psum = Eigen::Vector3f::Zero(), nsum = Eigen::Vector3f::Zero(),
                                csum = Eigen::Vector3f::Zero();
                for (int y = std::max(v - 1, 0); y <= std::min(v + 1, H - 1); ++y) {
                    for (int x = std::max(u - 1, 0); x <= std::min(u + 1, W - 1); ++x) {
                        if (action_[size_t(y) * W + x] != int32_t(i)) continue;
                        const Eigen::Vector3f& pc = lf.L.vertices(x, y);
                        const Eigen::Vector3f& nc = lf.L.normals(x, y);
                        const Eigen::Vector3f n = lf.R_wc * nc;
                        if (s_.normal[i].dot(n) <= cos_normal) continue;
                        const float w =
                            radial_weight(float(x), float(y), lf.K, config_.radial_sigma);
                        wsum += w;
                        psum += w * (lf.T_wc * pc);
                        nsum += w * n;
                        if (lf.has_color) csum += w * lf.color_at(x, y);
                        rmin =
                            std::min(rmin, surfel_radius(pc, nc, lf.focal, config_.min_cos_view));
                    }
                }
                if (wsum <= 0) continue;
                const float c = s_.confidence[i];
                const float inv = 1.0f / (c + wsum);
                s_.position[i] = (c * s_.position[i] + psum) * inv;
                s_.normal[i] = (c * s_.normal[i] + nsum).normalized();
                if (lf.has_color) {
                    const Eigen::Vector3f col = (c * s_.color[i].cast<float>() + csum) * inv;
                    s_.color[i] = (col.array() + 0.5f).min(255.0f).cast<uint8_t>();
                }
                s_.radius[i] = rmin;
                s_.confidence[i] = std::min(c + wsum, config_.max_confidence);
                s_.last_seen[i] = time_;
                ++here;
            }
        }
        n_updated += here;
    });
    last_.updated = n_updated;
}

// 4. Addition: the unmatched, uncovered measurements become surfels, into free slots first. The
// pixel list is gathered in order, so slots do not depend on the schedule.
void SurfelMap::add_surfels(const LevelFrame& lf) {
    const int W = lf.W;
    add_pixels_.clear();
    if (growth_)  // the memory bound (Map::set_growth): without it nothing is added
        for (size_t pix = 0; pix < lf.npix; ++pix)
            if (action_[pix] == kAdd) add_pixels_.push_back(uint32_t(pix));
    const size_t n_add = add_pixels_.size();
    const size_t reuse = std::min(n_add, free_.size());
    const size_t first_new = s_.size();
    if (n_add > reuse) s_.resize(first_new + (n_add - reuse));
    const size_t free_end = free_.size();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n_add, 1024), [&](const auto& r) {
        for (size_t k = r.begin(); k != r.end(); ++k) {
            const size_t i = k < reuse ? free_[free_end - 1 - k] : first_new + (k - reuse);
            const uint32_t pix = add_pixels_[k];
            const int u = int(pix % uint32_t(W)), v = int(pix / uint32_t(W));
            const Eigen::Vector3f& pc = lf.L.vertices(u, v);
            const Eigen::Vector3f& nc = lf.L.normals(u, v);
            s_.position[i] = lf.T_wc * pc;
            s_.normal[i] = lf.R_wc * nc;
            s_.radius[i] = surfel_radius(pc, nc, lf.focal, config_.min_cos_view);
            s_.confidence[i] = radial_weight(float(u), float(v), lf.K, config_.radial_sigma);
            s_.color[i] = lf.has_color ? Rgb8((lf.color_at(u, v).array() + 0.5f).cast<uint8_t>())
                                       : Rgb8(200, 200, 200);
            s_.created[i] = s_.last_seen[i] = time_;
        }
    });
    free_.resize(free_end - reuse);
    last_.added = n_add;
}

void SurfelMap::splat(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera, float threshold,
                      float radius_scale, std::vector<uint64_t>& zbuf, std::vector<uint64_t>& pick,
                      HitLists& hits) const {
    const int W = K.width, H = K.height;
    fill_empty(zbuf, size_t(W) * size_t(H));
    fill_empty(pick, size_t(W) * size_t(H));
    for (auto& list : hits) list.clear();
    const Eigen::Isometry3f T_cw = T_world_camera.cast<float>().inverse();
    const Eigen::Matrix3f R_cw = T_cw.linear();
    const float fx = float(K.fx), fy = float(K.fy), cx = float(K.cx), cy = float(K.cy);
    const float zmin = config_.min_depth, zmax = config_.max_depth + config_.max_distance;
    // Surface splatting (Keller sec. 3: surfels rendered as disks): each stable surfel in the
    // frustum covers the pixels whose ray meets its disk. Pass 1 keeps the nearest hit per
    // pixel and records every hit (a few per surfel), so pass 2 reads the hits instead of
    // visiting the whole map again.
    tbb::parallel_for(tbb::blocked_range<size_t>(0, s_.size(), kGrain), [&](const auto& r) {
        auto& local = hits.local();
        for (size_t i = r.begin(); i != r.end(); ++i) {
            if (s_.confidence[i] < threshold) continue;  // also skips free slots (0)
            const Eigen::Vector3f p = T_cw * s_.position[i];
            if (p.z() < zmin || p.z() > zmax) continue;
            const Eigen::Vector3f n = R_cw * s_.normal[i];
            const float np = n.dot(p);
            if (np >= 0) continue;  // back face
            const float rad = radius_scale * s_.radius[i], inv_r2 = 1.0f / (rad * rad);
            // The disk's extent along the image axes: r sqrt(1 - n_x^2) and r sqrt(1 - n_y^2)
            // (a tilted disk is narrow across its tilt), 10 % added for perspective.
            const float u0 = fx * p.x() / p.z() + cx, v0 = fy * p.y() / p.z() + cy;
            const float ex = std::sqrt(std::max(1.0f - n.x() * n.x(), 0.0f));
            const float ey = std::sqrt(std::max(1.0f - n.y() * n.y(), 0.0f));
            const float ru = std::min(1.1f * fx * rad * ex / p.z(), 8.0f);
            const float rv = std::min(1.1f * fy * rad * ey / p.z(), 8.0f);
            const int ua = std::max(int(std::ceil(u0 - ru)), 0),
                      ub = std::min(int(std::floor(u0 + ru)), W - 1);
            const int va = std::max(int(std::ceil(v0 - rv)), 0),
                      vb = std::min(int(std::floor(v0 + rv)), H - 1);
            for (int y = va; y <= vb; ++y) {
                const float dy = (float(y) - cy) / fy;
                for (int x = ua; x <= ub; ++x) {
                    // The ray (dx, dy, 1) meets the surfel's plane n . q = n . p at depth z.
                    const Eigen::Vector3f d((float(x) - cx) / fx, dy, 1.0f);
                    const float nd = n.dot(d);
                    if (nd >= -1e-3f) continue;  // grazing: no stable intersection
                    const float z = np / nd;
                    const float lateral2 = (d * z - p).squaredNorm() * inv_r2;
                    if (lateral2 > 1.0f) continue;
                    const uint32_t pix = uint32_t(y * W + x);
                    atomic_min(zbuf[pix], make_key(z, uint32_t(i)));
                    local.push_back({pix, uint32_t(i), z, lateral2});
                }
            }
        }
    });
    // Pass 2: of the hits within the noise band behind the nearest, the surfel whose centre is
    // nearest the ray. Taking the nearest hit itself would pick, of the several overlapping
    // disks per pixel, the one that noise or tilt puts in front: a bias towards the camera that
    // measurably degraded tracking (docs/SURFELS.md). Atomic minima: the result does not
    // depend on which thread recorded which hit.
    for (const auto& list : hits) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, list.size(), kGrain), [&](const auto& r) {
            for (size_t k = r.begin(); k != r.end(); ++k) {
                const Hit& h = list[k];
                const float front = key_depth(zbuf[h.pixel]);
                if (h.z <= front + config_.max_distance + 3.0f * axial_sigma(front))
                    atomic_min(pick[h.pixel], make_key(h.lateral2, h.slot));
            }
        });
    }
}

float SurfelMap::hit_depth(uint32_t slot, const Intrinsics& K, const Eigen::Isometry3f& T_cw, int u,
                           int v) const {
    const Eigen::Vector3f p = T_cw * s_.position[slot];
    const Eigen::Vector3f n = T_cw.linear() * s_.normal[slot];
    const Eigen::Vector3f d(float((u - K.cx) / K.fx), float((v - K.cy) / K.fy), 1.0f);
    return n.dot(p) / n.dot(d);
}

void SurfelMap::predict(const Intrinsics& K_frame, const Eigen::Isometry3d& T_world_camera,
                        raycast::Prediction& out) {
    // At predict_level the prediction has K_frame.level(predict_level) and images of that size,
    // as the TSDF raycast's (the tracker projects into prediction.K).
    const Intrinsics K = K_frame.level(config_.predict_level);
    splat(K, T_world_camera, stable_threshold(), config_.predict_radius_scale, zbuf_, pick_, hits_);
    out.reset(K, T_world_camera);
    const Eigen::Isometry3f T_wc = T_world_camera.cast<float>();
    const Eigen::Isometry3f T_cw = T_wc.inverse();
    const float fx = float(K.fx), fy = float(K.fy), cx = float(K.cx), cy = float(K.cy);
    const int W = K.width;
    tbb::parallel_for(
        tbb::blocked_range<int>(0, K.height, 8), [&](const tbb::blocked_range<int>& rows) {
            for (int v = rows.begin(); v != rows.end(); ++v) {
                for (int u = 0; u < W; ++u) {
                    const uint64_t key = pick_[size_t(v) * W + u];
                    if (key == kEmpty) {
                        out.vertices(u, v) = invalid_point();
                        out.normals(u, v) = invalid_point();
                        out.color(u, v) = Rgb8(0, 0, 0);
                        out.depth(u, v) = 0;
                        continue;
                    }
                    const uint32_t i = key_slot(key);
                    const float z = hit_depth(i, K, T_cw, u, v);
                    const Eigen::Vector3f q((float(u) - cx) / fx * z, (float(v) - cy) / fy * z, z);
                    out.vertices(u, v) = T_wc * q;
                    out.normals(u, v) = s_.normal[i];
                    out.color(u, v) = s_.color[i];
                    out.depth(u, v) = z;
                }
            }
        });
}

void SurfelMap::render(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                       DepthImage& depth, ColorImage* color) const {
    std::vector<uint64_t> zbuf, pick;
    HitLists hits;
    splat(K, T_world_camera, config_.stable_confidence, 1.0f, zbuf, pick, hits);
    resize_image(depth, K);
    if (color) resize_image(*color, K);
    const Eigen::Isometry3f T_cw = T_world_camera.cast<float>().inverse();
    const int W = K.width;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, pick.size(), 1 << 14), [&](const auto& r) {
        for (size_t k = r.begin(); k != r.end(); ++k) {
            const bool hit = pick[k] != kEmpty;
            const uint32_t i = key_slot(pick[k]);
            depth.data[k] = hit ? hit_depth(i, K, T_cw, int(k % W), int(k / W)) : 0.0f;
            if (color) color->data[k] = hit ? s_.color[i] : Rgb8(0, 0, 0);
        }
    });
}

tsdf::Volume SurfelMap::fuse_into_volume() const {
    tsdf::Volume volume(mesh_volume_);
    if (poses_.empty()) return volume;
    // Rendered views at evenly spaced fused poses: the surfels seen as the camera saw them, so
    // the TSDF's projective integration sees the surface from the sides it was scanned from.
    const size_t views = std::min(poses_.size(), size_t(config_.mesh_views));
    DepthImage depth;
    ColorImage color;
    for (size_t k = 0; k < views; ++k) {
        const size_t idx = views == 1 ? 0 : k * (poses_.size() - 1) / (views - 1);
        render(K_last_, poses_[idx], depth, &color);
        volume.integrate(depth, color, K_last_, poses_[idx]);
    }
    return volume;
}

namespace {

void write_surfel_ply(const std::string& path, const SurfelArrays& s, float min_confidence,
                      size_t count) {
    std::ofstream out(path, std::ios::binary);
    if (!out) throw std::runtime_error("cannot write " + path);
    out << "ply\nformat binary_little_endian 1.0\ncomment vscan surfel map\n"
        << "element vertex " << count << "\n"
        << "property float x\nproperty float y\nproperty float z\n"
        << "property float nx\nproperty float ny\nproperty float nz\n"
        << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        << "property float radius\nproperty float confidence\nend_header\n";
    static_assert(std::endian::native == std::endian::little, "PLY writer assumes little endian");
    std::vector<char> buf;
    buf.reserve(count * 35);
    auto put = [&](const void* p, size_t n) {
        const char* c = static_cast<const char*>(p);
        buf.insert(buf.end(), c, c + n);
    };
    for (size_t i = 0; i < s.size(); ++i) {
        if (s.confidence[i] < min_confidence || s.confidence[i] <= 0) continue;
        put(s.position[i].data(), 12);
        put(s.normal[i].data(), 12);
        put(s.color[i].data(), 3);
        put(&s.radius[i], 4);
        put(&s.confidence[i], 4);
    }
    out.write(buf.data(), std::streamsize(buf.size()));
    if (!out) throw std::runtime_error("failed writing " + path);
}

}  // namespace

MapExportResult SurfelMap::export_to(const MapExportOptions& options) const {
    const std::filesystem::path dir(options.output_dir);
    MapExportResult r;
    if (options.write_map) {
        const float c = config_.stable_confidence;
        const size_t n = stable_count();
        write_atomically((dir / "surfels.ply").string(),
                         [&](const std::string& tmp) { write_surfel_ply(tmp, s_, c, n); });
        TriMesh points;
        for (size_t i = 0; i < s_.size(); ++i) {
            if (s_.confidence[i] < c) continue;
            const auto& p = s_.position[i];
            const auto& nn = s_.normal[i];
            const auto h = points.add_vertex({p.x(), p.y(), p.z()});
            points.set_normal(h, {nn.x(), nn.y(), nn.z()});
            points.set_color(h, {s_.color[i].x(), s_.color[i].y(), s_.color[i].z()});
        }
        write_glb((dir / "surfels.glb").string(), points);  // no faces: glTF POINTS
        r.files.insert(r.files.end(), {"surfels.ply", "surfels.glb"});
    }
    if (options.write_mesh) {
        // The fused volume is freed before the files are written.
        tsdf::MeshArrays mesh = fuse_into_volume().extract_mesh_arrays(options.mesh_min_weight);
        write_mesh_files(std::move(mesh), options, r);
    }
    return r;
}

namespace {

// Checkpoint format: magic, version, then fixed-size fields and counted arrays, all raw
// (io/binary.hpp: native layout, read back by the same build). Version 1.
constexpr uint64_t kStateMagic = 0x66727573'6e637376;  // "vscnsurf"
constexpr uint32_t kStateVersion = 1;
static_assert(sizeof(Eigen::Vector3f) == 12 && sizeof(Rgb8) == 3, "packed Eigen vectors");

}  // namespace

void SurfelMap::save_state(std::ostream& os) const {
    binary::Writer w(os);
    w.value(kStateMagic);
    w.value(kStateVersion);
    w.value(int32_t(time_));
    w.value(K_last_);
    for (size_t v : {last_.updated, last_.added, last_.removed_unstable, last_.removed_free_space})
        w.value(uint64_t(v));
    w.vector(s_.position);
    w.vector(s_.normal);
    w.vector(s_.radius);
    w.vector(s_.confidence);
    w.vector(s_.color);
    w.vector(s_.created);
    w.vector(s_.last_seen);
    w.vector(free_);
    w.value(uint64_t(poses_.size()));
    for (const auto& T : poses_) w.value(Eigen::Matrix4d(T.matrix()));
    w.value(kStateMagic);  // end mark: catches a misaligned read
    w.check("the surfel map state");
}

void SurfelMap::load_state(std::istream& is) {
    binary::Reader r(is, "surfel map state");
    if (r.value<uint64_t>("header") != kStateMagic) r.fail("not a surfel map state");
    const auto version = r.value<uint32_t>("header");
    if (version != kStateVersion)
        throw std::runtime_error("surfel map state version " + std::to_string(version) +
                                 ", this build reads " + std::to_string(kStateVersion));
    // Everything goes into locals first: on an exception this map stays as it was.
    const auto time = r.value<int32_t>("frame count");
    const auto K = r.value<Intrinsics>("camera");
    SurfelFrameStats last;
    last.updated = r.value<uint64_t>("frame stats");
    last.added = r.value<uint64_t>("frame stats");
    last.removed_unstable = r.value<uint64_t>("frame stats");
    last.removed_free_space = r.value<uint64_t>("frame stats");
    SurfelArrays s;
    r.vector(s.position, "positions");
    const uint64_t n = s.position.size();
    r.vector(s.normal, "normals", n);
    r.vector(s.radius, "radii", n);
    r.vector(s.confidence, "confidences", n);
    r.vector(s.color, "colours", n);
    r.vector(s.created, "creation frames", n);
    r.vector(s.last_seen, "last-seen frames", n);
    std::vector<uint32_t> free_list;
    r.vector(free_list, "free list");
    const auto n_poses = r.value<uint64_t>("poses");
    if (time < 0 || n_poses != uint64_t(time) || free_list.size() > n)
        throw std::runtime_error("surfel map state inconsistent: " + std::to_string(time) +
                                 " frames, " + std::to_string(n_poses) + " poses, " +
                                 std::to_string(free_list.size()) + " free of " +
                                 std::to_string(n) + " slots");
    for (uint32_t slot : free_list)
        if (slot >= n || s.confidence[slot] != 0)
            throw std::runtime_error("surfel map state: free slot " + std::to_string(slot) +
                                     " is out of range or live");
    std::vector<Eigen::Isometry3d> poses(n_poses);
    for (auto& T : poses) T.matrix() = r.value<Eigen::Matrix4d>("poses");
    if (r.value<uint64_t>("end mark") != kStateMagic) r.fail("bad end mark");

    s_ = std::move(s);
    free_ = std::move(free_list);
    time_ = time;
    poses_ = std::move(poses);
    K_last_ = K;
    last_ = last;
}

MapStatistics SurfelMap::statistics() const {
    return {"surfels", "surfels", live_count(),
            s_.memory_bytes() + free_.capacity() * sizeof(uint32_t)};
}

}  // namespace vscan::scanner
