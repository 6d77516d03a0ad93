#include "trackers/deform/perturb.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>

#include "raycast/mesh_raycast.hpp"

namespace vscan::deform {
namespace {

Eigen::Vector3d point(const TriMesh& mesh, int i) {
    const auto& p = mesh.point(TriMesh::VertexHandle(i));
    return {p[0], p[1], p[2]};
}

void set_point(TriMesh& mesh, int i, const Eigen::Vector3d& p) {
    mesh.set_point(TriMesh::VertexHandle(i), {float(p.x()), float(p.y()), float(p.z())});
}

/// Box-Muller on the engine's raw output (the same numbers with any standard library).
double gaussian(std::mt19937_64& rng) {
    const double u1 = (double(rng() >> 11) + 0.5) * 0x1.0p-53, u2 = double(rng() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

double uniform(std::mt19937_64& rng) { return double(rng() >> 11) * 0x1.0p-53; }

Eigen::Vector3d random_direction(std::mt19937_64& rng) {
    for (;;) {
        const double x = gaussian(rng), y = gaussian(rng), z = gaussian(rng);
        const Eigen::Vector3d d(x, y, z);
        if (d.norm() > 1e-9) return d.normalized();
    }
}

void bounds(const TriMesh& mesh, Eigen::Vector3d& lo, Eigen::Vector3d& hi) {
    lo = Eigen::Vector3d::Constant(INFINITY);
    hi = -lo;
    for (auto v : mesh.vertices()) {
        const Eigen::Vector3d p = point(mesh, v.idx());
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
    }
}

}  // namespace

double mean_edge_length(const TriMesh& mesh) {
    double sum = 0;
    size_t n = 0;
    for (auto e : mesh.edges()) {
        const auto h = mesh.halfedge_handle(e, 0);
        sum += (point(mesh, mesh.from_vertex_handle(h).idx()) -
                point(mesh, mesh.to_vertex_handle(h).idx()))
                   .norm();
        ++n;
    }
    return n ? sum / double(n) : 0.0;
}

TriMesh add_noise(const TriMesh& mesh, double sigma, uint64_t seed) {
    TriMesh out = mesh;
    std::mt19937_64 rng(seed);
    for (auto v : out.vertices()) {
        const double x = gaussian(rng), y = gaussian(rng), z = gaussian(rng);
        set_point(out, v.idx(), point(out, v.idx()) + sigma * Eigen::Vector3d(x, y, z));
    }
    return out;
}

TriMesh add_outliers(const TriMesh& mesh, double fraction, double min_offset, double max_offset,
                     uint64_t seed) {
    TriMesh out = mesh;
    std::mt19937_64 rng(seed);
    std::vector<int> order(out.n_vertices());
    std::iota(order.begin(), order.end(), 0);
    // Fisher-Yates on the engine's raw output.
    for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[size_t(rng() % i)]);
    const size_t count = size_t(std::round(std::clamp(fraction, 0.0, 1.0) * double(order.size())));
    for (size_t k = 0; k < count; ++k) {
        const Eigen::Vector3d d = random_direction(rng);
        const double len = min_offset + (max_offset - min_offset) * uniform(rng);
        set_point(out, order[k], point(out, order[k]) + len * d);
    }
    return out;
}

icp::PointCloud render_view(const TriMesh& mesh, const Eigen::Vector3d& direction, int width,
                            int height, double distance, std::vector<int>* visible) {
    Eigen::Vector3d lo, hi;
    bounds(mesh, lo, hi);
    const Eigen::Vector3d centre = 0.5 * (lo + hi);
    const double D = (hi - lo).norm();
    // Camera z along `direction`, y roughly down the world's -y (any up vector not parallel).
    const Eigen::Vector3d z = direction.normalized();
    Eigen::Vector3d up =
        std::fabs(z.y()) < 0.9 ? Eigen::Vector3d(0, -1, 0) : Eigen::Vector3d(0, 0, 1);
    const Eigen::Vector3d x = up.cross(z).normalized(), y = z.cross(x);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear().col(0) = x;
    T.linear().col(1) = y;
    T.linear().col(2) = z;
    T.translation() = centre - distance * D * z;
    // Focal length so that the bounding sphere fills the smaller image side.
    Intrinsics K;
    K.width = width;
    K.height = height;
    const double f = 0.5 * std::min(width, height) * (distance * D) / (0.55 * D);
    K.fx = K.fy = f;
    K.cx = 0.5 * (width - 1);
    K.cy = 0.5 * (height - 1);
    const raycast::MeshScene scene(mesh);
    raycast::RenderOptions options;
    options.interpolate_normals = false;
    const raycast::MeshRender r = scene.render(K, T, options);
    icp::PointCloud cloud;
    for (int v = 0; v < height; ++v)
        for (int u = 0; u < width; ++u) {
            const float d = r.depth(u, v);
            if (!(d > 0)) continue;
            const Eigen::Vector3f pc = K.backproject(float(u), float(v), d);
            cloud.points.push_back((T * pc.cast<double>()).cast<float>());
            const Eigen::Vector3f n = r.normals(u, v);
            cloud.normals.push_back(
                n.allFinite() ? Eigen::Vector3f((T.linear() * n.cast<double>()).cast<float>())
                              : Eigen::Vector3f(0, 0, 1));
        }
    if (visible) {
        visible->clear();
        const Eigen::Isometry3d Tcw = T.inverse();
        for (auto vh : mesh.vertices()) {
            const Eigen::Vector3f pc = (Tcw * point(mesh, vh.idx())).cast<float>();
            float u, v;
            if (!K.project(pc, u, v)) continue;
            const int iu = int(std::lround(u)), iv = int(std::lround(v));
            if (iu < 0 || iv < 0 || iu >= width || iv >= height) continue;
            const float d = r.depth(iu, iv);
            if (d > 0 && std::fabs(d - pc.z()) < 0.01 * D) visible->push_back(vh.idx());
        }
    }
    return cloud;
}

icp::PointCloud sample_surface(const TriMesh& mesh, size_t count, uint64_t seed) {
    std::vector<std::array<Eigen::Vector3d, 3>> tris;
    std::vector<double> cdf;
    double total = 0;
    for (auto f : mesh.faces()) {
        std::array<Eigen::Vector3d, 3> t;
        int k = 0;
        for (auto v : mesh.fv_range(f))
            if (k < 3) t[size_t(k++)] = point(mesh, v.idx());
        if (k != 3) continue;
        total += 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).norm();
        tris.push_back(t);
        cdf.push_back(total);
    }
    icp::PointCloud out;
    if (tris.empty() || !(total > 0)) return out;
    std::mt19937_64 rng(seed);
    for (size_t i = 0; i < count; ++i) {
        const double a = uniform(rng) * total;
        const size_t f = std::min(
            tris.size() - 1, size_t(std::lower_bound(cdf.begin(), cdf.end(), a) - cdf.begin()));
        double u = uniform(rng), v = uniform(rng);
        if (u + v > 1) {
            u = 1 - u;
            v = 1 - v;
        }
        const auto& t = tris[f];
        const Eigen::Vector3d p = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
        Eigen::Vector3d n = (t[1] - t[0]).cross(t[2] - t[0]);
        n = n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d::UnitZ();
        out.points.push_back(p.cast<float>());
        out.normals.push_back(n.cast<float>());
    }
    return out;
}

VertexError vertex_error(const std::vector<Eigen::Vector3d>& result, const TriMesh& truth,
                         const std::vector<int>& subset) {
    if (result.size() != truth.n_vertices())
        throw std::invalid_argument("vertex_error: result and ground truth differ in vertex count");
    Eigen::Vector3d lo, hi;
    bounds(truth, lo, hi);
    const double D = (hi - lo).norm();
    std::vector<double> e;
    const auto add = [&](int i) {
        e.push_back((result[size_t(i)] - point(truth, i)).norm() / D * 100.0);
    };
    if (subset.empty())
        for (size_t i = 0; i < result.size(); ++i) add(int(i));
    else
        for (int i : subset) add(i);
    VertexError out;
    out.count = e.size();
    if (e.empty()) return out;
    double sq = 0;
    for (double x : e) sq += x * x;
    out.rmse = std::sqrt(sq / double(e.size()));
    out.max = *std::max_element(e.begin(), e.end());
    std::nth_element(e.begin(), e.begin() + std::ptrdiff_t(e.size() / 2), e.end());
    out.median = e[e.size() / 2];
    return out;
}

std::vector<int> farthest_points(const TriMesh& mesh, int count) {
    const size_t n = mesh.n_vertices();
    std::vector<int> out;
    if (n == 0 || count <= 0) return out;
    std::vector<double> d(n, INFINITY);
    int next = 0;
    for (int k = 0; k < count && size_t(k) < n; ++k) {
        out.push_back(next);
        const Eigen::Vector3d p = point(mesh, next);
        double best = -1;
        for (size_t i = 0; i < n; ++i) {
            d[i] = std::min(d[i], (point(mesh, int(i)) - p).norm());
            if (d[i] > best) {
                best = d[i];
                next = int(i);
            }
        }
    }
    return out;
}

}  // namespace vscan::deform
