// The hand model: the chain's Jacobians (model points and surface points) against central
// differences of its retraction, the primitives' closed-form closest points against brute force,
// the rest pose's joints, the joint limits under the solver, the pose parameters, htrack's
// calibration format (the shared default.calib when ../shared/data is present; malformed files
// always) and the hand's files (poses.csv, joints.csv, postures, masks).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "icp/se3.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "io/image_io.hpp"
#include "random_draws.hpp"
#include "temp_dir.hpp"
#include "trackers/hand/hand_io.hpp"
#include "trackers/hand/hand_model.hpp"

namespace vscan::hand {
namespace {

using test_util::draw3;

constexpr double kMm = 1e-3;

/// A pose with every angle drawn within the limits and a random wrist half a metre away.
HandPose random_pose(const HandGeometry& g, std::mt19937& rng) {
    std::uniform_real_distribution<double> unit(0.0, 1.0), sym(-1.0, 1.0);
    HandPose p;
    for (int i = 0; i < kAngles; ++i)
        p.angles[i] = g.lower[i] + (g.upper[i] - g.lower[i]) * unit(rng);
    const Eigen::Vector3d w = draw3<Eigen::Vector3d>([&] { return 1.5 * sym(rng); });
    p.R = icp::exp_so3(w);
    p.t = Eigen::Vector3d(0, 0, 0.5) + draw3<Eigen::Vector3d>([&] { return 0.1 * sym(rng); });
    return p;
}

/// J (over its blocks) spread to all dim() columns.
Eigen::MatrixXd full_jacobian(const icp::Model& model, const icp::PointJacobian& J) {
    Eigen::MatrixXd full = Eigen::MatrixXd::Zero(3, model.dim());
    int c = 0;
    for (int b : J.blocks) {
        const int n = model.layout().size(b);
        full.middleCols(model.layout().offset(b), n) = J.J.middleCols(c, n);
        c += n;
    }
    EXPECT_EQ(c, int(J.J.cols()));
    return full;
}

/// Every column of `J` against (f(retract(+h e_k)) - f(retract(-h e_k))) / 2h, relative tolerance
/// `rel` (with a floor of 1 mm per unit, so that columns the point does not depend on must be
/// zero to 1e-8).
template <class At>
void expect_columns_match(HandModel& model, const Eigen::MatrixXd& J, const At& at, double h,
                          double rel, const std::string& what) {
    const std::vector<double> saved = model.state();
    for (int k = 0; k < model.dim(); ++k) {
        Eigen::VectorXd dx = Eigen::VectorXd::Zero(model.dim());
        dx(k) = h;
        model.retract(dx);
        const Eigen::Vector3d plus = at();
        model.set_state(saved);
        model.retract(-dx);
        const Eigen::Vector3d minus = at();
        model.set_state(saved);
        const Eigen::Vector3d fd = (plus - minus) / (2 * h);
        const double scale = std::max({fd.norm(), J.col(k).norm(), 1e-3});
        EXPECT_LE((fd - J.col(k)).norm(), rel * scale)
            << what << " column " << k << ": fd " << fd.transpose() << " J "
            << J.col(k).transpose();
    }
    // set_state restored the pose exactly.
    EXPECT_EQ(model.state(), saved);
}

TEST(HandModel, ModelPointJacobianMatchesFiniteDifferences) {
    std::mt19937 rng(7);
    HandModel model(default_hand());
    ASSERT_GT(model.size(), 200u);
    for (int trial = 0; trial < 3; ++trial) {
        model.set_pose(random_pose(model.geometry(), rng));
        // Points spread over the model (palm, every finger's bones) by a stride.
        std::vector<size_t> points;
        for (size_t i = trial; i < model.size(); i += model.size() / 23) points.push_back(i);
        std::vector<int> deepest(kAngles + 1, 0);
        icp::PointJacobian J;
        for (size_t i : points) {
            model.jacobian(i, J);
            ASSERT_FALSE(J.blocks.empty());
            EXPECT_EQ(J.blocks.front(), 0) << "every point moves with the wrist";
            EXPECT_TRUE(std::is_sorted(J.blocks.begin(), J.blocks.end()));
            for (int b : J.blocks) deepest[size_t(b)] = 1;
            const Eigen::MatrixXd full = full_jacobian(model, J);
            expect_columns_match(
                model, full, [&] { return model.point(i); }, 1e-6, 1e-5,
                "point " + std::to_string(i));
        }
        // The points exercised the abduction and every flexion of some finger.
        int covered = 0;
        for (int b = 1; b <= kAngles; ++b) covered += deepest[size_t(b)];
        EXPECT_GE(covered, 16) << "trial " << trial;
    }
}

TEST(HandModel, SurfacePointJacobianMatchesFiniteDifferences) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> sym(-1.0, 1.0);
    HandModel model(default_hand());
    for (int trial = 0; trial < 3; ++trial) {
        model.set_pose(random_pose(model.geometry(), rng));
        std::vector<int> elements(model.geometry().bones.size(), 0);
        // Queries near the model: model points pushed out along their normals, plus noise.
        for (size_t i = 5 + trial; i < model.size(); i += model.size() / 17) {
            const Eigen::Vector3d q = model.point(i) + 0.005 * model.normal(i) +
                                      draw3<Eigen::Vector3d>([&] { return 0.002 * sym(rng); });
            icp::SurfacePoint at;
            Eigen::Vector3d x, n;
            ASSERT_TRUE(model.closest_on_surface(q, at, x, n));
            ASSERT_GE(at.element, 0);
            EXPECT_LT((model.surface_point(at) - x).norm(), 1e-12);
            EXPECT_NEAR(n.norm(), 1.0, 1e-12);
            ++elements[size_t(at.element)];
            icp::PointJacobian J;
            model.surface_jacobian(at, J);
            const Eigen::MatrixXd full = full_jacobian(model, J);
            expect_columns_match(
                model, full, [&] { return model.surface_point(at); }, 1e-6, 1e-5,
                "surface point on bone " + std::to_string(at.element));
        }
        int bones = 0;
        for (int e : elements) bones += e > 0;
        EXPECT_GE(bones, 8) << "trial " << trial;
    }
}

// ---------------------------------------------------------------------------------------------
// The primitives' closest points against brute force over their definition: a pill is the union
// of spheres centred on its axis with linearly varying radius, the plate the union of spheres of
// radius ra centred on its quad; for a query outside, the distance to a union of spheres is the
// least |q - c| - r over the centres.

double brute_pill_distance(const Primitive& p, const Eigen::Vector3d& q) {
    double best = INFINITY;
    const int n = 4000;
    for (int i = 0; i <= n; ++i) {
        const double s = double(i) / n;
        const Eigen::Vector3d c = p.a + s * (p.b - p.a);
        best = std::min(best, (q - c).norm() - (p.ra + s * (p.rb - p.ra)));
    }
    return best;
}

double brute_plate_distance(const Primitive& p, const Eigen::Vector3d& q) {
    double best = INFINITY;
    const int n = 200;
    const auto& c = p.corners;
    for (int j = 0; j <= n; ++j)
        for (int i = 0; i <= n; ++i) {
            const double s = double(i) / n, t = double(j) / n;
            const Eigen::Vector3d x =
                (1 - t) * ((1 - s) * c[0] + s * c[1]) + t * ((1 - s) * c[3] + s * c[2]);
            best = std::min(best, (q - x).squaredNorm());
        }
    return std::sqrt(best) - p.ra;
}

double brute_distance(const Primitive& p, const Eigen::Vector3d& q) {
    return p.plate ? brute_plate_distance(p, q) : brute_pill_distance(p, q);
}

/// Random queries within `reach` of the primitive's bounding box that are outside it, checked
/// against brute force: the distance, the point on the surface at that distance, the normal.
void check_primitive(const Primitive& p, std::mt19937& rng, int queries, const std::string& what) {
    std::uniform_real_distribution<double> sym(-1.0, 1.0);
    Eigen::Vector3d lo = p.a.cwiseMin(p.b), hi = p.a.cwiseMax(p.b);
    if (p.plate)
        for (const auto& c : p.corners) lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
    const Eigen::Vector3d centre = (lo + hi) / 2;
    const Eigen::Vector3d half =
        (hi - lo) / 2 + Eigen::Vector3d::Constant(std::max(p.ra, p.rb) + 0.02);
    int tested = 0;
    for (int k = 0; k < 20 * queries && tested < queries; ++k) {
        const Eigen::Vector3d q =
            centre + draw3<Eigen::Vector3d>([&] { return sym(rng); }).cwiseProduct(half);
        const double brute = brute_distance(p, q);
        if (brute <= 0.5 * kMm) continue;  // outside only
        ++tested;
        Eigen::Vector3d x, n;
        const double d = closest_on_primitive(p, q, x, n);
        EXPECT_NEAR(d, brute, 0.3 * kMm) << what << " query " << q.transpose();
        EXPECT_NEAR(n.norm(), 1.0, 1e-9) << what;
        // The point is where the distance says, on the surface, and the normal points at q.
        EXPECT_NEAR((q - x).norm(), d, 1e-9) << what;
        EXPECT_NEAR(brute_distance(p, x), 0.0, 0.3 * kMm) << what << " point " << x.transpose();
        EXPECT_GT(n.dot((q - x).normalized()), 1 - 1e-9) << what;
    }
    EXPECT_EQ(tested, queries) << what;
}

TEST(HandModel, ClosestOnPillMatchesBruteForce) {
    std::mt19937 rng(3);
    const HandGeometry g = default_hand();
    // The built-in hand's pills narrow towards the tip (ra > rb); one that widens checks the
    // other sign of the cone's slope, and a steep one the clamping at the big end.
    const Primitive& thumb = g.primitives[1];
    ASSERT_FALSE(thumb.plate);
    check_primitive(thumb, rng, 60, "thumb pill");
    for (const auto& p : g.primitives)
        if (p.bone == g.bone(Finger::Index, 3)) check_primitive(p, rng, 60, "index tip pill");
    Primitive widening;
    widening.a = Eigen::Vector3d(0.01, -0.02, 0.005);
    widening.b = Eigen::Vector3d(-0.01, 0.02, 0.0);
    widening.ra = 5 * kMm;
    widening.rb = 25 * kMm;
    check_primitive(widening, rng, 80, "widening pill");
}

TEST(HandModel, ClosestOnPlateMatchesBruteForce) {
    std::mt19937 rng(5);
    const HandGeometry g = default_hand();
    const Primitive& plate = g.primitives[0];
    ASSERT_TRUE(plate.plate);
    check_primitive(plate, rng, 80, "palm plate");
    // Queries straight above and below the middle of the palm: the normal is the plate's.
    const Eigen::Vector3d mid(0, 0.05, 0);
    for (double side : {1.0, -1.0}) {
        Eigen::Vector3d x, n;
        const double d =
            closest_on_primitive(plate, mid + side * Eigen::Vector3d(0, 0, 0.03), x, n);
        EXPECT_NEAR(d, 0.03 - plate.ra, 1e-12);
        EXPECT_NEAR(n.z(), side, 1e-12);
        EXPECT_NEAR(x.z(), side * plate.ra, 1e-12);
    }
}

TEST(HandModel, ClosestOnPrimitiveIsNegativeInside) {
    const HandGeometry g = default_hand();
    for (const auto& p : g.primitives) {
        const Eigen::Vector3d inside =
            p.plate ? Eigen::Vector3d(0, 0.05, 0.002) : Eigen::Vector3d(0.6 * p.a + 0.4 * p.b);
        Eigen::Vector3d x, n;
        EXPECT_LT(closest_on_primitive(p, inside, x, n), 0.0);
        EXPECT_NEAR(n.norm(), 1.0, 1e-9);
    }
}

// ---------------------------------------------------------------------------------------------
TEST(HandModel, RestPoseJointPositions) {
    const HandGeometry g = default_hand();
    HandPose pose;
    pose.R = icp::exp_so3(Eigen::Vector3d(0.3, -0.5, 2.0));
    pose.t = Eigen::Vector3d(0.02, -0.01, 0.45);
    const auto joints = joint_positions(g, pose);
    ASSERT_EQ(joints.size(), size_t(kJointCount));
    EXPECT_LT((joints[0] - pose.t).norm(), 1e-12);
    // The middle finger has no splay: joint 1 at (8, 94, 0) mm, then its bones (46, 28, 20 mm)
    // straight along the hand's y.
    const int m = 1 + 4 * int(Finger::Middle);
    EXPECT_EQ(joint_names()[size_t(m)], "middle1");
    EXPECT_EQ(joint_names()[size_t(m + 3)], "middle_tip");
    const Eigen::Vector3d base = pose.t + pose.R * Eigen::Vector3d(8, 94, 0) * kMm;
    EXPECT_LT((joints[size_t(m)] - base).norm(), 1e-12);
    EXPECT_LT((joints[size_t(m + 1)] - (base + pose.R * Eigen::Vector3d(0, 46, 0) * kMm)).norm(),
              1e-12);
    EXPECT_LT(
        (joints[size_t(m + 2)] - (base + pose.R * Eigen::Vector3d(0, 46 + 28, 0) * kMm)).norm(),
        1e-12);
    EXPECT_LT((joints[size_t(m + 3)] - (base + pose.R * Eigen::Vector3d(0, 46 + 28 + 20, 0) * kMm))
                  .norm(),
              1e-12);
    // The index finger is splayed by -0.1 rad about z: its tip 86 mm from its base along
    // Rz(-0.1) y.
    const int ix = 1 + 4 * int(Finger::Index);
    const Eigen::Vector3d ibase = pose.t + pose.R * Eigen::Vector3d(27, 90, 0) * kMm;
    const Eigen::Vector3d dir(std::sin(0.1), std::cos(0.1), 0);
    EXPECT_LT((joints[size_t(ix)] - ibase).norm(), 1e-12);
    EXPECT_LT((joints[size_t(ix + 3)] - (ibase + pose.R * dir * (42 + 25 + 19) * kMm)).norm(),
              1e-12);
    // Flexing the middle finger's last joint by -90 degrees turns its 20 mm bone towards the
    // palm side (hand -z).
    HandPose bent = pose;
    bent.angles[4 * int(Finger::Middle) + 3] = -M_PI / 2;
    const auto jb = joint_positions(g, bent);
    EXPECT_LT(
        (jb[size_t(m + 3)] - (joints[size_t(m + 2)] + pose.R * Eigen::Vector3d(0, 0, -20) * kMm))
            .norm(),
        1e-12);
    // The model's frames agree.
    HandModel model(g);
    model.set_pose(pose);
    EXPECT_LT((model.frame(g.bone(Finger::Middle, 4)).translation() - joints[size_t(m + 3)]).norm(),
              1e-12);
}

// ---------------------------------------------------------------------------------------------
TEST(HandModel, LimitsAreTheGeometrysAndFreezePinsThem) {
    const HandGeometry g = default_hand();
    HandModel model(g);
    ASSERT_EQ(model.dim(), kPoseDim);
    EXPECT_TRUE(model.bounded());
    const Eigen::VectorXd lo = model.lower(), hi = model.upper();
    ASSERT_EQ(lo.size(), kPoseDim);
    for (int i = 0; i < 6; ++i) {
        EXPECT_TRUE(std::isinf(lo[i]) && lo[i] < 0) << i;
        EXPECT_TRUE(std::isinf(hi[i]) && hi[i] > 0) << i;
    }
    EXPECT_EQ(Eigen::VectorXd(lo.tail<kAngles>()), Eigen::VectorXd(g.lower));
    EXPECT_EQ(Eigen::VectorXd(hi.tail<kAngles>()), Eigen::VectorXd(g.upper));
    EXPECT_TRUE((g.lower.array() < g.upper.array()).all());

    std::mt19937 rng(1);
    const HandPose p = random_pose(g, rng);
    model.set_pose(p);
    EXPECT_EQ(Eigen::VectorXd(model.value().tail<kAngles>()), Eigen::VectorXd(p.angles));
    model.set_fingers_frozen(true);
    EXPECT_EQ(Eigen::VectorXd(model.lower().tail<kAngles>()), Eigen::VectorXd(p.angles));
    EXPECT_EQ(Eigen::VectorXd(model.upper().tail<kAngles>()), Eigen::VectorXd(p.angles));
    EXPECT_TRUE(std::isinf(model.lower()[0]) && std::isinf(model.upper()[5]));
    model.set_fingers_frozen(false);
    EXPECT_EQ(Eigen::VectorXd(model.lower().tail<kAngles>()), Eigen::VectorXd(g.lower));
    EXPECT_EQ(Eigen::VectorXd(model.upper().tail<kAngles>()), Eigen::VectorXd(g.upper));
}

/// The model point nearest `p` among those that `block` moves.
size_t nearest_point_moved_by(const HandModel& model, const Eigen::Vector3d& p, int block) {
    icp::PointJacobian J;
    size_t best = model.size();
    double best_d = INFINITY;
    for (size_t i = 0; i < model.size(); ++i) {
        model.jacobian(i, J);
        if (std::find(J.blocks.begin(), J.blocks.end(), block) == J.blocks.end()) continue;
        const double d = (model.point(i) - p).norm();
        if (d < best_d) best_d = d, best = i;
    }
    return best;
}

TEST(HandModel, SolverKeepsAnglesWithinLimits) {
    const HandGeometry g = default_hand();
    HandModel model(g);
    HandPose start;
    start.t = Eigen::Vector3d(0, 0, 0.5);
    start.angles.setConstant(-0.1);
    model.set_pose(start);
    const auto joints = joint_positions(g, start);
    std::vector<icp::LandmarkTerm::Pair> pairs;
    // Pin the palm: its points (moved by the wrist alone) held where they are.
    icp::PointJacobian J;
    for (size_t i = 0; i < model.size(); i += 7) {
        model.jacobian(i, J);
        if (J.blocks.size() == 1) pairs.push_back({i, model.point(i)});
    }
    ASSERT_GE(pairs.size(), 5u);
    // The index fingertip pulled 12 cm behind the back of the hand (hand +z: far past the
    // hyperextension limit), the middle fingertip 15 cm through the palm towards the wrist
    // (past full flexion).
    const int ix_tip = 1 + 4 * int(Finger::Index) + 3, mid_tip = 1 + 4 * int(Finger::Middle) + 3;
    const size_t ip = nearest_point_moved_by(model, joints[size_t(ix_tip)], 1 + 4 * 1 + 3);
    const size_t mp = nearest_point_moved_by(model, joints[size_t(mid_tip)], 1 + 4 * 2 + 3);
    ASSERT_LT(ip, model.size());
    ASSERT_LT(mp, model.size());
    pairs.push_back({ip, model.point(ip) + Eigen::Vector3d(0, -0.03, 0.12)});
    pairs.push_back({mp, start.t + Eigen::Vector3d(0, -0.05, -0.15)});
    icp::LandmarkTerm landmarks(pairs, 1.0);
    icp::DampingTerm damping(1e-9);
    icp::SolverConfig sc;
    sc.max_iterations = 60;
    const auto report = icp::minimise(model, {&landmarks, &damping}, sc);
    EXPECT_GT(report.iterations, 0);
    EXPECT_LT(report.cost, report.initial_cost);
    const auto& a = model.pose().angles;
    for (int i = 0; i < kAngles; ++i) {
        EXPECT_GE(a[i], g.lower[i] - 1e-12) << parameter_names()[size_t(6 + i)];
        EXPECT_LE(a[i], g.upper[i] + 1e-12) << parameter_names()[size_t(6 + i)];
    }
    // The pull was strong enough to matter: the index finger is hyperextended to its limit in
    // some joint, the middle finger flexed to its limit in some joint.
    int index_at_upper = 0, middle_at_lower = 0;
    for (int k = 1; k < 4; ++k) {
        index_at_upper += std::fabs(a[4 + k] - g.upper[4 + k]) < 1e-6;
        middle_at_lower += std::fabs(a[8 + k] - g.lower[8 + k]) < 1e-6;
    }
    EXPECT_GE(index_at_upper, 1) << a.segment<4>(4).transpose();
    EXPECT_GE(middle_at_lower, 1) << a.segment<4>(8).transpose();
    // The palm stayed pinned (the wrist did not carry the hand off).
    EXPECT_LT((model.pose().t - start.t).norm(), 0.01);

    // With the fingers frozen the same pull moves only the wrist: the angles stay exactly.
    model.set_pose(start);
    model.set_fingers_frozen(true);
    const auto frozen = icp::minimise(model, {&landmarks, &damping}, sc);
    EXPECT_GT(frozen.iterations, 0);
    EXPECT_EQ(model.pose().angles, start.angles);
    EXPECT_GT((model.pose().t - start.t).norm() + (model.pose().R - start.R).norm(), 1e-4)
        << "the wrist did not move";
}

// ---------------------------------------------------------------------------------------------
TEST(HandPose, ParametersRoundTrip) {
    std::mt19937 rng(21);
    const HandGeometry g = default_hand();
    for (int trial = 0; trial < 50; ++trial) {
        const HandPose p = random_pose(g, rng);
        const auto x = p.parameters();
        EXPECT_LT((x.head<3>() - p.t).norm(), 1e-15);
        EXPECT_EQ(Eigen::VectorXd(x.tail<kAngles>()), Eigen::VectorXd(p.angles));
        const HandPose q = HandPose::from_parameters(x);
        EXPECT_LT((q.R - p.R).norm(), 1e-12) << trial;
        EXPECT_LT((q.t - p.t).norm(), 1e-15);
        EXPECT_EQ(q.angles, p.angles);
        // And back: the same parameters.
        EXPECT_LT((q.parameters() - x).norm(), 1e-9) << trial;
    }
    // Parameters -> pose -> parameters for Euler angles in the principal range (rx in
    // [0, pi), |ry| < pi / 2, |rz| < pi).
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int trial = 0; trial < 50; ++trial) {
        Eigen::Matrix<double, kPoseDim, 1> x;
        for (int i = 0; i < kPoseDim; ++i) x[i] = u(rng) - 0.5;
        x[3] = 0.05 + 3.0 * u(rng);
        x[4] = 1.5 * (2 * u(rng) - 1);
        x[5] = 3.0 * (2 * u(rng) - 1);
        EXPECT_LT((HandPose::from_parameters(x).parameters() - x).norm(), 1e-9) << trial;
    }
    // R = Rx(rx) Ry(ry) Rz(rz).
    Eigen::Matrix<double, kPoseDim, 1> x = Eigen::Matrix<double, kPoseDim, 1>::Zero();
    x.segment<3>(3) << 0.4, -0.3, 1.1;
    const Eigen::Matrix3d R = icp::exp_so3(Eigen::Vector3d(0.4, 0, 0)) *
                              icp::exp_so3(Eigen::Vector3d(0, -0.3, 0)) *
                              icp::exp_so3(Eigen::Vector3d(0, 0, 1.1));
    EXPECT_LT((HandPose::from_parameters(x).R - R).norm(), 1e-12);
}

TEST(HandPose, SmallNegativeRotationKeepsSmallParameters) {
    // A hand tilted slightly about x has rx ry rz near (-0.2, 0, 0), not an equivalent triple
    // near (pi - 0.2, pi, pi): poses.csv is read and plotted by angle, and a hand that tilts
    // back and forth through 0 must not jump by 2 pi in two of its columns.
    HandPose p;
    p.R = icp::exp_so3(Eigen::Vector3d(-0.2, 0.05, 0.1));
    const auto x = p.parameters();
    EXPECT_LT(x.segment<3>(3).lpNorm<Eigen::Infinity>(), 0.5) << x.segment<3>(3).transpose();
}

// ---------------------------------------------------------------------------------------------
// htrack's calibration format.

std::string shared_calibration() {
    return std::string(VSCAN_SHARED_DATA) + "/htrack_hand_model/default.calib";
}

TEST(HtrackCalibration, ReadsTheSharedDefault) {
    const std::string path = shared_calibration();
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is not present";
    const HandGeometry g = read_htrack_calibration(path);
    EXPECT_EQ(g.source, path);
    // The palm, 15 finger bones and 5 tip frames; a plate and 15 pills.
    ASSERT_EQ(g.bones.size(), size_t(1 + 4 * kFingers));
    ASSERT_EQ(g.primitives.size(), size_t(1 + 3 * kFingers));
    EXPECT_NO_THROW(g.validate());
    for (int f = 0; f < kFingers; ++f)
        for (int k = 1; k <= 4; ++k) {
            const int b = g.bone(Finger(f), k);
            EXPECT_EQ(g.bones[size_t(b)].joint, k);
            EXPECT_EQ(g.bones[size_t(b)].angles, k == 1 ? 2 : k <= 3 ? 1 : 0);
        }
    // The scale joint (0.811646) is folded into the lengths: HandIndex2 sits 38 mm along
    // HandIndex1, HandMiddle1 at (10, 80, 0) mm in the palm.
    const double s = 0.811646;
    EXPECT_NEAR(g.bones[size_t(g.bone(Finger::Index, 2))].rest.translation().norm(), 38 * s * kMm,
                1e-9);
    EXPECT_NEAR(g.bones[size_t(g.bone(Finger::Index, 3))].rest.translation().norm(), 22.8 * s * kMm,
                1e-9);
    EXPECT_LT((g.bones[size_t(g.bone(Finger::Middle, 1))].rest.translation() -
               Eigen::Vector3d(10, 80, 0) * s * kMm)
                  .norm(),
              1e-9);
    // The index finger's first pill spans its first segment.
    int first_index_pill = -1;
    for (size_t k = 0; k < g.primitives.size(); ++k)
        if (g.primitives[k].bone == g.bone(Finger::Index, 1)) first_index_pill = int(k);
    ASSERT_GE(first_index_pill, 0);
    const Primitive& pill = g.primitives[size_t(first_index_pill)];
    EXPECT_NEAR((pill.b - pill.a).norm(), 38 * s * kMm, 1e-9);
    EXPECT_NEAR(pill.ra, 8 * s * kMm, 1e-9);  // radius rows 13-15: index, the last finger listed
    for (const auto& p : g.primitives) {
        EXPECT_GT(p.ra, 0);
        if (!p.plate) {
            EXPECT_GT(p.rb, 0);
        }
        // Radii of a hand: millimetres, not metres.
        EXPECT_LT(std::max(p.ra, p.rb), 0.03);
    }
    // The rotations are rotations (rest_of takes the nearest one).
    for (const auto& b : g.bones)
        EXPECT_LT(
            (b.rest.linear() * b.rest.linear().transpose() - Eigen::Matrix3d::Identity()).norm(),
            1e-9)
            << b.name;
    // Limits are the built-in ones.
    const HandGeometry d = default_hand();
    EXPECT_EQ(g.lower, d.lower);
    EXPECT_EQ(g.upper, d.upper);
    // A model can be built on it and the hand is about adult size (middle finger tip ~15 cm
    // from the wrist at 0.81 scale).
    HandModel model(g);
    const auto joints = joint_positions(g, HandPose{});
    const double reach = joints[size_t(1 + 4 * int(Finger::Middle) + 3)].norm();
    EXPECT_GT(reach, 0.10);
    EXPECT_LT(reach, 0.20);
}

/// A well-formed calibration in htrack's layout (joints in htrack's order, scale 0.9), as lines.
std::vector<std::string> calibration_lines() {
    std::vector<std::string> l;
    const std::string I = "1 0 0 0 0 1 0 0 0 0 1 0 ";
    l.push_back("root root " + I + "0 0 0 1");
    l.push_back("pose root " + I + "0 0 0 1");
    l.push_back("scale pose 0.9 0 0 0 0 0.9 0 0 0 0 0.9 0 0 0 0 1");
    l.push_back("Hand scale " + I + "0 0 0 1");
    const char* fingers[5] = {"HandThumb", "HandPinky", "HandRing", "HandMiddle", "HandIndex"};
    const double x[5] = {20, -30, -10, 10, 30}, y[5] = {10, 80, 80, 80, 80};
    for (int f = 0; f < 5; ++f) {
        const std::string base = fingers[f];
        std::ostringstream s;
        s << base << "1 Hand " << I << x[f] << ' ' << y[f] << " 0 1";
        l.push_back(s.str());
        for (int k = 2; k <= 4; ++k)
            l.push_back(base + std::to_string(k) + " " + base + std::to_string(k - 1) + " " + I +
                        "0 " + std::to_string(40 - 8 * k) + " 0 1");
    }
    l.push_back("end_of_skeleton");
    l.push_back("0 36 41.6 10.8 10.8");
    for (int r = 1; r <= 15; ++r) l.push_back(std::to_string(r) + " 8 7.2 8 7.2");
    return l;
}

/// The line (1-based) that starts with `prefix`.
size_t line_of(const std::vector<std::string>& lines, const std::string& prefix) {
    for (size_t i = 0; i < lines.size(); ++i)
        if (lines[i].rfind(prefix, 0) == 0) return i + 1;
    ADD_FAILURE() << "no line starts with " << prefix;
    return 0;
}

std::string write_lines(const test_util::TempDir& dir, const std::string& name,
                        const std::vector<std::string>& lines) {
    const std::string path = dir.file(name);
    std::ofstream out(path);
    for (const auto& l : lines) out << l << '\n';
    return path;
}

/// Expects read_htrack_calibration to throw std::runtime_error whose message holds `path` (and
/// `path:line` when line > 0); returns the message.
std::string expect_calibration_error(const std::string& path, size_t line) {
    try {
        (void)read_htrack_calibration(path);
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find(path), std::string::npos) << what;
        if (line > 0) {
            EXPECT_NE(what.find(path + ":" + std::to_string(line)), std::string::npos) << what;
        }
        return what;
    } catch (const std::exception& e) {
        ADD_FAILURE() << path << ": not a std::runtime_error: " << e.what();
        return {};
    }
    ADD_FAILURE() << path << ": read without an error";
    return {};
}

TEST(HtrackCalibration, WellFormedFileReads) {
    test_util::TempDir dir("hand_calib_ok");
    const std::string path = write_lines(dir, "ok.calib", calibration_lines());
    const HandGeometry g = read_htrack_calibration(path);
    EXPECT_EQ(g.bones.size(), size_t(1 + 4 * kFingers));
    EXPECT_EQ(g.primitives.size(), size_t(1 + 3 * kFingers));
    // 0.9 folded in: HandIndex2 at 40 - 16 = 24 mm.
    EXPECT_NEAR(g.bones[size_t(g.bone(Finger::Index, 2))].rest.translation().norm(), 24 * 0.9 * kMm,
                1e-12);
    EXPECT_NEAR(g.primitives[1].ra, 8 * 0.9 * kMm, 1e-12);
}

TEST(HtrackCalibration, MalformedFilesNameFileAndLine) {
    test_util::TempDir dir("hand_calib_bad");
    const auto good = calibration_lines();
    {  // A joint row with 15 numbers.
        auto l = good;
        const size_t n = line_of(l, "HandIndex2");
        l[n - 1] = l[n - 1].substr(0, l[n - 1].rfind(' '));
        expect_calibration_error(write_lines(dir, "short_row.calib", l), n);
    }
    {  // A joint missing.
        auto l = good;
        l.erase(l.begin() + long(line_of(l, "HandRing3") - 1));
        const std::string what = expect_calibration_error(write_lines(dir, "missing.calib", l), 0);
        EXPECT_NE(what.find("HandRing3"), std::string::npos) << what;
    }
    {  // No end_of_skeleton: the radius rows are read as joints, the first one fails.
        auto l = good;
        const size_t n = line_of(l, "end_of_skeleton");
        l.erase(l.begin() + long(n - 1));
        expect_calibration_error(write_lines(dir, "no_end.calib", l), n);
    }
    {  // No end_of_skeleton and no radius rows.
        auto l = good;
        l.resize(line_of(l, "end_of_skeleton") - 1);
        const std::string what = expect_calibration_error(write_lines(dir, "no_radii.calib", l), 0);
        EXPECT_NE(what.find("end_of_skeleton"), std::string::npos) << what;
    }
    {  // A negative radius.
        auto l = good;
        const size_t n = line_of(l, "7 8 7.2");
        l[n - 1] = "7 8 -7.2 8 7.2";
        expect_calibration_error(write_lines(dir, "negative.calib", l), n);
    }
    {  // A missing radius row.
        auto l = good;
        l.erase(l.begin() + long(line_of(l, "9 8 7.2") - 1));
        const std::string what =
            expect_calibration_error(write_lines(dir, "missing_radius.calib", l), 0);
        EXPECT_NE(what.find("radius row 9"), std::string::npos) << what;
    }
    {  // A missing file.
        expect_calibration_error(dir.file("absent.calib"), 0);
    }
}

// ---------------------------------------------------------------------------------------------
// The hand's files.

TEST(HandIo, PosesCsvRoundTrip) {
    test_util::TempDir dir("hand_poses_csv");
    std::mt19937 rng(31);
    const HandGeometry g = default_hand();
    PoseTrack track;
    for (int k = 0; k < 12; ++k) {
        track.timestamps.push_back(1700000000.0 + k / 30.0);
        track.poses.push_back(random_pose(g, rng));
    }
    const std::string path = dir.file("poses.csv");
    write_poses_csv(path, track);
    {
        std::ifstream in(path);
        std::string header;
        std::getline(in, header);
        EXPECT_EQ(header.rfind("timestamp,tx,ty,tz,rx,ry,rz,thumb_abduction,", 0), 0u) << header;
        EXPECT_NE(header.find(",pinky_flexion3"), std::string::npos);
    }
    const PoseTrack back = read_poses_csv(path);
    ASSERT_EQ(back.poses.size(), track.poses.size());
    ASSERT_EQ(back.timestamps.size(), track.timestamps.size());
    for (size_t k = 0; k < track.poses.size(); ++k) {
        EXPECT_NEAR(back.timestamps[k], track.timestamps[k], 1e-6) << k;
        EXPECT_LT((back.poses[k].R - track.poses[k].R).norm(), 1e-7) << k;
        EXPECT_LT((back.poses[k].t - track.poses[k].t).norm(), 1e-8) << k;
        EXPECT_LT((back.poses[k].angles - track.poses[k].angles).lpNorm<Eigen::Infinity>(), 1e-8)
            << k;
    }
}

TEST(HandIo, JointsCsvRoundTrip) {
    test_util::TempDir dir("hand_joints_csv");
    std::mt19937 rng(33);
    const HandGeometry g = default_hand();
    JointTrack track;
    for (int k = 0; k < 9; ++k) {
        track.timestamps.push_back(1700000000.0 + k / 30.0);
        track.joints.push_back(joint_positions(g, random_pose(g, rng)));
    }
    const std::string path = dir.file("joints.csv");
    write_joints_csv(path, track);
    const JointTrack back = read_joints_csv(path);
    ASSERT_EQ(back.joints.size(), track.joints.size());
    for (size_t k = 0; k < track.joints.size(); ++k) {
        EXPECT_NEAR(back.timestamps[k], track.timestamps[k], 1e-6);
        ASSERT_EQ(back.joints[k].size(), size_t(kJointCount));
        for (int j = 0; j < kJointCount; ++j)
            EXPECT_LT(
                (back.joints[k][size_t(j)] - track.joints[k][size_t(j)]).lpNorm<Eigen::Infinity>(),
                5.1e-7)
                << k << " " << joint_names()[size_t(j)];
    }
    // A row cut short names the file and line.
    {
        std::ofstream out(path, std::ios::app);
        out << "1700000001.000000,0.1,0.2\n";
    }
    try {
        (void)read_joints_csv(path);
        ADD_FAILURE() << "a short row was read";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(path + ":11"), std::string::npos) << e.what();
    }
}

TEST(HandIo, MalformedPosturesNameFileAndLine) {
    test_util::TempDir dir("hand_postures");
    auto row = [](int n, const std::string& bad = "") {
        std::ostringstream s;
        for (int i = 0; i < n; ++i) s << (i ? " " : "") << 0.01 * i;
        if (!bad.empty()) s << ' ' << bad;
        return s.str();
    };
    {
        const std::string path = dir.file("ok.txt");
        std::ofstream(path) << row(26) << '\n' << row(26) << '\n';
        const auto postures = read_postures(path);
        ASSERT_EQ(postures.size(), 2u);
        EXPECT_DOUBLE_EQ(postures[1][25], 0.25);
    }
    {
        const std::string path = dir.file("short.txt");
        std::ofstream(path) << row(26) << '\n' << row(25) << '\n';
        try {
            (void)read_postures(path);
            ADD_FAILURE() << "a row of 25 values was read";
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find(path + ":2"), std::string::npos) << e.what();
        }
    }
    {
        const std::string path = dir.file("nan.txt");
        std::ofstream(path) << row(26) << '\n' << row(26) << '\n' << row(25, "abc") << '\n';
        try {
            (void)read_postures(path);
            ADD_FAILURE() << "a non-number was read";
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find(path + ":3"), std::string::npos) << e.what();
        }
    }
}

TEST(HandIo, MaskRoundTripAndWrongTypeThrows) {
    test_util::TempDir dir("hand_mask");
    Image<uint8_t> mask(17, 9, 0);
    for (int v = 2; v < 7; ++v)
        for (int u = 3; u < 11; ++u) mask(u, v) = 255;
    mask(0, 0) = 1;
    const std::string ok = dir.file("mask.png");
    write_mask(ok, mask);
    const Image<uint8_t> back = read_mask(ok);
    EXPECT_EQ(back.width, 17);
    EXPECT_EQ(back.height, 9);
    EXPECT_EQ(back.data, mask.data);

    Image<uint16_t> wide(17, 9, 1000);
    const std::string bad = dir.file("depth16.png");
    write_png16(bad, wide);
    try {
        (void)read_mask(bad);
        ADD_FAILURE() << "a 16-bit PNG was read as a mask";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
    EXPECT_THROW((void)read_mask(dir.file("absent.png")), std::runtime_error);
}

}  // namespace
}  // namespace vscan::hand
