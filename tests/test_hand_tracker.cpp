// The hand tracker on rendered frames with exact ground truth: the collision term separating
// interpenetrating fingers, one frame fitted from a perturbed truth, a short sequence tracked,
// re-initialisation after a jump, frames without a hand, scale calibration and the mask-free
// segmentation.
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "icp/se3.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "random_draws.hpp"
#include "short_run.hpp"
#include "term_checks.hpp"
#include "trackers/hand/hand_terms.hpp"
#include "trackers/hand/synth_hand.hpp"
#include "trackers/hand/tracker.hpp"

namespace vscan::hand {
namespace {

using test_util::draw3;

/// Mean distance of the joints (metres).
double joint_error(const HandGeometry& g, const HandPose& a, const HandPose& b) {
    const auto ja = joint_positions(g, a), jb = joint_positions(g, b);
    double sum = 0;
    for (size_t j = 0; j < ja.size(); ++j) sum += (ja[j] - jb[j]).norm();
    return sum / double(ja.size());
}

/// Frame k of the built-in motion, rendered with its sequence's noise seed.
HandSynthFrame motion_frame(const HandGeometry& g, const HandSynthConfig& c,
                            const std::vector<HandPose>& poses, int k) {
    return render_hand(g, poses[size_t(k)], c.K, c.noise, datasets::frame_seed(c.seed, k));
}

size_t count(const Image<uint8_t>& m) {
    size_t n = 0;
    for (uint8_t v : m.data) n += v ? 1 : 0;
    return n;
}

/// Whether the mask touches the image border (a hand partly out of view).
bool touches_border(const Image<uint8_t>& m) {
    for (int u = 0; u < m.width; ++u)
        if (m(u, 0) || m(u, m.height - 1)) return true;
    for (int v = 0; v < m.height; ++v)
        if (m(0, v) || m(m.width - 1, v)) return true;
    return false;
}

// ---------------------------------------------------------------------------------------------
HandPose colliding_pose() {
    HandPose p;
    p.t = Eigen::Vector3d(0, 0, 0.5);
    p.angles.setConstant(-0.1);
    p.angles[4 * int(Finger::Index)] = 0.6;    // index towards the pinky side
    p.angles[4 * int(Finger::Middle)] = -0.3;  // middle towards the thumb side
    return p;
}

TEST(HandCollision, RestPoseHasNoPenetrationAndAbductedFingersDo) {
    HandModel model(default_hand());
    HandPose open;
    open.t = Eigen::Vector3d(0, 0, 0.5);
    model.set_pose(open);
    EXPECT_LT(CollisionTerm::max_penetration(model), 0.0);
    model.set_pose(colliding_pose());
    EXPECT_GT(CollisionTerm::max_penetration(model), 0.002);
}

TEST(HandCollision, GradientMatchesFiniteDifferences) {
    HandModel model(default_hand());
    model.set_pose(colliding_pose());
    CollisionTerm term(1.0);
    test_util::expect_gradient_matches(model, term, 1e-6, 1e-5);
}

TEST(HandCollision, MinimisingPushesFingersApart) {
    HandModel model(default_hand());
    const HandPose start = colliding_pose();
    model.set_pose(start);
    const double before = CollisionTerm::max_penetration(model);
    ASSERT_GT(before, 0.002);
    CollisionTerm collision(1.0);
    icp::DampingTerm damping(1e-7);
    icp::SolverConfig sc;
    sc.max_iterations = 50;
    const auto report = icp::minimise(model, {&collision, &damping}, sc);
    const double after = CollisionTerm::max_penetration(model);
    EXPECT_LE(after, 0.0005) << "before " << before * 1e3 << " mm, after " << after * 1e3 << " mm, "
                             << report.iterations << " iterations";
    // The fingers were separated by the abductions (not by flexing them out of each other's
    // way), and every angle is within its limits.
    const auto& a = model.pose().angles;
    EXPECT_LT(a[4 * int(Finger::Index)], start.angles[4 * int(Finger::Index)]);
    EXPECT_GT(a[4 * int(Finger::Middle)], start.angles[4 * int(Finger::Middle)]);
    const HandGeometry& g = model.geometry();
    EXPECT_TRUE((a.array() >= g.lower.array() - 1e-12).all());
    EXPECT_TRUE((a.array() <= g.upper.array() + 1e-12).all());
}

// ---------------------------------------------------------------------------------------------
TEST(HandTracker, FitsOneFrameFromPerturbedTruth) {
    const HandGeometry g = default_hand();
    const HandSynthConfig c;
    const auto poses = synth_hand_motion(g, c);
    ASSERT_EQ(poses.size(), size_t(c.frames));
    const HandPose truth = poses[30];
    const HandSynthFrame f = render_hand(g, truth, c.K, c.noise, 77);
    ASSERT_GT(count(f.mask), 2000u);
    ASSERT_FALSE(touches_border(f.mask));

    std::mt19937 rng(4);
    std::uniform_real_distribution<double> sym(-1.0, 1.0);
    std::bernoulli_distribution coin(0.5);
    HandTracker tracker(g);
    double worst = 0, sum = 0, start_sum = 0;
    const int trials = 3;
    for (int trial = 0; trial < trials; ++trial) {
        HandPose start = truth;
        for (int i = 0; i < kAngles; ++i) start.angles[i] += coin(rng) ? 0.15 : -0.15;
        start.angles = start.angles.cwiseMax(g.lower).cwiseMin(g.upper);
        const Eigen::Vector3d axis = draw3<Eigen::Vector3d>([&] { return sym(rng); }).normalized();
        start.R = Eigen::AngleAxisd(0.1, axis).matrix() * truth.R;
        start.t += 0.01 * draw3<Eigen::Vector3d>([&] { return sym(rng); }).normalized();
        const double e0 = joint_error(g, start, truth);
        const HandFrameResult r = tracker.fit(f.depth, c.K, &f.mask, start, false);
        ASSERT_TRUE(r.hand_found);
        EXPECT_GT(r.points, 300u);
        EXPECT_GT(r.iterations, 0);
        const double e = joint_error(g, r.pose, truth);
        EXPECT_LT(e, 0.002) << "trial " << trial << ": from " << e0 * 1e3 << " mm to " << e * 1e3
                            << " mm, E3D " << r.e3d_mm << " mm, E2D " << r.e2d_px << " px";
        EXPECT_LT(r.e3d_mm, 2.5) << "trial " << trial;
        worst = std::max(worst, e);
        sum += e;
        start_sum += e0;
    }
    RecordProperty("mean_start_joint_error_mm", std::to_string(1e3 * start_sum / trials));
    RecordProperty("mean_joint_error_mm", std::to_string(1e3 * sum / trials));
    std::printf("fit from perturbed truth: start %.2f mm -> mean %.2f mm, worst %.2f mm\n",
                1e3 * start_sum / trials, 1e3 * sum / trials, 1e3 * worst);
}

TEST(HandTracker, TracksShortSyntheticSequence) {
    const HandGeometry g = default_hand();
    HandSynthConfig c;
    c.frames = test_util::short_run() ? 20 : 40;  // the sanitizer run's short form
    const auto poses = synth_hand_motion(g, c);
    HandTracker tracker(g);
    double sum = 0, worst = 0, e3d = 0;
    int worst_frame = -1;
    for (int k = 0; k < c.frames; ++k) {
        const HandSynthFrame f = motion_frame(g, c, poses, k);
        const HandFrameResult r = tracker.track(f.depth, c.K, &f.mask);
        ASSERT_TRUE(r.hand_found) << k;
        const double e = joint_error(g, r.pose, poses[size_t(k)]);
        sum += e;
        e3d += r.e3d_mm;
        if (e > worst) worst = e, worst_frame = k;
    }
    const double mean = sum / c.frames;
    std::printf(
        "%d frames: mean joint error %.2f mm, worst %.2f mm (frame %d), E3D %.2f mm, %d "
        "re-initialisations\n",
        c.frames, 1e3 * mean, 1e3 * worst, worst_frame, e3d / c.frames,
        tracker.reinitialisations());
    EXPECT_LT(mean, 0.005);
    EXPECT_LT(e3d / c.frames, 2.5);
    EXPECT_LT(worst, 0.015) << "frame " << worst_frame;
}

/// The pose turned by `angle` about the camera's optical axis through `pivot`, then moved.
HandPose turned(const HandPose& p, double angle, const Eigen::Vector3d& pivot,
                const Eigen::Vector3d& move) {
    const Eigen::Matrix3d Q = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitZ()).matrix();
    HandPose q = p;
    q.R = Q * p.R;
    q.t = pivot + Q * (p.t - pivot) + move;
    return q;
}

TEST(HandTracker, RecoversAfterJump) {
    const HandGeometry g = default_hand();
    HandSynthConfig c;
    c.frames = 10;
    const auto poses = synth_hand_motion(g, c);
    HandTracker tracker(g);
    for (int k = 0; k < 5; ++k) {
        const HandSynthFrame f = motion_frame(g, c, poses, k);
        const HandFrameResult r = tracker.track(f.depth, c.K, &f.mask);
        ASSERT_TRUE(r.hand_found);
        // The first frame starts from canonical poses; the sequence test's bound holds.
        EXPECT_LT(joint_error(g, r.pose, poses[size_t(k)]), 0.015) << k;
    }
    const int before = tracker.reinitialisations();
    // From frame 5 on the hand is turned by 90 degrees about the optical axis (through the
    // middle of the palm) and moved 5 cm sideways.
    std::vector<double> errors;
    bool reinit_first = false;
    for (int k = 5; k < 10; ++k) {
        const HandPose& p = poses[size_t(k)];
        const Eigen::Vector3d pivot = p.t + p.R * Eigen::Vector3d(0, 0.05, 0);
        const HandPose truth = turned(p, M_PI / 2, pivot, Eigen::Vector3d(0.05, 0, 0));
        const HandSynthFrame f =
            render_hand(g, truth, c.K, c.noise, datasets::frame_seed(c.seed, k));
        ASSERT_FALSE(touches_border(f.mask)) << "the turned hand left the image";
        const HandFrameResult r = tracker.track(f.depth, c.K, &f.mask);
        ASSERT_TRUE(r.hand_found);
        if (k == 5) {
            reinit_first = r.reinitialised;
            // The global pose is found again at once: the wrist and the hand's orientation.
            EXPECT_LT((r.pose.t - truth.t).norm(), 0.003);
            EXPECT_LT(Eigen::AngleAxisd(r.pose.R * truth.R.transpose()).angle(), 0.05);
        }
        errors.push_back(joint_error(g, r.pose, truth));
        std::printf("after the jump, frame %d: joint error %.2f mm, E3D %.2f mm, E2D %.2f px%s\n",
                    k, 1e3 * errors.back(), r.e3d_mm, r.e2d_px,
                    r.reinitialised ? ", re-initialised" : "");
    }
    const int reinits = tracker.reinitialisations() - before;
    std::printf("re-initialisations after the jump: %d (first frame: %s)\n", reinits,
                reinit_first ? "yes" : "no");
    // Either failure detection caught the jump or the first fit converged anyway.
    EXPECT_TRUE(reinits >= 1 || errors[0] < 0.005) << errors[0] * 1e3 << " mm";
    // Recovered as well as a cold start does on these frames: from one view the first and
    // second flexion of a finger trade off (measured 4-6 mm in the first frames of the
    // sequence, 2 mm once temporal smoothing has had ~20 frames). Lost would be tens of mm.
    for (size_t i = 0; i < errors.size(); ++i)
        EXPECT_LT(errors[i], 0.006) << "frame " << 5 + i << " after the jump";
}

TEST(HandTracker, NoHandAndBadMask) {
    const Intrinsics K = default_hand_intrinsics();
    HandTracker tracker(default_hand());
    const DepthImage empty(K.width, K.height, 0.0f);
    HandFrameResult r = tracker.track(empty, K);
    EXPECT_FALSE(r.hand_found);
    EXPECT_EQ(r.points, 0u);
    const Image<uint8_t> all(K.width, K.height, 255);
    r = tracker.track(empty, K, &all);
    EXPECT_FALSE(r.hand_found);
    EXPECT_TRUE(trackers::segment_nearest_blob(empty, nullptr).empty());
    // A far wall alone is no hand either (nothing within the depth range).
    const DepthImage far(K.width, K.height, 3.0f);
    EXPECT_FALSE(tracker.track(far, K).hand_found);

    const HandGeometry g = default_hand();
    const auto poses = synth_hand_motion(g, HandSynthConfig{});
    const HandSynthFrame f = render_hand(g, poses[0], K, HandSynthConfig::hand_noise(), 3);
    const Image<uint8_t> small(K.width / 2, K.height, 255);
    EXPECT_THROW((void)tracker.track(f.depth, K, &small), std::invalid_argument);
    EXPECT_THROW((void)tracker.fit(f.depth, K, &small, poses[0], false), std::invalid_argument);
    EXPECT_THROW((void)trackers::segment_nearest_blob(f.depth, &small), std::invalid_argument);
    // An empty mask on a frame with a hand: no hand.
    const Image<uint8_t> none(K.width, K.height, 0);
    EXPECT_FALSE(tracker.track(f.depth, K, &none).hand_found);
}

TEST(HandTracker, CalibratesScale) {
    const double truth_scale = 1.1;
    const HandGeometry big = default_hand().scaled(truth_scale);
    HandSynthConfig c;
    c.frames = 24;
    const auto poses = synth_hand_motion(big, c);
    std::vector<HandSynthFrame> frames;
    for (int k = 0; k < c.frames; k += 3) frames.push_back(motion_frame(big, c, poses, k));
    ASSERT_EQ(frames.size(), 8u);
    HandTracker tracker(default_hand());
    std::vector<HandPose> tracked;
    std::vector<const DepthImage*> depths;
    std::vector<const Image<uint8_t>*> masks;
    for (const auto& f : frames) {
        const HandFrameResult r = tracker.track(f.depth, c.K, &f.mask);
        ASSERT_TRUE(r.hand_found);
        tracked.push_back(r.pose);
        depths.push_back(&f.depth);
        masks.push_back(&f.mask);
    }
    const double s = calibrate_scale(tracker, depths, masks, tracked, c.K);
    std::printf("calibrated scale %.4f (truth %.2f)\n", s, truth_scale);
    EXPECT_NEAR(s, truth_scale, 0.03);
    EXPECT_DOUBLE_EQ(tracker.scale(), s);
    std::vector<HandPose> none;
    EXPECT_THROW((void)calibrate_scale(tracker, depths, masks, none, c.K), std::invalid_argument);
}

TEST(HandSegment, NearestBlobWithoutMask) {
    const HandGeometry g = default_hand();
    const HandSynthConfig c;
    const auto poses = synth_hand_motion(g, c);
    for (int k : {0, 45}) {
        HandSynthFrame f = render_hand(g, poses[size_t(k)], c.K, c.noise, 9 + uint64_t(k));
        // A wall 1.2 m away behind the hand.
        for (float& z : f.depth.data)
            if (!(z > 0)) z = 1.2f;
        const Image<uint8_t> seg = trackers::segment_nearest_blob(f.depth, nullptr);
        ASSERT_EQ(seg.width, f.mask.width);
        ASSERT_EQ(seg.height, f.mask.height);
        size_t both = 0, either = 0;
        for (size_t i = 0; i < seg.size(); ++i) {
            both += seg.data[i] && f.mask.data[i];
            either += seg.data[i] || f.mask.data[i];
        }
        const double iou = double(both) / double(std::max<size_t>(either, 1));
        EXPECT_GT(iou, 0.95) << "frame " << k << ": " << count(seg) << " segmented, "
                             << count(f.mask) << " rendered";
        // The same with the mask given: exactly the mask (every mask pixel has depth).
        const Image<uint8_t> given = trackers::segment_nearest_blob(f.depth, &f.mask);
        EXPECT_EQ(count(given), count(f.mask));
    }
}

}  // namespace
}  // namespace vscan::hand
