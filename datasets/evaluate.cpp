#include "datasets/evaluate.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>

#include <tbb/parallel_for.h>

#include "icp/kabsch.hpp"
#include "io/association.hpp"
#include "raycast/mesh_raycast.hpp"

namespace vscan::eval {
namespace {

std::vector<std::pair<size_t, size_t>> match_stamps(const Trajectory& gt, const Trajectory& est,
                                                    double max_difference) {
    std::vector<double> a, b;
    for (const auto& p : gt) a.push_back(p.timestamp);
    for (const auto& p : est) b.push_back(p.timestamp);
    return associate(a, b, max_difference);
}

}  // namespace

ErrorStats error_stats(std::vector<double> e) {
    ErrorStats s;
    s.count = e.size();
    if (e.empty()) return s;
    const double n = double(e.size());
    double sum = 0, sq = 0;
    for (double x : e) sum += x, sq += x * x;
    s.mean = sum / n;
    s.rmse = std::sqrt(sq / n);
    s.std = std::sqrt(std::max(0.0, sq / n - s.mean * s.mean));
    std::sort(e.begin(), e.end());
    s.min = e.front();
    s.max = e.back();
    // numpy.median: the mean of the two middle values for an even count.
    const size_t m = e.size() / 2;
    s.median = e.size() % 2 ? e[m] : 0.5 * (e[m - 1] + e[m]);
    return s;
}

AteResult compute_ate(const Trajectory& gt, const Trajectory& est, double max_difference,
                      bool with_scale) {
    AteResult r;
    r.matches = match_stamps(gt, est, max_difference);
    if (r.matches.size() < 2)
        throw std::invalid_argument("only " + std::to_string(r.matches.size()) +
                                    " poses match between the trajectories (max difference " +
                                    std::to_string(max_difference) +
                                    " s); at least 2 are needed — check the timestamps");
    const size_t n = r.matches.size();
    Eigen::Matrix3Xd model(3, n), data(3, n);  // model = estimate, data = ground truth
    for (size_t k = 0; k < n; ++k) {
        data.col(k) = gt[r.matches[k].first].T_world_camera.translation();
        model.col(k) = est[r.matches[k].second].T_world_camera.translation();
    }
    // Horn (1987) / Umeyama (1991) with the determinant fix so the result is a proper rotation,
    // as evaluate_ate.py's align().
    const icp::SimilarityFit fit = icp::fit_similarity(model, data, with_scale);
    r.rotation = fit.rotation;
    r.translation = fit.translation;
    r.scale = fit.scale;
    r.errors.resize(n);
    for (size_t k = 0; k < n; ++k)
        r.errors[k] = (r.scale * r.rotation * model.col(k) + r.translation - data.col(k)).norm();
    r.error = error_stats(r.errors);
    return r;
}

RpeResult compute_rpe(const Trajectory& gt, const Trajectory& est, double delta, DeltaUnit unit,
                      double max_difference) {
    const auto m = match_stamps(gt, est, max_difference);
    if (m.size() < 2)
        throw std::invalid_argument("only " + std::to_string(m.size()) +
                                    " poses match between the trajectories; RPE needs 2");
    if (!(delta > 0)) throw std::invalid_argument("RPE delta must be positive");
    // Distance travelled along the ground truth up to each match (for metre intervals).
    std::vector<double> travelled(m.size(), 0.0);
    for (size_t k = 1; k < m.size(); ++k)
        travelled[k] = travelled[k - 1] + (gt[m[k].first].T_world_camera.translation() -
                                           gt[m[k - 1].first].T_world_camera.translation())
                                              .norm();
    std::vector<double> et, er;
    for (size_t i = 0; i < m.size(); ++i) {
        size_t j = i + size_t(std::llround(delta));
        if (unit != DeltaUnit::kFrames) {
            // The match closest to one interval later, as evaluate_rpe.py's find_closest_index;
            // once that is the last pose the interval runs past the end.
            auto value = [&](size_t k) {
                return unit == DeltaUnit::kSeconds ? est[m[k].second].timestamp : travelled[k];
            };
            const double target = value(i) + delta;
            j = i + 1;
            while (j + 1 < m.size() &&
                   std::abs(value(j + 1) - target) <= std::abs(value(j) - target))
                ++j;
            if (j + 1 == m.size()) break;
        }
        if (j >= m.size() || j == i) break;
        const Eigen::Isometry3d Q =
            gt[m[i].first].T_world_camera.inverse() * gt[m[j].first].T_world_camera;
        const Eigen::Isometry3d P =
            est[m[i].second].T_world_camera.inverse() * est[m[j].second].T_world_camera;
        const Eigen::Isometry3d E = Q.inverse() * P;
        et.push_back(E.translation().norm());
        er.push_back(Eigen::AngleAxisd(E.rotation()).angle() * 180.0 / M_PI);
    }
    RpeResult r;
    r.pairs = et.size();
    if (et.empty())
        throw std::invalid_argument("the trajectories are shorter than the RPE interval");
    r.translation = error_stats(et);
    r.rotation = error_stats(er);
    return r;
}

Eigen::Isometry3d align_poses(const Trajectory& gt, const Trajectory& est, double max_difference) {
    const auto matches = match_stamps(gt, est, max_difference);
    if (matches.empty()) throw std::invalid_argument("no poses match between the trajectories");
    // Chordal L2 mean of the rotations of T_gt_i · T_est_i⁻¹: average the rotation matrices
    // and project onto SO(3).
    Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
    for (const auto& [i, j] : matches)
        R_sum += (gt[i].T_world_camera * est[j].T_world_camera.inverse()).rotation();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = icp::closest_rotation(R_sum);
    // With the rotation fixed, the translation minimising Σ |R p_est + t - p_gt|² over the
    // camera centres is the one that makes the aligned centroids coincide.
    Eigen::Vector3d c_gt = Eigen::Vector3d::Zero(), c_est = Eigen::Vector3d::Zero();
    for (const auto& [i, j] : matches) {
        c_gt += gt[i].T_world_camera.translation();
        c_est += est[j].T_world_camera.translation();
    }
    c_gt /= double(matches.size());
    c_est /= double(matches.size());
    T.translation() = c_gt - T.linear() * c_est;
    return T;
}

std::vector<Eigen::Vector3f> sample_surface(const TriMesh& mesh, size_t n, uint32_t seed) {
    std::vector<Eigen::Vector3f> pts;
    std::vector<std::array<Eigen::Vector3f, 3>> tris;
    std::vector<double> cdf;
    double area = 0;
    for (const auto& f : mesh.faces()) {
        std::array<Eigen::Vector3f, 3> t;
        int k = 0;
        for (const auto& v : f.vertices()) {
            const auto& p = mesh.point(v);
            t[k++] = {p[0], p[1], p[2]};
        }
        area += 0.5 * double((t[1] - t[0]).cross(t[2] - t[0]).norm());
        tris.push_back(t);
        cdf.push_back(area);
    }
    if (tris.empty() || area <= 0) return pts;
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    pts.reserve(n);
    for (size_t s = 0; s < n; ++s) {
        const size_t i = std::min<size_t>(
            tris.size() - 1, std::lower_bound(cdf.begin(), cdf.end(), U(rng) * area) - cdf.begin());
        // Uniform point in a triangle: reflect (a, b) into the lower half of the unit square.
        double a = U(rng), b = U(rng);
        if (a + b > 1) a = 1 - a, b = 1 - b;
        const auto& t = tris[i];
        pts.push_back(t[0] + float(a) * (t[1] - t[0]) + float(b) * (t[2] - t[0]));
    }
    return pts;
}

MeshAccuracy compare_meshes(const TriMesh& mesh, const TriMesh& gt, size_t samples, uint32_t seed) {
    MeshAccuracy r;
    const raycast::MeshScene gt_scene(gt), mesh_scene(mesh);
    auto distances = [](const raycast::MeshScene& scene, const std::vector<Eigen::Vector3f>& pts) {
        std::vector<double> d(pts.size());
        tbb::parallel_for(size_t(0), pts.size(),
                          [&](size_t i) { d[i] = scene.closest_point(pts[i]); });
        return d;
    };
    const auto acc = distances(gt_scene, sample_surface(mesh, samples, seed));
    const auto comp = distances(mesh_scene, sample_surface(gt, samples, seed + 1));
    r.accuracy = error_stats(acc);
    if (!acc.empty()) {
        auto sorted = acc;
        std::sort(sorted.begin(), sorted.end());
        r.accuracy_p90 = sorted[std::min(sorted.size() - 1, size_t(0.9 * double(sorted.size())))];
    }
    r.completeness_dist = error_stats(comp);
    auto fraction = [&](double d) {
        if (comp.empty()) return 0.0;
        return double(std::count_if(comp.begin(), comp.end(), [d](double x) { return x <= d; })) /
               double(comp.size());
    };
    r.completeness_1cm = fraction(0.01);
    r.completeness_2cm = fraction(0.02);
    r.completeness_5cm = fraction(0.05);
    r.vertex_error.resize(mesh.n_vertices());
    tbb::parallel_for(size_t(0), size_t(mesh.n_vertices()), [&](size_t i) {
        const auto& p = mesh.point(TriMesh::VertexHandle(int(i)));
        r.vertex_error[i] = gt_scene.closest_point({p[0], p[1], p[2]});
    });
    return r;
}

void transform_mesh(TriMesh& mesh, const Eigen::Isometry3d& T) {
    const Eigen::Matrix3f R = T.rotation().cast<float>();
    const Eigen::Vector3f t = T.translation().cast<float>();
    for (auto v : mesh.vertices()) {
        auto& p = mesh.point(v);
        const Eigen::Vector3f q = R * Eigen::Vector3f(p[0], p[1], p[2]) + t;
        p = {q.x(), q.y(), q.z()};
        if (mesh.has_vertex_normals()) {
            const auto& n = mesh.normal(v);
            const Eigen::Vector3f m = R * Eigen::Vector3f(n[0], n[1], n[2]);
            mesh.set_normal(v, {m.x(), m.y(), m.z()});
        }
    }
}

}  // namespace vscan::eval
