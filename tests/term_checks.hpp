#pragma once
// Checks that every model and term of the registration core must pass: the Jacobian of a
// model's points and the gradient of a term's cost against central finite differences of the
// model's own retraction.
#include <string>

#include <gtest/gtest.h>

#include "icp/model.hpp"
#include "icp/normal_equations.hpp"
#include "icp/term.hpp"

namespace vscan::test_util {

/// d point_i / d x_j (central differences of retract) against Model::jacobian, every point in
/// `points` and every column; blocks the point does not list must not move it.
inline void expect_jacobian_matches(icp::Model& model, const std::vector<size_t>& points, double h,
                                    double tol) {
    icp::PointJacobian J;
    const std::vector<double> saved = model.state();
    for (size_t i : points) {
        model.jacobian(i, J);
        Eigen::MatrixXd full = Eigen::MatrixXd::Zero(3, model.dim());
        int c = 0;
        for (int b : J.blocks) {
            const int n = model.layout().size(b);
            full.middleCols(model.layout().offset(b), n) = J.J.middleCols(c, n);
            c += n;
        }
        for (int j = 0; j < model.dim(); ++j) {
            Eigen::VectorXd dx = Eigen::VectorXd::Zero(model.dim());
            dx(j) = h;
            model.retract(dx);
            const Eigen::Vector3d plus = model.point(i);
            model.set_state(saved);
            model.retract(-dx);
            const Eigen::Vector3d minus = model.point(i);
            model.set_state(saved);
            EXPECT_LT(((plus - minus) / (2 * h) - full.col(j)).norm(), tol)
                << "point " << i << " column " << j;
        }
    }
}

/// d cost / d x_j by central differences of the retraction against 2 g_j from linearise (the
/// term's g is sum w J^T r and its cost sum w r^2), at the correspondences of one update.
inline void expect_gradient_matches(icp::Model& model, icp::Term& term, double h, double rel_tol) {
    term.update(model);
    icp::NormalEquations eq(model.layout(), icp::Storage::Dense, nullptr);
    term.linearise(model, eq);
    ASSERT_GT(eq.count, 0u) << term.name() << " added no rows";
    // Its cost at the linearisation point is exactly what its rows say (sum w r^2).
    EXPECT_NEAR(term.cost(model, Eigen::VectorXd::Zero(model.dim())), eq.cost,
                1e-10 * std::max(1.0, eq.cost))
        << term.name();
    const std::vector<double> saved = model.state();
    const double scale = std::max(1e-12, eq.g.lpNorm<Eigen::Infinity>());
    for (int j = 0; j < model.dim(); ++j) {
        Eigen::VectorXd step = Eigen::VectorXd::Zero(model.dim());
        step(j) = h;
        model.retract(step);
        const double plus = term.cost(model, step);
        model.set_state(saved);
        model.retract(-step);
        const double minus = term.cost(model, -step);
        model.set_state(saved);
        const double fd = (plus - minus) / (2 * h);
        EXPECT_NEAR(fd, 2 * eq.g(j), rel_tol * 2 * scale) << term.name() << " parameter " << j;
    }
}

}  // namespace vscan::test_util
