#include "raycast/mesh_raycast.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "icp/kdtree.hpp"

namespace vscan::raycast {
namespace {

using Vec3 = Eigen::Vector3f;
constexpr float kInf = std::numeric_limits<float>::infinity();
const Rgb8 kDefaultGrey(200, 200, 200);

void check_device(RTCDevice device, const char* what) {
    const RTCError e = rtcGetDeviceError(device);
    if (e != RTC_ERROR_NONE)
        throw std::runtime_error(std::string("Embree error ") + std::to_string(int(e)) + " in " +
                                 what);
}

// One Embree device for the process (Embree's advice: a device owns the thread pool and
// caches); each scene keeps a reference, so the device outlives every scene.
RTCDevice shared_device() {
    static const RTCDevice device = [] {
        RTCDevice d = rtcNewDevice(nullptr);
        if (!d) throw std::runtime_error("Embree: cannot create a device");
        return d;
    }();
    rtcRetainDevice(device);
    return device;
}

// Ray packet width: primary rays of neighbouring pixels are coherent, so Embree's packet
// traversal amortises node tests across them.
constexpr int kPacket = 8;

// Flat copies of what rays and point queries read (Embree has its own copy for the BVH).
struct Geometry {
    std::vector<Vec3> positions;          // per vertex
    std::vector<Vec3> normals;            // per vertex (empty when unusable)
    std::vector<Eigen::Vector3f> colors;  // per vertex, 0..255 (empty when none)
    std::vector<Eigen::Vector3i> tris;    // per primitive
    std::vector<int> face_id;             // primitive -> OpenMesh face index

    [[nodiscard]] Vec3 face_normal(unsigned prim) const {
        const auto& t = tris[prim];
        return (positions[t[1]] - positions[t[0]]).cross(positions[t[2]] - positions[t[0]]);
    }
};

using VertexTree = icp::KdTree<Vec3>;

}  // namespace

struct MeshScene::Impl : Geometry {
    TriMesh mesh;
    RTCDevice device = nullptr;
    RTCScene scene = nullptr;
    // Built on the first closest-point query (rendering never needs it).
    std::once_flag tree_once;
    // The vertices that belong to a triangle, and the tree over them.
    std::vector<Vec3> tree_points;
    icp::VectorAdaptor<Vec3> cloud{&tree_points};
    std::unique_ptr<VertexTree> tree;

    const VertexTree& vertex_tree() {
        std::call_once(tree_once, [this] {
            std::vector<char> used(positions.size(), 0);
            for (const auto& t : tris)
                for (int k = 0; k < 3; ++k) used[t[k]] = 1;
            for (size_t i = 0; i < positions.size(); ++i)
                if (used[i]) tree_points.push_back(positions[i]);
            tree = std::make_unique<VertexTree>(3, cloud,
                                                nanoflann::KDTreeSingleIndexAdaptorParams(16));
        });
        return *tree;
    }
};

namespace {

struct PointQueryData {
    const Geometry* impl = nullptr;
    Vec3 closest = Vec3::Constant(std::numeric_limits<float>::quiet_NaN());
    unsigned prim = RTC_INVALID_GEOMETRY_ID;
    float distance = std::numeric_limits<float>::infinity();
};

// Embree calls this for every triangle whose bounds intersect the query sphere; shrinking the
// radius prunes the rest of the traversal (Embree's closest_point tutorial).
bool point_query_callback(RTCPointQueryFunctionArguments* args) {
    auto* data = static_cast<PointQueryData*>(args->userPtr);
    const auto& impl = *data->impl;
    const auto& t = impl.tris[args->primID];
    const Vec3 p(args->query->x, args->query->y, args->query->z);
    const Vec3 q = closest_point_on_triangle(p, impl.positions[t[0]], impl.positions[t[1]],
                                             impl.positions[t[2]]);
    const float d = (q - p).norm();
    if (d < args->query->radius) {
        args->query->radius = d;
        data->closest = q;
        data->distance = d;
        data->prim = args->primID;
        return true;
    }
    return false;
}

}  // namespace

Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
    // Ericson 2005, 5.1.5: test the Voronoi regions of the vertices, then of the edges, else
    // the point projects inside the face.
    const Vec3 ab = b - a, ac = c - a, ap = p - a;
    const float d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return a;
    const Vec3 bp = p - b;
    const float d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return b;
    const float vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) {
        const float den = d1 - d3;
        return den > 0 ? Vec3(a + (d1 / den) * ab) : a;
    }
    const Vec3 cp = p - c;
    const float d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return c;
    const float vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) {
        const float den = d2 - d6;
        return den > 0 ? Vec3(a + (d2 / den) * ac) : a;
    }
    const float va = d3 * d6 - d5 * d4;
    if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
        const float den = (d4 - d3) + (d5 - d6);
        return den > 0 ? Vec3(b + ((d4 - d3) / den) * (c - b)) : b;
    }
    const float sum = va + vb + vc;
    if (!(sum > 0)) {
        // Degenerate (collinear) triangle that fell through: closest of the three edges.
        auto on_segment = [&](const Vec3& s, const Vec3& e) {
            const Vec3 d = e - s;
            const float len2 = d.squaredNorm();
            const float t = len2 > 0 ? std::clamp(d.dot(p - s) / len2, 0.0f, 1.0f) : 0.0f;
            return Vec3(s + t * d);
        };
        Vec3 best = on_segment(a, b);
        for (const Vec3& q : {on_segment(b, c), on_segment(c, a)})
            if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
        return best;
    }
    const float denom = 1.0f / sum;
    return a + ab * (vb * denom) + ac * (vc * denom);
}

MeshScene::MeshScene(const TriMesh& mesh) : impl_(std::make_unique<Impl>()) {
    auto& m = *impl_;
    m.mesh = mesh;
    const size_t nv = mesh.n_vertices();
    m.positions.resize(nv);
    bool normals_ok = mesh.has_vertex_normals() && nv > 0;
    bool any_color = false;
    if (normals_ok) m.normals.resize(nv);
    if (mesh.has_vertex_colors()) m.colors.resize(nv);
    for (const auto vh : mesh.all_vertices()) {
        const int i = vh.idx();
        const auto& p = mesh.point(vh);
        m.positions[i] = Vec3(p[0], p[1], p[2]);
        if (normals_ok) {
            const auto& n = mesh.normal(vh);
            const Vec3 nn(n[0], n[1], n[2]);
            if (!(std::abs(nn.squaredNorm() - 1.0f) < 0.1f)) normals_ok = false;
            m.normals[i] = nn;
        }
        if (!m.colors.empty()) {
            const auto& c = mesh.color(vh);
            m.colors[i] = Vec3(c[0], c[1], c[2]);
            any_color = any_color || c[0] || c[1] || c[2];
        }
    }
    if (!normals_ok) m.normals.clear();
    if (!any_color) m.colors.clear();

    m.tris.reserve(mesh.n_faces());
    m.face_id.reserve(mesh.n_faces());
    for (const auto fh : mesh.faces()) {
        Eigen::Vector3i t;
        int k = 0;
        for (const auto vh : mesh.fv_range(fh)) {
            if (k < 3) t[k] = vh.idx();
            ++k;
        }
        if (k != 3) continue;  // TriMesh faces are triangles; be defensive anyway
        m.tris.push_back(t);
        m.face_id.push_back(fh.idx());
    }

    m.device = shared_device();
    m.scene = rtcNewScene(m.device);
    rtcSetSceneBuildQuality(m.scene, RTC_BUILD_QUALITY_HIGH);
    if (!m.tris.empty()) {
        RTCGeometry geom = rtcNewGeometry(m.device, RTC_GEOMETRY_TYPE_TRIANGLE);
        auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
            geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), nv));
        auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
            geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), m.tris.size()));
        check_device(m.device, "buffer allocation");
        for (size_t i = 0; i < nv; ++i)
            for (int k = 0; k < 3; ++k) vb[3 * i + k] = m.positions[i][k];
        for (size_t i = 0; i < m.tris.size(); ++i)
            for (int k = 0; k < 3; ++k) ib[3 * i + k] = unsigned(m.tris[i][k]);
        rtcCommitGeometry(geom);
        rtcAttachGeometry(m.scene, geom);
        rtcReleaseGeometry(geom);
    }
    rtcCommitScene(m.scene);
    check_device(m.device, "scene build");
}

MeshScene::~MeshScene() {
    if (impl_) {
        if (impl_->scene) rtcReleaseScene(impl_->scene);
        if (impl_->device) rtcReleaseDevice(impl_->device);
    }
}

const TriMesh& MeshScene::mesh() const { return impl_->mesh; }
size_t MeshScene::triangle_count() const { return impl_->tris.size(); }
bool MeshScene::has_colors() const { return !impl_->colors.empty(); }
bool MeshScene::has_vertex_normals() const { return !impl_->normals.empty(); }

MeshRender MeshScene::render(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera) const {
    return render(K, T_world_camera, RenderOptions{});
}

MeshRender MeshScene::render(const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
                             const RenderOptions& options) const {
    if (!K.is_valid()) throw std::invalid_argument("MeshScene::render: invalid intrinsics");
    const int W = K.width, H = K.height;
    MeshRender out;
    out.depth = DepthImage(W, H, 0.0f);
    out.normals = PointMap(W, H, invalid_point());
    out.color = ColorImage(W, H, Rgb8(0, 0, 0));
    out.face = Image<int>(W, H, -1);
    const auto& m = *impl_;
    if (m.tris.empty()) return out;

    const Eigen::Matrix3f R = T_world_camera.rotation().cast<float>();
    const Vec3 origin = T_world_camera.translation().cast<float>();
    const bool use_vn = options.interpolate_normals && !m.normals.empty();
    const bool use_color = !m.colors.empty();
    const float fx = float(K.fx), fy = float(K.fy), cx = float(K.cx), cy = float(K.cy);

    // With the camera-frame direction ((u - cx) / fx, (v - cy) / fy, 1), the ray parameter t
    // of a hit is its camera-frame z, i.e. the depth.
    auto shade_hit = [&](int u, int v, const Vec3& dir_cam, float t, unsigned prim, float bu,
                         float bv) {
        const auto& tri = m.tris[prim];
        const float w0 = 1.0f - bu - bv;
        Vec3 n_world =
            use_vn ? Vec3(w0 * m.normals[tri[0]] + bu * m.normals[tri[1]] + bv * m.normals[tri[2]])
                   : m.face_normal(prim);
        Vec3 n = R.transpose() * n_world;
        const float len = n.norm();
        if (len > 0) {
            n /= len;
            if (n.dot(dir_cam) > 0) n = -n;
        } else {
            n = -dir_cam.normalized();
        }
        out.depth(u, v) = t;
        out.normals(u, v) = n;
        out.face(u, v) = m.face_id[prim];
        if (use_color) {
            const Vec3 c = w0 * m.colors[tri[0]] + bu * m.colors[tri[1]] + bv * m.colors[tri[2]];
            out.color(u, v) = (c.array() + 0.5f).min(255.0f).max(0.0f).cast<uint8_t>().matrix();
        } else {
            out.color(u, v) = kDefaultGrey;
        }
    };

    tbb::parallel_for(tbb::blocked_range<int>(0, H), [&](const tbb::blocked_range<int>& rows) {
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (int v = rows.begin(); v != rows.end(); ++v) {
            for (int u0 = 0; u0 < W; u0 += kPacket) {
                alignas(32) int valid[kPacket];
                alignas(32) RTCRayHit8 rh;
                Vec3 dir_cam[kPacket];
                for (int i = 0; i < kPacket; ++i) {
                    const int u = u0 + i;
                    valid[i] = u < W ? -1 : 0;
                    dir_cam[i] = Vec3((float(u) - cx) / fx, (float(v) - cy) / fy, 1.0f);
                    const Vec3 d = R * dir_cam[i];
                    rh.ray.org_x[i] = origin.x();
                    rh.ray.org_y[i] = origin.y();
                    rh.ray.org_z[i] = origin.z();
                    rh.ray.dir_x[i] = d.x();
                    rh.ray.dir_y[i] = d.y();
                    rh.ray.dir_z[i] = d.z();
                    rh.ray.tnear[i] = options.min_depth;
                    rh.ray.tfar[i] = options.max_depth;
                    rh.ray.time[i] = 0;
                    rh.ray.mask[i] = 0xFFFFFFFFu;
                    rh.ray.id[i] = unsigned(i);
                    rh.ray.flags[i] = 0;
                    rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
                    rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
                }
                rtcIntersect8(valid, m.scene, &ctx, &rh);
                for (int i = 0; i < kPacket; ++i) {
                    if (!valid[i] || rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) continue;
                    const int u = u0 + i;
                    unsigned prim = rh.hit.primID[i];
                    float t = rh.ray.tfar[i], bu = rh.hit.u[i], bv = rh.hit.v[i];
                    if (options.cull_back_faces) {
                        // Re-trace past back faces one ray at a time (rare: only for culled
                        // views, whose walls are few).
                        const Vec3 d = R * dir_cam[i];
                        bool found = true;
                        for (int guard = 0; guard < 64 && m.face_normal(prim).dot(d) > 0; ++guard) {
                            RTCRayHit r1;
                            r1.ray.org_x = origin.x();
                            r1.ray.org_y = origin.y();
                            r1.ray.org_z = origin.z();
                            r1.ray.dir_x = d.x();
                            r1.ray.dir_y = d.y();
                            r1.ray.dir_z = d.z();
                            r1.ray.tnear = std::nextafter(t, kInf) + 1e-6f * t;
                            r1.ray.tfar = options.max_depth;
                            r1.ray.time = 0;
                            r1.ray.mask = 0xFFFFFFFFu;
                            r1.ray.id = 0;
                            r1.ray.flags = 0;
                            r1.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                            r1.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
                            RTCIntersectContext c1;
                            rtcInitIntersectContext(&c1);
                            rtcIntersect1(m.scene, &c1, &r1);
                            if (r1.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
                                found = false;
                                break;
                            }
                            prim = r1.hit.primID;
                            t = r1.ray.tfar;
                            bu = r1.hit.u;
                            bv = r1.hit.v;
                        }
                        if (!found || m.face_normal(prim).dot(d) > 0) continue;
                    }
                    shade_hit(u, v, dir_cam[i], t, prim, bu, bv);
                }
            }
        }
    });
    return out;
}

float MeshScene::closest_point(const Eigen::Vector3f& p, Eigen::Vector3f* closest,
                               int* face) const {
    const auto& m = *impl_;
    if (m.tris.empty()) {
        if (closest) *closest = Vec3::Constant(std::numeric_limits<float>::quiet_NaN());
        if (face) *face = -1;
        return kInf;
    }
    // Embree visits every triangle whose bounds meet the query sphere, in no particular order,
    // so an infinite start radius tests many triangles before it shrinks. The nearest vertex
    // (k-d tree) bounds the distance from above, so one query with that radius is exact and
    // only touches the triangles around the answer. Should rounding leave it empty, the
    // radius grows until a triangle is found.
    float radius = kInf;
    if (p.allFinite()) {
        uint32_t nearest = 0;
        float d2 = kInf;
        nanoflann::KNNResultSet<float, uint32_t> result(1);
        result.init(&nearest, &d2);
        impl_->vertex_tree().findNeighbors(result, p.data(), nanoflann::SearchParams());
        radius = std::sqrt(d2) * (1.0f + 1e-5f) + 1e-7f;
    }
    PointQueryData data;
    data.impl = &m;
    for (;; radius *= 2.0f) {
        alignas(16) RTCPointQuery query;
        query.x = p.x();
        query.y = p.y();
        query.z = p.z();
        query.time = 0;
        query.radius = radius;
        RTCPointQueryContext ctx;
        rtcInitPointQueryContext(&ctx);
        rtcPointQuery(m.scene, &query, &ctx, point_query_callback, &data);
        if (data.prim != RTC_INVALID_GEOMETRY_ID || !(radius < kInf)) break;
    }
    if (data.prim == RTC_INVALID_GEOMETRY_ID) {
        // Only for non-finite queries: nothing could be compared against.
        if (closest) *closest = data.closest;
        if (face) *face = -1;
        return kInf;
    }
    if (closest) *closest = data.closest;
    if (face) *face = m.face_id[data.prim];
    return data.distance;
}

bool MeshScene::occluded(const Eigen::Vector3f& from, const Eigen::Vector3f& to) const {
    const auto& m = *impl_;
    if (m.tris.empty()) return false;
    const Vec3 d = to - from;
    RTCRay ray;
    ray.org_x = from.x();
    ray.org_y = from.y();
    ray.org_z = from.z();
    ray.dir_x = d.x();
    ray.dir_y = d.y();
    ray.dir_z = d.z();
    ray.tnear = 1e-4f;
    ray.tfar = 1.0f - 1e-4f;
    ray.time = 0;
    ray.mask = 0xFFFFFFFFu;
    ray.id = 0;
    ray.flags = 0;
    RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    rtcOccluded1(m.scene, &ctx, &ray);
    // Embree marks an occluded ray by setting tfar to -inf.
    return ray.tfar < 0;
}

ColorImage shade(const MeshRender& render, const Eigen::Vector3f& light_dir_camera) {
    const int W = render.depth.width, H = render.depth.height;
    ColorImage out(W, H, Rgb8(30, 30, 30));
    const Vec3 l = light_dir_camera.normalized();
    const float ambient = 0.3f, diffuse = 0.7f;
    tbb::parallel_for(0, H, [&](int v) {
        for (int u = 0; u < W; ++u) {
            const Vec3& n = render.normals(u, v);
            if (!valid(n) || !(render.depth(u, v) > 0)) continue;
            const float k = ambient + diffuse * std::max(0.0f, n.dot(l));
            const Vec3 c = render.color(u, v).cast<float>() * k;
            out(u, v) = (c.array() + 0.5f).min(255.0f).max(0.0f).cast<uint8_t>().matrix();
        }
    });
    return out;
}

Eigen::Isometry3d auto_viewpoint(const TriMesh& mesh, const Intrinsics& K) {
    return auto_viewpoint(mesh, K, Vec3(0, -1, 0));
}

Eigen::Isometry3d auto_viewpoint(const TriMesh& mesh, const Intrinsics& K,
                                 const Eigen::Vector3f& up_world) {
    if (!K.is_valid()) throw std::invalid_argument("auto_viewpoint: invalid intrinsics");
    if (!(up_world.norm() > 0)) throw std::invalid_argument("auto_viewpoint: zero up vector");
    Eigen::AlignedBox3d box;
    for (const auto vh : mesh.vertices()) {
        const auto& p = mesh.point(vh);
        box.extend(Eigen::Vector3d(p[0], p[1], p[2]));
    }
    if (box.isEmpty()) box.extend(Eigen::Vector3d::Zero());
    const double radius = std::max(0.5 * box.diagonal().norm(), 1e-3);

    // The viewing direction: from the front-upper-right, towards -offset.
    const Eigen::Vector3d up = up_world.cast<double>().normalized();
    Eigen::Vector3d right = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(up) * up;
    if (right.norm() < 0.1)
        right = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(up) * up;
    right.normalize();
    const Eigen::Vector3d front = right.cross(up);
    const Eigen::Vector3d offset = (0.5 * right + 0.45 * up + 1.0 * front).normalized();
    const Eigen::Vector3d z = -offset;
    const Eigen::Vector3d x = z.cross(up).normalized();
    const Eigen::Vector3d y = z.cross(x);

    // The vertices in the view's axes about the box centre (a, b across, c along the view).
    const Eigen::Vector3d center = box.center();
    std::vector<Eigen::Vector3d> q;
    q.reserve(mesh.n_vertices());
    for (const auto vh : mesh.vertices()) {
        const auto& p = mesh.point(vh);
        const Eigen::Vector3d d = Eigen::Vector3d(p[0], p[1], p[2]) - center;
        q.emplace_back(x.dot(d), y.dot(d), z.dot(d));
    }
    if (q.empty()) q.emplace_back(Eigen::Vector3d::Zero());

    // Frame the vertices, not the bounding sphere: the camera at (sx, sy, -dist) in those axes
    // sees vertex (a, b, c) at (a - sx, b - sy) / (c + dist) in normalised image coordinates,
    // which must stay within 95 % of the half field of view on each side (tan_x, tan_y) and in
    // front of the camera. The distance is the least that fits, then the camera shifts across
    // to centre the picture, a few times (each shift changes the fit a little). A scan's few
    // stray fragments would shrink the picture: the fit keeps 99.5 % of the vertices in view
    // (all of them when there are fewer than 200).
    const double tan_x = 0.95 * 0.5 * K.width / std::abs(K.fx);
    const double tan_y = 0.95 * 0.5 * K.height / std::abs(K.fy);
    const double near = 0.05 * radius;
    std::vector<double> values(q.size());
    const auto quantile = [&](double fraction) {                 // of `values`, reordering it
        const double at = fraction * double(values.size() - 1);  // outward: the extremes of few
        const size_t k = size_t(fraction < 0.5 ? std::floor(at) : std::ceil(at));
        std::nth_element(values.begin(), values.begin() + std::ptrdiff_t(k), values.end());
        return values[k];
    };
    double sx = 0, sy = 0;
    const auto fit_distance = [&] {
        for (size_t i = 0; i < q.size(); ++i) {
            const Eigen::Vector3d& v = q[i];
            values[i] = std::max({near - v.z(), std::abs(v.x() - sx) / tan_x - v.z(),
                                  std::abs(v.y() - sy) / tan_y - v.z()});
        }
        return std::max(0.0, quantile(0.995));
    };
    double dist = fit_distance();
    for (int round = 0; round < 4; ++round) {
        const auto middle = [&](auto coordinate) {  // of the kept 99.5 %, normalised
            for (size_t i = 0; i < q.size(); ++i)
                values[i] = coordinate(q[i]) / std::max(q[i].z() + dist, near);
            return 0.5 * (quantile(0.0025) + quantile(0.9975));
        };
        const double mx = middle([&](const Eigen::Vector3d& v) { return v.x() - sx; });
        const double my = middle([&](const Eigen::Vector3d& v) { return v.y() - sy; });
        sx += mx * dist;
        sy += my * dist;
        dist = fit_distance();
    }

    Eigen::Matrix3d Rwc;
    Rwc.col(0) = x;
    Rwc.col(1) = y;
    Rwc.col(2) = z;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Rwc;
    T.translation() = center + sx * x + sy * y - dist * z;
    return T;
}

}  // namespace vscan::raycast
