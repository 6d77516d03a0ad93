#include "icp/registration.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "icp/rigid_model.hpp"
#include "icp/sparse_icp.hpp"
#include "icp/terms.hpp"

namespace vscan::icp {

Result register_rigid(const PointCloud& source, const CorrespondenceSearch& target,
                      const Eigen::Isometry3d& T_target_source, const IcpConfig& config) {
    Result result;
    result.transform = T_target_source;
    if (source.empty()) return result;
    DataTermConfig data;
    data.point_weight = config.point_weight;
    data.plane_weight = config.plane_weight;
    data.kernel = config.kernel;
    data.trim_fraction = config.trim_fraction;
    data.max_distance = config.max_distance;
    PointToTargetTerm match(target, data);
    DampingTerm damping(config.damping);
    std::vector<Term*> terms = {&match};
    if (config.damping > 0) terms.push_back(&damping);

    RigidModel model(source.points, T_target_source, config.max_distance);
    SolverConfig solver;
    solver.solver = config.solver;
    solver.max_iterations = config.max_iterations;
    solver.lambda = config.lm_lambda;
    solver.tolerance = config.tolerance;
    solver.storage = Storage::Dense;
    // Six matches at least: fewer cannot fix a pose. A match is one row (plane), three (point)
    // or three (both, folded: icp/terms.cpp add_match).
    const size_t rows = config.point_weight > 0 ? 3 : 1;
    solver.min_residuals = 6 * std::max<size_t>(1, rows);
    const SolverReport report = minimise(model, terms, solver);

    const TermReport& m = report.terms.front();
    result.transform = model.transform();
    result.converged = report.converged;
    result.iterations = report.iterations;
    result.inliers = m.inliers;
    result.inlier_ratio = double(m.inliers) / double(source.size());
    result.rmse = m.rmse;
    result.min_eigenvalue = m.inliers ? report.min_eigenvalue / double(m.inliers) : 0.0;
    result.condition = report.condition;
    return result;
}

std::vector<AlignLevel> default_schedule() {
    // Fractions of the target's bounding-box diagonal D. The first level (multi-start, see
    // AlignConfig) is coarse and its gate wide (D / 3), so that points find the surface they
    // belong to after a large rotation; each later level shrinks gate and kernel with the
    // voxel, so that outliers the coarse level still matched fall out at the finer ones.
    return {
        {0.06, 0.3, 0.10, 30},
        {0.02, 0.06, 0.03, 30},
        {0.008, 0.02, 0.01, 20},
        {0.003, 0.008, 0.004, 15},
    };
}

namespace {

/// Share of source points within `distance` of the target, moved by T.
double fitness(const PointCloud& source, const KdTreeSearch& target, const Eigen::Isometry3d& T,
               float distance) {
    const float d2 = distance * distance;
    const auto body = [&](const tbb::blocked_range<size_t>& r, size_t count) {
        Match m;
        for (size_t i = r.begin(); i != r.end(); ++i)
            if (target.find((T * source.points[i].cast<double>()).cast<float>(), d2, m)) ++count;
        return count;
    };
    const size_t n = tbb::parallel_reduce(tbb::blocked_range<size_t>(0, source.size(), 256),
                                          size_t(0), body, std::plus<>());
    return source.empty() ? 0.0 : double(n) / double(source.size());
}

/// T_init, then T_init composed with rotations by `deg` about the source centroid around the 6
/// axis and 8 cube-diagonal directions.
std::vector<Eigen::Isometry3d> start_poses(const PointCloud& source,
                                           const Eigen::Isometry3d& T_init, double deg) {
    std::vector<Eigen::Isometry3d> starts = {T_init};
    if (!(deg > 0)) return starts;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : source.points) c += p.cast<double>();
    c /= double(std::max<size_t>(1, source.size()));
    std::vector<Eigen::Vector3d> axes;
    for (int k = 0; k < 3; ++k)
        for (double s : {1.0, -1.0}) axes.push_back(s * Eigen::Vector3d::Unit(k));
    for (int m = 0; m < 8; ++m)
        axes.push_back(
            Eigen::Vector3d(m & 1 ? 1 : -1, m & 2 ? 1 : -1, m & 4 ? 1 : -1).normalized());
    for (const auto& axis : axes) {
        Eigen::Isometry3d R = Eigen::Isometry3d::Identity();
        R.linear() = Eigen::AngleAxisd(deg * M_PI / 180.0, axis).toRotationMatrix();
        R.translation() = c - R.linear() * c;
        starts.push_back(T_init * R);
    }
    return starts;
}

}  // namespace

Result align(const PointCloud& source_in, const PointCloud& target_in,
             const Eigen::Isometry3d& T_init, const AlignConfig& config) {
    if (source_in.empty()) throw std::invalid_argument("align: the source has no points");
    if (target_in.empty()) throw std::invalid_argument("align: the target has no points");
    PointCloud target = target_in;
    const bool need_normals = config.method != Method::PointToPoint;
    if (need_normals && !normals_usable(target)) estimate_normals(target, config.normal_neighbours);
    PointCloud source;
    source.points = source_in.points;
    const double D = bounding_diagonal(target);
    if (!(D > 0)) throw std::invalid_argument("align: the target has zero extent");

    // Every level's clouds and target k-d tree, built once.
    struct Prepared {
        PointCloud src;
        std::unique_ptr<KdTreeSearch> tree;
    };
    std::vector<Prepared> prepared(config.levels.size());
    for (size_t l = 0; l < config.levels.size(); ++l) {
        const float voxel = float(config.levels[l].voxel * D);
        prepared[l].src = voxel_downsample(source, voxel);
        PointCloud tgt = voxel_downsample(target, voxel);
        if (!need_normals) tgt.normals.clear();
        prepared[l].tree = std::make_unique<KdTreeSearch>(std::move(tgt));
    }

    Result result;
    result.transform = T_init;
    int iterations = 0;
    for (size_t l = 0; l < config.levels.size(); ++l) {
        const AlignLevel& level = config.levels[l];
        const PointCloud& src = prepared[l].src;
        const KdTreeSearch& tree = *prepared[l].tree;
        const int iters = config.max_iterations > 0 ? config.max_iterations : level.iterations;
        const auto run = [&](const Eigen::Isometry3d& T0) {
            if (config.method == Method::Sparse) {
                SparseIcpConfig s;
                s.point_to_plane = true;
                s.p = config.p;
                s.max_icp = iters;
                s.max_distance = float(level.max_distance * D);
                s.scale = D;
                return sparse_icp(src, tree, T0, s);
            }
            IcpConfig c;
            c.plane_weight = config.method == Method::PointToPlane ? 1.0 : 0.0;
            c.point_weight = config.method == Method::PointToPoint ? 1.0 : 0.0;
            c.kernel.type = config.kernel;
            c.kernel.scale = float(level.kernel_scale * D);
            // lp's scale only regularises the weight near 0: a tenth of the level's scale.
            if (config.kernel == KernelType::SparseLp) c.kernel.scale *= 0.1f;
            c.kernel.p = config.p;
            c.trim_fraction = config.trim_fraction;
            c.max_distance = float(level.max_distance * D);
            c.max_iterations = iters;
            c.solver = config.solver;
            c.tolerance = config.tolerance;
            return register_rigid(src, tree, T0, c);
        };
        Result r;
        if (l == 0) {
            // Candidates are scored on the next level's finer clouds, where a wrong local
            // minimum and the right one differ more than on the coarse voxels.
            const size_t judge = std::min<size_t>(1, config.levels.size() - 1);
            const double judge_distance =
                std::max(config.fitness_distance, 0.5 * config.levels[judge].voxel) * D;
            double best = -1;
            for (const auto& T0 : start_poses(src, result.transform, config.start_angle_deg)) {
                Result candidate = run(T0);
                iterations += candidate.iterations;
                const double f = fitness(prepared[judge].src, *prepared[judge].tree,
                                         candidate.transform, float(judge_distance));
                if (f > best) {
                    best = f;
                    r = candidate;
                }
            }
        } else {
            r = run(result.transform);
            iterations += r.iterations;
        }
        result = r;
    }
    result.iterations = iterations;
    return result;
}

}  // namespace vscan::icp
