// 2D face landmarks: the rigs' landmark vertices (built-in, a folder's landmarks.txt, ICT's
// vertex_indices.json when ../shared/data is present), the landmark file reader and its errors,
// synthetic landmarks against the hand-computed projection (noise 0), hidden and off-image
// landmarks, and a frame whose expression depth alone recovers poorly, recovered better with
// landmarks. (The landmark term's Jacobian is tested in the core, test_icp_registration.)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "face_poses.hpp"
#include "temp_dir.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/face_tracker.hpp"
#include "trackers/face/landmarks.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::face {
namespace {

using test::head_pose;
using test::index_of;
using test::kDeg;

namespace fs = std::filesystem;
using test_util::TempDir;

datasets::NoiseConfig exact() {
    datasets::NoiseConfig n;
    n.enabled = false;
    return n;
}

/// The error message of `f`, which must throw std::runtime_error.
template <typename F>
std::string error_of(F f) {
    try {
        f();
    } catch (const std::runtime_error& e) {
        return e.what();
    }
    ADD_FAILURE() << "no error";
    return "";
}

// ---------------------------------------------------------------------------------------------
TEST(FaceLandmarks, BuiltInFaceHasLandmarksOnItsFeatures) {
    const BlendshapeRig rig = default_face();
    ASSERT_EQ(rig.landmarks(), 31);
    EXPECT_GE(rig.rigid_landmarks.size(), 8u);
    std::vector<int> sorted = rig.landmark_vertices;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(std::unique(sorted.begin(), sorted.end()), sorted.end()) << "a vertex twice";
    // Mirror pairs: the first 12 landmarks are the subject's left, the next 12 the right.
    for (int k = 0; k < 12; ++k) {
        const Eigen::Vector3f l = rig.neutral[size_t(rig.landmark_vertices[size_t(k)])];
        const Eigen::Vector3f r = rig.neutral[size_t(rig.landmark_vertices[size_t(k + 12)])];
        EXPECT_GT(l.x(), 0.005f) << k;
        EXPECT_NEAR(l.x(), -r.x(), 0.002f) << k;
        EXPECT_NEAR(l.y(), r.y(), 0.002f) << k;
    }
    // The nose tip (landmark 26) is the front-most landmark.
    for (int k = 0; k < rig.landmarks(); ++k)
        EXPECT_LE(rig.neutral[size_t(rig.landmark_vertices[size_t(k)])].z(),
                  rig.neutral[size_t(rig.landmark_vertices[26])].z())
            << k;
    // An index out of range fails validation.
    BlendshapeRig bad = rig;
    bad.landmark_vertices.push_back(int(rig.neutral.size()));
    EXPECT_THROW(bad.validate(), std::invalid_argument);
    bad = rig;
    bad.rigid_landmarks.push_back(rig.landmarks());
    EXPECT_THROW(bad.validate(), std::invalid_argument);
}

TEST(FaceLandmarks, FolderLandmarksTxt) {
    TempDir dir("face_landmarks_txt");
    const std::string model = dir.file("model");
    fs::create_directories(model);
    std::ofstream(model + "/neutral.obj")
        << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n";
    std::ofstream(model + "/smile.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 1\n";
    EXPECT_EQ(read_blendshape_folder(model, 1.0).landmarks(), 0);  // none: no landmarks
    std::ofstream(model + "/landmarks.txt") << "# vertex per landmark\n3\n0\n\n1\n";
    const BlendshapeRig rig = read_blendshape_folder(model, 1.0);
    EXPECT_EQ(rig.landmark_vertices, (std::vector<int>{3, 0, 1}));
    std::ofstream(model + "/landmarks.txt") << "3\n0\n4\n";
    std::string e = error_of([&] { (void)read_blendshape_folder(model, 1.0); });
    EXPECT_NE(e.find(model + "/landmarks.txt:3"), std::string::npos) << e;
    std::ofstream(model + "/landmarks.txt") << "3\nnose\n";
    e = error_of([&] { (void)read_blendshape_folder(model, 1.0); });
    EXPECT_NE(e.find(model + "/landmarks.txt:2"), std::string::npos) << e;
}

TEST(FaceLandmarks, IctFolderGivesIbug68) {
    const std::string ict = VSCAN_SHARED_DATA "/ict_facekit";
    if (!fs::exists(ict + "/vertex_indices.json")) GTEST_SKIP() << "no " << ict;
    const BlendshapeRig rig = read_blendshape_folder(ict, 0.01);
    ASSERT_EQ(rig.landmarks(), 68);
    EXPECT_EQ(rig.landmark_vertices[0], 1225);  // idx_to_landmark_verts in file order
    EXPECT_EQ(rig.rigid_landmarks, (std::vector<int>{0, 36, 39, 42, 45, 16, 28, 31, 35}));
    // iBUG 36 and 45 are the outer eye corners: the subject's right and left (model -x, +x).
    EXPECT_LT(rig.neutral[size_t(rig.landmark_vertices[36])].x(), -0.02f);
    EXPECT_GT(rig.neutral[size_t(rig.landmark_vertices[45])].x(), 0.02f);
}

TEST(FaceLandmarks, ReaderAcceptsAGoodFileAndNamesFileAndLineOfABadOne) {
    TempDir dir("face_landmarks_reader");
    const std::string path = dir.file("1.000000.txt");
    std::ofstream(path) << "# x y\n10.5 20.25\nnan nan\r\n\n-3 4e2\n";
    const Landmarks2D l = read_landmarks_file(path, 3);
    ASSERT_EQ(l.size(), 3u);
    EXPECT_EQ(l[0], Eigen::Vector2d(10.5, 20.25));
    EXPECT_TRUE(std::isnan(l[1].x()) && std::isnan(l[1].y()));
    EXPECT_EQ(l[2], Eigen::Vector2d(-3, 400));
    // Too few lines: the end of the file is named.
    std::string e = error_of([&] { (void)read_landmarks_file(path, 4); });
    EXPECT_NE(e.find(path + ":6:"), std::string::npos) << e;
    EXPECT_NE(e.find("3 landmark lines"), std::string::npos) << e;
    // Too many: the first extra line.
    e = error_of([&] { (void)read_landmarks_file(path, 2); });
    EXPECT_NE(e.find(path + ":5:"), std::string::npos) << e;
    // A bad number, a lone nan, an infinity, a missing value.
    for (const auto& [text, line] : std::vector<std::pair<std::string, int>>{
             {"1 2\n3 x4\n", 2}, {"1 2\nnan 4\n", 2}, {"inf 2\n3 4\n", 1}, {"1 2\n3\n", 2}}) {
        std::ofstream(path) << text;
        e = error_of([&] { (void)read_landmarks_file(path, 2); });
        EXPECT_NE(e.find(path + ":" + std::to_string(line) + ":"), std::string::npos) << e;
    }
    EXPECT_NE(error_of([&] {
                  (void)read_landmarks_file(dir.file("missing.txt"), 2);
              }).find("missing.txt"),
              std::string::npos);
}

TEST(FaceLandmarks, SynthFaceWritesTheTrueProjectionAtNoiseZero) {
    TempDir dir("face_landmarks_synth");
    const BlendshapeRig rig = default_face();
    FaceSynthConfig c;
    c.frames = 3;
    c.noise.enabled = false;
    c.landmark.noise_px = 0;
    write_face_sequence(dir.file("seq"), rig, c, false);
    ASSERT_TRUE(fs::exists(dir.file("seq/landmarks/README")));
    const auto states = synth_face_motion(rig, c);
    for (int n = 0; n < c.frames; ++n) {
        char stem[64];
        std::snprintf(stem, sizeof stem, "%.6f", c.start_time + n / c.fps);
        ASSERT_TRUE(fs::exists(dir.file("seq/depth/" + std::string(stem) + ".png"))) << stem;
        const Landmarks2D l =
            read_landmarks_file(dir.file("seq/landmarks/" + std::string(stem) + ".txt"), 31);
        // Landmark 26, the nose tip, by hand: the posed vertex through the pinhole.
        const FaceState& s = states[size_t(n)];
        const int v = rig.landmark_vertices[26];
        Eigen::Vector3d p = rig.neutral[size_t(v)].cast<double>();
        for (int k = 0; k < rig.expressions(); ++k)
            p += s.weights[k] * rig.deltas[size_t(k)][size_t(v)].cast<double>();
        const Eigen::Vector3d q = s.pose * p;
        EXPECT_NEAR(l[26].x(), c.K.fx * q.x() / q.z() + c.K.cx, 1e-3) << stem;
        EXPECT_NEAR(l[26].y(), c.K.fy * q.y() / q.z() + c.K.cy, 1e-3) << stem;
        // The others agree with project_landmarks, and most are seen.
        const Landmarks2D all = project_landmarks(
            rig, s, c.K, render_face(rig, s, c.K, exact(), 1).depth, c.landmark, 0);
        int seen = 0;
        for (int k = 0; k < 31; ++k) {
            if (std::isnan(all[size_t(k)].x())) {
                EXPECT_TRUE(std::isnan(l[size_t(k)].x())) << k;
                continue;
            }
            ++seen;
            EXPECT_NEAR((l[size_t(k)] - all[size_t(k)]).norm(), 0.0, 2e-3) << k;
        }
        EXPECT_GE(seen, 27) << stem;
    }
    // --no-landmarks: none written.
    c.landmarks = false;
    write_face_sequence(dir.file("seq2"), rig, c, false);
    EXPECT_FALSE(fs::exists(dir.file("seq2/landmarks")));
}

TEST(FaceLandmarks, HiddenAndOffImageLandmarksAreNaNAndNoiseIsSeeded) {
    const BlendshapeRig rig = default_face();
    const Intrinsics K = FaceSynthConfig().K;
    FaceState s;
    s.weights = Eigen::VectorXd::Zero(rig.expressions());
    LandmarkSynthConfig lc;
    // Turned 70 degrees to the subject's left: the far (right) outer eye corner (landmark 15)
    // and right mouth corner (17) are hidden behind the face; the near ones (3, 5) are seen.
    s.pose = head_pose(70 * kDeg);
    const FaceSynthFrame f = render_face(rig, s, K, exact(), 1, &lc);
    ASSERT_EQ(f.landmarks.size(), 31u);
    int hidden = 0;
    for (const auto& p : f.landmarks) hidden += std::isnan(p.x());
    std::printf("70 degrees yaw: %d of 31 landmarks hidden\n", hidden);
    EXPECT_GE(hidden, 4);
    EXPECT_TRUE(f.landmarks[3].allFinite());
    // Off the image (the head 80 cm to the side at 0.65 m): all NaN.
    s.pose = head_pose(0, 0, 0.65, Eigen::Vector3d(0.8, 0, 0));
    for (const auto& p : render_face(rig, s, K, exact(), 1, &lc).landmarks)
        EXPECT_TRUE(std::isnan(p.x()) && std::isnan(p.y()));
    // Noise: seeded (the same twice), about noise_px per axis.
    s.pose = head_pose(0);
    const Landmarks2D a = render_face(rig, s, K, exact(), 5, &lc).landmarks;
    const Landmarks2D b = render_face(rig, s, K, exact(), 5, &lc).landmarks;
    LandmarkSynthConfig none;
    none.noise_px = 0;
    const Landmarks2D t = render_face(rig, s, K, exact(), 5, &none).landmarks;
    double e2 = 0;
    int n = 0;
    for (size_t k = 0; k < a.size(); ++k) {
        if (!a[k].allFinite()) continue;
        EXPECT_EQ(a[k], b[k]);
        e2 += (a[k] - t[k]).squaredNorm();
        n += 2;
    }
    ASSERT_GT(n, 40);
    EXPECT_GT(std::sqrt(e2 / n), 0.8);
    EXPECT_LT(std::sqrt(e2 / n), 2.5);
}

TEST(FaceLandmarks, TrackerRefusesAWrongLandmarkCount) {
    const BlendshapeRig rig = default_face();
    FaceState s;
    s.pose = head_pose(0);
    s.weights = Eigen::VectorXd::Zero(rig.expressions());
    const Intrinsics K = FaceSynthConfig().K;
    const FaceSynthFrame f = render_face(rig, s, K, exact(), 1);
    FaceTracker tracker(rig);
    const Landmarks2D three(3, Eigen::Vector2d(320, 240));
    EXPECT_THROW((void)tracker.track(f.depth, K, std::nullopt, &three), std::invalid_argument);
    // All unseen: tracked from depth alone.
    const Landmarks2D unseen(31, Eigen::Vector2d::Constant(std::nan("")));
    const FaceFrameResult r = tracker.track(f.depth, K, std::nullopt, &unseen);
    EXPECT_TRUE(r.face_found);
    EXPECT_EQ(r.landmarks, 0);
}

/// Weight RMSE after 4 frames of one expression held (sensor noise seeded from `seed`), tracked
/// from depth alone (`landmark_px` < 0) or with landmarks of that noise.
double weight_rmse(const BlendshapeRig& rig, const FaceState& truth, int seed, double landmark_px) {
    FaceTracker tracker(rig);
    LandmarkSynthConfig lc;
    lc.noise_px = std::max(landmark_px, 0.0);
    const bool landmarks = landmark_px >= 0;
    FaceFrameResult r;
    for (int n = 0; n < 4; ++n) {
        const Intrinsics K = FaceSynthConfig().K;
        const FaceSynthFrame f =
            render_face(rig, truth, K, datasets::NoiseConfig(), uint64_t(seed + n), &lc);
        r = tracker.track(f.depth, K, std::nullopt, landmarks ? &f.landmarks : nullptr);
        EXPECT_TRUE(r.face_found);
        if (landmarks) {
            EXPECT_GE(r.landmarks, 28);
        } else {
            EXPECT_EQ(r.landmarks, 0);
        }
    }
    return std::sqrt((r.state.weights - truth.weights).squaredNorm() / rig.expressions());
}

TEST(FaceLandmarks, LandmarksRecoverAnExpressionDepthAloneDoesNot) {
    // A smile with the brows lowered. With the closest-pixel lookup, depth alone settled browDown
    // at 0.7-0.8 for its true 0.6 (and the smile low): weight RMSE 0.085 over these seeds, 0.049
    // with 0.5 px landmarks, 0.075 with 1.5 px. The sub-pixel lookup (the default) takes depth
    // alone to 0.048; 0.5 px landmarks still help (0.036), 1.5 px ones no longer do here (0.053).
    const BlendshapeRig rig = default_face();
    FaceState truth;
    truth.pose = head_pose(10 * kDeg, 5 * kDeg);
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.identity = Eigen::VectorXd::Zero(rig.identities());
    truth.weights[index_of(rig.names, "mouthSmile_L")] = 0.8;
    truth.weights[index_of(rig.names, "browDown")] = 0.6;
    double depth = 0, good = 0, noisy = 0;
    const std::vector<int> seeds = {11, 21, 31, 41, 51, 61};
    for (int seed : seeds) {
        const double d = weight_rmse(rig, truth, seed, -1), g = weight_rmse(rig, truth, seed, 0.5),
                     n = weight_rmse(rig, truth, seed, 1.5);
        std::printf(
            "seed %d: weight RMSE %.4f from depth, %.4f with 0.5 px landmarks, %.4f with "
            "1.5 px\n",
            seed, d, g, n);
        depth += d / double(seeds.size());
        good += g / double(seeds.size());
        noisy += n / double(seeds.size());
    }
    std::printf("mean: %.4f from depth, %.4f with 0.5 px landmarks, %.4f with 1.5 px\n", depth,
                good, noisy);
    // Measured: 0.048 from depth, 0.036 at 0.5 px, 0.053 at 1.5 px.
    EXPECT_LT(depth, 0.06);
    EXPECT_LT(good, 0.045);
    EXPECT_LT(good, 0.85 * depth);
    EXPECT_LT(noisy, 0.065);
}

}  // namespace
}  // namespace vscan::face
