// Registration core: known transforms recovered on a procedural shape and on the Stanford
// models, with noise, outliers, partial overlap and rotations up to 45 deg, forward and inverse.
#include <cmath>
#include <filesystem>
#include <random>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "icp/correspondence.hpp"
#include "icp/registration.hpp"
#include "icp/sparse_icp.hpp"
#include "io/mesh_io.hpp"
#include "random_draws.hpp"

namespace vscan::icp {
namespace {

/// A smooth star-shaped surface without symmetries: r(d) = 1 + bumps(d) on the unit sphere.
Eigen::Vector3f blob_point(const Eigen::Vector3f& d) {
    const float r = 1.0f + 0.25f * std::sin(3.0f * d.x() + 1.0f) * std::cos(2.0f * d.y()) +
                    0.15f * std::sin(5.0f * d.z() + 0.5f * d.x()) + 0.2f * d.x() * d.y();
    return r * d;
}

/// n points of the blob at random directions (seeded): two calls with different seeds sample
/// different points, so source and target share no exact correspondences.
PointCloud sample_blob(size_t n, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> g(0, 1);
    PointCloud c;
    c.points.reserve(n);
    while (c.points.size() < n) {
        const auto d = test_util::draw3<Eigen::Vector3f>([&] { return g(rng); });
        if (d.norm() > 1e-6f) c.points.push_back(blob_point(d.normalized()));
    }
    return c;
}

/// Surface samples of a mesh: area-weighted random points on its triangles.
PointCloud sample_mesh(const TriMesh& mesh, size_t n, unsigned seed) {
    std::vector<Eigen::Vector3f> a, b, c;
    std::vector<double> cdf;
    double total = 0;
    for (auto f : mesh.faces()) {
        auto it = mesh.cfv_iter(f);
        Eigen::Vector3f p[3];
        for (int k = 0; k < 3; ++k, ++it) {
            const auto q = mesh.point(*it);
            p[k] = {q[0], q[1], q[2]};
        }
        a.push_back(p[0]);
        b.push_back(p[1]);
        c.push_back(p[2]);
        total += 0.5 * double((p[1] - p[0]).cross(p[2] - p[0]).norm());
        cdf.push_back(total);
    }
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0, 1);
    PointCloud out;
    for (size_t i = 0; i < n; ++i) {
        const size_t f =
            size_t(std::lower_bound(cdf.begin(), cdf.end(), u(rng) * total) - cdf.begin());
        float s = float(u(rng)), t = float(u(rng));
        if (s + t > 1) {
            s = 1 - s;
            t = 1 - t;
        }
        out.points.push_back(a[f] + s * (b[f] - a[f]) + t * (c[f] - a[f]));
    }
    return out;
}

struct Degradation {
    double keep_halfspace = 0.75;  ///< fraction of the extent kept along a cut direction
    double noise = 0.002;          ///< Gaussian sigma, fraction of the bounding-box diagonal
    double outliers = 0.3;         ///< outliers / kept points, uniform in the inflated box
    unsigned seed = 1;
};

/// Partial overlap (a cut), noise and uniform outliers.
PointCloud degrade(const PointCloud& in, const Degradation& d, const Eigen::Vector3f& cut_dir) {
    std::mt19937 rng(d.seed);
    const double D = bounding_diagonal(in);
    std::normal_distribution<float> noise(0, float(d.noise * D));
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(INFINITY), hi = -lo;
    float dmin = INFINITY, dmax = -INFINITY;
    for (const auto& p : in.points) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
        dmin = std::min(dmin, p.dot(cut_dir));
        dmax = std::max(dmax, p.dot(cut_dir));
    }
    const float cut = dmin + float(d.keep_halfspace) * (dmax - dmin);
    PointCloud out;
    for (const auto& p : in.points)
        if (p.dot(cut_dir) <= cut)
            out.points.push_back(p + test_util::draw3<Eigen::Vector3f>([&] { return noise(rng); }));
    const Eigen::Vector3f mid = 0.5f * (lo + hi), half = 0.6f * (hi - lo);
    std::uniform_real_distribution<float> u(-1, 1);
    const size_t n_out = size_t(d.outliers * double(out.points.size()));
    for (size_t i = 0; i < n_out; ++i)
        out.points.push_back(
            mid + half.cwiseProduct(test_util::draw3<Eigen::Vector3f>([&] { return u(rng); })));
    return out;
}

PointCloud transformed(const PointCloud& c, const Eigen::Isometry3d& T) {
    PointCloud out;
    const Eigen::Isometry3f Tf = T.cast<float>();
    for (const auto& p : c.points) out.points.push_back(Tf * p);
    return out;
}

Eigen::Isometry3d make_transform(double deg, const Eigen::Vector3d& axis,
                                 const Eigen::Vector3d& t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(deg * M_PI / 180.0, axis.normalized()).toRotationMatrix();
    T.translation() = t;
    return T;
}

double rotation_error_deg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
    const Eigen::AngleAxisd aa(Eigen::Matrix3d(A.linear().transpose() * B.linear()));
    return std::fabs(aa.angle()) * 180.0 / M_PI;
}

/// A registration problem: target = surface sample (degraded), source = another sample
/// (degraded, other cut) moved by T_gt^-1, so that T_gt takes source into target.
struct Pair {
    PointCloud source, target;
    Eigen::Isometry3d T_target_source;
    double diagonal = 1;
};

Pair make_pair(const PointCloud& a, const PointCloud& b, const Eigen::Isometry3d& T_gt,
               double outliers, unsigned seed) {
    Pair p;
    Degradation dt{0.8, 0.002, outliers, seed};
    Degradation ds{0.8, 0.002, outliers, seed + 100};
    p.target = degrade(a, dt, Eigen::Vector3f(1, 0.2f, 0).normalized());
    p.source =
        transformed(degrade(b, ds, Eigen::Vector3f(-0.3f, 1, 0.4f).normalized()), T_gt.inverse());
    p.T_target_source = T_gt;
    p.diagonal = bounding_diagonal(a);
    return p;
}

struct Errors {
    double rotation_deg, translation;  ///< translation as a fraction of the diagonal
};

Errors errors(const Result& r, const Pair& p) {
    return {rotation_error_deg(r.transform, p.T_target_source),
            (r.transform.translation() - p.T_target_source.translation()).norm() / p.diagonal};
}

class BlobTest : public ::testing::Test {
  protected:
    PointCloud a = sample_blob(20000, 11), b = sample_blob(20000, 12);
};

/// align() of the 30-degree pair of blobs a, b (25 % outliers) from the identity by `method`.
Errors align_thirty_degrees(const PointCloud& a, const PointCloud& b, Method method) {
    const Eigen::Isometry3d T = make_transform(30, {-1, 0.5, 1}, {-0.2, 0.1, 0.3});
    const Pair pair = make_pair(a, b, T, 0.25, 2);
    AlignConfig config;
    config.method = method;
    const Errors e =
        errors(align(pair.source, pair.target, Eigen::Isometry3d::Identity(), config), pair);
    std::printf("method %d: %.4f deg, %.5f D\n", int(method), e.rotation_deg, e.translation);
    return e;
}

/// The outlier case: blobs a, b 20 degrees apart with 40 % outliers inside the correspondence
/// gate (10 % of the diagonal, so the outliers near the surface are matched), one level at full
/// resolution, from a 5 degree error.
struct OutlierCase {
    Pair pair;
    Eigen::Isometry3d T0;
    KdTreeSearch tree;
    float D;

    OutlierCase(const PointCloud& a, const PointCloud& b)
        : pair(make_pair(a, b, make_transform(20, {1, 1, 0}, {0.05, 0, 0}), 0.4, 4)),
          T0(make_transform(5, {0, 0, 1}, {0, 0, 0}) * pair.T_target_source),
          tree(with_normals(pair.target)),
          D(float(pair.diagonal)) {}

    static PointCloud with_normals(PointCloud c) {
        estimate_normals(c);
        return c;
    }
    /// register_rigid with the kernel `type` at scale `scale` D.
    [[nodiscard]] Errors robust(KernelType type, float scale) const {
        IcpConfig c;
        c.kernel = {type, scale * D, 0.5f};
        c.max_distance = 0.1f * D;
        c.max_iterations = 60;
        return errors(register_rigid(pair.source, tree, T0, c), pair);
    }
    [[nodiscard]] Errors sparse() const {
        SparseIcpConfig sc;
        sc.point_to_plane = true;
        sc.max_distance = 0.1f * D;
        sc.max_icp = 40;
        return errors(sparse_icp(pair.source, tree, T0, sc), pair);
    }
};

TEST_F(BlobTest, RecoversLargeRotationForwardAndInverse) {
    const Eigen::Isometry3d T = make_transform(45, {1, 2, 0.5}, {0.3, -0.2, 0.15});
    const Pair pair = make_pair(a, b, T, 0.3, 1);
    const Result fwd = align(pair.source, pair.target, Eigen::Isometry3d::Identity());
    const Errors ef = errors(fwd, pair);
    std::printf("forward: %.4f deg, %.5f D, inliers %.3f, rmse %.5f, %d it\n", ef.rotation_deg,
                ef.translation, fwd.inlier_ratio, fwd.rmse, fwd.iterations);
    EXPECT_LT(ef.rotation_deg, 0.2);
    EXPECT_LT(ef.translation, 0.002);

    // Inverse: target into source must give T^-1.
    Pair inv = pair;
    std::swap(inv.source, inv.target);
    inv.T_target_source = T.inverse();
    const Result back = align(inv.source, inv.target, Eigen::Isometry3d::Identity());
    const Errors eb = errors(back, inv);
    std::printf("inverse: %.4f deg, %.5f D\n", eb.rotation_deg, eb.translation);
    EXPECT_LT(eb.rotation_deg, 0.2);
    EXPECT_LT(eb.translation, 0.002);
}

TEST_F(BlobTest, PointToPointAndSparseRecoverThirtyDegrees) {
    for (Method method : {Method::PointToPoint, Method::Sparse}) {
        const Errors e = align_thirty_degrees(a, b, method);
        EXPECT_LT(e.rotation_deg, 0.3) << int(method);
        EXPECT_LT(e.translation, 0.003) << int(method);
    }
}

TEST_F(BlobTest, LevenbergMarquardtAndTrimmedRecover) {
    const Eigen::Isometry3d T = make_transform(40, {0.3, -1, 0.2}, {0.1, 0.1, -0.2});
    const Pair pair = make_pair(a, b, T, 0.2, 3);
    AlignConfig lm;
    lm.solver = SolverType::LevenbergMarquardt;
    AlignConfig trimmed;
    trimmed.kernel = KernelType::Trimmed;
    trimmed.trim_fraction = 0.6f;
    for (const AlignConfig& config : {lm, trimmed}) {
        const Errors e =
            errors(align(pair.source, pair.target, Eigen::Isometry3d::Identity(), config), pair);
        std::printf("%s: %.4f deg, %.5f D\n",
                    config.kernel == KernelType::Trimmed ? "trimmed" : "LM", e.rotation_deg,
                    e.translation);
        // Trimming at a fixed fraction keeps some outliers and drops some inliers: looser.
        EXPECT_LT(e.rotation_deg, 0.4);
        EXPECT_LT(e.translation, 0.003);
    }
}

// The quantitative claim: with 40 % outliers inside the correspondence gate, L2 is pulled off
// the surface while robust kernels and Sparse ICP are not (OutlierCase).
TEST_F(BlobTest, RobustKernelsAndSparseBeatL2WithOutliers) {
    const OutlierCase oc(a, b);
    const Errors l2 = oc.robust(KernelType::L2, 1.0f);
    const Errors tukey = oc.robust(KernelType::Tukey, 0.01f);
    const Errors cauchy = oc.robust(KernelType::Cauchy, 0.005f);
    const Errors lp = oc.robust(KernelType::SparseLp, 0.0005f);
    const Errors sparse = oc.sparse();
    std::printf("rotation error: L2 %.4f, Tukey %.4f, Cauchy %.4f, lp %.4f, sparse ICP %.4f deg\n",
                l2.rotation_deg, tukey.rotation_deg, cauchy.rotation_deg, lp.rotation_deg,
                sparse.rotation_deg);
    std::printf("translation / D: L2 %.5f, Tukey %.5f, Cauchy %.5f, lp %.5f, sparse ICP %.5f\n",
                l2.translation, tukey.translation, cauchy.translation, lp.translation,
                sparse.translation);
    // The outliers pull L2 off (0.39 deg, 0.00058 D when written); every robust method stays
    // within absolute bounds (at most 0.17 deg, 0.00024 D), and at half of L2's error or less.
    EXPECT_GT(l2.rotation_deg, 0.3);
    for (const Errors& e : {tukey, cauchy, lp, sparse}) {
        EXPECT_LT(e.rotation_deg, 0.25);
        EXPECT_LT(e.translation, 0.0004);
        EXPECT_LT(e.rotation_deg, 0.5 * l2.rotation_deg);
        EXPECT_LT(e.translation, 0.5 * l2.translation);
    }
}

TEST_F(BlobTest, DeterministicForAnyThreadCount) {
    const Eigen::Isometry3d T = make_transform(30, {1, 0, 1}, {0.1, 0.2, 0});
    const Pair pair = make_pair(a, b, T, 0.3, 5);
    AlignConfig config;
    config.levels.resize(2);  // enough to exercise the reductions
    Eigen::Matrix4d first;
    for (int threads : {1, 2, 3}) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
        const Result r = align(pair.source, pair.target, Eigen::Isometry3d::Identity(), config);
        if (threads == 1)
            first = r.transform.matrix();
        else
            EXPECT_EQ(r.transform.matrix(), first) << threads << " threads";
    }
}

TEST_F(BlobTest, PriorRowsJoinTheSystem) {
    // A strong damping prior (E_prior = lambda |dx|^2) shortens every step: after one iteration
    // the estimate has moved less than without it, in the same direction.
    const Eigen::Isometry3d T = make_transform(10, {0, 1, 0}, {0, 0, 0});
    PointCloud target = a;
    estimate_normals(target);
    const KdTreeSearch tree(target);
    const PointCloud source = transformed(b, T.inverse());
    IcpConfig c;
    c.max_iterations = 1;
    c.max_distance = 1.0f;
    c.kernel.type = KernelType::L2;
    const Result free_rigid = register_rigid(source, tree, Eigen::Isometry3d::Identity(), c);
    c.damping = 1e5;
    const Result damped = register_rigid(source, tree, Eigen::Isometry3d::Identity(), c);
    const double free_angle = Eigen::AngleAxisd(free_rigid.transform.linear()).angle();
    const double damped_angle = Eigen::AngleAxisd(damped.transform.linear()).angle();
    EXPECT_GT(free_angle, 0.05);
    EXPECT_LT(damped_angle, 0.8 * free_angle);
}

TEST(Correspondence, KdTreeFindsTheClosestPointWithinTheGate) {
    PointCloud c;
    for (int i = 0; i < 10; ++i) c.points.emplace_back(float(i), 0.0f, 0.0f);
    const KdTreeSearch tree(c);
    Match m;
    ASSERT_TRUE(tree.find({3.4f, 0.3f, 0.0f}, 1.0f, m));
    EXPECT_EQ(m.point, Eigen::Vector3f(3, 0, 0));
    EXPECT_NEAR(m.distance_sq, 0.16f + 0.09f, 1e-6f);
    EXPECT_FALSE(m.normal.allFinite());  // the cloud has no normals
    EXPECT_FALSE(tree.find({3.5f, 2.0f, 0.0f}, 1.0f, m));
}

TEST(PointCloud, NormalsOfASphereAreRadial) {
    PointCloud c;
    std::mt19937 rng(7);
    std::normal_distribution<float> g(0, 1);
    for (int i = 0; i < 5000; ++i)
        c.points.push_back(test_util::draw3<Eigen::Vector3f>([&] { return g(rng); }).normalized());
    estimate_normals(c, 12);
    for (size_t i = 0; i < c.size(); ++i) EXPECT_GT(c.normals[i].dot(c.points[i]), 0.99f);
    const PointCloud d = voxel_downsample(c, 0.2f);
    EXPECT_LT(d.size(), c.size() / 5);
    EXPECT_TRUE(d.has_normals());
}

/// The Stanford models (../shared/data/stanford_models), when present: 45 deg, 30 % outliers,
/// partial overlap, noise 0.2 % of D; forward and inverse.
class StanfordTest : public ::testing::TestWithParam<const char*> {};

TEST_P(StanfordTest, RecoversFortyFiveDegreesForwardAndInverse) {
    const std::filesystem::path path =
        std::filesystem::path(VSCAN_SHARED_DATA) / "stanford_models" / GetParam();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " not present";
    const TriMesh mesh = read_mesh(path.string());
    const PointCloud a = sample_mesh(mesh, 20000, 21), b = sample_mesh(mesh, 20000, 22);
    const double D = bounding_diagonal(a);
    const Eigen::Isometry3d T =
        make_transform(45, {0.4, 1, -0.3}, Eigen::Vector3d(0.03, -0.02, 0.04) * D);
    const Pair pair = make_pair(a, b, T, 0.3, 9);
    const Errors ef = errors(align(pair.source, pair.target, Eigen::Isometry3d::Identity()), pair);
    Pair inv = pair;
    std::swap(inv.source, inv.target);
    inv.T_target_source = T.inverse();
    const Errors eb = errors(align(inv.source, inv.target, Eigen::Isometry3d::Identity()), inv);
    std::printf("%s: forward %.4f deg %.5f D, inverse %.4f deg %.5f D\n", GetParam(),
                ef.rotation_deg, ef.translation, eb.rotation_deg, eb.translation);
    EXPECT_LT(ef.rotation_deg, 0.2);
    EXPECT_LT(ef.translation, 0.002);
    EXPECT_LT(eb.rotation_deg, 0.2);
    EXPECT_LT(eb.translation, 0.002);
}

INSTANTIATE_TEST_SUITE_P(Models, StanfordTest,
                         ::testing::Values("stanford-bunny.obj", "dragon.ply", "armadillo.obj",
                                           "bunny.off"));

// The two BlobTests above that carry Sparse ICP, at 3000 points: align from 30 degrees by
// point-to-point and by Sparse ICP; Sparse ICP against L2 with 40 % outliers. The sanitizer run
// (tools/sanitize.sh) leaves those 20000-point tests out (150-160 s each under ASan) and runs
// this instead; the robust kernels of the second are run there by the other BlobTests and the
// kernel tests. Fewer points register less exactly: the align bound is looser.
TEST(SmallBlob, SparseIcpRecoversThirtyDegreesAndResistsOutliers) {
    const PointCloud a = sample_blob(3000, 11), b = sample_blob(3000, 12);
    for (Method method : {Method::PointToPoint, Method::Sparse}) {
        const Errors e = align_thirty_degrees(a, b, method);
        EXPECT_LT(e.rotation_deg, 1.0) << int(method);  // sparse: 0.33 deg
        EXPECT_LT(e.translation, 0.005) << int(method);
    }
    const OutlierCase oc(a, b);
    const Errors l2 = oc.robust(KernelType::L2, 1.0f);
    const Errors sparse = oc.sparse();
    std::printf("outliers: L2 %.4f deg %.5f D, sparse %.4f deg %.5f D\n", l2.rotation_deg,
                l2.translation, sparse.rotation_deg, sparse.translation);
    // As the 20000-point BlobTest: within absolute bounds (0.52 deg, 0.0006 D when written) and
    // under half of L2's error (1.83 deg).
    EXPECT_LT(sparse.rotation_deg, 0.8);
    EXPECT_LT(sparse.translation, 0.001);
    EXPECT_LT(sparse.rotation_deg, 0.5 * l2.rotation_deg);
    EXPECT_LT(sparse.translation, 0.5 * l2.translation);
}

}  // namespace
}  // namespace vscan::icp
