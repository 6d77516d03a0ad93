// The SE(3) and SO(3) exponentials against Eigen's angle-axis and the matrix exponential of the
// twist, from large angles down to zero, and the exponential about a pivot.
#include <random>

#include <gtest/gtest.h>
#include <unsupported/Eigen/MatrixFunctions>

#include "icp/se3.hpp"

namespace vscan::icp {
namespace {

TEST(IcpSe3, ExpMatchesAngleAxisAndMatrixExponential) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    for (double scale : {1.5, 0.3, 1e-3, 1e-5, 1e-9, 0.0}) {
        for (int k = 0; k < 20; ++k) {
            Vector6d xi;
            for (int i = 0; i < 6; ++i) xi[i] = U(rng) * scale;
            const Eigen::Vector3d w = xi.head<3>();
            const Eigen::Isometry3d T = exp_se3(xi);

            const Eigen::Matrix3d R_ref =
                w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix()
                             : Eigen::Matrix3d::Identity();
            EXPECT_LT((exp_so3(w) - R_ref).norm(), 1e-14);
            EXPECT_LT((T.linear() - R_ref).norm(), 1e-14);

            Eigen::Matrix4d X = Eigen::Matrix4d::Zero();  // the twist as a 4x4 matrix
            X.topLeftCorner<3, 3>() = skew(w);
            X.topRightCorner<3, 1>() = xi.tail<3>();
            const Eigen::Matrix4d E = X.exp();
            EXPECT_LT((T.matrix() - E).norm(), 1e-13) << "scale " << scale;
        }
    }
}

TEST(IcpSe3, ExpAboutPivotRotatesAboutIt) {
    Vector6d xi;
    xi << 0.1, -0.2, 0.3, 0.01, 0.02, -0.03;
    const Eigen::Vector3d c(1.0, -2.0, 3.0);
    const Eigen::Isometry3d T = exp_se3_about(xi, c);
    const Eigen::Isometry3d expected =
        Eigen::Translation3d(c) * exp_se3(xi) * Eigen::Translation3d(-c);
    EXPECT_LT((T.matrix() - expected.matrix()).norm(), 1e-14);
    // The pivot moves by the translational part only (to first order, exactly V v).
    EXPECT_LT((T * c - (c + exp_se3(xi).translation())).norm(), 1e-14);
}

}  // namespace
}  // namespace vscan::icp
