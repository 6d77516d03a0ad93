// The 6x6 normal equations: add() and joins against the direct sums, the float row accumulator
// flushed by the deterministic and the plain reduction, and the step of a full and of a
// singular system.
#include <cmath>
#include <random>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>

#include "icp/linear_system.hpp"

namespace vscan::icp {
namespace {

using Vector6d = LinearSystem6::Vector;

TEST(IcpLinearSystem, AddJoinAndReductionEqualDirectSum) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    const int rows = 37, per_row = 11;
    std::vector<Vector6d> J;
    std::vector<double> r, w;
    for (int i = 0; i < rows * per_row; ++i) {
        Vector6d j;
        for (int k = 0; k < 6; ++k) j[k] = U(rng);
        J.push_back(j);
        r.push_back(U(rng));
        w.push_back(0.5 + 0.5 * U(rng));
    }
    // Direct sums.
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
    Vector6d b = Vector6d::Zero();
    double cost = 0, r2 = 0;
    for (size_t i = 0; i < J.size(); ++i) {
        A += w[i] * J[i] * J[i].transpose();
        b += w[i] * r[i] * J[i];
        cost += w[i] * r[i] * r[i];
        r2 += r[i] * r[i];
    }
    const auto expect_equal = [&](const LinearSystem6& s, double tol) {
        EXPECT_EQ(s.count, J.size());
        EXPECT_LT((s.JtJ - A).norm(), tol);
        EXPECT_LT((s.Jtr - b).norm(), tol);
        EXPECT_NEAR(s.cost, cost, tol);
        EXPECT_NEAR(s.residual_sq, r2, tol);
        EXPECT_LT((s.JtJ - s.JtJ.transpose()).norm(), 1e-15);
    };

    // add() on one system, and on two halves joined.
    LinearSystem6 all, first, second;
    for (size_t i = 0; i < J.size(); ++i) {
        all.add(J[i], r[i], w[i]);
        (i < J.size() / 2 ? first : second).add(J[i], r[i], w[i]);
    }
    expect_equal(all, 1e-10);
    expect_equal(first + second, 1e-10);
    LinearSystem6 joined = first;
    joined += second;
    expect_equal(joined, 1e-10);

    // RowAccumulator (float, chunked: 11 per row exercises the partial flush; 4 per chunk the
    // full one), flushed per row by reduce_rows.
    const auto row_fn = [&](auto chunk_tag) {
        constexpr int kChunk = decltype(chunk_tag)::value;
        return [&](int row, LinearSystem6& s) {
            RowAccumulator<6, kChunk> acc;
            for (int k = 0; k < per_row; ++k) {
                const size_t i = size_t(row) * per_row + k;
                float j[6];
                for (int c = 0; c < 6; ++c) j[c] = float(J[i][c]);
                acc.add(j, float(r[i]), float(w[i]), s);
            }
            acc.flush_into(s);
        };
    };
    expect_equal(reduce_rows<6>(rows, row_fn(std::integral_constant<int, 256>{})), 1e-4);
    expect_equal(reduce_rows<6>(rows, row_fn(std::integral_constant<int, 4>{}), false), 1e-4);

    // The step solves the normal equations.
    const Step<6> step = solve(all);
    ASSERT_TRUE(step.ok);
    EXPECT_LT((A * step.dx + b).norm(), 1e-10);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(A);
    EXPECT_NEAR(step.min_eigenvalue, eig.eigenvalues()(0), 1e-10);
    EXPECT_NEAR(step.max_eigenvalue, eig.eigenvalues()(5), 1e-10);
}

TEST(IcpLinearSystem, SingularSystemGivesNoMotionAlongNullDirections) {
    LinearSystem6 s;  // only x translation observed
    Vector6d J = Vector6d::Zero();
    J[3] = 1.0;
    s.add(J, 0.5, 1.0);
    s.add(J, 0.3, 1.0);
    const Step<6> step = solve(s);
    ASSERT_TRUE(step.ok);
    EXPECT_NEAR(step.dx[3], -0.4, 1e-15);
    EXPECT_NEAR(step.dx.norm(), std::abs(step.dx[3]), 1e-15);
    EXPECT_EQ(step.min_eigenvalue, 0.0);
    EXPECT_TRUE(std::isinf(step.condition()));
}

}  // namespace
}  // namespace vscan::icp
