#include "icp/registration.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include "icp/linear_system.hpp"
#include "icp/residuals.hpp"
#include "icp/sparse_icp.hpp"

namespace vscan::icp {
namespace {

constexpr int kBlock = 128;  // source points per reduction row

/// Per-iteration state, allocated once per register_icp call.
struct Workspace {
    std::vector<Eigen::Vector3d> moved;
    std::vector<Match> matches;
    std::vector<float> residual;  ///< the kernel's residual: |n . (m - q)| or |m - q|
    std::vector<float> weight;    ///< kernel weight, 0 for no match
    std::vector<float> scratch;   ///< residuals of the matched points (trim threshold)
    explicit Workspace(size_t n) : moved(n), matches(n), residual(n), weight(n) {
        scratch.reserve(n);
    }
};

/// The weighted match cost of the moved points `moved` with fixed matches and weights.
double match_cost(const Workspace& ws, const std::vector<Eigen::Vector3d>& moved,
                  const IcpConfig& config) {
    const auto body = [&](const tbb::blocked_range<size_t>& r, double sum) {
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const float w = ws.weight[i];
            if (w <= 0) continue;
            const Eigen::Vector3d q = ws.matches[i].point.cast<double>();
            double e = 0;
            if (config.plane_weight > 0) {
                const double rp = point_to_plane(moved[i], q, ws.matches[i].normal.cast<double>());
                e += config.plane_weight * rp * rp;
            }
            if (config.point_weight > 0) e += config.point_weight * (moved[i] - q).squaredNorm();
            sum += w * e;
        }
        return sum;
    };
    return tbb::parallel_deterministic_reduce(tbb::blocked_range<size_t>(0, moved.size(), 1024),
                                              0.0, body, std::plus<>());
}

}  // namespace

Result register_icp(const PointCloud& source, const CorrespondenceSearch& target,
                    Parameterisation<6>& param, const IcpConfig& config) {
    const bool plane = config.plane_weight > 0;
    if (plane && !target.has_normals())
        throw std::invalid_argument("register_icp: point-to-plane needs target normals");
    Result result;
    const size_t n = source.size();
    if (n == 0) return result;
    Workspace ws(n);
    std::vector<Eigen::Vector3d> trial(n);
    const float gate_sq = config.max_distance * config.max_distance;
    double lambda = config.lm_lambda;
    for (int it = 0; it < config.max_iterations; ++it) {
        param.linearise(source.points);
        // Data association, independent per point (deterministic for any thread count).
        tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 256), [&](const auto& r) {
            for (size_t i = r.begin(); i != r.end(); ++i) {
                const Eigen::Vector3d m = param.apply(i, source.points[i].cast<double>());
                ws.moved[i] = m;
                Match& match = ws.matches[i];
                float res = -1;  // -1: no match
                if (target.find(m.cast<float>(), gate_sq, match)) {
                    if (!plane)
                        res = std::sqrt(match.distance_sq);
                    else if (match.normal.allFinite())
                        res = float(std::fabs(point_to_plane(m, match.point.cast<double>(),
                                                             match.normal.cast<double>())));
                }
                ws.residual[i] = res;
            }
        });
        RobustKernel kernel = config.kernel;
        if (kernel.type == KernelType::Trimmed) {
            ws.scratch.clear();
            for (size_t i = 0; i < n; ++i)
                if (ws.residual[i] >= 0) ws.scratch.push_back(ws.residual[i]);
            kernel.scale = trim_threshold(ws.scratch, config.trim_fraction);
        }
        size_t inliers = 0;
        double sum_r2 = 0;
        for (size_t i = 0; i < n; ++i) {
            const float r = ws.residual[i];
            const float w = r >= 0 ? kernel.weight(r) : 0.0f;
            ws.weight[i] = w;
            if (w > 0) {
                ++inliers;
                sum_r2 += double(r) * r;
            }
        }
        result.inliers = inliers;
        result.inlier_ratio = double(inliers) / double(n);
        result.rmse = inliers ? std::sqrt(sum_r2 / double(inliers)) : 0.0;
        if (inliers < 6) break;

        // J^T W J and J^T W r over blocks of points, reduced deterministically.
        const int blocks = int((n + kBlock - 1) / kBlock);
        LinearSystem<6> system = reduce_rows<6>(
            blocks,
            [&](int b, LinearSystem<6>& s) {
                const size_t end = std::min(n, size_t(b + 1) * kBlock);
                for (size_t i = size_t(b) * kBlock; i < end; ++i) {
                    const double w = ws.weight[i];
                    if (w <= 0) continue;
                    const auto J = param.jacobian(i, ws.moved[i]);
                    const Eigen::Vector3d q = ws.matches[i].point.cast<double>();
                    if (plane)
                        add_point_to_plane<6>(s, ws.moved[i], q,
                                              ws.matches[i].normal.cast<double>(), J,
                                              config.plane_weight * w);
                    if (config.point_weight > 0)
                        add_point_to_point<6>(s, ws.moved[i], q, J, config.point_weight * w);
                }
            },
            config.deterministic);
        const double cost = system.cost;
        param.add_prior(system);

        Step<6> step;
        if (config.solver == SolverType::GaussNewton) {
            step = solve(system);
            if (!step.ok) break;
            param.update(step.dx);
        } else {
            // Levenberg-Marquardt: try the damped step against the same matches and weights.
            const std::vector<double> saved = param.state();
            bool accepted = false;
            for (int retry = 0; retry < 8 && !accepted; ++retry) {
                step = solve(system, lambda);
                if (!step.ok) break;
                param.update(step.dx);
                tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1024), [&](const auto& r) {
                    for (size_t i = r.begin(); i != r.end(); ++i)
                        trial[i] = param.apply(i, source.points[i].cast<double>());
                });
                if (match_cost(ws, trial, config) <= cost) {
                    accepted = true;
                    lambda = std::max(1e-9, lambda / 3.0);
                } else {
                    param.set_state(saved);
                    lambda *= 10.0;
                }
            }
            if (!step.ok) break;
            if (!accepted) {  // no damping lowers the cost: a minimum for these matches
                result.converged = true;
                ++result.iterations;
                break;
            }
        }
        ++result.iterations;
        result.min_eigenvalue = step.min_eigenvalue / double(inliers);
        result.condition = step.condition();
        if (step.dx.head<3>().norm() < config.tolerance &&
            step.dx.tail<3>().norm() < config.tolerance * config.max_distance) {
            result.converged = true;
            break;
        }
    }
    return result;
}

Result register_rigid(const PointCloud& source, const CorrespondenceSearch& target,
                      const Eigen::Isometry3d& T_target_source, const IcpConfig& config) {
    RigidParameterisation rigid(T_target_source);
    Result result = register_icp(source, target, rigid, config);
    result.transform = rigid.transform();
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
            c.deterministic = config.deterministic;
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
