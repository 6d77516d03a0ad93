#pragma once
/// @brief The one solver of the registration core: Gauss-Newton or Levenberg-Marquardt over a
/// Model (icp/model.hpp) and the Terms of its energy (icp/term.hpp), dense or sparse normal
/// equations (icp/normal_equations.hpp), box bounds by an active set.
///
/// Each outer iteration fixes correspondences and robust weights (Term::update), then takes
/// `steps_per_update` steps of the linearised problem: H dx = -g from every term's rows, with
/// parameters at an active bound held (at a lower bound with the gradient pushing below it, or
/// at an upper one pushing above) and the step clipped to the box. Levenberg-Marquardt solves
/// (H + lambda diag H) dx = -g and accepts the step only if the total cost sum_t E_t (priors
/// included) does not rise, lambda / 3; otherwise it undoes the step, lambda x 10, up to
/// `lm_retries` times. The run stops when Model::step_size(dx) falls below the tolerance, when
/// no damping lowers the cost, or after max_iterations.
#include <memory>
#include <vector>

#include "icp/model.hpp"
#include "icp/normal_equations.hpp"
#include "icp/term.hpp"

namespace vscan::icp {

enum class SolverType { GaussNewton, LevenbergMarquardt };

struct SolverConfig {
    SolverType solver = SolverType::LevenbergMarquardt;
    int max_iterations = 30;   ///< outer iterations (correspondence updates)
    int steps_per_update = 1;  ///< linearisations per correspondence update
    double lambda = 1e-4;      ///< initial Levenberg-Marquardt damping (relative, diag scaling)
    int lm_retries = 8;
    double tolerance = 1e-4;  ///< on Model::step_size of a step
    Storage storage = Storage::Auto;
    /// Fewer rows than this in a linearisation end the run (too few matches to fix the model).
    size_t min_residuals = 1;
};

struct SolverReport {
    bool converged = false;
    int iterations = 0;                 ///< steps taken (accepted, or the last rejected one)
    int rejected = 0;                   ///< Levenberg-Marquardt trial steps undone
    double initial_cost = 0, cost = 0;  ///< total energy before the first and after the last step
    double min_eigenvalue = 0;          ///< of H at the last step (dense storage; 0 for sparse)
    double condition = 0;               ///< its largest / smallest eigenvalue (+inf if singular)
    size_t residuals = 0;               ///< rows in the last linearisation
    std::vector<TermReport> terms;      ///< per term, at the final parameters
};

/// @brief What one problem can reuse from call to call: the sparsity pattern the terms declared,
/// the normal equations' storage and the sparse symbolic factorisation. Valid while the model's
/// layout and the terms' coupling stay the same (a schedule of stages over the same terms, the
/// frames of a sequence); a workspace used with another dimension or storage starts afresh.
class SolverWorkspace {
  public:
    SolverWorkspace();
    ~SolverWorkspace();
    SolverWorkspace(const SolverWorkspace&) = delete;
    SolverWorkspace& operator=(const SolverWorkspace&) = delete;

  private:
    struct State;
    std::unique_ptr<State> state_;
    friend SolverReport minimise(Model&, const std::vector<Term*>&, const SolverConfig&,
                                 SolverWorkspace*);
};

/// @brief Minimises sum_t E_t over `model` (see the file comment). Terms are not owned.
/// `workspace` (optional) carries the pattern and factorisation over to the next call.
[[nodiscard]] SolverReport minimise(Model& model, const std::vector<Term*>& terms,
                                    const SolverConfig& config = {},
                                    SolverWorkspace* workspace = nullptr);

}  // namespace vscan::icp
