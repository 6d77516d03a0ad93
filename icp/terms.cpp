#include "icp/terms.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

namespace vscan::icp {
namespace {

/// Sum of f(k) over [0, n), deterministic for any thread count.
template <class F>
double deterministic_sum(size_t n, const F& f) {
    return tbb::parallel_deterministic_reduce(
        tbb::blocked_range<size_t>(0, n, 1024), 0.0,
        [&](const tbb::blocked_range<size_t>& r, double s) {
            for (size_t k = r.begin(); k != r.end(); ++k) s += f(k);
            return s;
        },
        std::plus<>());
}

/// The kernel residual of a match: |n . (m - q)| with a plane term, else |m - q|; -1 when the
/// plane term has no normal.
float kernel_residual(const DataTermConfig& c, const Eigen::Vector3d& m, const Eigen::Vector3d& q,
                      const Eigen::Vector3d& n) {
    if (c.plane_weight <= 0) return float((m - q).norm());
    if (!n.allFinite()) return -1.0f;
    return float(std::fabs(n.dot(m - q)));
}

/// The weighted cost of one match at model point m (plane and point parts).
double match_cost(const DataTermConfig& c, const MatchState& s, const Eigen::Vector3d& m) {
    double e = 0;
    if (c.plane_weight > 0) {
        const double r = s.n.dot(m - s.q);
        e += c.plane_weight * r * r;
    }
    if (c.point_weight > 0) e += c.point_weight * (m - s.q).squaredNorm();
    return s.weight * e;
}

/// Adds one match's rows. With both parts, w_plane (n . e)^2 + w_point |e|^2 = e^T M e with
/// M = w_plane n n^T + w_point I, so the four rows (plane and point) are folded into three,
/// U J and U e with U^T U = M (Cholesky): the same H, g and cost for a quarter less work.
void add_match(const DataTermConfig& c, double weight, const MatchState& s,
               const Eigen::Vector3d& m, const PointJacobian& J, NormalEquations& eq) {
    const double w = weight * s.weight;
    if (!(w > 0)) return;
    const bool plane = c.plane_weight > 0, point = c.point_weight > 0;
    thread_local Eigen::MatrixXd A;
    const Eigen::Vector3d e = m - s.q;
    if (plane && point) {
        const Eigen::Matrix3d M = w * (c.plane_weight * s.n * s.n.transpose() +
                                       c.point_weight * Eigen::Matrix3d::Identity());
        const Eigen::Matrix3d U = M.llt().matrixU();
        A.noalias() = U * J.J;
        eq.add(J.blocks, A, U * e, 1.0);
    } else if (plane) {
        A.noalias() = s.n.transpose() * J.J;
        eq.add(J.blocks, A, Eigen::Matrix<double, 1, 1>(s.n.dot(e)), w * c.plane_weight);
    } else if (point) {
        eq.add(J.blocks, J.J, e, w * c.point_weight);
    }
}

bool normals_compatible(const DataTermConfig& c, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b) {
    if (c.max_normal_angle_deg >= 180.0 || !a.allFinite() || !b.allFinite()) return true;
    return a.dot(b) >= std::cos(c.max_normal_angle_deg * M_PI / 180.0);
}

/// The rows of every weighted match, each on its model point (MatchState::model_index).
void linearise_matches(const DataTermConfig& c, double weight,
                       const std::vector<MatchState>& matches, const Model& model,
                       NormalEquations& equations) {
    equations.accumulate(matches.size(), [&](size_t k, NormalEquations& eq) {
        const MatchState& s = matches[k];
        if (s.weight <= 0) return;
        thread_local PointJacobian J;
        if (s.surface.element >= 0) {
            model.surface_jacobian(s.surface, J);
            add_match(c, weight, s, model.surface_point(s.surface), J, eq);
            return;
        }
        model.jacobian(size_t(s.model_index), J);
        add_match(c, weight, s, model.point(size_t(s.model_index)), J, eq);
    });
}

/// weight x sum of the weighted matches' costs at the model's current points.
double matches_cost(const DataTermConfig& c, double weight, const std::vector<MatchState>& matches,
                    const Model& model) {
    return weight * deterministic_sum(matches.size(), [&](size_t k) {
               const MatchState& s = matches[k];
               if (!(s.weight > 0)) return 0.0;
               return match_cost(c, s,
                                 s.surface.element >= 0 ? model.surface_point(s.surface)
                                                        : model.point(size_t(s.model_index)));
           });
}

}  // namespace

size_t assign_weights(const DataTermConfig& c, std::vector<MatchState>& matches, double& rmse) {
    RobustKernel kernel = c.kernel;
    if (kernel.type == KernelType::Trimmed) {
        std::vector<float> r;
        r.reserve(matches.size());
        for (const auto& m : matches)
            if (m.residual >= 0) r.push_back(m.residual);
        kernel.scale = trim_threshold(r, c.trim_fraction);
    }
    size_t inliers = 0;
    double sum = 0;
    for (auto& m : matches) {
        m.weight = m.residual >= 0 ? kernel.weight(m.residual) : 0.0f;
        if (m.weight > 0) {
            ++inliers;
            sum += double(m.residual) * m.residual;
        }
    }
    rmse = inliers ? std::sqrt(sum / double(inliers)) : 0.0;
    return inliers;
}

// ---------------------------------------------------------------------------------------------
void MatchTerm::linearise(const Model& model, NormalEquations& equations) const {
    linearise_matches(config_, weight_, matches_, model, equations);
}

double MatchTerm::cost(const Model& model, const Eigen::VectorXd&) const {
    return matches_cost(config_, weight_, matches_, model);
}

TermReport MatchTerm::report(const Model& model) const {
    TermReport r = Term::report(model);
    r.residuals = matches_.size();
    r.inliers = inliers_;
    r.rmse = rmse_;
    return r;
}

// ---------------------------------------------------------------------------------------------
PointToTargetTerm::PointToTargetTerm(const CorrespondenceSearch& target,
                                     const DataTermConfig& config, double weight,
                                     std::vector<size_t> points)
    : MatchTerm(config, weight), target_(&target), points_(std::move(points)) {
    if (config_.plane_weight > 0 && !target.has_normals())
        throw std::invalid_argument("point-to-plane needs target normals");
}

void PointToTargetTerm::declare(const Model& model, SparsityPattern& pattern) const {
    PointJacobian J;
    const size_t n = points_.empty() ? model.size() : points_.size();
    for (size_t k = 0; k < n; ++k) {
        model.jacobian(model_point(k), J);
        pattern.add(J.blocks);
    }
}

void PointToTargetTerm::update(const Model& model) {
    const size_t n = points_.empty() ? model.size() : points_.size();
    for (size_t i : points_)
        if (i >= model.size())
            throw std::out_of_range("point_to_target: model point " + std::to_string(i) + " of " +
                                    std::to_string(model.size()));
    matches_.resize(n);
    const float gate_sq = config_.max_distance * config_.max_distance;
    tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 256), [&](const auto& r) {
        Match match;
        for (size_t k = r.begin(); k != r.end(); ++k) {
            const size_t i = model_point(k);
            const Eigen::Vector3d m = model.point(i);
            MatchState& s = matches_[k];
            s.residual = -1;
            s.model_index = int(i);
            if (!target_->find(m.cast<float>(), gate_sq, match)) continue;
            s.q = match.point.cast<double>();
            s.n = match.normal.cast<double>();
            if (!normals_compatible(config_, s.n, model.normal(i))) continue;
            s.residual = kernel_residual(config_, m, s.q, s.n);
        }
    });
    inliers_ = assign_weights(config_, matches_, rmse_);
}

// ---------------------------------------------------------------------------------------------
TargetToModelTerm::TargetToModelTerm(PointCloud data, const DataTermConfig& config, double weight)
    : MatchTerm(config, weight), data_(std::move(data)) {}

void TargetToModelTerm::declare(const Model& model, SparsityPattern& pattern) const {
    declare_points(model, pattern);
}

void TargetToModelTerm::update(const Model& model) {
    if (model.has_surface()) {
        update_surface(model);
        return;
    }
    // The search follows the model: a k-d tree over its current points and normals.
    PointCloud current;
    current.points.resize(model.size());
    current.normals.resize(model.size());
    bool normals = true;
    for (size_t i = 0; i < model.size(); ++i) {
        current.points[i] = model.point(i).cast<float>();
        current.normals[i] = model.normal(i).cast<float>();
        normals = normals && current.normals[i].allFinite();
    }
    if (!normals) current.normals.clear();
    if (config_.plane_weight > 0 && !normals)
        throw std::invalid_argument("target-to-model point-to-plane needs model normals");
    const KdTreeSearch search(std::move(current));
    const float gate_sq = config_.max_distance * config_.max_distance;
    matches_.resize(data_.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, data_.size(), 256), [&](const auto& r) {
        Match match;
        for (size_t k = r.begin(); k != r.end(); ++k) {
            MatchState& s = matches_[k];
            s.residual = -1;
            s.model_index = -1;
            if (!search.find(data_.points[k], gate_sq, match)) continue;
            // q is the data point, n the model's normal: r = n . (m - d).
            s.q = data_.points[k].cast<double>();
            s.n = match.normal.cast<double>();
            s.model_index = match.index;
            if (data_.has_normals() &&
                !normals_compatible(config_, s.n, data_.normals[k].cast<double>()))
                continue;
            s.residual = kernel_residual(config_, model.point(size_t(match.index)), s.q, s.n);
        }
    });
    inliers_ = assign_weights(config_, matches_, rmse_);
}

void TargetToModelTerm::update_surface(const Model& model) {
    // The model answers closest points on its own surface: no search to build.
    const double gate = config_.max_distance;
    matches_.resize(data_.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, data_.size(), 128), [&](const auto& r) {
        for (size_t k = r.begin(); k != r.end(); ++k) {
            MatchState& s = matches_[k];
            s.residual = -1;
            s.model_index = -1;
            s.q = data_.points[k].cast<double>();
            Eigen::Vector3d m, n;
            if (!model.closest_on_surface(s.q, s.surface, m, n) || !((m - s.q).norm() <= gate)) {
                s.surface.element = -1;
                continue;
            }
            s.n = n;
            if (data_.has_normals() &&
                !normals_compatible(config_, s.n, data_.normals[k].cast<double>()))
                continue;
            s.residual = kernel_residual(config_, m, s.q, s.n);
        }
    });
    inliers_ = assign_weights(config_, matches_, rmse_);
}

// ---------------------------------------------------------------------------------------------
void LandmarkTerm::update(const Model& model) {
    for (const auto& p : pairs_)
        if (p.model_point >= model.size())
            throw std::out_of_range("landmark names model point " + std::to_string(p.model_point) +
                                    " of " + std::to_string(model.size()));
}

void LandmarkTerm::declare(const Model& model, SparsityPattern& pattern) const {
    PointJacobian J;
    for (const auto& p : pairs_) {
        model.jacobian(p.model_point, J);
        pattern.add(J.blocks);
    }
}

void LandmarkTerm::linearise(const Model& model, NormalEquations& equations) const {
    PointJacobian J;
    for (const auto& p : pairs_) {
        model.jacobian(p.model_point, J);
        equations.add(J.blocks, J.J, model.point(p.model_point) - p.target, weight_);
    }
}

double LandmarkTerm::cost(const Model& model, const Eigen::VectorXd&) const {
    double sum = 0;
    for (const auto& p : pairs_) sum += (model.point(p.model_point) - p.target).squaredNorm();
    return weight_ * sum;
}

TermReport LandmarkTerm::report(const Model& model) const {
    TermReport r = Term::report(model);
    r.residuals = r.inliers = pairs_.size();
    double sum = 0;
    for (const auto& p : pairs_) sum += (model.point(p.model_point) - p.target).squaredNorm();
    r.rmse = pairs_.empty() ? 0.0 : std::sqrt(sum / double(pairs_.size()));
    return r;
}

// ---------------------------------------------------------------------------------------------
void DampingTerm::linearise(const Model& model, NormalEquations& equations) const {
    if (weight_ <= 0) return;
    for (int b = 0; b < model.layout().blocks(); ++b) equations.add_diagonal(b, weight_);
}

double DampingTerm::cost(const Model&, const Eigen::VectorXd& step) const {
    return weight_ * step.squaredNorm();
}

// ---------------------------------------------------------------------------------------------
GaussianPrior::GaussianPrior(std::vector<int> parameters, Eigen::VectorXd mean,
                             Eigen::MatrixXd sqrt_information, double weight, std::string name)
    : Term(weight),
      parameters_(std::move(parameters)),
      mean_(std::move(mean)),
      L_(std::move(sqrt_information)),
      name_(std::move(name)) {
    if (mean_.size() != Eigen::Index(parameters_.size()) || L_.cols() != mean_.size())
        throw std::invalid_argument("GaussianPrior: parameters, mean and L disagree in size");
}

Eigen::VectorXd GaussianPrior::residual(const Model& model) const {
    const Eigen::VectorXd x = model.value();
    Eigen::VectorXd d(mean_.size());
    for (size_t k = 0; k < parameters_.size(); ++k)
        d(Eigen::Index(k)) = x(parameters_[k]) - mean_(Eigen::Index(k));
    return L_ * d;
}

void GaussianPrior::update(const Model& model) {
    if (!model.has_values())
        throw std::invalid_argument(
            "GaussianPrior: the model's parameters are not a vector (Model::has_values)");
    for (int p : parameters_)
        if (p < 0 || p >= model.dim())
            throw std::invalid_argument("GaussianPrior: parameter " + std::to_string(p) +
                                        " of a model with " + std::to_string(model.dim()));
}

void GaussianPrior::declare(const Model& model, SparsityPattern& pattern) const {
    std::vector<int> blocks;
    const BlockLayout& L = model.layout();
    for (int p : parameters_)
        for (int b = 0; b < L.blocks(); ++b)
            if (p >= L.offset(b) && p < L.offset(b) + L.size(b)) blocks.push_back(b);
    std::sort(blocks.begin(), blocks.end());
    blocks.erase(std::unique(blocks.begin(), blocks.end()), blocks.end());
    pattern.add(blocks);
}

void GaussianPrior::linearise(const Model& model, NormalEquations& equations) const {
    const BlockLayout& L = model.layout();
    std::vector<int> blocks;
    std::vector<int> block_of(parameters_.size());
    for (size_t k = 0; k < parameters_.size(); ++k)
        for (int b = 0; b < L.blocks(); ++b)
            if (parameters_[k] >= L.offset(b) && parameters_[k] < L.offset(b) + L.size(b)) {
                block_of[k] = b;
                blocks.push_back(b);
            }
    std::sort(blocks.begin(), blocks.end());
    blocks.erase(std::unique(blocks.begin(), blocks.end()), blocks.end());
    // Columns of the listed blocks, in order; parameter k's column holds L's column k.
    std::vector<int> start(blocks.size());
    int cols = 0;
    for (size_t i = 0; i < blocks.size(); ++i) {
        start[i] = cols;
        cols += L.size(blocks[i]);
    }
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(L_.rows(), cols);
    for (size_t k = 0; k < parameters_.size(); ++k) {
        const size_t i =
            size_t(std::lower_bound(blocks.begin(), blocks.end(), block_of[k]) - blocks.begin());
        J.col(start[i] + parameters_[k] - L.offset(block_of[k])) += L_.col(Eigen::Index(k));
    }
    equations.add(blocks, J, residual(model), weight_);
}

double GaussianPrior::cost(const Model& model, const Eigen::VectorXd&) const {
    return weight_ * residual(model).squaredNorm();
}

// ---------------------------------------------------------------------------------------------
void L1Prior::update(const Model& model) {
    if (!model.has_values()) throw std::invalid_argument(name_ + ": the model has no values");
    for (int p : parameters_)
        if (p < 0 || p >= model.dim())
            throw std::invalid_argument(name_ + ": parameter " + std::to_string(p) + " of " +
                                        std::to_string(model.dim()));
}

void L1Prior::linearise(const Model& model, NormalEquations& equations) const {
    if (weight_ <= 0) return;
    const Eigen::VectorXd x = model.value();
    for (int p : parameters_) {
        equations.g[p] += 0.5 * weight_ * (x[p] < 0 ? -1.0 : 1.0);
    }
}

double L1Prior::cost(const Model& model, const Eigen::VectorXd&) const {
    const Eigen::VectorXd x = model.value();
    double sum = 0;
    for (int p : parameters_) sum += std::fabs(x[p]);
    return weight_ * sum;
}

}  // namespace vscan::icp
