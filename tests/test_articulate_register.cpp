// Articulated registration: the piecewise-rigid model's Jacobian and the joint term's rows
// against finite differences, a hinged pair of boxes recovered part by part from two
// independent samplings, bad input refused, and a horse gallop pair when ../shared/data is
// present.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <stdexcept>

#include <gtest/gtest.h>

#include "articulate_shapes.hpp"
#include "icp/normal_equations.hpp"
#include "io/mesh_io.hpp"
#include "term_checks.hpp"
#include "trackers/articulate/articulate.hpp"

namespace vscan::articulate {
namespace {

using test_util::hinged_boxes;
using test_util::hinged_placement;

Eigen::Isometry3d random_pose(std::mt19937& rng) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() =
        Eigen::AngleAxisd(1.5 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized())
            .matrix();
    T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
    return T;
}

/// Three parts of ten points each, every part at its own pose.
PiecewiseRigidModel three_part_model(std::mt19937& rng) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::vector<Eigen::Vector3d> points, normals;
    std::vector<int> part;
    for (int i = 0; i < 30; ++i) {
        points.emplace_back(u(rng), u(rng), u(rng));
        normals.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
        part.push_back(i % 3);
    }
    std::vector<Eigen::Isometry3d> T;
    for (int p = 0; p < 3; ++p) T.push_back(random_pose(rng));
    return PiecewiseRigidModel(points, normals, part, T, 0.5);
}

TEST(PiecewiseRigid, JacobianMatchesFiniteDifferences) {
    std::mt19937 rng(1);
    PiecewiseRigidModel model = three_part_model(rng);
    ASSERT_EQ(model.dim(), 18);
    EXPECT_EQ(model.parts(), 3);
    // A point of each part: only its own block moves it.
    test_util::expect_jacobian_matches(model, {0, 1, 2, 13, 29}, 1e-6, 1e-7);
    // After a step, about the moved centroids.
    Eigen::VectorXd dx(18);
    for (int j = 0; j < 18; ++j) dx(j) = 0.05 * std::sin(1.0 + j);
    model.retract(dx);
    test_util::expect_jacobian_matches(model, {3, 7, 11}, 1e-6, 1e-7);
    // Normals turn with their part.
    for (size_t i : {0, 1, 2}) EXPECT_NEAR(model.normal(i).norm(), 1.0, 1e-12);
}

TEST(PiecewiseRigid, StateRoundTripAndStepSize) {
    std::mt19937 rng(2);
    PiecewiseRigidModel model = three_part_model(rng);
    const std::vector<double> saved = model.state();
    const Eigen::Vector3d before = model.point(4);
    Eigen::VectorXd dx = Eigen::VectorXd::Zero(18);
    dx.segment<3>(6) = Eigen::Vector3d(0.0, 0.02, 0.0);  // part 1 turns 0.02 rad
    dx.segment<3>(15) = Eigen::Vector3d(0.0, 0.0, 0.3);  // part 2 moves 0.3 = 0.6 scales
    EXPECT_NEAR(model.step_size(dx), 0.6, 1e-12);
    model.retract(dx);
    EXPECT_GT((model.point(4) - before).norm(), 1e-3);  // point 4 is part 1's
    model.set_state(saved);
    EXPECT_LT((model.point(4) - before).norm(), 1e-12);
    // A point naming a part that does not exist, or mismatched sizes, are refused.
    EXPECT_THROW(PiecewiseRigidModel({Eigen::Vector3d::Zero()}, {}, {1},
                                     {Eigen::Isometry3d::Identity()}, 1.0),
                 std::out_of_range);
    EXPECT_THROW(PiecewiseRigidModel({Eigen::Vector3d::Zero()}, {}, {},
                                     {Eigen::Isometry3d::Identity()}, 1.0),
                 std::invalid_argument);
}

TEST(JointTerm, RowsMatchFiniteDifferencesOfItsCost) {
    std::mt19937 rng(3);
    PiecewiseRigidModel model = three_part_model(rng);
    // Joints between parts given either way round (a > b too), of different weights.
    std::vector<Joint> joints = {{0, 1, Eigen::Vector3d(0.1, 0.2, -0.3), 1.0},
                                 {2, 1, Eigen::Vector3d(-0.4, 0.0, 0.5), 2.5},
                                 {0, 2, Eigen::Vector3d(0.3, -0.6, 0.2), 0.5}};
    JointTerm term(model, joints, 0.7);
    test_util::expect_gradient_matches(model, term, 1e-6, 1e-6);
    // Its cost by hand: weight x sum w_j |T_a x_j - T_b x_j|^2.
    double sum = 0;
    for (const auto& j : joints)
        sum += j.weight * (model.transform(j.a) * j.x - model.transform(j.b) * j.x).squaredNorm();
    EXPECT_NEAR(term.cost(model, Eigen::VectorXd::Zero(18)), 0.7 * sum, 1e-12);
    // The blocks it couples are declared: sparse equations take its rows.
    icp::SparsityPattern pattern(3);
    term.declare(model, pattern);
    pattern.finalise();
    icp::NormalEquations sparse(model.layout(), icp::Storage::Sparse, &pattern);
    EXPECT_NO_THROW(term.linearise(model, sparse));
    EXPECT_NEAR(sparse.cost, 0.7 * sum, 1e-12);
    // Parts that share a pose satisfy every joint.
    const Eigen::Isometry3d P = random_pose(rng);
    PiecewiseRigidModel same({Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()}, {}, {0, 1}, {P, P},
                             1.0);
    const JointTerm together(same, {joints[0]});
    EXPECT_LT(together.cost(same, Eigen::VectorXd::Zero(12)), 1e-24);
}

/// The samples of `S` whose neighbours within the frame radius all share their normal.
std::vector<size_t> flat_samples(const Shape& S) {
    std::vector<size_t> flat;
    for (size_t i = 0; i < S.samples.size(); ++i) {
        std::vector<unsigned> near;
        const Eigen::Vector3f n = S.cloud.normals[size_t(S.samples[i])];
        S.tree->within(S.cloud.points[size_t(S.samples[i])],
                       float(FeatureConfig{}.frame_radius * S.diagonal), near);
        bool same = true;
        for (unsigned k : near) same = same && S.cloud.normals[k].dot(n) > 1.0f - 1e-6f;
        if (same) flat.push_back(i);
    }
    return flat;
}

TEST(Features, BoxEdgesGiveDistinctFrames) {
    // Flat faces have no direction of largest normal variation; the edges and corners do, and
    // at the default radii most samples of these thin boxes lie near one.
    const auto boxes = hinged_boxes(0.0, 1);
    const Shape S = build_shape(shape_points(boxes.mesh), FeatureConfig{});
    ASSERT_EQ(S.samples.size(), 1500u);
    ASSERT_EQ(S.frames.size(), S.samples.size());
    EXPECT_GT(S.spacing, 0.0);
    size_t distinct = 0;
    for (size_t i = 0; i < S.samples.size(); ++i) {
        EXPECT_LT((S.frames[i].col(2) - S.normal(int(i))).norm(), 1e-6) << i;
        const float len = S.spin[i].norm();
        EXPECT_TRUE(std::abs(len - 1.0f) < 1e-4f || len == 0.0f) << i;
        distinct += S.frame_quality[i] >= MotionSamplingConfig{}.min_frame_quality;
    }
    EXPECT_GT(distinct, S.samples.size() / 2);  // 1174
    const size_t flat = flat_samples(S).size();
    EXPECT_GT(flat, 100u);  // 297: the middle of the large faces
    EXPECT_LT(distinct, S.samples.size() - flat / 2);
}

// Every frame is a rotation and a flat patch gives no distinct frame. (Before 1d064a2 the
// normal, a float cast to double with |n| = 1 + 2.4e-8, was projected out imperfectly: where
// the neighbours' normals all equalled n the frame came out as (n, 0, n), determinant 1.7e-4,
// and with no floor on lambda1 (1e-13 there) its quality was 1e12, the most distinct there is:
// 16 of these 1500 samples.)
TEST(Features, FlatNeighbourhoodsGiveNoFrame) {
    const Shape S = build_shape(shape_points(hinged_boxes(0.0, 1).mesh), FeatureConfig{});
    for (size_t i = 0; i < S.samples.size(); ++i) {
        const Eigen::Matrix3d& F = S.frames[i];
        EXPECT_LT((F.transpose() * F - Eigen::Matrix3d::Identity()).norm(), 1e-6) << i;
        EXPECT_NEAR(F.determinant(), 1.0, 1e-6) << i;
    }
    for (size_t i : flat_samples(S))
        EXPECT_LT(S.frame_quality[i], MotionSamplingConfig{}.min_frame_quality) << i;
}

double rotation_deg(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
    return Eigen::AngleAxisd(A.linear().transpose() * B.linear()).angle() * 180.0 / M_PI;
}

TEST(RegisterArticulated, HingedBoxesPartByPart) {
    // Two slanted boxes, the second turned 40 degrees about the hinge and the whole moved,
    // sampled independently (different points and order). Plain boxes fail here: each has three
    // 180-degree symmetries whose motions fit the data exactly as well as the true one, and the
    // labelling took one of them for both parts (a single expansion move cannot flip both
    // parts to the true pair at once, which only the hinge's smoothness cost tells apart); the
    // slanted ends break the symmetries (articulate_shapes.hpp).
    //
    // Measured with the default config: rotation errors 0.005 and 0.022 degrees, translation
    // errors at the boxes' centroids 0.013% and 0.003% of the diagonal (without refinement
    // 0.09 and 0.06 degrees). The joint term holds one point per hinge, on the axis of the two
    // parts' relative motion; when it held every seam-edge midpoint near both motions' images
    // (up to 0.028 from the axis, where the true motions put them 0.019 apart) the errors were
    // 0.17 and 0.42 degrees and 0.43% of the diagonal.
    const auto source = hinged_boxes(0.0, 1);
    const auto target = hinged_boxes(40.0, 2, 3000, hinged_placement());
    const icp::PointCloud sp = shape_points(source.mesh), tp = shape_points(target.mesh);
    const double D = icp::bounding_diagonal(sp);
    const ArticulateResult r = register_articulated(sp, tp);
    // Which stage went wrong, if one did.
    SCOPED_TRACE(testing::Message()
                 << r.motions << " motions sampled, " << r.modes << " modes, " << r.labels_used
                 << " labels used, " << r.transforms.size() << " parts");
    // Edges and corners of flat-faced boxes give distinct frames: motions to cluster.
    EXPECT_GT(r.motions, 1000u);
    ASSERT_EQ(r.transforms.size(), 2u);
    ASSERT_EQ(r.labels.size(), sp.size());
    ASSERT_EQ(r.points.size(), sp.size());
    // Each box is one part, apart from a rim of samples at the hinge where both fit.
    int on[2][2] = {{0, 0}, {0, 0}};  // [box][part]
    Eigen::Vector3d centroid[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    for (size_t i = 0; i < sp.size(); ++i) {
        ASSERT_TRUE(r.labels[i] == 0 || r.labels[i] == 1) << i;
        ++on[source.part[i]][r.labels[i]];
        centroid[source.part[i]] += sp.points[i].cast<double>();
    }
    for (int b = 0; b < 2; ++b) {
        centroid[b] /= double(on[b][0] + on[b][1]);
        const int p = on[b][1] > on[b][0] ? 1 : 0;
        SCOPED_TRACE(testing::Message() << "box " << b << " (part " << p << ")");
        EXPECT_GT(on[b][p], 0.95 * (on[b][0] + on[b][1]));
        const Eigen::Isometry3d& T = r.transforms[size_t(p)];
        EXPECT_LT(rotation_deg(T, target.motion[b]), 1.0);
        EXPECT_LT((T * centroid[b] - target.motion[b] * centroid[b]).norm(), 0.005 * D);
    }
    EXPECT_NE(on[0][0] > on[0][1], on[1][0] > on[1][1]) << "both boxes on one part";
    // The two parts meet in one joint.
    ASSERT_EQ(r.joints.size(), 1u);
    EXPECT_EQ(r.joints[0].a, 0);
    EXPECT_EQ(r.joints[0].b, 1);
    // ... near the hinge, x = 0, y = 0.035.
    EXPECT_LT(std::abs(r.joints[0].x.x()), 0.03);
    EXPECT_LT(std::abs(r.joints[0].x.y() - 0.035), 0.03);
}

TEST(RegisterArticulated, BadInputIsRefused) {
    // Too few points for features.
    TriMesh few;
    for (int i = 0; i < 19; ++i) {
        const auto v = few.add_vertex({float(i), float(i % 3), 0.0f});
        few.set_normal(v, {0.0f, 0.0f, 1.0f});
    }
    EXPECT_THROW((void)shape_points(few), std::invalid_argument);
    EXPECT_THROW((void)shape_points(TriMesh()), std::invalid_argument);
    // Two flat planes: every normal alike, no sample has a distinct frame, so no motion.
    const auto plane = [](unsigned seed, const Eigen::Isometry3d& T) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-0.5, 0.5);
        icp::PointCloud c;
        for (int i = 0; i < 3000; ++i) {
            c.points.push_back((T * Eigen::Vector3d(u(rng), u(rng), 0.0)).cast<float>());
            c.normals.push_back((T.linear() * Eigen::Vector3d::UnitZ()).cast<float>());
        }
        return c;
    };
    EXPECT_THROW((void)register_articulated(plane(1, Eigen::Isometry3d::Identity()),
                                            plane(2, hinged_placement())),
                 std::runtime_error);
}

// A tilted plane's PCA normals differ by float round-off: no frame is distinct, no motion is
// sampled. (Before 1d064a2, 1368 of its 1500 samples got a "distinct" frame, for the reason
// Features.FlatNeighbourhoodsGiveNoFrame gives, and register_articulated returned one part
// from ~25000 motions instead of throwing; BadInputIsRefused's planes have normals that are
// all exactly one float vector, so C = 0 there either way.)
TEST(RegisterArticulated, TiltedPlanesWithEstimatedNormalsAreRefused) {
    const auto plane = [](unsigned seed, const Eigen::Isometry3d& T) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-0.5, 0.5);
        TriMesh m;  // no normals: shape_points estimates them
        for (int i = 0; i < 3000; ++i) {
            const Eigen::Vector3d p = T * Eigen::Vector3d(u(rng), u(rng), 0.0);
            m.set_normal(m.add_vertex({float(p.x()), float(p.y()), float(p.z())}), {0, 0, 0});
        }
        return shape_points(m);
    };
    const icp::PointCloud a = plane(1, hinged_placement().inverse()),
                          b = plane(2, hinged_placement());
    const Shape S = build_shape(a, FeatureConfig{});
    for (double q : S.frame_quality) EXPECT_LT(q, MotionSamplingConfig{}.min_frame_quality);
    EXPECT_THROW((void)register_articulated(a, b), std::runtime_error);
}

/// The horse gallop's frames share topology: vertex i is the same point of the horse in each,
/// which the registration does not know (it sees two point sets) and the check uses.
TEST(RegisterArticulated, HorseGallopPair) {
    const std::filesystem::path dir = std::filesystem::path(VSCAN_SHARED_DATA) / "horse_gallop";
    if (!std::filesystem::exists(dir / "0001.obj") || !std::filesystem::exists(dir / "0004.obj"))
        GTEST_SKIP() << dir << " not present";
    const TriMesh source = read_mesh((dir / "0001.obj").string()),
                  truth = read_mesh((dir / "0004.obj").string());
    ASSERT_EQ(source.n_vertices(), truth.n_vertices());
    const icp::PointCloud sp = shape_points(source), tp = shape_points(truth);
    const ArticulateResult r = register_articulated(sp, tp);
    ASSERT_EQ(r.points.size(), sp.size());
    const double D = icp::bounding_diagonal(tp);
    size_t close = 0;
    for (size_t i = 0; i < sp.size(); ++i)
        close += (r.points[i] - tp.points[i].cast<double>()).norm() < 0.05 * D;
    const double share = double(close) / double(sp.size());
    // Measured 86.7% (15 parts) at 1d064a2; 86.5% (15 parts) at 61148c6, with and without
    // limb moves (none changes a part here). Earlier states of the library gave 80-84%, where
    // three lower-leg parts (about 1000 vertices) took the motion that lays them on the other
    // leg: within 0.4% of the diagonal of the target's surface, 16-20% of their own place.
    EXPECT_GT(share, 0.85) << r.transforms.size() << " parts";
}

}  // namespace
}  // namespace vscan::articulate
