// Optical flow (icp/lucas_kanade.hpp, icp/horn_schunck.hpp) against known answers: analytic
// textures moved by known flow fields, a real TUM frame warped by a known affine motion.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include <tbb/global_control.h>
#include <Eigen/Geometry>

#include "icp/horn_schunck.hpp"
#include "icp/lucas_kanade.hpp"
#include "io/image_io.hpp"

namespace {

using namespace vscan;
using namespace vscan::icp;
namespace fs = std::filesystem;

/// A smooth random texture: 0.5 + a sum of plane waves with wavelengths 7..40 px, so it can be
/// evaluated exactly at any (subpixel) point and moved without resampling error.
struct Texture {
    struct Wave {
        double kx, ky, phase, amplitude;
    };
    std::vector<Wave> waves;
    explicit Texture(uint32_t seed, int count = 16) {
        std::mt19937 rng(seed);
        const auto uniform = [&rng] { return double(rng()) / 4294967296.0; };
        for (int i = 0; i < count; ++i) {
            const double angle = 2 * M_PI * uniform(), wavelength = 7.0 + 33.0 * uniform();
            const double k = 2 * M_PI / wavelength;
            waves.push_back({k * std::cos(angle), k * std::sin(angle), 2 * M_PI * uniform(),
                             0.35 / count * (0.5 + uniform())});
        }
    }
    [[nodiscard]] float operator()(double x, double y) const {
        double s = 0.5;
        for (const auto& w : waves) s += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
        return float(s);
    }
};

/// A pair moved by the invertible map x -> A(x): I(x) = f(x), J(y) = f(A⁻¹(y)), so
/// I(x) = J(A(x)) and the true flow is A(x) - x.
struct Pair {
    GrayImage I, J;
    FlowField truth;
};
Pair make_pair(const Texture& f, int w, int h, const Eigen::Affine2d& A) {
    Pair p{GrayImage(w, h), GrayImage(w, h), FlowField(w, h, Eigen::Vector2f::Zero())};
    const Eigen::Affine2d Ainv = A.inverse();
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const Eigen::Vector2d q(x, y), src = Ainv * q;
            p.I(x, y) = f(x, y);
            p.J(x, y) = f(src.x(), src.y());
            p.truth(x, y) = (A * q - q).cast<float>();
        }
    return p;
}

/// Rotation by `degrees` and zoom `scale` about `centre`, then a translation.
Eigen::Affine2d similarity(double degrees, double scale, const Eigen::Vector2d& centre,
                           const Eigen::Vector2d& shift) {
    return Eigen::Translation2d(centre + shift) * Eigen::Rotation2Dd(degrees * M_PI / 180) *
           Eigen::Scaling(scale) * Eigen::Translation2d(-centre);
}

constexpr int kW = 192, kH = 160;
constexpr int kBorder = 16;  // the interior: windows and warps stay inside both images

double valid_fraction(const FlowField& flow, int border) {
    size_t n = 0, valid = 0;
    for (int y = border; y < flow.height - border; ++y)
        for (int x = border; x < flow.width - border; ++x, ++n) valid += flow(x, y).allFinite();
    return double(valid) / double(n);
}

TEST(Flow, TranslationSubpixel) {
    const Pair p = make_pair(Texture(1), kW, kH, Eigen::Affine2d(Eigen::Translation2d(2.5, -1.25)));
    const FlowField lk = lucas_kanade_dense(p.I, p.J);
    EXPECT_GT(valid_fraction(lk, kBorder), 0.99);
    EXPECT_LT(mean_endpoint_error(lk, p.truth, kBorder), 0.1);
    const FlowField hs = horn_schunck(p.I, p.J);
    EXPECT_EQ(flow_stats(hs).valid, hs.size());
    EXPECT_LT(mean_endpoint_error(hs, p.truth, kBorder), 0.1);
}

TEST(Flow, RotationAndZoom) {
    // 2° and 3 % about the centre plus a shift: up to ~6 px in the interior.
    const auto A = similarity(2.0, 1.03, {kW / 2.0, kH / 2.0}, {1.5, 0.75});
    const Pair p = make_pair(Texture(2), kW, kH, A);
    EXPECT_GT(flow_stats(p.truth).max_magnitude, 5.0);
    const FlowField lk = lucas_kanade_dense(p.I, p.J);
    EXPECT_GT(valid_fraction(lk, kBorder), 0.99);
    EXPECT_LT(mean_endpoint_error(lk, p.truth, kBorder), 0.2);
    EXPECT_LT(mean_endpoint_error(horn_schunck(p.I, p.J), p.truth, kBorder), 0.2);
}

TEST(Flow, LargeDisplacementNeedsThePyramid) {
    const Pair p = make_pair(Texture(3), kW, kH, Eigen::Affine2d(Eigen::Translation2d(7.7, -5.4)));
    const int border = kBorder + 8;
    EXPECT_LT(mean_endpoint_error(lucas_kanade_dense(p.I, p.J), p.truth, border), 0.1);
    EXPECT_LT(mean_endpoint_error(horn_schunck(p.I, p.J), p.truth, border), 0.1);
    // One level sees only the 7..40 px waves at full resolution: 9.4 px is beyond its reach.
    LucasKanadeConfig single;
    single.levels = 1;
    const FlowField lk1 = lucas_kanade_dense(p.I, p.J, single);
    EXPECT_GT(mean_endpoint_error(lk1, p.truth, border), 1.0);
}

TEST(Flow, SparseTrackerFollowsPoints) {
    std::vector<Eigen::Vector2f> points;
    for (float y = 20.3f; y < kH - 20; y += 13.0f)
        for (float x = 20.7f; x < kW - 20; x += 13.0f) points.emplace_back(x, y);
    // A translation is within the constant-displacement model: exact up to interpolation. A
    // rotation and zoom is not: across a 15 px window the flow varies by ±0.2 px here, and the
    // tracker returns a texture-weighted window average (the same bias as OpenCV's).
    const auto shift = Eigen::Affine2d(Eigen::Translation2d(-3.2, 2.4));
    const auto rotation = similarity(-1.5, 0.98, {kW / 2.0, kH / 2.0}, {-3.2, 2.4});
    for (const auto& [A, mean_tolerance, worst_tolerance] :
         {std::tuple{shift, 0.02, 0.05}, std::tuple{rotation, 0.08, 0.2}}) {
        const Pair p = make_pair(Texture(4), kW, kH, A);
        const auto tracked = lucas_kanade_track(p.I, p.J, points);
        ASSERT_EQ(tracked.size(), points.size());
        double worst = 0, sum = 0;
        for (size_t i = 0; i < points.size(); ++i) {
            ASSERT_TRUE(tracked[i].found) << "point " << i;
            const Eigen::Vector2d expected = A * points[i].cast<double>();
            const double e = (tracked[i].position.cast<double>() - expected).norm();
            worst = std::max(worst, e);
            sum += e;
            EXPECT_LT(tracked[i].error, 0.01f);
        }
        EXPECT_LT(sum / double(points.size()), mean_tolerance);
        EXPECT_LT(worst, worst_tolerance);
    }
    // A point whose window leaves the image entirely is not found.
    const Pair p = make_pair(Texture(4), kW, kH, shift);
    EXPECT_FALSE(lucas_kanade_track(p.I, p.J, {Eigen::Vector2f(-40, 10)})[0].found);
}

TEST(Flow, TexturelessWindowsAreInvalid) {
    // Left half textured, right half flat: the aperture problem makes the right half invalid.
    const Texture f(5);
    GrayImage I(kW, kH, 0.5f), J(kW, kH, 0.5f);
    for (int y = 0; y < kH; ++y)
        for (int x = 0; x < kW / 2; ++x) {
            I(x, y) = f(x, y);
            J(x, y) = f(x - 1.0, y);
        }
    const FlowField lk = lucas_kanade_dense(I, J);
    EXPECT_TRUE(lk(kW / 4, kH / 2).allFinite());
    EXPECT_NEAR(lk(kW / 4, kH / 2).x(), 1.0f, 0.1f);
    for (int y = 0; y < kH; ++y)
        for (int x = kW / 2 + 8; x < kW; ++x) ASSERT_FALSE(lk(x, y).allFinite()) << x << "," << y;
    const auto tracked = lucas_kanade_track(I, J, {Eigen::Vector2f(kW * 0.75f, kH / 2.0f)});
    EXPECT_FALSE(tracked[0].found);
}

TEST(Flow, WarpAndPyramidConventions) {
    const Texture f(6);
    GrayImage I(64, 48);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x) I(x, y) = f(x, y);
    const auto pyramid = gaussian_pyramid(I, 5, 8);
    ASSERT_EQ(pyramid.size(), 3u);  // 64x48, 32x24, 16x12 (8x6 is below min_size)
    EXPECT_EQ(pyramid[2].width, 16);
    EXPECT_EQ(pyramid[2].height, 12);
    // A constant image stays constant through the blur.
    const auto flat = gaussian_pyramid(GrayImage(33, 17, 0.25f), 3, 4);
    ASSERT_EQ(flat.size(), 3u);
    EXPECT_EQ(flat[1].width, 17);
    EXPECT_EQ(flat[1].height, 9);
    for (float v : flat[2].data) EXPECT_NEAR(v, 0.25f, 1e-6f);
    // warp_image samples at x + d.
    EXPECT_FLOAT_EQ(sample_bilinear(I, 10.5f, 20.0f), 0.5f * (I(10, 20) + I(11, 20)));
    const GrayImage shifted = warp_image(I, FlowField(64, 48, Eigen::Vector2f(1, 2)));
    EXPECT_FLOAT_EQ(shifted(10, 20), I(11, 22));
}

TEST(Flow, InvalidArguments) {
    const GrayImage a(32, 32, 0.5f), b(31, 32, 0.5f);
    EXPECT_THROW((void)lucas_kanade_dense(a, b), std::invalid_argument);
    EXPECT_THROW((void)horn_schunck(a, b), std::invalid_argument);
    LucasKanadeConfig even;
    even.window = 8;
    EXPECT_THROW((void)lucas_kanade_dense(a, a, even), std::invalid_argument);
    HornSchunckConfig zero;
    zero.alpha = 0;
    EXPECT_THROW((void)horn_schunck(a, a, zero), std::invalid_argument);
    // Images smaller than the window or the pyramid still work (one level, clipped windows).
    const Texture f(8);
    GrayImage tiny(5, 4), shifted(5, 4);
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < 5; ++x)
            tiny(x, y) = f(7 * x, 7 * y), shifted(x, y) = f(7 * x - 1, 7 * y);
    EXPECT_EQ(lucas_kanade_dense(tiny, shifted).size(), 20u);
    EXPECT_EQ(flow_stats(horn_schunck(tiny, shifted)).valid, 20u);
}

TEST(Flow, ResultDoesNotDependOnThreads) {
    const auto A = similarity(2.0, 1.03, {kW / 2.0, kH / 2.0}, {1.5, 0.75});
    const Pair p = make_pair(Texture(7), kW, kH, A);
    const FlowField lk = lucas_kanade_dense(p.I, p.J);
    const FlowField hs = horn_schunck(p.I, p.J);
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    const FlowField lk1 = lucas_kanade_dense(p.I, p.J);
    const FlowField hs1 = horn_schunck(p.I, p.J);
    for (size_t i = 0; i < lk.size(); ++i) {
        ASSERT_TRUE(lk.data[i] == lk1.data[i] ||
                    (!lk.data[i].allFinite() && !lk1.data[i].allFinite()))
            << i;
        ASSERT_EQ(hs.data[i], hs1.data[i]) << i;
    }
}

/// A real TUM frame (fr1/rpy) moved by a known affine motion: I is a crop of the frame, J the
/// same crop of the frame resampled (bilinear) through the motion, so that J has real content
/// everywhere. The sharpest of every 20th frame keeps motion blur out of the way.
TEST(Flow, RealFrameMovedByKnownMotion) {
    const fs::path dir = fs::path(VSCAN_SHARED_DATA) / "tum_fr1_rpy_part1" / "rgb";
    if (!fs::is_directory(dir)) GTEST_SKIP() << dir << " not present";
    std::vector<fs::path> frames;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().extension() == ".png") frames.push_back(e.path());
    if (frames.empty()) GTEST_SKIP() << "no PNG in " << dir;
    std::sort(frames.begin(), frames.end());
    GrayImage frame;
    double sharpest = -1;
    for (size_t k = 0; k < frames.size(); k += 20) {
        GrayImage g = to_gray(read_rgb(frames[k].string()));
        double energy = 0;
        for (int y = 0; y < g.height; ++y)
            for (int x = 1; x < g.width; ++x) energy += std::abs(g(x, y) - g(x - 1, y));
        if (energy > sharpest) sharpest = energy, frame = std::move(g);
    }
    constexpr int m = 32;  // margin: the motion never samples outside the frame
    const int w = frame.width - 2 * m, h = frame.height - 2 * m;
    const auto A = similarity(1.0, 1.01, {w / 2.0, h / 2.0}, {3.0, -2.0});
    const Eigen::Affine2d Ainv = A.inverse();
    GrayImage I(w, h), J(w, h);
    FlowField truth(w, h, Eigen::Vector2f::Zero());
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const Eigen::Vector2d q(x, y), src = Ainv * q;
            I(x, y) = frame(x + m, y + m);
            J(x, y) = sample_bilinear(frame, float(src.x() + m), float(src.y() + m));
            truth(x, y) = (A * q - q).cast<float>();
        }
    ASSERT_GT(flow_stats(truth).max_magnitude, 5.0);
    const int border = 16;
    const FlowField lk = lucas_kanade_dense(I, J);
    const FlowField hs = horn_schunck(I, J);
    const double lk_epe = mean_endpoint_error(lk, truth, border);
    const double hs_epe = mean_endpoint_error(hs, truth, border);
    std::printf("real frame %dx%d, up to %.1f px: LK EPE %.3f px (%.1f%% valid), HS EPE %.3f px\n",
                w, h, flow_stats(truth).max_magnitude, lk_epe, 100 * valid_fraction(lk, border),
                hs_epe);
    EXPECT_GT(valid_fraction(lk, border), 0.8);
    EXPECT_LT(lk_epe, 0.15);
    EXPECT_LT(hs_epe, 0.15);
    // Sparse tracking of a grid, as cv::calcOpticalFlowPyrLK would be used: the found points
    // land within 0.1 px (median; the window-average bias of a rotating field included).
    std::vector<Eigen::Vector2f> points;
    for (int y = 24; y < h - 24; y += 16)
        for (int x = 24; x < w - 24; x += 16) points.emplace_back(x, y);
    const auto tracked = lucas_kanade_track(I, J, points);
    std::vector<double> errors;
    for (size_t i = 0; i < points.size(); ++i)
        if (tracked[i].found)
            errors.push_back(
                (tracked[i].position.cast<double>() - A * points[i].cast<double>()).norm());
    ASSERT_GT(errors.size(), points.size() * 3 / 4);
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    EXPECT_LT(errors[errors.size() / 2], 0.1);

    // The same grid through OpenCV's pyramidal LK (Bouguet's implementation, 21x21 window,
    // 3 levels, on the 8-bit images): ours must be at least as close to the known motion.
    cv::Mat I8(h, w, CV_8U), J8(h, w, CV_8U);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            I8.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0f * I(x, y));
            J8.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0f * J(x, y));
        }
    std::vector<cv::Point2f> cv_points, cv_found;
    for (const auto& p : points) cv_points.emplace_back(p.x(), p.y());
    std::vector<uint8_t> status;
    std::vector<float> cv_error;
    cv::calcOpticalFlowPyrLK(I8, J8, cv_points, cv_found, status, cv_error, cv::Size(21, 21), 3);
    std::vector<double> cv_errors;
    for (size_t i = 0; i < points.size(); ++i)
        if (status[i])
            cv_errors.push_back(
                (Eigen::Vector2d(cv_found[i].x, cv_found[i].y) - A * points[i].cast<double>())
                    .norm());
    ASSERT_GT(cv_errors.size(), points.size() * 3 / 4);
    std::nth_element(cv_errors.begin(), cv_errors.begin() + cv_errors.size() / 2, cv_errors.end());
    std::printf("sparse LK median error: vscan %.3f px (%zu found), OpenCV %.3f px (%zu found)\n",
                errors[errors.size() / 2], errors.size(), cv_errors[cv_errors.size() / 2],
                cv_errors.size());
    EXPECT_LE(errors[errors.size() / 2], cv_errors[cv_errors.size() / 2] + 0.02);
}

}  // namespace
