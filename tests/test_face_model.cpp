// The face model: FaceModel's Jacobian against central differences of its retraction, the
// weights' bounds (pinned by set_frozen, held by the solver), the built-in rig's shapes and what
// its expressions do, the OBJ folder reader (a tiny synthetic folder; the ICT Face Model when
// ../shared/data is present), coefficients.csv, and the two core pieces the face tracker
// brought: the l1 prior and the projective lookup in an organised point map.
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "icp/correspondence.hpp"
#include "icp/normal_equations.hpp"
#include "icp/se3.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "random_draws.hpp"
#include "temp_dir.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::face {
namespace {

using test_util::draw3;
namespace fs = std::filesystem;

int index_of(const std::vector<std::string>& names, const std::string& name) {
    const auto it = std::find(names.begin(), names.end(), name);
    return it == names.end() ? -1 : int(it - names.begin());
}

/// A head pose: a rotation of up to ~1 rad about a random axis, 0.6 m in front of the camera.
Eigen::Isometry3d random_pose(std::mt19937& rng) {
    std::uniform_real_distribution<double> sym(-1.0, 1.0);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = icp::exp_so3(draw3<Eigen::Vector3d>([&] { return 0.6 * sym(rng); }));
    T.translation() =
        Eigen::Vector3d(0, 0, 0.6) + draw3<Eigen::Vector3d>([&] { return 0.05 * sym(rng); });
    return T;
}

Eigen::VectorXd uniform(int n, double lo, double hi, std::mt19937& rng) {
    std::uniform_real_distribution<double> d(lo, hi);
    Eigen::VectorXd v(n);
    for (int i = 0; i < n; ++i) v[i] = d(rng);
    return v;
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

// ---------------------------------------------------------------------------------------------
TEST(FaceModel, JacobianMatchesFiniteDifferences) {
    const BlendshapeRig rig = default_face();
    const int K = rig.expressions(), I = rig.identities();
    ASSERT_EQ(K, 10);
    ASSERT_EQ(I, 2);
    // Model points spread over the face by a stride, plus the points each expression moves most
    // (so that every expression column is checked where it is not zero).
    std::vector<int> vertices;
    for (int v = 3; v < int(rig.neutral.size()); v += 211) vertices.push_back(v);
    for (const auto& d : rig.deltas) {
        int best = 0;
        for (int v = 0; v < int(d.size()); ++v)
            if (d[size_t(v)].norm() > d[size_t(best)].norm()) best = v;
        vertices.push_back(best);
    }
    for (const auto& d : rig.identity_deltas) {
        int best = 0;
        for (int v = 0; v < int(d.size()); ++v)
            if (d[size_t(v)].norm() > d[size_t(best)].norm()) best = v;
        vertices.push_back(best);
    }
    FaceModel model(rig, vertices);
    ASSERT_EQ(model.size(), vertices.size());
    ASSERT_EQ(model.dim(), 6 + K + I + 1);  // the scale after the identity, in its block
    ASSERT_EQ(model.layout().blocks(), 3);
    std::mt19937 rng(5);
    for (int trial = 0; trial < 3; ++trial) {
        FaceState s;
        s.pose = random_pose(rng);
        s.weights = uniform(K, 0.1, 0.9, rng);
        s.identity = uniform(I, 0.1, 0.9, rng);
        s.scale = 0.9 + 0.1 * trial;  // the scale multiplies the weights' columns
        model.set(s);
        const std::vector<double> saved = model.state();
        std::vector<int> nonzero(size_t(model.dim()), 0);
        icp::PointJacobian J;
        const double h = 1e-6;
        for (size_t i = 0; i < model.size(); ++i) {
            model.jacobian(i, J);
            ASSERT_EQ(J.blocks, (std::vector<int>{0, 1, 2}));
            const Eigen::MatrixXd full = full_jacobian(model, J);
            for (int k = 0; k < model.dim(); ++k) {
                Eigen::VectorXd dx = Eigen::VectorXd::Zero(model.dim());
                dx(k) = h;
                model.retract(dx);
                const Eigen::Vector3d plus = model.point(i);
                model.set_state(saved);
                model.retract(-dx);
                const Eigen::Vector3d minus = model.point(i);
                model.set_state(saved);
                const Eigen::Vector3d fd = (plus - minus) / (2 * h);
                const double scale = std::max({fd.norm(), full.col(k).norm(), 1e-3});
                EXPECT_LE((fd - full.col(k)).norm(), 1e-6 * scale)
                    << "trial " << trial << " point " << i << " (vertex " << vertices[i]
                    << ") column " << k << ": fd " << fd.transpose() << " J "
                    << full.col(k).transpose();
                if (full.col(k).norm() > 1e-4) nonzero[size_t(k)] = 1;
            }
        }
        EXPECT_EQ(model.state(), saved);
        // Every column was exercised somewhere.
        for (int k = 0; k < model.dim(); ++k) EXPECT_TRUE(nonzero[size_t(k)]) << "column " << k;
        // The point is where the posed shape puts it.
        const auto shape = rig.shape(s.weights, s.identity);
        for (size_t i = 0; i < model.size(); ++i)
            EXPECT_LT(
                (model.point(i) - s.pose * (s.scale * shape[size_t(vertices[i])].cast<double>()))
                    .norm(),
                1e-6);
        // get() returns what set() was given.
        const FaceState back = model.get();
        EXPECT_LT((back.pose.matrix() - s.pose.matrix()).norm(), 1e-12);
        EXPECT_LT((back.weights - s.weights).norm(), 1e-15);
        EXPECT_LT((back.identity - s.identity).norm(), 1e-15);
        EXPECT_EQ(back.scale, s.scale);
    }
}

// ---------------------------------------------------------------------------------------------
TEST(FaceModel, BoundsAndFreezing) {
    const BlendshapeRig rig = default_face();
    const int K = rig.expressions(), I = rig.identities();
    FaceModel model(rig, {0, 100, 2000});
    EXPECT_TRUE(model.bounded());
    EXPECT_TRUE(model.has_values());
    std::mt19937 rng(2);
    FaceState s;
    s.pose = random_pose(rng);
    s.weights = uniform(K, 0.1, 0.9, rng);
    s.identity = uniform(I, -1.0, 1.0, rng);
    model.set(s);
    const std::vector<int> ex = model.expression_parameters();
    ASSERT_EQ(int(ex.size()), K);
    for (int k = 0; k < K; ++k) EXPECT_EQ(ex[size_t(k)], 6 + k);

    model.set_frozen(false, false);
    Eigen::VectorXd lo = model.lower(), hi = model.upper(), x = model.value();
    ASSERT_EQ(lo.size(), model.dim());
    ASSERT_EQ(hi.size(), model.dim());
    for (int i = 0; i < 6; ++i) {
        EXPECT_TRUE(std::isinf(lo[i]) && lo[i] < 0) << i;
        EXPECT_TRUE(std::isinf(hi[i]) && hi[i] > 0) << i;
    }
    for (int k = 0; k < K; ++k) {
        EXPECT_EQ(lo[6 + k], 0.0);
        EXPECT_EQ(hi[6 + k], 1.0);
        EXPECT_EQ(x[6 + k], s.weights[k]);
    }
    for (int j = 0; j < I; ++j) {
        EXPECT_EQ(lo[6 + K + j], -3.0);
        EXPECT_EQ(hi[6 + K + j], 3.0);
        EXPECT_EQ(x[6 + K + j], s.identity[j]);
    }
    // Frozen: the bounds pin the weights where they are.
    model.set_frozen(true, true);
    lo = model.lower(), hi = model.upper(), x = model.value();
    EXPECT_EQ(Eigen::VectorXd(lo.tail(K + I)), Eigen::VectorXd(x.tail(K + I)));
    EXPECT_EQ(Eigen::VectorXd(hi.tail(K + I)), Eigen::VectorXd(x.tail(K + I)));
    model.set_frozen(false, true);  // the default: identity held, expressions free
    lo = model.lower(), hi = model.upper();
    EXPECT_EQ(lo[6], 0.0);
    EXPECT_EQ(hi[6], 1.0);
    EXPECT_EQ(lo[6 + K], s.identity[0]);
    EXPECT_EQ(hi[6 + K], s.identity[0]);
    // The scale, after the identity: free in [0.75, 1 / 0.75] with it (or on its own), else
    // pinned.
    const int sp = model.scale_parameter();
    ASSERT_EQ(sp, 6 + K + I);
    ASSERT_EQ(sp, model.dim() - 1);
    EXPECT_EQ(model.value()[sp], 1.0);
    EXPECT_EQ(lo[sp], 1.0);
    EXPECT_EQ(hi[sp], 1.0);
    model.set_frozen(false, true, false);
    EXPECT_EQ(model.lower()[sp], 0.75);
    EXPECT_EQ(model.upper()[sp], 1.0 / 0.75);
    EXPECT_EQ(model.lower()[6 + K], s.identity[0]);
    // A held pose: its six components pinned to the value 0 (the pose has no value).
    model.set_pose_frozen(true);
    for (int i = 0; i < 6; ++i) {
        EXPECT_EQ(model.lower()[i], 0.0);
        EXPECT_EQ(model.upper()[i], 0.0);
        EXPECT_EQ(model.value()[i], 0.0);
    }
    EXPECT_EQ(model.upper()[6], 1.0);
    model.set_pose_frozen(false);
    EXPECT_TRUE(std::isinf(model.lower()[0]));
}

/// The vertex that expression / identity delta `d` moves most, and its displacement.
int most_moved(const std::vector<Eigen::Vector3f>& d) {
    int best = 0;
    for (int v = 0; v < int(d.size()); ++v)
        if (d[size_t(v)].norm() > d[size_t(best)].norm()) best = v;
    return best;
}

/// Vertices no expression moves (the pose anchors of a landmark fit; the "wide" identity moves
/// every vertex off x = 0).
std::vector<int> unmoved_vertices(const BlendshapeRig& rig) {
    std::vector<int> out;
    for (int v = 0; v < int(rig.neutral.size()); ++v) {
        double m = 0;
        for (const auto& d : rig.deltas) m = std::max(m, double(d[size_t(v)].norm()));
        if (m < 1e-6) out.push_back(v);
    }
    return out;
}

TEST(FaceModel, SolverKeepsWeightsWithinBounds) {
    const BlendshapeRig rig = default_face();
    const int K = rig.expressions(), I = rig.identities();
    const int jaw = index_of(rig.names, "jawOpen");
    const int brow = index_of(rig.names, "browUp_L");
    const int nose = index_of(rig.identity_names, "nose");
    ASSERT_GE(jaw, 0);
    ASSERT_GE(brow, 0);
    ASSERT_GE(nose, 0);
    // Anchors spread over the vertices no expression moves hold the pose; one vertex is pulled
    // along jawOpen's delta to 3x its full strength, one against browUp_L's to -2x, and one along
    // the nose identity to 6 standard deviations.
    std::vector<int> anchors = unmoved_vertices(rig);
    ASSERT_GE(anchors.size(), 20u);
    std::vector<int> vertices;
    for (size_t k = 0; k < anchors.size(); k += anchors.size() / 12) vertices.push_back(anchors[k]);
    const int chin = most_moved(rig.deltas[size_t(jaw)]);
    const int tip = most_moved(rig.identity_deltas[size_t(nose)]);
    const int brow_vertex = most_moved(rig.deltas[size_t(brow)]);
    vertices.push_back(chin);
    vertices.push_back(brow_vertex);
    vertices.push_back(tip);
    FaceModel model(rig, vertices);
    std::mt19937 rng(3);
    FaceState s;
    s.pose = random_pose(rng);
    s.weights = uniform(K, 0.1, 0.9, rng);
    s.identity = uniform(I, -0.5, 0.5, rng);
    model.set(s);
    std::vector<icp::LandmarkTerm::Pair> held, pairs;
    for (size_t i = 0; i + 3 < model.size(); ++i) held.push_back({i, model.point(i)});
    const size_t ci = model.size() - 3, bi = model.size() - 2, ti = model.size() - 1;
    pairs.push_back(
        {ci, model.point(ci) +
                 s.pose.linear() * (3.0 * rig.deltas[size_t(jaw)][size_t(chin)]).cast<double>()});
    pairs.push_back(
        {bi, model.point(bi) - s.pose.linear() * ((2.0 + s.weights[brow]) *
                                                  rig.deltas[size_t(brow)][size_t(brow_vertex)])
                                                     .cast<double>()});
    pairs.push_back(
        {ti, model.point(ti) +
                 s.pose.linear() *
                     (6.0 * rig.identity_deltas[size_t(nose)][size_t(tip)]).cast<double>()});
    icp::LandmarkTerm hold(held, 100.0), landmarks(pairs, 1.0);
    icp::DampingTerm damping(1e-9);
    icp::SolverConfig sc;
    sc.max_iterations = 50;
    model.set_frozen(false, false, true);
    const auto report = icp::minimise(model, {&hold, &landmarks, &damping}, sc);
    EXPECT_GT(report.iterations, 0);
    EXPECT_LT(report.cost, report.initial_cost);
    const FaceState r = model.get();
    for (int k = 0; k < K; ++k) {
        EXPECT_GE(r.weights[k], 0.0) << rig.names[size_t(k)];
        EXPECT_LE(r.weights[k], 1.0) << rig.names[size_t(k)];
    }
    for (int j = 0; j < I; ++j) {
        EXPECT_GE(r.identity[j], -3.0) << rig.identity_names[size_t(j)];
        EXPECT_LE(r.identity[j], 3.0) << rig.identity_names[size_t(j)];
    }
    // The pulls drove the jaw and the nose to their upper bounds, the brow to its lower one.
    EXPECT_NEAR(r.weights[jaw], 1.0, 1e-9);
    EXPECT_NEAR(r.weights[brow], 0.0, 1e-9);
    EXPECT_NEAR(r.identity[nose], 3.0, 1e-9);
    // The anchors held the pose.
    EXPECT_LT((r.pose.translation() - s.pose.translation()).norm(), 1e-3);
    EXPECT_LT(Eigen::AngleAxisd(r.pose.linear() * s.pose.linear().transpose()).angle(), 0.01);
}

// ---------------------------------------------------------------------------------------------
TEST(BlendshapeRig, ShapeIsNeutralPlusWeightedDeltas) {
    const BlendshapeRig rig = default_face();
    EXPECT_NO_THROW(rig.validate());
    EXPECT_EQ(rig.source, "built-in");
    EXPECT_EQ(rig.neutral.size(), 64u * 64u);
    EXPECT_EQ(rig.triangles.size(), 2u * 63u * 63u);
    EXPECT_FALSE(rig.rigid_vertices.empty());
    EXPECT_LT(rig.rigid_vertices.size(), rig.neutral.size());
    const std::vector<std::string> names = {
        "jawOpen",  "mouthSmile_L", "mouthSmile_R", "browUp_L",    "browUp_R",
        "browDown", "eyeBlink_L",   "eyeBlink_R",   "mouthPucker", "cheekPuff"};
    EXPECT_EQ(rig.names, names);
    EXPECT_EQ(rig.identity_names, (std::vector<std::string>{"wide", "nose"}));

    std::mt19937 rng(9);
    const Eigen::VectorXd x = uniform(rig.expressions(), 0.0, 1.0, rng);
    const Eigen::VectorXd y = uniform(rig.identities(), -2.0, 2.0, rng);
    const auto shape = rig.shape(x, y);
    ASSERT_EQ(shape.size(), rig.neutral.size());
    for (int v : {0, 1000, 2080, 4095, most_moved(rig.deltas[1])}) {
        Eigen::Vector3d want = rig.neutral[size_t(v)].cast<double>();
        for (int k = 0; k < rig.expressions(); ++k)
            want += x[k] * rig.deltas[size_t(k)][size_t(v)].cast<double>();
        for (int j = 0; j < rig.identities(); ++j)
            want += y[j] * rig.identity_deltas[size_t(j)][size_t(v)].cast<double>();
        EXPECT_LT((shape[size_t(v)].cast<double>() - want).norm(), 1e-6) << "vertex " << v;
    }
    // Empty weights: the neutral; expressions alone: no identity.
    EXPECT_EQ(rig.shape(Eigen::VectorXd()), rig.neutral);
    const auto ex_only = rig.shape(x);
    const int v = most_moved(rig.deltas[0]);
    Eigen::Vector3d want = rig.neutral[size_t(v)].cast<double>();
    for (int k = 0; k < rig.expressions(); ++k)
        want += x[k] * rig.deltas[size_t(k)][size_t(v)].cast<double>();
    EXPECT_LT((ex_only[size_t(v)].cast<double>() - want).norm(), 1e-6);

    // An inconsistent rig does not validate.
    BlendshapeRig bad = rig;
    bad.deltas[3].pop_back();
    EXPECT_THROW(bad.validate(), std::invalid_argument);
    bad = rig;
    bad.rigid_vertices.push_back(int(rig.neutral.size()));
    EXPECT_THROW(bad.validate(), std::invalid_argument);
    bad = rig;
    bad.names.pop_back();
    EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(BlendshapeRig, ExpressionsMoveWhatTheirNamesSay) {
    const BlendshapeRig rig = default_face();
    // The face: y up, +x the face's left (ARKit's _L), front towards +z; about 20 cm tall.
    float ymin = 1e9f, ymax = -1e9f, xmax = -1e9f;
    int chin = 0;
    for (int v = 0; v < int(rig.neutral.size()); ++v) {
        const auto& p = rig.neutral[size_t(v)];
        if (p.y() < ymin) ymin = p.y(), chin = v;
        ymax = std::max(ymax, p.y());
        xmax = std::max(xmax, p.x());
    }
    EXPECT_NEAR(ymax - ymin, 0.2, 0.03);
    auto one = [&](const std::string& name, double w) {
        Eigen::VectorXd x = Eigen::VectorXd::Zero(rig.expressions());
        const int k = index_of(rig.names, name);
        EXPECT_GE(k, 0) << name;
        if (k >= 0) x[k] = w;
        return rig.shape(x);
    };
    // jawOpen lowers the chin (the lowest vertex) by about 2 cm and leaves the forehead.
    const auto jaw = one("jawOpen", 1.0);
    EXPECT_LT(jaw[size_t(chin)].y() - rig.neutral[size_t(chin)].y(), -0.015f);
    int top = 0;
    for (int v = 0; v < int(rig.neutral.size()); ++v)
        if (rig.neutral[size_t(v)].y() > rig.neutral[size_t(top)].y()) top = v;
    EXPECT_EQ(jaw[size_t(top)], rig.neutral[size_t(top)]);

    // The mouth's height: between the chin and the nose tip (the vertex farthest along +z).
    int nose = 0;
    for (int v = 0; v < int(rig.neutral.size()); ++v)
        if (rig.neutral[size_t(v)].z() > rig.neutral[size_t(nose)].z()) nose = v;
    const float mouth_y = 0.5f * (rig.neutral[size_t(nose)].y() + ymin);
    EXPECT_LT(std::fabs(rig.neutral[size_t(nose)].x()), 0.005f);
    // mouthSmile_L raises the mouth's +x corner: the vertex nearest (+3 cm, mouth height) on the
    // front moves up; its mirror image does not move much. mouthSmile_R the other way.
    auto nearest_front = [&](float x, float y) {
        int best = -1;
        float bd = 1e9f;
        for (int v = 0; v < int(rig.neutral.size()); ++v) {
            const auto& p = rig.neutral[size_t(v)];
            if (p.z() < 0.03f) continue;
            const float d = std::hypot(p.x() - x, p.y() - y);
            if (d < bd) bd = d, best = v;
        }
        return best;
    };
    const int left = nearest_front(0.03f, mouth_y), right = nearest_front(-0.03f, mouth_y);
    ASSERT_GE(left, 0);
    ASSERT_GE(right, 0);
    const auto smile_l = one("mouthSmile_L", 1.0), smile_r = one("mouthSmile_R", 1.0);
    EXPECT_GT(smile_l[size_t(left)].y() - rig.neutral[size_t(left)].y(), 0.002f);
    EXPECT_GT(smile_l[size_t(left)].x() - rig.neutral[size_t(left)].x(), 0.0f);
    EXPECT_LT(std::fabs(smile_l[size_t(right)].y() - rig.neutral[size_t(right)].y()), 0.0005f);
    EXPECT_GT(smile_r[size_t(right)].y() - rig.neutral[size_t(right)].y(), 0.002f);
    EXPECT_LT(smile_r[size_t(right)].x() - rig.neutral[size_t(right)].x(), 0.0f);
    // The smile's largest displacement is in the lower half, on its side.
    const int ls = most_moved(rig.deltas[size_t(index_of(rig.names, "mouthSmile_L"))]);
    EXPECT_GT(rig.neutral[size_t(ls)].x(), 0.01f);
    EXPECT_LT(rig.neutral[size_t(ls)].y(), rig.neutral[size_t(nose)].y());
    // browUp_L raises a vertex in the upper half at +x; eyeBlink_R moves one at -x.
    const int bu = most_moved(rig.deltas[size_t(index_of(rig.names, "browUp_L"))]);
    EXPECT_GT(rig.neutral[size_t(bu)].x(), 0.01f);
    EXPECT_GT(rig.neutral[size_t(bu)].y(), rig.neutral[size_t(nose)].y());
    EXPECT_GT(rig.deltas[size_t(index_of(rig.names, "browUp_L"))][size_t(bu)].y(), 0.005f);
    const int br = most_moved(rig.deltas[size_t(index_of(rig.names, "eyeBlink_R"))]);
    EXPECT_LT(rig.neutral[size_t(br)].x(), -0.01f);
    EXPECT_GT(rig.neutral[size_t(br)].y(), rig.neutral[size_t(nose)].y());
    // The identity "wide" widens: the widest vertex moves out by 8 %.
    int widest = 0;
    for (int v = 0; v < int(rig.neutral.size()); ++v)
        if (rig.neutral[size_t(v)].x() > rig.neutral[size_t(widest)].x()) widest = v;
    EXPECT_NEAR(rig.identity_deltas[0][size_t(widest)].x(), 0.08f * xmax, 1e-6f);
}

// ---------------------------------------------------------------------------------------------
void write_text(const std::string& path, const std::string& text) {
    std::ofstream out(path);
    out << text;
}

/// A unit quad in centimetres (one `f` with four corners), offsets per vertex for the shapes.
std::string quad_obj(const std::vector<Eigen::Vector3f>& v, bool faces) {
    std::string s = "# test\no quad\n";
    for (const auto& p : v)
        s += "v " + std::to_string(p.x()) + " " + std::to_string(p.y()) + " " +
             std::to_string(p.z()) + "\n";
    s += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n";
    if (faces) s += "f 1/1/1 2/2/1 3/3/1 4/4/1\n";
    return s;
}

void expect_throws_naming(const std::function<void()>& fn, const std::string& needle,
                          const std::string& what) {
    try {
        fn();
        ADD_FAILURE() << what << ": no exception";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
            << what << ": '" << e.what() << "' does not name '" << needle << "'";
    } catch (const std::exception& e) {
        ADD_FAILURE() << what << ": not a runtime_error: " << e.what();
    }
}

TEST(BlendshapeFolder, ReadsATinyFolder) {
    test_util::TempDir dir("face_folder");
    const std::vector<Eigen::Vector3f> neutral = {{0, 0, 0}, {10, 0, 0}, {10, 10, 0}, {0, 10, 0}};
    auto moved = [&](const Eigen::Vector3f& d, int only) {
        auto v = neutral;
        for (int i = 0; i < 4; ++i)
            if (only < 0 || i == only) v[size_t(i)] += d;
        return v;
    };
    write_text(dir.file("neutral.obj"), quad_obj(neutral, true));
    write_text(dir.file("smile.obj"), quad_obj(moved({0, 2, 1}, 2), true));
    write_text(dir.file("blink.obj"), quad_obj(moved({0, 0, -3}, 0), false));
    write_text(dir.file("identity000.obj"), quad_obj(moved({1, 0, 0}, -1), false));
    write_text(dir.file("notes.txt"), "not a mesh\n");
    const BlendshapeRig rig = read_blendshape_folder(dir.path.string(), 0.01);
    EXPECT_EQ(rig.source, dir.path.string());
    ASSERT_EQ(rig.neutral.size(), 4u);
    EXPECT_LT((rig.neutral[2] - Eigen::Vector3f(0.1f, 0.1f, 0)).norm(), 1e-7f);
    // The quad, fan-triangulated (indices with texture and normal indices).
    ASSERT_EQ(rig.triangles.size(), 2u);
    EXPECT_EQ(rig.triangles[0], (std::array<int, 3>{0, 1, 2}));
    EXPECT_EQ(rig.triangles[1], (std::array<int, 3>{0, 2, 3}));
    // Expressions by stem, sorted; the identity recognised by its prefix.
    EXPECT_EQ(rig.names, (std::vector<std::string>{"blink", "smile"}));
    EXPECT_EQ(rig.identity_names, (std::vector<std::string>{"identity000"}));
    ASSERT_EQ(rig.deltas.size(), 2u);
    ASSERT_EQ(rig.identity_deltas.size(), 1u);
    for (int i = 0; i < 4; ++i) {
        const Eigen::Vector3f blink =
            i == 0 ? Eigen::Vector3f(0, 0, -0.03f) : Eigen::Vector3f::Zero();
        const Eigen::Vector3f smile =
            i == 2 ? Eigen::Vector3f(0, 0.02f, 0.01f) : Eigen::Vector3f::Zero();
        EXPECT_LT((rig.deltas[0][size_t(i)] - blink).norm(), 1e-7f) << i;
        EXPECT_LT((rig.deltas[1][size_t(i)] - smile).norm(), 1e-7f) << i;
        EXPECT_LT((rig.identity_deltas[0][size_t(i)] - Eigen::Vector3f(0.01f, 0, 0)).norm(), 1e-7f)
            << i;
    }
    // No vertex_indices.json: no vertex sets (all vertices are the face).
    EXPECT_TRUE(rig.face_vertices.empty());
    EXPECT_TRUE(rig.rigid_vertices.empty());
    EXPECT_NO_THROW(rig.validate());
    // The rig works as a model.
    FaceModel model(rig, {0, 1, 2, 3});
    EXPECT_EQ(model.dim(), 6 + 2 + 1 + 1);

    // A scale of 1 keeps the units.
    const BlendshapeRig cm = read_blendshape_folder(dir.path.string(), 1.0);
    EXPECT_LT((cm.deltas[1][2] - Eigen::Vector3f(0, 2, 1)).norm(), 1e-6f);
    EXPECT_THROW((void)read_blendshape_folder(dir.path.string(), 0.0), std::runtime_error);
}

TEST(BlendshapeFolder, VertexIndicesKeepTheFacesPiece) {
    // Two pieces: the face quad (vertices 0-3) and a separate triangle (4-6, an "eyeball").
    test_util::TempDir dir("face_folder_json");
    std::string obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\nv 6 5 5\nv 5 6 5\n";
    write_text(dir.file("neutral.obj"), obj + "f 1 2 3 4\nf 5 6 7\n");
    write_text(dir.file("open.obj"), obj);
    write_text(dir.file("vertex_indices.json"),
               R"({"idx_to_fitting_verts": [2, 0, 1, 1], "idx_to_rigid_verts": [3]})");
    const BlendshapeRig rig = read_blendshape_folder(dir.path.string(), 1.0);
    EXPECT_EQ(rig.face_vertices, (std::vector<int>{0, 1, 2}));
    EXPECT_EQ(rig.rigid_vertices, (std::vector<int>{3}));
    ASSERT_EQ(rig.triangles.size(), 2u);  // the eyeball's triangle dropped
    for (const auto& t : rig.triangles)
        for (int i : t) EXPECT_LT(i, 4);
    EXPECT_EQ(rig.neutral.size(), 7u);  // vertices are kept (one topology)

    write_text(dir.file("vertex_indices.json"), R"({"idx_to_fitting_verts": [0, 7]})");
    expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 1.0); },
                         "vertex_indices.json", "vertex index out of range");
    write_text(dir.file("vertex_indices.json"), "{ not json");
    expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 1.0); },
                         "vertex_indices.json", "malformed json");
}

TEST(BlendshapeFolder, BadInputThrowsNamingTheFile) {
    const std::vector<Eigen::Vector3f> quad = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    {
        test_util::TempDir dir("face_bad_count");
        write_text(dir.file("neutral.obj"), quad_obj(quad, true));
        auto three = quad;
        three.pop_back();
        write_text(dir.file("jawOpen.obj"), quad_obj(three, false));
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "jawOpen.obj", "another vertex count");
    }
    {
        test_util::TempDir dir("face_bad_v");
        write_text(dir.file("neutral.obj"), quad_obj(quad, true));
        // Line 5: the third vertex (after the comment and `o` lines and two vertices).
        write_text(dir.file("smile.obj"), "# test\no quad\nv 0 0 0\nv 1 0 0\nv 1 one 0\nv 0 1 0\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "smile.obj:5", "malformed v line");
        write_text(dir.file("smile.obj"), "v 0 0 0\nv 1 0 0\nv 1 1\nv 0 1 0\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "smile.obj:3", "short v line");
        write_text(dir.file("smile.obj"), "v 0 0 0\nv 1 0 0\nv 1 nan 0\nv 0 1 0\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "smile.obj:3", "non-finite v line");
        write_text(dir.file("smile.obj"), quad_obj(quad, false));
        EXPECT_NO_THROW((void)read_blendshape_folder(dir.path.string(), 0.01));
        // The neutral's faces: an index beyond its vertices, a face index 0.
        write_text(dir.file("neutral.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 9\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "neutral.obj", "face index out of range");
        write_text(dir.file("neutral.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 0 3\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "neutral.obj:5", "face index 0");
        write_text(dir.file("neutral.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n");
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             "neutral.obj", "neutral without faces");
    }
    {
        test_util::TempDir dir("face_no_neutral");
        write_text(dir.file("smile.obj"), quad_obj(quad, true));
        expect_throws_naming([&] { (void)read_blendshape_folder(dir.path.string(), 0.01); },
                             dir.path.string(), "folder without neutral.obj");
    }
    const std::string missing = (fs::temp_directory_path() / "vscan_no_such_face_folder").string();
    expect_throws_naming([&] { (void)read_blendshape_folder(missing, 0.01); }, missing,
                         "missing folder");
}

// ---------------------------------------------------------------------------------------------
std::string ict_dir() { return std::string(VSCAN_SHARED_DATA) + "/ict_facekit"; }

TEST(BlendshapeFolder, IctFaceModel) {
    if (!fs::exists(ict_dir() + "/generic_neutral_mesh.obj"))
        GTEST_SKIP() << ict_dir() << " is not present";
    const BlendshapeRig rig = read_blendshape_folder(ict_dir(), 0.01);
    EXPECT_EQ(rig.expressions(), 47);
    EXPECT_EQ(rig.identities(), 10);
    EXPECT_EQ(rig.neutral.size(), 26719u);
    EXPECT_GE(index_of(rig.names, "jawOpen"), 0);
    EXPECT_GE(index_of(rig.names, "mouthSmile_L"), 0);
    EXPECT_EQ(rig.identity_names.front(), "identity000");
    EXPECT_EQ(rig.identity_names.back(), "identity009");
    EXPECT_FALSE(rig.face_vertices.empty());
    EXPECT_FALSE(rig.rigid_vertices.empty());
    EXPECT_LT(rig.rigid_vertices.size(), rig.face_vertices.size());
    // 25836 quads and 548 triangles: 52220 triangles in all; the eyeballs, lashes and teeth
    // dropped.
    EXPECT_LT(rig.triangles.size(), 52220u);
    EXPECT_GT(rig.triangles.size(), 10000u);
    Eigen::AlignedBox3f box;
    for (const auto& p : rig.neutral) box.extend(p);
    const Eigen::Vector3f size = box.sizes();
    EXPECT_NEAR(size.y(), 0.34, 0.03) << size.transpose();
    EXPECT_NEAR(size.x(), 0.25, 0.03) << size.transpose();
    // jawOpen lowers something by centimetres.
    const auto& jaw = rig.deltas[size_t(index_of(rig.names, "jawOpen"))];
    float lowest = 0;
    for (const auto& d : jaw) lowest = std::min(lowest, d.y());
    EXPECT_LT(lowest, -0.005f);
    EXPECT_NO_THROW(rig.validate());
}

// ---------------------------------------------------------------------------------------------
TEST(CoefficientsCsv, RoundTrip) {
    test_util::TempDir dir("face_csv");
    const BlendshapeRig rig = default_face();
    std::mt19937 rng(13);
    CoefficientTrack t;
    t.names = rig.names;
    for (int n = 0; n < 4; ++n) {
        FaceState s;
        s.pose = random_pose(rng);
        s.weights = uniform(rig.expressions(), 0.0, 1.0, rng);
        if (n == 0) s.weights.setZero();
        if (n == 1) s.weights.setOnes();
        t.timestamps.push_back(1700000000.0 + n / 30.0);
        t.states.push_back(s);
    }
    const std::string path = dir.file("coefficients.csv");
    write_coefficients_csv(path, t);
    const CoefficientTrack r = read_coefficients_csv(path);
    EXPECT_EQ(r.names, t.names);
    ASSERT_EQ(r.states.size(), t.states.size());
    ASSERT_EQ(r.timestamps.size(), t.timestamps.size());
    for (size_t n = 0; n < t.states.size(); ++n) {
        EXPECT_NEAR(r.timestamps[n], t.timestamps[n], 1e-6);
        EXPECT_LT((r.states[n].pose.translation() - t.states[n].pose.translation()).norm(), 1e-6);
        EXPECT_LT((r.states[n].pose.linear() - t.states[n].pose.linear()).norm(), 1e-6);
        ASSERT_EQ(r.states[n].weights.size(), t.states[n].weights.size());
        EXPECT_LT((r.states[n].weights - t.states[n].weights).lpNorm<Eigen::Infinity>(), 1e-5);
    }
    // The header names the columns.
    std::ifstream in(path);
    std::string header;
    std::getline(in, header);
    EXPECT_EQ(header.rfind("timestamp,tx,ty,tz,qx,qy,qz,qw,jawOpen,mouthSmile_L", 0), 0u) << header;
}

TEST(CoefficientsCsv, MalformedRowsNameFileAndLine) {
    test_util::TempDir dir("face_csv_bad");
    const std::string path = dir.file("c.csv");
    const std::string header = "timestamp,tx,ty,tz,qx,qy,qz,qw,jawOpen,blink\n";
    const std::string good = "1.0,0,0,0.5,0,0,0,1,0.25,0.5\n";
    write_text(path, header + good + good);
    const CoefficientTrack ok = read_coefficients_csv(path);
    EXPECT_EQ(ok.names, (std::vector<std::string>{"jawOpen", "blink"}));
    ASSERT_EQ(ok.states.size(), 2u);
    EXPECT_DOUBLE_EQ(ok.states[0].weights[1], 0.5);
    EXPECT_DOUBLE_EQ(ok.states[0].pose.translation().z(), 0.5);

    write_text(path, header + good + "2.0,0,0,0.5,0,0,0,1,0.25\n");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":3", "short row");
    write_text(path, header + good + good + "2.0,0,0,0.5,0,0,0,1,0.25,0.5,0.7\n");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":4", "long row");
    write_text(path, header + "2.0,0,0,0.5,0,0,0,1,abc,0.5\n");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":2", "non-number");
    write_text(path, header + "2.0,0,0,0.5,0,0,0,1,0.1x,0.5\n");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":2",
                         "trailing characters");
    write_text(path, header + "2.0,0,0,0.5,0,0,0,1,,0.5\n");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":2", "empty cell");
    write_text(path, "time,tx,ty,tz,qx,qy,qz,qw\n" + good);
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path + ":1", "bad header");
    write_text(path, "");
    expect_throws_naming([&] { (void)read_coefficients_csv(path); }, path, "empty file");
    expect_throws_naming([&] { (void)read_coefficients_csv(dir.file("missing.csv")); },
                         dir.file("missing.csv"), "missing file");
}

// ---------------------------------------------------------------------------------------------
TEST(L1Prior, CostIsWeightedSumOfMagnitudes) {
    const BlendshapeRig rig = default_face();
    const int K = rig.expressions();
    FaceModel model(rig, {0, 1, 2});
    FaceState s;
    s.weights = Eigen::VectorXd::Zero(K);
    s.weights[0] = 0.3, s.weights[2] = 0.7, s.weights[5] = 0.2;
    s.identity = Eigen::Vector2d(-0.5, 1.25);
    model.set(s);
    // Expressions 0, 1, 2 and both identity weights (one negative).
    icp::L1Prior l1({6, 7, 8, 6 + K, 6 + K + 1}, 2.5);
    EXPECT_EQ(l1.name(), "l1_prior");
    l1.update(model);
    const double want = 2.5 * (0.3 + 0.0 + 0.7 + 0.5 + 1.25);
    EXPECT_NEAR(l1.cost(model, Eigen::VectorXd::Zero(model.dim())), want, 1e-12);
    // The cost is at the current parameters, whatever the step.
    EXPECT_NEAR(l1.cost(model, Eigen::VectorXd::Ones(model.dim())), want, 1e-12);
    // g (half the gradient): weight / 2 sign(x), + at 0; nothing elsewhere.
    icp::NormalEquations eq(model.layout(), icp::Storage::Dense, nullptr);
    eq.set_zero();
    l1.linearise(model, eq);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(model.dim());
    g[6] = g[7] = g[8] = 1.25;
    g[6 + K] = -1.25;
    g[6 + K + 1] = 1.25;
    EXPECT_LT((eq.g - g).norm(), 1e-12) << eq.g.transpose();
    EXPECT_EQ(eq.dense_matrix().norm(), 0.0);
    // Moving a weight changes the cost by weight x the change.
    Eigen::VectorXd dx = Eigen::VectorXd::Zero(model.dim());
    dx[8] = -0.2;
    model.retract(dx);
    EXPECT_NEAR(l1.cost(model, dx), want - 2.5 * 0.2, 1e-12);
    // Bad parameter indices.
    icp::L1Prior bad({model.dim()}, 1.0, "bad");
    EXPECT_THROW(bad.update(model), std::invalid_argument);
    icp::L1Prior negative({-1}, 1.0, "negative");
    EXPECT_THROW(negative.update(model), std::invalid_argument);
}

TEST(L1Prior, DrivesAnUnneededWeightToZero) {
    const BlendshapeRig rig = default_face();
    const int K = rig.expressions();
    const int jaw = index_of(rig.names, "jawOpen"), brow = index_of(rig.names, "browUp_L");
    ASSERT_GE(jaw, 0);
    ASSERT_GE(brow, 0);
    std::vector<int> vertices;
    for (int v = 0; v < int(rig.neutral.size()); v += 7) vertices.push_back(v);
    FaceModel model(rig, vertices);
    std::mt19937 rng(21);
    FaceState truth;
    truth.pose = random_pose(rng);
    truth.weights = Eigen::VectorXd::Zero(K);
    truth.weights[jaw] = 0.6;
    truth.weights[brow] = 0.03;  // barely there: the landmarks hardly need it
    model.set(truth);
    std::vector<icp::LandmarkTerm::Pair> pairs;
    for (size_t i = 0; i < model.size(); ++i) pairs.push_back({i, model.point(i)});
    // The fit's curvature along one weight: w sum |d_k(v)|^2 over the landmarks. The l1 prior
    // moves an isolated weight by l1 / (2 w sum |d_k|^2); the brow weight goes to its bound
    // when that exceeds 0.03.
    auto curvature = [&](int k) {
        double s = 0;
        for (int v : vertices) s += rig.deltas[size_t(k)][size_t(v)].squaredNorm();
        return s;
    };
    const double w = 1.0 / double(pairs.size());  // weak: a mean squared residual
    const double brow_threshold = 0.03 * 2 * w * curvature(brow);
    const double l1_weight = 4 * brow_threshold;
    const double jaw_shift = l1_weight / (2 * w * curvature(jaw));
    ASSERT_LT(jaw_shift, 0.05);  // the jaw's pull is far stronger than the brow's

    for (bool with_l1 : {false, true}) {
        FaceState start = truth;
        start.weights = Eigen::VectorXd::Constant(K, 0.3);
        model.set(start);
        icp::LandmarkTerm landmarks(pairs, w);
        icp::L1Prior sparse(model.expression_parameters(), with_l1 ? l1_weight : 0.0);
        icp::SolverConfig sc;
        sc.max_iterations = 60;
        sc.tolerance = 1e-9;
        const auto report = icp::minimise(model, {&landmarks, &sparse}, sc);
        EXPECT_GT(report.iterations, 0);
        const FaceState r = model.get();
        SCOPED_TRACE(with_l1 ? "with the l1 prior" : "without");
        for (int k = 0; k < K; ++k) {
            EXPECT_GE(r.weights[k], 0.0) << rig.names[size_t(k)];
            EXPECT_LE(r.weights[k], 1.0) << rig.names[size_t(k)];
        }
        if (!with_l1) {
            // The landmarks alone recover the truth.
            EXPECT_LT((r.weights - truth.weights).lpNorm<Eigen::Infinity>(), 1e-4)
                << r.weights.transpose();
        } else {
            // The brow weight and every weight the landmarks do not need: exactly 0, at the
            // bound; the jaw only shrunk by about the predicted amount.
            for (int k = 0; k < K; ++k) {
                if (k != jaw) {
                    EXPECT_EQ(r.weights[k], 0.0) << rig.names[size_t(k)];
                }
            }
            EXPECT_NEAR(r.weights[jaw], 0.6 - jaw_shift, 0.3 * jaw_shift)
                << "predicted shift " << jaw_shift;
            EXPECT_LT(r.weights[jaw], 0.6);
        }
    }
}

// ---------------------------------------------------------------------------------------------
/// The plane z = 1 seen by a 64 x 48 camera: an organised point map and its normals (towards
/// the camera), with a few invalid (NaN) pixels.
struct PlaneMaps {
    Intrinsics K;
    PointMap points, normals;
    PlaneMaps() {
        K.fx = K.fy = 50;
        K.cx = 31.5;
        K.cy = 23.5;
        K.width = 64;
        K.height = 48;
        points = PointMap(K.width, K.height, invalid_point());
        normals = PointMap(K.width, K.height, invalid_point());
        for (int v = 0; v < K.height; ++v)
            for (int u = 0; u < K.width; ++u) {
                points(u, v) = K.backproject(float(u), float(v), 1.0f);
                normals(u, v) = Eigen::Vector3f(0, 0, -1);
            }
    }
};

TEST(ProjectiveSearch, FindsThePixelsPointAndNormal) {
    PlaneMaps m;
    const icp::ProjectiveSearch search(m.points, m.normals, m.K, 1);
    EXPECT_TRUE(search.has_normals());
    std::mt19937 rng(8);
    std::uniform_real_distribution<float> du(-0.3f, 0.3f), dz(-0.005f, 0.005f);
    for (int trial = 0; trial < 50; ++trial) {
        const int u = 2 + trial % 60, v = 2 + (trial * 7) % 44;
        // A query just off the plane, projecting within 0.3 pixels of (u, v).
        const float z = 1.0f + dz(rng);
        const Eigen::Vector3f q = m.K.backproject(float(u) + du(rng), float(v) + du(rng), z);
        icp::Match match;
        ASSERT_TRUE(search.find(q, 0.02f * 0.02f, match)) << u << ", " << v;
        EXPECT_EQ(match.index, v * m.K.width + u);
        EXPECT_EQ(match.point, m.points(u, v));
        EXPECT_EQ(match.normal, Eigen::Vector3f(0, 0, -1));
        EXPECT_NEAR(match.distance_sq, (m.points(u, v) - q).squaredNorm(), 1e-9f);
    }
}

// The sub-pixel lookup: on a plane, the match is the query's own ray at the plane's depth
// (not the nearest pixel's point); where one of the four pixels has no depth, the pixel the
// query projects into.
TEST(ProjectiveSearch, SubpixelLookupIsOnTheQuerysRay) {
    PlaneMaps m;
    const icp::ProjectiveSearch nearest(m.points, m.normals, m.K, 1);
    const icp::SubpixelProjectiveSearch search(m.points, m.normals, m.K, 0.01f, nearest);
    icp::Match match;
    const Eigen::Vector3f q = m.K.backproject(20.3f, 10.4f, 1.004f);
    ASSERT_TRUE(search.find(q, 0.02f * 0.02f, match));
    EXPECT_LT((match.point - m.K.backproject(20.3f, 10.4f, 1.0f)).norm(), 1e-6f);
    EXPECT_LT((match.normal - Eigen::Vector3f(0, 0, -1)).norm(), 1e-6f);
    EXPECT_NEAR(match.distance_sq, (q - m.K.backproject(20.3f, 10.4f, 1.0f)).squaredNorm(), 1e-9f);
    EXPECT_EQ(match.index, 10 * m.K.width + 20);
    PlaneMaps holed;
    holed.points(21, 11) = invalid_point();
    const icp::ProjectiveSearch nearest_holed(holed.points, holed.normals, holed.K, 1);
    const icp::SubpixelProjectiveSearch fallback(holed.points, holed.normals, holed.K, 0.01f,
                                                 nearest_holed);
    ASSERT_TRUE(fallback.find(q, 0.02f * 0.02f, match));
    EXPECT_EQ(match.point, holed.points(20, 10));
    EXPECT_FALSE(fallback.find(q, 0.001f * 0.001f, match));  // the gate
}

TEST(ProjectiveSearch, GateAndInvalidPixels) {
    PlaneMaps m;
    // The query's own pixel (20, 10) is invalid: its valid neighbour nearest the query wins.
    m.points(20, 10) = invalid_point();
    // A pixel whose point is valid but whose normal is not.
    m.normals(40, 30) = invalid_point();
    const icp::ProjectiveSearch search(m.points, m.normals, m.K, 1);
    icp::Match match;
    const Eigen::Vector3f at = m.K.backproject(20.2f, 10.0f, 1.0f);
    ASSERT_TRUE(search.find(at, 0.05f * 0.05f, match));
    EXPECT_EQ(match.index, 10 * m.K.width + 21);
    EXPECT_TRUE(valid(match.point));
    // A whole invalid window: nothing.
    const icp::ProjectiveSearch narrow(m.points, m.normals, m.K, 0);
    EXPECT_FALSE(narrow.find(m.K.backproject(20.0f, 10.0f, 1.0f), 0.05f * 0.05f, match));
    EXPECT_TRUE(narrow.find(m.K.backproject(21.0f, 10.0f, 1.0f), 0.05f * 0.05f, match));
    // A pixel without a valid normal is never the match (no match, or a neighbour with one).
    if (search.find(m.K.backproject(40.0f, 30.0f, 1.0f), 0.05f * 0.05f, match)) {
        EXPECT_NE(match.index, 30 * m.K.width + 40);
        EXPECT_TRUE(valid(match.normal));
    }
    // The gate: a query 3 cm in front of the plane matches within 4 cm, not within 2 cm.
    const Eigen::Vector3f off = m.K.backproject(30.0f, 20.0f, 0.97f);
    EXPECT_TRUE(search.find(off, 0.04f * 0.04f, match));
    EXPECT_NEAR(std::sqrt(match.distance_sq), 0.03f, 1e-3f);
    EXPECT_FALSE(search.find(off, 0.02f * 0.02f, match));
    // Behind the camera, or projecting outside the image: nothing.
    EXPECT_FALSE(search.find(Eigen::Vector3f(0, 0, -1), 1.0f, match));
    EXPECT_FALSE(search.find(m.K.backproject(200.0f, 20.0f, 1.0f), 1.0f, match));
    // Without normals: matches carry NaN normals.
    const icp::ProjectiveSearch bare(m.points, PointMap(), m.K, 1);
    EXPECT_FALSE(bare.has_normals());
    ASSERT_TRUE(bare.find(m.K.backproject(40.0f, 30.0f, 1.0f), 0.01f, match));
    EXPECT_FALSE(valid(match.normal));
    // Maps of different sizes are refused.
    EXPECT_THROW(icp::ProjectiveSearch(m.points, PointMap(3, 3, invalid_point()), m.K, 1),
                 std::invalid_argument);
}

}  // namespace
}  // namespace vscan::face
