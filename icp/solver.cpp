#include "icp/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vscan::icp {
namespace {

double total_cost(const Model& model, const std::vector<Term*>& terms,
                  const Eigen::VectorXd& step) {
    double sum = 0;
    for (const Term* t : terms) sum += t->cost(model, step);
    return sum;
}

/// Parameters at a bound that the gradient pushes outward: held for this step.
std::vector<char> active_bounds(const Model& model, const Eigen::VectorXd& g) {
    std::vector<char> fixed(size_t(model.dim()), 0);
    if (!model.bounded()) return fixed;
    const Eigen::VectorXd x = model.value(), lo = model.lower(), hi = model.upper();
    for (int j = 0; j < model.dim(); ++j) {
        const double eps = 1e-12 * std::max(1.0, std::fabs(x(j)));
        // The step is -H^-1 g; g > 0 pushes x down, g < 0 pushes it up.
        if ((x(j) <= lo(j) + eps && g(j) > 0) || (x(j) >= hi(j) - eps && g(j) < 0))
            fixed[size_t(j)] = 1;
    }
    return fixed;
}

/// Shortens no component but clips each bounded one to the box: lo <= x + dx <= hi.
void clip_to_bounds(const Model& model, Eigen::VectorXd& dx) {
    if (!model.bounded()) return;
    const Eigen::VectorXd x = model.value(), lo = model.lower(), hi = model.upper();
    for (int j = 0; j < model.dim(); ++j) dx(j) = std::clamp(dx(j), lo(j) - x(j), hi(j) - x(j));
}

}  // namespace

struct SolverWorkspace::State {
    SparsityPattern pattern;
    NormalEquations equations;
    LinearSolver solver;
    int dim;
    bool sparse;
    State(const Model& model, const std::vector<Term*>& terms, bool sparse_storage)
        : pattern(model.layout().blocks()),
          equations((declare(model, terms, sparse_storage), model.layout()),
                    sparse_storage ? Storage::Sparse : Storage::Dense,
                    sparse_storage ? &pattern : nullptr),
          dim(model.dim()),
          sparse(sparse_storage) {}
    int declare(const Model& model, const std::vector<Term*>& terms, bool sparse_storage) {
        if (sparse_storage) {
            for (const Term* t : terms) t->declare(model, pattern);
            pattern.finalise();
        }
        return 0;
    }
};

SolverWorkspace::SolverWorkspace() = default;
SolverWorkspace::~SolverWorkspace() = default;

SolverReport minimise(Model& model, const std::vector<Term*>& terms, const SolverConfig& config,
                      SolverWorkspace* workspace) {
    SolverReport report;
    const int n = model.dim();
    const bool sparse =
        config.storage == Storage::Sparse || (config.storage == Storage::Auto && n > kDenseMaxDim);
    SolverWorkspace local;
    SolverWorkspace& ws = workspace ? *workspace : local;
    if (!ws.state_ || ws.state_->dim != n || ws.state_->sparse != sparse)
        ws.state_ = std::make_unique<SolverWorkspace::State>(model, terms, sparse);
    NormalEquations& equations = ws.state_->equations;
    LinearSolver& solver = ws.state_->solver;
    const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
    double lambda = config.lambda;
    bool first = true;
    for (int it = 0; it < config.max_iterations; ++it) {
        for (Term* t : terms) t->update(model);
        bool stop = false;
        for (int s = 0; s < config.steps_per_update && !stop; ++s) {
            equations.set_zero();
            for (const Term* t : terms) t->linearise(model, equations);
            report.residuals = equations.count;
            if (equations.count < std::max<size_t>(1, config.min_residuals)) {
                stop = true;
                break;
            }
            const double cost = total_cost(model, terms, zero);
            if (first) {
                report.initial_cost = cost;
                first = false;
            }
            report.cost = cost;
            const std::vector<char> fixed = active_bounds(model, equations.g);
            SolveStep step;
            if (config.solver == SolverType::GaussNewton) {
                step = solver.solve(equations, 0.0, fixed);
                if (!step.ok) {
                    stop = true;
                    break;
                }
                clip_to_bounds(model, step.dx);
                model.retract(step.dx);
                report.cost = total_cost(model, terms, step.dx);
            } else {
                const std::vector<double> saved = model.state();
                bool accepted = false;
                for (int retry = 0; retry < config.lm_retries && !accepted; ++retry) {
                    step = solver.solve(equations, lambda, fixed);
                    if (!step.ok) break;
                    clip_to_bounds(model, step.dx);
                    model.retract(step.dx);
                    const double trial = total_cost(model, terms, step.dx);
                    if (trial <= cost) {
                        accepted = true;
                        report.cost = trial;
                        lambda = std::max(1e-9, lambda / 3.0);
                    } else {
                        model.set_state(saved);
                        ++report.rejected;
                        lambda *= 10.0;
                    }
                }
                if (!step.ok) {
                    stop = true;
                    break;
                }
                if (!accepted) {  // no damping lowers the cost: a minimum for these matches
                    report.converged = true;
                    ++report.iterations;
                    stop = true;
                    break;
                }
            }
            ++report.iterations;
            report.min_eigenvalue = step.min_eigenvalue;
            report.condition = step.min_eigenvalue > 0 ? step.max_eigenvalue / step.min_eigenvalue
                                                       : std::numeric_limits<double>::infinity();
            if (model.step_size(step.dx) < config.tolerance) {
                report.converged = true;
                stop = true;
            }
        }
        if (stop) break;
    }
    for (const Term* t : terms) report.terms.push_back(t->report(model));
    return report;
}

}  // namespace vscan::icp
