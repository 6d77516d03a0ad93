// Sequence tracking with the articulated start (trackers/articulate/sequence.hpp): a hinged
// pair of boxes whose hinge swings 45 degrees a frame (the far end moves 37 % of the diagonal
// between frames, as a horse's leg does between the held gallop frames) is tracked within
// 2 % of the diagonal with the articulated start and not (7 %) from the previous result; the
// guard keeps the better start; compose moves the deformation on by per-vertex motions; bad input
// refused.
#include <cmath>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "articulate_shapes.hpp"
#include "trackers/articulate/sequence.hpp"

namespace vscan::articulate {
namespace {

using test_util::hinged_boxes;

/// Per-vertex RMSE of `vertices` against the source's points moved by their parts' true
/// motions at `angle_deg`, as a fraction of the diagonal.
double hinge_rmse(const test_util::HingedShape& source, const std::vector<Eigen::Vector3d>& v,
                  double angle_deg, double diagonal) {
    const auto truth = hinged_boxes(angle_deg, 99, 10);  // only its motions are used
    double sum = 0;
    size_t i = 0;
    for (auto vh : source.mesh.vertices()) {
        const auto& p = source.mesh.point(vh);
        const Eigen::Vector3d q = truth.motion[source.part[i]] * Eigen::Vector3d(p[0], p[1], p[2]);
        sum += (v[i] - q).squaredNorm();
        ++i;
    }
    return std::sqrt(sum / double(i)) / diagonal;
}

deform::Target hinge_target(double angle_deg, unsigned seed) {
    return deform::make_target(shape_points(hinged_boxes(angle_deg, seed).mesh));
}

/// Tracks the straight pose through 45 and 90 degrees; the worst per-vertex RMSE over the
/// frames (fraction of the diagonal) and the starts kept.
double track_hinge(const SequenceTrackConfig& config, std::vector<SequenceInit>* kept = nullptr) {
    const auto source = hinged_boxes(0.0, 1);
    deform::NonRigidRegistration reg(source.mesh, deform::NonRigidConfig{});
    const double D = reg.diagonal();
    double worst = 0;
    unsigned seed = 2;
    for (double angle : {45.0, 90.0}) {
        const SequenceFrame f = track_frame(reg, hinge_target(angle, seed++), config);
        EXPECT_EQ(f.result.vertices.size(), source.mesh.n_vertices());
        EXPECT_TRUE(f.articulate_error.empty()) << f.articulate_error;
        const double e = hinge_rmse(source, f.result.vertices, angle, D);
        // The registration is left at the kept result: the next frame starts there.
        EXPECT_LT(hinge_rmse(source, reg.model().moved(), angle, D), e + 1e-12);
        worst = std::max(worst, e);
        if (kept) kept->push_back(f.kept);
    }
    return worst;
}

TEST(ArticulatedSequence, LargeHingeMotionTrackedOnlyWithTheArticulatedStart) {
    // Measured (per-vertex RMSE, % of the diagonal, at 45 / 90 degrees): from the previous
    // result 1.50 / 7.22. Articulated, guarded (margin 0, the default): 1.50 / 1.83; at 45
    // degrees both starts fit the data alike (0.141 against 0.144 %) and the previous one is
    // kept (the articulated one's result: 0.98), at 90 the articulated one (0.145 against
    // 0.79 %). With a 5 % margin: 0.98 / 1.68, articulated both times. The articulated start
    // alone is 0.49 / 1.48: the non-rigid stages after it cost up to 0.5 % here (a Euclidean
    // graph at the hinge of a point cloud).
    SequenceTrackConfig articulated;
    std::vector<SequenceInit> kept;
    const double with = track_hinge(articulated, &kept);
    SequenceTrackConfig previous;
    previous.init = SequenceInit::Previous;
    const double without = track_hinge(previous);
    EXPECT_LT(with, 0.02);
    EXPECT_GT(without, 0.05);
    EXPECT_GT(without, 3 * with);
    ASSERT_EQ(kept.size(), 2u);
    EXPECT_EQ(kept[1], SequenceInit::Articulated);
    // A tie goes to the articulated start with a margin.
    SequenceTrackConfig margin;
    margin.guard_margin = 0.05;
    kept.clear();
    EXPECT_LT(track_hinge(margin, &kept), 0.02);
    ASSERT_EQ(kept.size(), 2u);
    EXPECT_EQ(kept[0], SequenceInit::Articulated);
    EXPECT_EQ(kept[1], SequenceInit::Articulated);
}

TEST(ArticulatedSequence, GuardKeepsTheBetterFit) {
    // A frame the previous result already fits: both starts land on it; the guard reports both
    // fits and keeps the previous start only where its fit is better by more than the margin.
    const auto source = hinged_boxes(0.0, 1);
    for (double margin : {0.0, 0.05}) {
        SCOPED_TRACE(margin);
        deform::NonRigidRegistration reg(source.mesh, deform::NonRigidConfig{});
        SequenceTrackConfig config;
        config.guard_margin = margin;
        const SequenceFrame f = track_frame(reg, hinge_target(0.0, 5), config);
        ASSERT_TRUE(std::isfinite(f.fit_previous));
        ASSERT_TRUE(std::isfinite(f.fit_articulated));
        EXPECT_EQ(f.kept == SequenceInit::Articulated,
                  f.fit_articulated <= (1 + margin) * f.fit_previous);
        EXPECT_LT(hinge_rmse(source, f.result.vertices, 0.0, reg.diagonal()), 0.01);
        EXPECT_GT(f.parts, 0u);
        EXPECT_EQ(f.other.vertices.size(), source.mesh.n_vertices());
        // The registration is left at the kept result.
        for (size_t i = 0; i < f.result.vertices.size(); ++i)
            ASSERT_LT((reg.model().moved()[i] - f.result.vertices[i]).norm(), 1e-12) << i;
    }
}

TEST(ArticulatedSequence, ComposeMovesTheCurrentDeformationOn) {
    const auto source = hinged_boxes(0.0, 1, 500);
    deform::NonRigidRegistration reg(source.mesh, deform::NonRigidConfig{});
    Eigen::Isometry3d A = Eigen::Isometry3d::Identity(), B = Eigen::Isometry3d::Identity();
    A.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
    A.translation() = Eigen::Vector3d(0.1, -0.2, 0.3);
    B.linear() = Eigen::AngleAxisd(-0.7, Eigen::Vector3d(0, 1, 1).normalized()).matrix();
    B.translation() = Eigen::Vector3d(-0.3, 0.05, 0.2);
    const size_t n = source.mesh.n_vertices();
    const std::vector<Eigen::Vector3d> rest = reg.model().moved();
    const std::vector<double> state = reg.state();
    reg.compose(std::vector<Eigen::Isometry3d>(n, A));
    reg.compose(std::vector<Eigen::Isometry3d>(n, B));
    for (size_t i = 0; i < n; ++i)
        ASSERT_LT((reg.model().moved()[i] - B * (A * rest[i])).norm(), 1e-9) << i;
    reg.set_state(state);
    for (size_t i = 0; i < n; ++i) ASSERT_LT((reg.model().moved()[i] - rest[i]).norm(), 1e-12);
    EXPECT_THROW(reg.compose(std::vector<Eigen::Isometry3d>(n - 1)), std::invalid_argument);
}

TEST(ArticulatedSequence, DataFitAndBadInput) {
    const auto shape = hinged_boxes(30.0, 3, 500);
    const deform::Target t = deform::make_target(shape_points(shape.mesh));
    std::vector<Eigen::Vector3d> v;
    for (const auto& p : t.cloud.points) v.push_back(p.cast<double>());
    EXPECT_NEAR(data_fit(v, t, 0.03, 1.0), 0.0, 1e-9);
    // Every vertex moved 1 unit away: both directions truncated at 0.03.
    for (auto& p : v) p += Eigen::Vector3d(0, 0, 1);
    EXPECT_NEAR(data_fit(v, t, 0.03, 1.0), 0.03, 1e-9);
    EXPECT_THROW((void)data_fit({}, t, 0.03, 1.0), std::invalid_argument);
    EXPECT_EQ(parse_sequence_init("previous"), SequenceInit::Previous);
    EXPECT_EQ(parse_sequence_init("articulated"), SequenceInit::Articulated);
    try {
        (void)parse_sequence_init("skeleton");
        FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("skeleton"), std::string::npos);
    }
}

}  // namespace
}  // namespace vscan::articulate
