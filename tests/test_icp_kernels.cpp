// Robust kernels: IRLS weights against hand-computed values, the trim threshold, and the lp
// shrinkage operator of Sparse ICP.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "icp/kernels.hpp"
#include "icp/sparse_icp.hpp"

namespace vscan::icp {
namespace {

TEST(Kernels, HandComputedWeights) {
    // L2: 1 everywhere.
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::L2, 0.01f}.weight(0.0f)), 1.0f);
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::L2, 0.01f}.weight(123.0f)), 1.0f);
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::L2, 1.0f}.weight(7.0f)), 1.0f);

    // Huber: 1 up to the scale s (inclusive), s / |r| beyond.
    const RobustKernel huber{KernelType::Huber, 0.01f};
    EXPECT_FLOAT_EQ(huber.weight(0.005f), 1.0f);
    EXPECT_FLOAT_EQ(huber.weight(0.01f), 1.0f);
    EXPECT_FLOAT_EQ(huber.weight(0.02f), 0.5f);
    EXPECT_FLOAT_EQ(huber.weight(-0.04f), 0.25f);
    EXPECT_FLOAT_EQ(RobustKernel::huber_weight(-0.04f, 0.01f), 0.25f);
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::Huber, 1.0f}.weight(0.5f)), 1.0f);
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::Huber, 1.0f}.weight(-4.0f)), 0.25f);

    // Tukey: (1 - (r/s)^2)^2 inside the scale, 0 outside; even in r.
    const RobustKernel tukey{KernelType::Tukey, 1.0f};
    EXPECT_FLOAT_EQ(tukey.weight(0.0f), 1.0f);
    EXPECT_FLOAT_EQ(tukey.weight(0.5f), 0.5625f);  // (1 - 0.25)^2
    EXPECT_FLOAT_EQ(tukey.weight(-0.5f), 0.5625f);
    EXPECT_FLOAT_EQ(tukey.weight(1.5f), 0.0f);
    // Scale: Tukey with s = 2 at r = 1 is (1 - 1/4)^2.
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::Tukey, 2.0f}.weight(-1.0f)), 0.5625f);

    // Geman-McClure: 1 / (1 + (r/s)^2)^2.
    const RobustKernel gm{KernelType::GemanMcClure, 1.0f};
    EXPECT_FLOAT_EQ(gm.weight(0.0f), 1.0f);
    EXPECT_FLOAT_EQ(gm.weight(0.5f), 0.64f);       // 1 / 1.25^2
    EXPECT_FLOAT_EQ(gm.weight(1.0f), 0.25f);       // 1 / (1 + 1)^2
    EXPECT_FLOAT_EQ(gm.weight(-2.0f), 1.0f / 25);  // 1 / (1 + 4)^2

    // Cauchy: 1 / (1 + (r/s)^2).
    EXPECT_FLOAT_EQ((RobustKernel{KernelType::Cauchy, 1.0f}.weight(0.5f)), 0.8f);  // 1 / 1.25
    const RobustKernel cauchy{KernelType::Cauchy, 2.0f};
    EXPECT_FLOAT_EQ(cauchy.weight(0.0f), 1.0f);
    EXPECT_FLOAT_EQ(cauchy.weight(2.0f), 0.5f);  // 1 / (1 + 1)
    EXPECT_FLOAT_EQ(cauchy.weight(1.0f), 0.8f);  // 1 / (1 + 0.25)
}

TEST(Kernels, TrimmedAndSparseLp) {
    const RobustKernel trimmed{KernelType::Trimmed, 0.3f};
    EXPECT_EQ(trimmed.weight(0.3f), 1.0f);
    EXPECT_EQ(trimmed.weight(-0.2f), 1.0f);
    EXPECT_EQ(trimmed.weight(0.31f), 0.0f);
    // lp, p = 0.5: w = 0.5 |r|^-1.5; at r = 4: 0.5 / 8 = 0.0625. Below s = 0.01 the weight is
    // frozen at 0.5 * 0.01^-1.5 = 500.
    const RobustKernel lp{KernelType::SparseLp, 0.01f, 0.5f};
    EXPECT_FLOAT_EQ(lp.weight(4.0f), 0.0625f);
    EXPECT_NEAR(lp.weight(0.0f), 500.0f, 1e-2f);
    EXPECT_NEAR(lp.weight(0.001f), 500.0f, 1e-2f);
    // p = 1 is IRLS for l1: w = 1 / |r|.
    const RobustKernel l1{KernelType::SparseLp, 1e-6f, 1.0f};
    EXPECT_FLOAT_EQ(l1.weight(0.25f), 4.0f);
}

TEST(Kernels, TrimThresholdKeepsTheBestFraction) {
    std::vector<float> r = {0.9f, 0.1f, 0.5f, 0.3f, 0.7f, 0.2f, 0.4f, 0.8f, 0.6f, 1.0f};
    std::vector<float> copy = r;
    EXPECT_FLOAT_EQ(trim_threshold(copy, 0.7f), 0.7f);  // 7 of 10 kept: 0.1 ... 0.7
    copy = r;
    EXPECT_FLOAT_EQ(trim_threshold(copy, 1.0f), 1.0f);
    copy = r;
    EXPECT_FLOAT_EQ(trim_threshold(copy, 0.05f), 0.1f);  // at least one
    std::vector<float> none;
    EXPECT_EQ(trim_threshold(none, 0.5f), 0.0f);
}

TEST(SparseIcp, ShrinkageIsTheLpProximalOperator) {
    // p = 1: soft thresholding, z = h - 1/mu above 1/mu, else 0.
    EXPECT_NEAR(shrink_lp(0.5, 10.0, 1.0), 0.4, 1e-12);
    EXPECT_EQ(shrink_lp(0.05, 10.0, 1.0), 0.0);
    // p = 0.5: the result minimises f(z) = |z|^p + mu/2 (z - h)^2, checked by brute force.
    for (double h : {0.05, 0.2, 0.4, 1.0, 3.0}) {
        const double mu = 10.0, p = 0.5;
        const auto f = [&](double z) {
            return std::pow(std::fabs(z), p) + 0.5 * mu * (z - h) * (z - h);
        };
        double best = 0, best_f = f(0);
        for (int k = 1; k <= 200000; ++k) {
            const double z = h * k / 200000.0;
            if (f(z) < best_f) best_f = f(z), best = z;
        }
        const double z = shrink_lp(h, mu, p);
        EXPECT_NEAR(f(z), best_f, 1e-6) << "h = " << h;
        EXPECT_NEAR(z, best, 1e-3 * std::max(1.0, h)) << "h = " << h;
    }
}

}  // namespace
}  // namespace vscan::icp
