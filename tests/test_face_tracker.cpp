// The face tracker on rendered frames with exact ground truth (the built-in face unless said):
// one frame's weights and head pose recovered, the head pose from exact and from noisy depth,
// a short noisy sequence (bounds, weight RMSE, face-area vertex error), frames without a face,
// identity calibration, and one frame of the ICT Face Model when ../shared/data is present.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "face_poses.hpp"
#include "trackers/face/face_model.hpp"
#include "trackers/face/face_tracker.hpp"
#include "trackers/face/synth_face.hpp"

namespace vscan::face {
namespace {

using test::head_pose;
using test::index_of;
using test::kDeg;

double translation_mm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return 1e3 * (a.translation() - b.translation()).norm();
}

double rotation_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return Eigen::AngleAxisd(a.linear() * b.linear().transpose()).angle() / kDeg;
}

/// Mean distance (mm) of the face-area vertices (all of them where the rig names none) between
/// two posed states.
double face_vertex_error_mm(const BlendshapeRig& rig, const FaceState& a, const FaceState& b) {
    const auto sa = rig.shape(a.weights, a.identity), sb = rig.shape(b.weights, b.identity);
    double sum = 0;
    size_t n = 0;
    auto add = [&](int v) {
        sum +=
            (a.pose * sa[size_t(v)].cast<double>() - b.pose * sb[size_t(v)].cast<double>()).norm();
        ++n;
    };
    if (rig.face_vertices.empty())
        for (int v = 0; v < int(rig.neutral.size()); ++v) add(v);
    else
        for (int v : rig.face_vertices) add(v);
    return 1e3 * sum / double(std::max<size_t>(n, 1));
}

datasets::NoiseConfig exact() {
    datasets::NoiseConfig n;
    n.enabled = false;
    return n;
}

const Intrinsics& camera() {
    static const Intrinsics K = FaceSynthConfig().K;
    return K;
}

// ---------------------------------------------------------------------------------------------
TEST(FaceTracker, RecoversWeightsAndPoseOfOneExactFrame) {
    const BlendshapeRig rig = default_face();
    FaceState truth;
    truth.pose = head_pose(15 * kDeg);
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.identity = Eigen::VectorXd::Zero(rig.identities());
    truth.weights[index_of(rig.names, "jawOpen")] = 0.6;
    truth.weights[index_of(rig.names, "mouthSmile_L")] = 0.4;
    truth.weights[index_of(rig.names, "eyeBlink_R")] = 0.7;
    const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
    // Priors off: the data alone decide, so the truth is the minimum. With the closest pixel
    // (the lookup the 0.02 was set for) and with the default sub-pixel lookup, which on
    // exact depth settles the blinks about 0.027 off (its interpolated depth across the lids'
    // crease; under noise it is the better one, SubpixelLookupFitsNoisyDepthCloser).
    for (const bool subpixel : {false, true}) {
        FaceTrackerConfig config;
        config.temporal_weight = 0;
        config.sparsity_weight = 0;
        config.subpixel_lookup = subpixel;
        FaceTracker tracker(rig, config);
        FaceFrameResult r;
        for (int n = 0; n < 3; ++n) {
            r = tracker.track(f.depth, camera());
            ASSERT_TRUE(r.face_found) << "frame " << n;
        }
        const double bound = subpixel ? 0.03 : 0.02;
        double worst = 0;
        for (int k = 0; k < rig.expressions(); ++k) {
            const double e = std::fabs(r.state.weights[k] - truth.weights[k]);
            worst = std::max(worst, e);
            EXPECT_LT(e, bound) << rig.names[size_t(k)] << ": " << r.state.weights[k] << ", truth "
                                << truth.weights[k] << ", sub-pixel " << subpixel;
        }
        const double t = translation_mm(r.state.pose, truth.pose),
                     a = rotation_deg(r.state.pose, truth.pose);
        EXPECT_LT(t, 0.5);
        EXPECT_LT(a, 0.2);
        EXPECT_LT(r.rmse_mm, 0.2);
        EXPECT_GT(r.matches, 500u);
        std::printf(
            "one exact frame, %s: worst weight error %.4f, pose %.3f mm / %.3f deg, RMSE %.3f "
            "mm\n",
            subpixel ? "sub-pixel lookup" : "closest pixel", worst, t, a, r.rmse_mm);
    }
}

TEST(FaceTracker, RigidPoseOfANeutralFace) {
    const BlendshapeRig rig = default_face();
    FaceState truth;
    truth.pose = head_pose(-12 * kDeg, 8 * kDeg, 0.7, Eigen::Vector3d(0.02, -0.01, 0));
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.identity = Eigen::VectorXd::Zero(rig.identities());
    // Exact depth: within 0.1 mm. The weights stay near 0: within 0.03 with the closest pixel,
    // 0.04 with the default sub-pixel lookup (the blinks, as in the test above).
    for (const bool subpixel : {false, true}) {
        const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
        FaceTrackerConfig config;
        config.subpixel_lookup = subpixel;
        FaceTracker tracker(rig, config);
        const FaceFrameResult r = tracker.track(f.depth, camera());
        ASSERT_TRUE(r.face_found);
        const double t = translation_mm(r.state.pose, truth.pose),
                     a = rotation_deg(r.state.pose, truth.pose);
        EXPECT_LT(t, 0.1);
        EXPECT_LT(a, 0.05);
        EXPECT_LT(r.state.weights.maxCoeff(), subpixel ? 0.04 : 0.03)
            << r.state.weights.transpose();
        std::printf("neutral, exact depth, %s: pose %.4f mm / %.4f deg, max weight %.4f\n",
                    subpixel ? "sub-pixel lookup" : "closest pixel", t, a,
                    r.state.weights.maxCoeff());
    }
    // The rigid step alone (no joint iterations): within 0.1 mm too.
    {
        const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
        FaceTrackerConfig config;
        config.full_iterations = 0;
        FaceTracker tracker(rig, config);
        const FaceFrameResult r = tracker.track(f.depth, camera());
        const double t = translation_mm(r.state.pose, truth.pose),
                     a = rotation_deg(r.state.pose, truth.pose);
        EXPECT_LT(t, 0.1);
        EXPECT_LT(a, 0.05);
        EXPECT_EQ(r.state.weights, truth.weights);
        std::printf("neutral, exact depth, rigid step alone: pose %.4f mm / %.4f deg\n", t, a);
    }
    // Sensor noise (seeded): within 1 mm and 0.5 degrees.
    {
        const FaceSynthFrame f = render_face(rig, truth, camera(), datasets::NoiseConfig(), 7);
        FaceTracker tracker(rig);
        const FaceFrameResult r = tracker.track(f.depth, camera());
        ASSERT_TRUE(r.face_found);
        const double t = translation_mm(r.state.pose, truth.pose),
                     a = rotation_deg(r.state.pose, truth.pose);
        EXPECT_LT(t, 1.0);
        EXPECT_LT(a, 0.5);
        std::printf("neutral, sensor noise: pose %.3f mm / %.3f deg, max weight %.3f\n", t, a,
                    r.state.weights.maxCoeff());
    }
}

TEST(FaceTracker, NoisySequenceKeepsBoundsAndAccuracy) {
    const BlendshapeRig rig = default_face();
    FaceSynthConfig c;
    c.frames = 30;
    const auto truth = synth_face_motion(rig, c);
    ASSERT_EQ(truth.size(), 30u);
    FaceTracker tracker(rig);
    double w_sum = 0, v_sum = 0, t_sum = 0, a_sum = 0, worst_v = 0;
    for (int n = 0; n < c.frames; ++n) {
        const FaceState& g = truth[size_t(n)];
        const FaceSynthFrame f = render_face(rig, g, c.K, c.noise, datasets::frame_seed(c.seed, n));
        const FaceFrameResult r = tracker.track(f.depth, c.K);
        ASSERT_TRUE(r.face_found) << "frame " << n;
        ASSERT_EQ(r.state.weights.size(), rig.expressions());
        for (int k = 0; k < rig.expressions(); ++k) {
            EXPECT_GE(r.state.weights[k], 0.0) << "frame " << n << " " << rig.names[size_t(k)];
            EXPECT_LE(r.state.weights[k], 1.0) << "frame " << n << " " << rig.names[size_t(k)];
        }
        w_sum += std::sqrt((r.state.weights - g.weights).squaredNorm() / rig.expressions());
        const double v = face_vertex_error_mm(rig, r.state, g);
        v_sum += v;
        worst_v = std::max(worst_v, v);
        t_sum += translation_mm(r.state.pose, g.pose);
        a_sum += rotation_deg(r.state.pose, g.pose);
    }
    const double n = c.frames;
    std::printf(
        "30 noisy frames: mean weight RMSE %.4f, face vertex error %.3f mm (worst %.3f), pose "
        "%.3f mm / %.3f deg, %d re-initialisations\n",
        w_sum / n, v_sum / n, worst_v, t_sum / n, a_sum / n, tracker.reinitialisations());
    EXPECT_LT(w_sum / n, 0.12);
    EXPECT_LT(v_sum / n, 1.2);
}

/// Mean weight RMSE and face vertex error (mm) of the built-in face tracked over `frames` noisy
/// frames of seed 1 with colour, under `config`; `photometric` counts the frames the colour
/// term was in.
std::pair<double, double> track_with_colour(const FaceTrackerConfig& config, int frames,
                                            int* photometric = nullptr) {
    const BlendshapeRig rig = default_face();
    FaceSynthConfig c;
    c.frames = frames;
    const auto truth = synth_face_motion(rig, c);
    FaceTracker tracker(rig, config);
    double w = 0, v = 0;
    for (int n = 0; n < frames; ++n) {
        const FaceSynthFrame f =
            render_face(rig, truth[size_t(n)], c.K, c.noise, datasets::frame_seed(c.seed, n),
                        nullptr, c.appearance);
        const FaceFrameResult r = tracker.track(f.depth, c.K, std::nullopt, nullptr, &f.color);
        EXPECT_TRUE(r.face_found) << "frame " << n;
        if (photometric && r.photometric > 0) ++*photometric;
        if (n == 0) {
            EXPECT_EQ(r.photometric, 0) << "no previous frame to see the texture in";
        }
        for (int k = 0; k < rig.expressions(); ++k) {
            EXPECT_GE(r.state.weights[k], 0.0);
            EXPECT_LE(r.state.weights[k], 1.0);
        }
        w += std::sqrt((r.state.weights - truth[size_t(n)].weights).squaredNorm() /
                       rig.expressions());
        v += face_vertex_error_mm(rig, r.state, truth[size_t(n)]);
    }
    return {w / frames, v / frames};
}

TEST(FaceTracker, ColourTermTracksTheTextureAndAlternationRuns) {
    // 10 noisy frames with the synthetic skin texture, depth and colour only (no landmarks).
    FaceTrackerConfig off;
    off.photometric_weight = 0;
    FaceTrackerConfig on = off;
    on.photometric_weight = 1;
    int used = 0;
    const auto a = track_with_colour(off, 10), b = track_with_colour(on, 10, &used);
    std::printf("weight RMSE %.4f -> %.4f, face vertex error %.3f -> %.3f mm with colour\n",
                a.first, b.first, a.second, b.second);
    EXPECT_EQ(used, 9) << "the colour term is in every frame after the first";
    EXPECT_LT(b.second, a.second) << "colour brings the face vertices closer";
    EXPECT_LT(b.first, 0.12);
    // Alternating pose and weights tracks too (measured against the joint solve in
    // docs/FACE.md).
    FaceTrackerConfig alt = off;
    alt.alternate_rounds = 3;
    const auto c = track_with_colour(alt, 4);
    EXPECT_LT(c.first, 0.15);
    EXPECT_LT(c.second, 1.5);
}

TEST(FaceTracker, NoFaceThenFoundAgain) {
    const BlendshapeRig rig = default_face();
    FaceState truth;
    truth.pose = head_pose(5 * kDeg);
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.weights[index_of(rig.names, "jawOpen")] = 0.3;
    const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
    FaceTracker tracker(rig);
    const DepthImage empty(camera().width, camera().height, 0.0f);
    // Before any face, and after one: not found, and the last state is kept.
    EXPECT_FALSE(tracker.track(empty, camera()).face_found);
    ASSERT_TRUE(tracker.track(f.depth, camera()).face_found);
    const FaceFrameResult lost = tracker.track(empty, camera());
    EXPECT_FALSE(lost.face_found);
    EXPECT_EQ(lost.matches, 0u);
    const FaceFrameResult again = tracker.track(f.depth, camera());
    ASSERT_TRUE(again.face_found);
    EXPECT_LT(translation_mm(again.state.pose, truth.pose), 1.0);
    EXPECT_LT(rotation_deg(again.state.pose, truth.pose), 0.5);
    EXPECT_NEAR(again.state.weights[index_of(rig.names, "jawOpen")], 0.3, 0.05);
    // A region of interest that holds no face is no face either.
    EXPECT_FALSE(tracker.track(f.depth, camera(), Eigen::Vector4i(0, 0, 40, 40)).face_found);
}

/// A person of identity (wide 1.0, nose -0.8) along the built-in motion, exact depth.
FaceSynthConfig calibration_sequence(const BlendshapeRig& rig) {
    FaceSynthConfig c;
    c.frames = 14;
    c.seed = 3;
    c.noise.enabled = false;
    c.identity = Eigen::VectorXd::Zero(rig.identities());
    c.identity[index_of(rig.identity_names, "wide")] = 1.0;
    c.identity[index_of(rig.identity_names, "nose")] = -0.8;
    return c;
}

TEST(FaceTracker, IdentityCalibration) {
    const BlendshapeRig rig = default_face();
    const FaceSynthConfig c = calibration_sequence(rig);
    const auto truth = synth_face_motion(rig, c);
    FaceTracker tracker(rig);
    tracker.set_calibrating(true);
    Eigen::VectorXd held;
    for (int n = 0; n < c.frames; ++n) {
        if (n == 10) tracker.set_calibrating(false);
        const FaceSynthFrame f =
            render_face(rig, truth[size_t(n)], c.K, c.noise, datasets::frame_seed(c.seed, n));
        const FaceFrameResult r = tracker.track(f.depth, c.K);
        ASSERT_TRUE(r.face_found) << "frame " << n;
        ASSERT_EQ(r.state.identity.size(), rig.identities());
        if (n < 10) continue;
        // Held after calibration: the same on every later frame, near the truth.
        if (held.size()) {
            EXPECT_EQ(r.state.identity, held) << "frame " << n;
        }
        held = r.state.identity;
        for (int j = 0; j < rig.identities(); ++j)
            EXPECT_NEAR(r.state.identity[j], c.identity[j], 0.15)
                << "frame " << n << " " << rig.identity_names[size_t(j)];
    }
    ASSERT_EQ(held.size(), 2);
    std::printf(
        "calibrated identity (exact depth): wide %.3f (truth 1.0), nose %.3f (truth -0.8)\n",
        held[0], held[1]);
}

TEST(FaceTracker, CalibrationHoldsTheMeanOfTheFittedFrames) {
    // The identity is fitted on the calibrating frames after the first (the first frame locks
    // the pose with the identity held); switching calibration off holds the mean of the fitted
    // identities, not one pulled towards the first frame's unfitted start. Here over all the
    // fitted frames (calibration_skip 0; the default leaves out the first half of them).
    const BlendshapeRig rig = default_face();
    const FaceSynthConfig c = calibration_sequence(rig);
    const auto truth = synth_face_motion(rig, c);
    FaceTrackerConfig config;
    config.calibration_skip = 0;
    FaceTracker tracker(rig, config);
    tracker.set_calibrating(true);
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(rig.identities());
    int fitted = 0;
    for (int n = 0; n < 10; ++n) {
        const FaceSynthFrame f =
            render_face(rig, truth[size_t(n)], c.K, c.noise, datasets::frame_seed(c.seed, n));
        const FaceFrameResult r = tracker.track(f.depth, c.K);
        ASSERT_TRUE(r.face_found) << "frame " << n;
        ASSERT_FALSE(r.reinitialised) << "frame " << n;
        if (n == 0) {
            EXPECT_EQ(r.state.identity, Eigen::VectorXd::Zero(rig.identities()))
                << "the first frame holds the identity";
            continue;
        }
        // Fitted: near the truth on each frame.
        EXPECT_LT((r.state.identity - c.identity).lpNorm<Eigen::Infinity>(), 0.1)
            << "frame " << n << ": " << r.state.identity.transpose();
        sum += r.state.identity;
        ++fitted;
    }
    const Eigen::VectorXd mean = sum / fitted;
    tracker.set_calibrating(false);
    const FaceSynthFrame f =
        render_face(rig, truth[10], c.K, c.noise, datasets::frame_seed(c.seed, 10));
    const FaceFrameResult r = tracker.track(f.depth, c.K);
    ASSERT_TRUE(r.face_found);
    std::printf("held identity %.4f %.4f, mean of the %d fitted frames %.4f %.4f\n",
                r.state.identity[0], r.state.identity[1], fitted, mean[0], mean[1]);
    EXPECT_LT((r.state.identity - mean).lpNorm<Eigen::Infinity>(), 1e-9)
        << "held " << r.state.identity.transpose() << ", mean of the fitted frames "
        << mean.transpose();
    EXPECT_LT((r.state.identity - c.identity).lpNorm<Eigen::Infinity>(), 0.05);
}

TEST(FaceTracker, CalibrationRecoversThePersonsScale) {
    // A person 8 % larger (and another 8 % smaller) than the model, of neutral identity, with
    // Kinect noise and 2D landmarks: calibration on 10 frames recovers the scale within 1 %
    // (measured 0.54 % and 0.10 %), and then holds it.
    const BlendshapeRig rig = default_face();
    for (double scale : {1.08, 0.92}) {
        FaceSynthConfig c;
        c.frames = 11;
        c.seed = 1;
        c.scale = scale;
        const auto truth = synth_face_motion(rig, c);
        FaceTracker tracker(rig);
        tracker.set_calibrating(true);
        for (int n = 0; n < c.frames; ++n) {
            if (n == 10) tracker.set_calibrating(false);
            // With synth-face's 2D landmarks (1.5 px noise), as vscan face tracks by default.
            const FaceSynthFrame f = render_face(rig, truth[size_t(n)], c.K, c.noise,
                                                 datasets::frame_seed(c.seed, n), &c.landmark);
            const FaceFrameResult r = tracker.track(f.depth, c.K, std::nullopt, &f.landmarks);
            ASSERT_TRUE(r.face_found) << "frame " << n;
            if (n == 0) {
                EXPECT_EQ(r.state.scale, 1.0) << "the first frame holds the scale";
            }
            if (n >= 10) {
                EXPECT_EQ(r.state.scale, tracker.scale()) << "held, frame " << n;
            }
        }
        std::printf("scale %.3f: calibrated %.4f\n", scale, tracker.scale());
        EXPECT_NEAR(tracker.scale(), scale, 0.01 * scale);
    }
    // Without calibrate_scale the scale stays 1.
    FaceSynthConfig c;
    c.frames = 3;
    c.scale = 1.08;
    FaceTrackerConfig config;
    config.calibrate_scale = false;
    FaceTracker tracker(rig, config);
    tracker.set_calibrating(true);
    for (const auto& s : synth_face_motion(rig, c))
        EXPECT_EQ(tracker.track(render_face(rig, s, c.K, c.noise, 1).depth, c.K).state.scale, 1.0);
}

// ---------------------------------------------------------------------------------------------
TEST(FaceTracker, SubpixelLookupFitsNoisyDepthCloser) {
    // One expression held over 10 frames of fresh sensor noise. The nearest of the 3x3 pixels
    // around a model point's projection is, under noise, the one whose noise happens to bring
    // it closest: the residuals shrink towards 0 and the fit follows the noise. The depth
    // interpolated at the sub-pixel projection is not chosen by its noise.
    const BlendshapeRig rig = default_face();
    FaceState truth;
    truth.pose = head_pose(10 * kDeg);
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.identity = Eigen::VectorXd::Zero(rig.identities());
    truth.weights[index_of(rig.names, "jawOpen")] = 0.4;
    truth.weights[index_of(rig.names, "mouthSmile_R")] = 0.5;
    truth.weights[index_of(rig.names, "browUp_L")] = 0.6;
    const datasets::NoiseConfig noise;
    auto fit = [&](bool subpixel) {
        FaceTrackerConfig config;
        config.subpixel_lookup = subpixel;
        FaceTracker tracker(rig, config);
        double w = 0, v = 0;
        for (int n = 0; n < 10; ++n) {
            const FaceSynthFrame f = render_face(rig, truth, camera(), noise, uint64_t(100 + n));
            const FaceFrameResult r = tracker.track(f.depth, camera());
            EXPECT_TRUE(r.face_found);
            if (n < 2) continue;
            w += std::sqrt((r.state.weights - truth.weights).squaredNorm() / rig.expressions());
            v += face_vertex_error_mm(rig, r.state, truth);
        }
        return std::pair<double, double>{w / 8, v / 8};
    };
    const auto a = fit(false), b = fit(true);
    std::printf(
        "noisy frames of one expression: weight RMSE %.4f -> %.4f, face vertex error %.3f -> "
        "%.3f mm (nearest pixel -> sub-pixel)\n",
        a.first, b.first, a.second, b.second);
    EXPECT_LT(b.first, a.first);
    EXPECT_LT(b.second, a.second);
    EXPECT_LT(b.first, 0.06);
}

TEST(FaceTracker, VelocityPriorFollowsARampWithoutLag) {
    // A smile rising steadily (0.05 a frame) on exact depth: the temporal prior about the last
    // weights holds each frame back, the prior about the last weights plus their velocity does
    // not.
    const BlendshapeRig rig = default_face();
    const int smile = index_of(rig.names, "mouthSmile_L");
    auto lag = [&](double velocity) {
        FaceTrackerConfig config;
        config.temporal_weight = 10;  // heavy, so that the lag is well above the fit's noise
        config.temporal_velocity = velocity;
        FaceTracker tracker(rig, config);
        double sum = 0;
        for (int n = 0; n < 14; ++n) {
            FaceState truth;
            truth.pose = head_pose(5 * kDeg);
            truth.weights = Eigen::VectorXd::Zero(rig.expressions());
            truth.identity = Eigen::VectorXd::Zero(rig.identities());
            truth.weights[smile] = 0.05 * n;
            const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
            const FaceFrameResult r = tracker.track(f.depth, camera());
            EXPECT_TRUE(r.face_found);
            if (n >= 6) sum += truth.weights[smile] - r.state.weights[smile];
        }
        return sum / 8;
    };
    const double held = lag(0), predicted = lag(1);
    std::printf(
        "smile ramp, mean lag of the weight: %.4f about the last weights, %.4f with "
        "their velocity\n",
        held, predicted);
    EXPECT_GT(held, 0.01);
    EXPECT_LT(std::fabs(predicted), 0.5 * held);
}

TEST(FaceTracker, IctFaceOneFrame) {
    const std::string dir = std::string(VSCAN_SHARED_DATA) + "/ict_facekit";
    if (!std::filesystem::exists(dir + "/generic_neutral_mesh.obj"))
        GTEST_SKIP() << dir << " is not present";
    const BlendshapeRig rig = read_blendshape_folder(dir, 0.01);
    const int jaw = index_of(rig.names, "jawOpen"), smile = index_of(rig.names, "mouthSmile_L");
    ASSERT_GE(jaw, 0);
    ASSERT_GE(smile, 0);
    FaceState truth;
    truth.pose = head_pose(10 * kDeg);
    truth.weights = Eigen::VectorXd::Zero(rig.expressions());
    truth.identity = Eigen::VectorXd::Zero(rig.identities());
    truth.weights[jaw] = 0.5;
    truth.weights[smile] = 0.5;
    const FaceSynthFrame f = render_face(rig, truth, camera(), exact(), 1);
    FaceTracker tracker(rig);
    FaceFrameResult r;
    for (int n = 0; n < 3; ++n) {
        r = tracker.track(f.depth, camera());
        ASSERT_TRUE(r.face_found) << "frame " << n;
    }
    const double t = translation_mm(r.state.pose, truth.pose),
                 a = rotation_deg(r.state.pose, truth.pose);
    std::printf(
        "ICT, exact depth, frame 3: jawOpen %.3f (truth 0.5), mouthSmile_L %.3f (truth 0.5), "
        "pose %.3f mm / %.3f deg, face vertex error %.3f mm, RMSE %.3f mm\n",
        r.state.weights[jaw], r.state.weights[smile], t, a,
        face_vertex_error_mm(rig, r.state, truth), r.rmse_mm);
    EXPECT_NEAR(r.state.weights[jaw], 0.5, 0.1);
    EXPECT_LT(t, 1.0);
}

}  // namespace
}  // namespace vscan::face
