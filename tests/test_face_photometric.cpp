// The face tracker's colour term (trackers/face/photometric.hpp) on frames of the built-in face
// rendered with its synthetic skin texture: the grey image, the term's gradient against finite
// differences, and a frame's change of weights and head pose recovered from colour alone.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "face_poses.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "term_checks.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/photometric.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::face {
namespace {

using test::head_pose;
using test::index_of;
using test::kDeg;

datasets::NoiseConfig exact() {
    datasets::NoiseConfig n;
    n.enabled = false;
    return n;
}

icp::PinholeView view_of(const Intrinsics& K) {
    icp::PinholeView v;
    v.fx = K.fx, v.fy = K.fy, v.cx = K.cx, v.cy = K.cy;
    return v;
}

/// Every 4th vertex of the face, facing the camera at `s`, with the grey value `grey` has at its
/// projection.
std::vector<PhotometricTerm::Observation> observe(FaceModel& model, const FaceState& s,
                                                  const icp::PinholeView& view,
                                                  const Image<float>& grey) {
    model.set(s);
    std::vector<PhotometricTerm::Observation> out;
    for (size_t i = 0; i < model.size(); i += 4) {
        Eigen::Vector2d uv, g;
        double c = 0;
        if (model.normal(i).dot(model.point(i).normalized()) < -0.5 &&
            view.project(model.point(i), uv) &&
            icp::sample_with_gradient(grey, uv.x(), uv.y(), c, g))
            out.push_back({i, c});
    }
    return out;
}

std::vector<int> all_vertices(const BlendshapeRig& rig) {
    std::vector<int> v(rig.neutral.size());
    for (size_t i = 0; i < v.size(); ++i) v[i] = int(i);
    return v;
}

TEST(FacePhotometric, GreyImageIsTheChannelMeanAndBlurKeepsAConstant) {
    ColorImage c(8, 6, Rgb8(30, 60, 90));
    c(3, 2) = Rgb8(255, 255, 255);
    const Image<float> g = grey_image(c, 0);
    EXPECT_NEAR(g(0, 0), 60.0 / 255.0, 1e-6);
    EXPECT_NEAR(g(3, 2), 1.0, 1e-6);
    const Image<float> b = grey_image(ColorImage(8, 6, Rgb8(30, 60, 90)), 1.5);
    for (float x : b.data) EXPECT_NEAR(x, 60.0 / 255.0, 1e-6);
    // Blurred, the bright pixel spreads but keeps its sum (away from the borders).
    const Image<float> s = grey_image(c, 0.8);
    double extra = 0;
    for (float x : s.data) extra += x - 60.0 / 255.0;
    EXPECT_NEAR(extra, 1.0 - 60.0 / 255.0, 1e-3);
    EXPECT_LT(s(3, 2), 0.5f);
}

TEST(FacePhotometric, TheSkinTextureIsFixedToTheVerticesAndHasContrast) {
    const BlendshapeRig rig = default_face();
    FaceAppearance a;
    const auto c = skin_albedo(rig, a);
    ASSERT_EQ(c.size(), rig.neutral.size());
    double lo = 255, hi = 0;
    for (const auto& x : c) lo = std::min<double>(lo, x.x()), hi = std::max<double>(hi, x.x());
    EXPECT_GT(hi - lo, 40.0);  // contrast 0.2 of a red of 224
    a.texture_contrast = 0;
    for (const auto& x : skin_albedo(rig, a)) EXPECT_EQ(x, Eigen::Vector3f(224, 186, 160));
}

TEST(FacePhotometric, GradientMatchesFiniteDifferences) {
    const BlendshapeRig rig = default_face();
    const Intrinsics K = FaceSynthConfig().K;
    FaceState s0;
    s0.pose = head_pose(10 * kDeg, 5 * kDeg);
    s0.weights = Eigen::VectorXd::Constant(rig.expressions(), 0.2);
    s0.identity = Eigen::VectorXd::Zero(rig.identities());
    FaceState s1 = s0;
    s1.weights[index_of(rig.names, "jawOpen")] = 0.4;
    s1.pose.translation().x() += 0.001;
    const Image<float> a = grey_image(render_face(rig, s0, K, exact(), 1).color, 1.0);
    const Image<float> b = grey_image(render_face(rig, s1, K, exact(), 1).color, 1.0);
    FaceModel model(rig, all_vertices(rig));
    model.set_frozen(false, false);
    const icp::PinholeView view = view_of(K);
    PhotometricTerm term(view, b, observe(model, s0, view, a), 0.7);
    model.set(s0);
    // A small step: the bilinear interpolant is smooth within a pixel cell.
    test_util::expect_gradient_matches(model, term, 1e-7, 2e-3);
}

TEST(FacePhotometric, RecoversAFramesChangeOfWeightsAndPoseFromColourAlone) {
    const BlendshapeRig rig = default_face();
    const Intrinsics K = FaceSynthConfig().K;
    FaceState s0;
    s0.pose = head_pose(8 * kDeg, -4 * kDeg);
    s0.weights = Eigen::VectorXd::Zero(rig.expressions());
    s0.identity = Eigen::VectorXd::Zero(rig.identities());
    s0.weights[index_of(rig.names, "jawOpen")] = 0.3;
    s0.weights[index_of(rig.names, "mouthSmile_L")] = 0.2;
    FaceState s1 = s0;
    s1.weights[index_of(rig.names, "jawOpen")] = 0.4;
    s1.weights[index_of(rig.names, "mouthSmile_L")] = 0.35;
    s1.weights[index_of(rig.names, "browUp_R")] = 0.15;
    s1.pose = head_pose(9 * kDeg, -3.5 * kDeg, 0.65, {0.001, -0.0005, 0});
    const Image<float> a = grey_image(render_face(rig, s0, K, exact(), 1).color, 1.0);
    const Image<float> b = grey_image(render_face(rig, s1, K, exact(), 1).color, 1.0);
    FaceModel model(rig, all_vertices(rig));
    const icp::PinholeView view = view_of(K);
    PhotometricTerm term(view, b, observe(model, s0, view, a), 1.0,
                         icp::RobustKernel{icp::KernelType::Huber, 0.05f});
    icp::DampingTerm damping(1e-9);
    model.set(s0);
    model.set_frozen(false, true);
    icp::SolverConfig sc;
    sc.max_iterations = 30;
    sc.tolerance = 1e-8;
    EXPECT_GT(icp::minimise(model, {&term, &damping}, sc).iterations, 0);
    const FaceState r = model.get();
    const double before = (s0.weights - s1.weights).norm();
    const double after = (r.weights - s1.weights).norm();
    std::printf("weights %.4f -> %.4f, translation %.3f mm\n", before, after,
                1e3 * (r.pose.translation() - s1.pose.translation()).norm());
    EXPECT_LT(after, 0.2 * before);
    EXPECT_LT(1e3 * (r.pose.translation() - s1.pose.translation()).norm(), 0.3);
}

}  // namespace
}  // namespace vscan::face
