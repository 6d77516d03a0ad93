// The general registration core: models and terms against finite differences, dense and sparse
// normal equations against each other, Levenberg-Marquardt judged by the total energy, box
// bounds, and the result independent of the thread count.
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "icp/camera_terms.hpp"
#include "icp/correspondence.hpp"
#include "icp/normal_equations.hpp"
#include "icp/rigid_model.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "random_draws.hpp"
#include "term_checks.hpp"

namespace vscan::icp {
namespace {

/// A linear model in miniature (a blendshape rig without the head pose): point i is
/// b_i + sum_k x_k d_ik, parameters in blocks of `block` entries, optionally bounded to [0, 1].
class LinearModel final : public Model {
  public:
    LinearModel(int points, int params, int block, bool bounded, unsigned seed)
        : layout_(params / block, block), bounded_(bounded), x_(Eigen::VectorXd::Zero(params)) {
        std::mt19937 rng(seed);
        std::normal_distribution<double> g(0, 1);
        base_.resize(size_t(points));
        delta_.resize(size_t(points));
        for (int i = 0; i < points; ++i) {
            base_[size_t(i)] = test_util::draw3<Eigen::Vector3d>([&] { return g(rng); });
            delta_[size_t(i)] = Eigen::MatrixXd::Zero(3, params);
            // Each point depends on two blocks: its own (i mod blocks) and the next one.
            for (int b : blocks_of(i))
                for (int c = 0; c < block; ++c)
                    delta_[size_t(i)].col(b * block + c) =
                        0.3 * test_util::draw3<Eigen::Vector3d>([&] { return g(rng); });
        }
    }
    [[nodiscard]] std::vector<int> blocks_of(int i) const {
        const int nb = layout_.blocks();
        const int a = i % nb, b = (i + 1) % nb;
        if (a == b) return {a};
        return a < b ? std::vector<int>{a, b} : std::vector<int>{b, a};
    }
    [[nodiscard]] const BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return base_.size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override {
        return base_[i] + delta_[i] * x_;
    }
    void jacobian(size_t i, PointJacobian& J) const override {
        J.blocks = blocks_of(int(i));
        const int bs = layout_.size(0);
        J.J.resize(3, Eigen::Index(bs * J.blocks.size()));
        for (size_t k = 0; k < J.blocks.size(); ++k)
            J.J.middleCols(Eigen::Index(k) * bs, bs) = delta_[i].middleCols(J.blocks[k] * bs, bs);
    }
    void retract(const Eigen::VectorXd& dx) override { x_ += dx; }
    [[nodiscard]] std::vector<double> state() const override {
        return {x_.data(), x_.data() + x_.size()};
    }
    void set_state(const std::vector<double>& s) override {
        x_ = Eigen::Map<const Eigen::VectorXd>(s.data(), x_.size());
    }
    [[nodiscard]] bool bounded() const override { return bounded_; }
    [[nodiscard]] bool has_values() const override { return true; }
    [[nodiscard]] Eigen::VectorXd value() const override { return x_; }
    [[nodiscard]] Eigen::VectorXd lower() const override {
        return bounded_ ? Eigen::VectorXd::Zero(dim()) : Model::lower();
    }
    [[nodiscard]] Eigen::VectorXd upper() const override {
        return bounded_ ? Eigen::VectorXd::Ones(dim()) : Model::upper();
    }
    Eigen::VectorXd& x() { return x_; }

  private:
    BlockLayout layout_;
    bool bounded_;
    Eigen::VectorXd x_;
    std::vector<Eigen::Vector3d> base_;
    std::vector<Eigen::MatrixXd> delta_;
};

/// Points on a wavy sheet with normals (a target with some curvature in every direction).
PointCloud wavy_sheet(int n, double scale) {
    PointCloud c;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            const double x = scale * (i - n / 2) / n, y = scale * (j - n / 2) / n;
            const double z = 0.2 * scale * std::sin(3 * x / scale) * std::cos(2 * y / scale);
            const double dzdx = 0.6 * std::cos(3 * x / scale) * std::cos(2 * y / scale);
            const double dzdy = -0.4 * std::sin(3 * x / scale) * std::sin(2 * y / scale);
            c.points.emplace_back(float(x), float(y), float(z));
            c.normals.push_back(Eigen::Vector3d(-dzdx, -dzdy, 1).normalized().cast<float>());
        }
    return c;
}

TEST(RigidModel, JacobianMatchesFiniteDifferences) {
    std::vector<Eigen::Vector3f> points = {
        {0.3f, -0.2f, 1.1f}, {-0.5f, 0.4f, 0.9f}, {0.1f, 0.7f, 1.4f}};
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.2, -0.1, 0.5);
    RigidModel model(points, T);
    PointJacobian J;
    for (size_t i = 0; i < points.size(); ++i) {
        model.jacobian(i, J);
        ASSERT_EQ(J.blocks, std::vector<int>{0});
    }
    test_util::expect_jacobian_matches(model, {0, 1, 2}, 1e-6, 1e-7);
}

TEST(Terms, GradientsMatchFiniteDifferences) {
    PointCloud target = wavy_sheet(40, 2.0);
    const KdTreeSearch tree(target);
    // Source: a shifted, rotated patch of the sheet (every match exists within the gate).
    std::vector<Eigen::Vector3f> source;
    for (size_t i = 0; i < target.size(); i += 7) source.push_back(target.points[i]);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.02, -0.03, 0.04);
    RigidModel rigid(source, T);

    DataTermConfig c;
    c.max_distance = 0.5f;
    c.kernel = {KernelType::Huber, 0.02f};
    c.point_weight = 0.3;
    c.plane_weight = 1.0;
    PointToTargetTerm to_target(tree, c, 0.7);
    test_util::expect_gradient_matches(rigid, to_target, 1e-6, 1e-5);

    // Data to model: the sheet's points to the moved source (model normals from the sheet's).
    std::vector<Eigen::Vector3f> source_normals;
    for (size_t i = 0; i < target.size(); i += 7) source_normals.push_back(target.normals[i]);
    RigidModel with_normals(source, T, 1.0, &source_normals);
    TargetToModelTerm to_model(target, c, 1.3);
    test_util::expect_gradient_matches(with_normals, to_model, 1e-6, 1e-5);

    LandmarkTerm landmarks(
        {{0, Eigen::Vector3d(0.1, 0.2, 0.3)}, {5, Eigen::Vector3d(-0.4, 0.0, 0.2)}}, 2.0);
    test_util::expect_gradient_matches(rigid, landmarks, 1e-6, 1e-6);

    LinearModel linear(30, 8, 2, false, 7);
    linear.x() = Eigen::VectorXd::LinSpaced(8, 0.1, 0.8);
    Eigen::MatrixXd L = Eigen::MatrixXd::Identity(3, 3);
    L(0, 1) = 0.5;
    L(2, 0) = -0.3;
    GaussianPrior prior({1, 4, 6}, Eigen::Vector3d(0.2, 0.1, 0.9), L, 3.0);
    test_util::expect_gradient_matches(linear, prior, 1e-6, 1e-6);
    LandmarkTerm linear_landmarks({{3, Eigen::Vector3d(1, 0, 0)}, {17, Eigen::Vector3d(0, 1, 0)}});
    test_util::expect_gradient_matches(linear, linear_landmarks, 1e-6, 1e-6);
}

TEST(NormalEquations, DenseAndSparseGiveTheSameStep) {
    // 40 blocks of 3: points couple neighbouring blocks, the prior couples three far apart.
    LinearModel model(200, 120, 3, false, 3);
    model.x() = Eigen::VectorXd::Constant(120, 0.2);
    std::vector<LandmarkTerm::Pair> pairs;
    std::mt19937 rng(5);
    std::normal_distribution<double> g(0, 1);
    for (size_t i = 0; i < model.size(); ++i)
        pairs.push_back(
            {i, model.point(i) + 0.1 * test_util::draw3<Eigen::Vector3d>([&] { return g(rng); })});
    LandmarkTerm data(pairs, 1.0);
    GaussianPrior prior({0, 50, 119}, Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity(), 0.5);
    DampingTerm damping(1e-3);
    std::vector<Term*> terms = {&data, &prior, &damping};

    SparsityPattern pattern(model.layout().blocks());
    for (Term* t : terms) t->declare(model, pattern);
    pattern.finalise();
    NormalEquations dense(model.layout(), Storage::Dense, nullptr);
    NormalEquations sparse(model.layout(), Storage::Sparse, &pattern);
    for (Term* t : terms) {
        t->linearise(model, dense);
        t->linearise(model, sparse);
    }
    ASSERT_FALSE(dense.sparse());
    ASSERT_TRUE(sparse.sparse());
    EXPECT_LT((dense.dense_matrix() - sparse.dense_matrix()).norm(),
              1e-12 * dense.dense_matrix().norm());
    EXPECT_EQ(dense.g, sparse.g);
    LinearSolver a, b;
    const std::vector<char> none(120, 0);
    for (double lambda : {0.0, 1e-2}) {
        const SolveStep sd = a.solve(dense, lambda, none), ss = b.solve(sparse, lambda, none);
        ASSERT_TRUE(sd.ok);
        ASSERT_TRUE(ss.ok);
        EXPECT_LT((sd.dx - ss.dx).norm(), 1e-7 * sd.dx.norm()) << "lambda " << lambda;
    }
    // accumulate's parts sum to what one sequential pass gives (5000 rows: 8 parts).
    NormalEquations parallel(model.layout(), Storage::Sparse, &pattern), serial = parallel;
    const auto row = [&](size_t k, NormalEquations& e) {
        thread_local PointJacobian Jk;
        model.jacobian(k % model.size(), Jk);
        e.add(Jk.blocks, Jk.J, Eigen::Vector3d(std::sin(0.1 * k), std::cos(0.3 * k), 0.5),
              1.0 + 0.001 * k);
    };
    parallel.accumulate(5000, row);
    for (size_t k = 0; k < 5000; ++k) row(k, serial);
    EXPECT_EQ(parallel.count, serial.count);
    EXPECT_LT((parallel.dense_matrix() - serial.dense_matrix()).norm(),
              1e-12 * serial.dense_matrix().norm());
    EXPECT_LT((parallel.g - serial.g).norm(), 1e-12 * serial.g.norm());
    // A row with blocks out of order, or an undeclared pair of blocks, is an error (and
    // nothing of it is added).
    const Eigen::VectorXd g_before = sparse.g;
    EXPECT_THROW(sparse.add({1, 0}, Eigen::MatrixXd::Ones(1, 6), Eigen::VectorXd::Ones(1), 1.0),
                 std::logic_error);
    EXPECT_THROW(dense.add({1, 0}, Eigen::MatrixXd::Ones(1, 6), Eigen::VectorXd::Ones(1), 1.0),
                 std::logic_error);
    EXPECT_THROW(sparse.add({0, 20}, Eigen::MatrixXd::Ones(1, 6), Eigen::VectorXd::Ones(1), 1.0),
                 std::logic_error);
    EXPECT_EQ(sparse.g, g_before);

    // minimise with either storage reaches the same parameters.
    LinearModel m1 = model, m2 = model;
    SolverConfig config;
    config.max_iterations = 5;
    config.storage = Storage::Dense;
    (void)minimise(m1, terms, config);
    config.storage = Storage::Sparse;
    (void)minimise(m2, terms, config);
    EXPECT_LT((m1.x() - m2.x()).norm(), 1e-8);
}

/// A prior that reports its cost but adds no rows: a step from the other terms' rows alone may
/// raise the total energy, and only a solver that judges the total would notice.
class CostOnlyPrior final : public Term {
  public:
    using Term::Term;
    [[nodiscard]] std::string name() const override { return "cost_only"; }
    void declare(const Model&, SparsityPattern&) const override {}
    void linearise(const Model&, NormalEquations&) const override {}
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd&) const override {
        return weight_ * model.value().squaredNorm();
    }
};

TEST(Solver, LevenbergMarquardtAcceptsAndRejectsByTotalEnergy) {
    // One parameter: the data pull x to 1 (E = (x - 1)^2 through a landmark), the prior 10 x^2.
    // The Gauss-Newton step of the data rows jumps to x = 1, where the total is 10 > 1 (x = 0):
    // Levenberg-Marquardt must refuse it, damp, and accept a short step with a lower total.
    LinearModel model(1, 1, 1, false, 1);
    PointJacobian J;
    model.jacobian(0, J);
    // The landmark sits where x = 1 puts point 0.
    LandmarkTerm data({{0, model.point(0) + J.J.col(0)}});
    CostOnlyPrior prior(10.0 * J.J.col(0).squaredNorm());
    std::vector<Term*> terms = {&data, &prior};
    SolverConfig config;
    config.max_iterations = 1;
    config.solver = SolverType::GaussNewton;
    LinearModel gn = model;
    (void)minimise(gn, terms, config);
    EXPECT_NEAR(gn.x()(0), 1.0, 1e-9);  // Gauss-Newton does not look

    config.solver = SolverType::LevenbergMarquardt;
    config.lambda = 1e-4;
    const SolverReport r = minimise(model, terms, config);
    EXPECT_GE(r.rejected, 1);
    EXPECT_GT(model.x()(0), 0.0);
    EXPECT_LT(model.x()(0), 2.0 / 11.0);  // (x - 1)^2 + 10 x^2 < 1 there
    EXPECT_LT(r.cost, r.initial_cost);
    EXPECT_NEAR(r.initial_cost, J.J.col(0).squaredNorm(), 1e-12);
}

TEST(Solver, BoxBoundsHoldAndFreeParametersConverge) {
    // Landmarks ask for x = (1.5, -0.5, 0.3, 0.7, ...): the first two leave [0, 1] and must stop
    // at the bounds, the others are reached.
    LinearModel truth(60, 6, 1, false, 11);
    Eigen::VectorXd wanted(6);
    wanted << 1.5, -0.5, 0.3, 0.7, 0.05, 0.95;
    truth.x() = wanted;
    std::vector<LandmarkTerm::Pair> pairs;
    for (size_t i = 0; i < truth.size(); ++i) pairs.push_back({i, truth.point(i)});
    LandmarkTerm data(pairs);
    LinearModel model(60, 6, 1, true, 11);
    model.x() = Eigen::VectorXd::Constant(6, 0.5);
    std::vector<Term*> terms = {&data};
    SolverConfig config;
    config.max_iterations = 50;
    config.tolerance = 1e-10;
    (void)minimise(model, terms, config);
    for (int j = 0; j < 6; ++j) {
        EXPECT_GE(model.x()(j), 0.0);
        EXPECT_LE(model.x()(j), 1.0);
    }
    EXPECT_DOUBLE_EQ(model.x()(0), 1.0);
    EXPECT_DOUBLE_EQ(model.x()(1), 0.0);
    // The sparse path holds active bounds differently (a dominant diagonal): the same answer.
    LinearModel sparse_model(60, 6, 1, true, 11);
    sparse_model.x() = Eigen::VectorXd::Constant(6, 0.5);
    SolverConfig sparse_config = config;
    sparse_config.storage = Storage::Sparse;
    (void)minimise(sparse_model, terms, sparse_config);
    EXPECT_LT((sparse_model.x() - model.x()).norm(), 1e-8);
    // The optimum of the box-constrained problem (KKT): no gradient along the free parameters,
    // and the gradient at each active bound points out of the box.
    NormalEquations eq(model.layout(), Storage::Dense, nullptr);
    data.linearise(model, eq);
    EXPECT_LT(eq.g(0), 0.0);  // descent (-g) would raise x_0 above 1
    EXPECT_GT(eq.g(1), 0.0);  // and lower x_1 below 0
    for (int j = 2; j < 6; ++j) EXPECT_NEAR(eq.g(j), 0.0, 1e-9 * eq.g.head<2>().norm()) << j;
}

TEST(Solver, SameResultForAnyThreadCount) {
    PointCloud target = wavy_sheet(60, 2.0);
    const KdTreeSearch tree(target);
    std::vector<Eigen::Vector3f> source;
    for (size_t i = 0; i < target.size(); i += 3) source.push_back(target.points[i]);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.1, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.05, 0.02, -0.03);
    DataTermConfig c;
    c.max_distance = 0.5f;
    c.kernel = {KernelType::Tukey, 0.1f};
    Eigen::Matrix4d first;
    for (int threads : {1, 2, 4}) {
        tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
        RigidModel model(source, T);
        PointToTargetTerm term(tree, c);
        std::vector<Term*> terms = {&term};
        (void)minimise(model, terms, {});
        if (threads == 1)
            first = model.transform().matrix();
        else
            EXPECT_EQ(model.transform().matrix(), first) << threads << " threads";
    }
}

/// A camera 3 units in front of the origin, looking at it along +z.
PinholeView test_view() {
    PinholeView v;
    v.fx = 400;
    v.fy = 420;
    v.cx = 160;
    v.cy = 120;
    v.T_camera_world = Eigen::Isometry3d::Identity();
    v.T_camera_world.translation() = Eigen::Vector3d(0.1, -0.05, 3.0);
    return v;
}

/// Distance (pixels) to a disc of radius r around (u0, v0), 0 inside: a smooth distance field.
Image<float> disc_distance(int w, int h, double u0, double v0, double r) {
    Image<float> d(w, h);
    for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u) d(u, v) = float(std::max(0.0, std::hypot(u - u0, v - v0) - r));
    return d;
}

TEST(CameraTerms, GradientsMatchFiniteDifferences) {
    std::vector<Eigen::Vector3f> points;
    for (int i = 0; i < 12; ++i)
        points.emplace_back(0.4f * std::cos(0.5f * i), 0.3f * std::sin(0.7f * i),
                            0.2f * std::sin(1.3f * i));
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(0.2, Eigen::Vector3d(0.3, 1, 0.1).normalized()).toRotationMatrix();
    RigidModel model(points, T);
    std::vector<ProjectedLandmarkTerm::Observation> obs;
    for (size_t i = 0; i < points.size(); i += 2)
        obs.push_back({i, Eigen::Vector2d(150 + 3.0 * i, 110 - 2.0 * i)});
    ProjectedLandmarkTerm landmarks(test_view(), obs, 0.5, {KernelType::Huber, 20.0f});
    test_util::expect_gradient_matches(model, landmarks, 1e-7, 1e-5);
    // Points project around (173, 103) +- 60 px; the disc covers some of them only.
    const Image<float> distance = disc_distance(320, 240, 190, 110, 25);
    SilhouetteTerm silhouette(test_view(), distance, 2.0);
    test_util::expect_gradient_matches(model, silhouette, 1e-7, 1e-4);
}

TEST(CameraTerms, ProjectedLandmarksRecoverAPose) {
    // Twelve points seen by the camera from a known pose; start 6 degrees and 5 cm off.
    std::vector<Eigen::Vector3f> points;
    for (int i = 0; i < 12; ++i)
        points.emplace_back(0.4f * std::cos(0.5f * i), 0.3f * std::sin(0.7f * i),
                            0.2f * std::sin(1.3f * i));
    Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
    truth.linear() =
        Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix();
    truth.translation() = Eigen::Vector3d(0.05, 0.02, 0.1);
    const PinholeView view = test_view();
    std::vector<ProjectedLandmarkTerm::Observation> obs;
    for (size_t i = 0; i < points.size(); ++i) {
        Eigen::Vector2d uv;
        ASSERT_TRUE(view.project(truth * points[i].cast<double>(), uv));
        obs.push_back({i, uv});
    }
    Eigen::Isometry3d start = truth;
    start.linear() =
        Eigen::AngleAxisd(0.1, Eigen::Vector3d(0, 1, 1).normalized()).toRotationMatrix() *
        start.linear();
    start.translation() += Eigen::Vector3d(0.03, -0.04, 0.0);
    RigidModel model(points, start);
    ProjectedLandmarkTerm term(view, obs);
    std::vector<Term*> terms = {&term};
    SolverConfig config;
    config.max_iterations = 50;
    config.tolerance = 1e-12;
    (void)minimise(model, terms, config);
    EXPECT_LT((model.transform().translation() - truth.translation()).norm(), 1e-7);
    EXPECT_LT(Eigen::AngleAxisd(model.transform().linear() * truth.linear().transpose()).angle(),
              1e-7);
}

TEST(CameraTerms, SilhouettePullsPointsIntoTheMask) {
    // A flat disc of points facing the camera, shifted sideways out of the mask's disc: the
    // silhouette term alone (translation only moves it: the model is rigid) must bring every
    // point inside.
    std::vector<Eigen::Vector3f> points;
    for (int i = 0; i < 200; ++i) {
        const float a = 0.1f * float(i), r = 0.1f * std::sqrt(float(i) / 200.0f);
        points.emplace_back(r * std::cos(a), r * std::sin(a), 0.0f);
    }
    const PinholeView view = test_view();
    // The mask: the disc as seen at its true place, 4 px wider.
    Eigen::Vector2d centre;
    ASSERT_TRUE(view.project(Eigen::Vector3d::Zero(), centre));
    const Image<float> distance =
        disc_distance(320, 240, centre.x(), centre.y(), 0.1 * view.fx / 3.0 + 4);
    Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
    start.translation() = Eigen::Vector3d(0.12, -0.06, 0.0);
    RigidModel model(points, start);
    SilhouetteTerm term(view, distance);
    term.update(model);
    ASSERT_GT(term.report(model).inliers, 20u) << "points start outside the mask";
    DampingTerm damping(1e-6);
    std::vector<Term*> terms = {&term, &damping};
    SolverConfig config;
    config.max_iterations = 40;
    const auto worst = [&] {
        double d_max = 0;
        for (size_t i = 0; i < model.size(); ++i) {
            Eigen::Vector2d uv, g;
            double d = 0;
            EXPECT_TRUE(view.project(model.point(i), uv) &&
                        sample_with_gradient(distance, uv.x(), uv.y(), d, g));
            d_max = std::max(d_max, d);
        }
        return d_max;
    };
    const double before = worst();
    EXPECT_GT(before, 5.0);
    (void)minimise(model, terms, config);
    // Points are pulled until they reach the mask (the term is one-sided: they stop at its edge).
    EXPECT_LT(worst(), 0.05) << "pixels outside the mask, from " << before;
}

}  // namespace
}  // namespace vscan::icp
