#pragma once
/// @brief The term seam of the registration core: one piece of the energy E = sum_t E_t.
///
/// A term knows which parameter blocks its residuals couple (declare, once per problem), fixes
/// its correspondences and robust IRLS weights at the current parameters (update, once per
/// outer iteration), adds its weighted rows to the normal equations (linearise), and reports
/// its cost at the current parameters with those correspondences and weights fixed (cost), so
/// that Levenberg-Marquardt compares the whole energy before and after a step. Its weight and
/// robust kernel are its own.
#include <cstddef>
#include <string>

#include <Eigen/Core>

#include "icp/model.hpp"
#include "icp/normal_equations.hpp"

namespace vscan::icp {

/// What a term reports after a solve.
struct TermReport {
    std::string name;
    double cost = 0;       ///< weight x sum w_i r_i^2 at the final parameters
    size_t residuals = 0;  ///< rows in the last linearisation
    size_t inliers = 0;    ///< residuals with a non-zero robust weight (data terms)
    double rmse = 0;       ///< RMSE of the inliers' unweighted residuals
};

class Term {
  public:
    explicit Term(double weight = 1.0) : weight_(weight) {}
    virtual ~Term() = default;

    [[nodiscard]] virtual std::string name() const = 0;
    /// @brief Declares the pairs of blocks its rows couple (sparse normal equations).
    virtual void declare(const Model& model, SparsityPattern& pattern) const = 0;
    /// @brief Finds correspondences and robust weights at the model's current parameters.
    virtual void update(const Model& model) { (void)model; }
    /// @brief Adds weight x its rows, linearised at the current parameters, to `equations`.
    virtual void linearise(const Model& model, NormalEquations& equations) const = 0;
    /// @brief weight x sum w_i r_i^2 at the current parameters, correspondences and weights as
    /// of the last update; `step` is the total step applied since the last linearisation (zero
    /// there), which priors on the step itself (damping) need.
    [[nodiscard]] virtual double cost(const Model& model, const Eigen::VectorXd& step) const = 0;
    /// @brief Residual statistics of the last update (data terms override).
    [[nodiscard]] virtual TermReport report(const Model& model) const {
        TermReport r;
        r.name = name();
        r.cost = cost(model, Eigen::VectorXd::Zero(model.dim()));
        return r;
    }

    [[nodiscard]] double weight() const { return weight_; }
    void set_weight(double w) { weight_ = w; }

  protected:
    double weight_;
};

/// @brief Declares every model point's blocks (terms whose rows each involve one model point).
inline void declare_points(const Model& model, SparsityPattern& pattern) {
    PointJacobian J;
    for (size_t i = 0; i < model.size(); ++i) {
        model.jacobian(i, J);
        pattern.add(J.blocks);
    }
}

}  // namespace vscan::icp
