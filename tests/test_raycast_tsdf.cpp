// TSDF raycasting: predictions of fused analytic scenes against their exact depth and normals.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "raycast/tsdf_raycast.hpp"
#include "test_tsdf_scenes.hpp"

namespace vscan::raycast {
namespace {

using test::look_at;
using test::make_intrinsics;
using test::render_depth;

double median(std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return v[v.size() / 2];
}

double percentile(std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[size_t(q * double(v.size() - 1))];
}

/// A sphere of radius r at the origin fused from cameras at 1 m looking at it from `eyes`.
tsdf::Volume fused_sphere(double r, const std::vector<Eigen::Vector3d>& eyes) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    tsdf::Volume vol;
    for (const auto& eye : eyes) {
        const auto T = look_at(eye, Eigen::Vector3d::Zero());
        vol.integrate(render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T), {}, K, T);
    }
    return vol;
}

/// Nine cameras within 20 degrees of -z: a scan of the sphere's front, as a tracker sees it.
std::vector<Eigen::Vector3d> front_eyes() {
    std::vector<Eigen::Vector3d> eyes;
    for (int i = 0; i < 9; ++i) {
        const double a = (i % 3 - 1) * 0.35, b = (i / 3 - 1) * 0.35;
        eyes.push_back(Eigen::Vector3d(std::sin(a), std::sin(b), -1).normalized());
    }
    return eyes;
}

struct Comparison {
    int expected = 0, hits = 0, false_hits = 0;
    std::vector<double> depth_error, normal_error_deg;
    std::vector<double> normal_error_frontal_deg;  ///< incidence below 60 degrees
};

Comparison compare_sphere(const Prediction& pred, const DepthImage& truth, double r) {
    Comparison c;
    const Eigen::Vector3f eye = pred.T_world_camera.translation().cast<float>();
    for (int v = 0; v < truth.height; ++v) {
        for (int u = 0; u < truth.width; ++u) {
            const bool sees = truth(u, v) > 0;
            const bool hit = pred.depth(u, v) > 0;
            c.expected += sees;
            if (!hit) {
                EXPECT_FALSE(valid(pred.vertices(u, v)));
                EXPECT_FALSE(valid(pred.normals(u, v)));
                continue;
            }
            if (!sees) {
                ++c.false_hits;
                continue;
            }
            ++c.hits;
            c.depth_error.push_back(std::abs(double(pred.depth(u, v)) - truth(u, v)));
            const Eigen::Vector3f p = pred.vertices(u, v);
            EXPECT_NEAR(p.norm(), r, 0.01);
            // The vertex is the camera point at the predicted depth.
            const Eigen::Vector3f p_cam = pred.T_world_camera.inverse().cast<float>() * p;
            EXPECT_NEAR(p_cam.z(), pred.depth(u, v), 1e-4f);
            const Eigen::Vector3f n = pred.normals(u, v);
            EXPECT_NEAR(n.norm(), 1.0f, 1e-4f);
            EXPECT_LT(n.dot(p - eye), 0.0f) << "normals face the camera";
            const double cosine = std::min(1.0f, n.dot(p.normalized()));
            c.normal_error_deg.push_back(std::acos(cosine) * 180 / M_PI);
            const double incidence =
                std::acos(std::abs((p - eye).normalized().dot(p.normalized())));
            if (incidence < M_PI / 3)
                c.normal_error_frontal_deg.push_back(c.normal_error_deg.back());
        }
    }
    return c;
}

TEST(RaycastTsdf, ScannedSphereMatchesAnalyticDepthAndNormals) {
    const double r = 0.3;
    const tsdf::Volume vol = fused_sphere(r, front_eyes());
    const Intrinsics K = make_intrinsics(640, 480, 525);
    const auto T = look_at({0.1, -0.05, -0.95}, {0.02, 0.0, 0.01});  // a view not fused
    const DepthImage truth = render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T);
    const Prediction pred = raycast(vol, K, T);
    EXPECT_EQ(pred.depth.width, K.width);
    EXPECT_EQ(pred.vertices.height, K.height);
    const Comparison c = compare_sphere(pred, truth, r);
    ASSERT_GT(c.expected, 50000);
    EXPECT_GT(double(c.hits) / c.expected, 0.95);
    EXPECT_LT(double(c.false_hits) / c.expected, 0.02);  // a rim of a pixel or so
    EXPECT_LT(median(c.depth_error), 0.5e-3);
    EXPECT_LT(percentile(c.depth_error, 0.95), 4e-3);  // the silhouette rim
    EXPECT_LT(median(c.normal_error_deg), 1.0);
    EXPECT_LT(percentile(c.normal_error_frontal_deg, 0.95), 4.0);
}

TEST(RaycastTsdf, SphereFusedFromAllAroundMatchesAnalyticDepth) {
    // Views from all sides: each surface point is also seen at grazing angles, whose projective
    // distances are too long, so the fused surface is less exact than a scan's.
    const double r = 0.3;
    const tsdf::Volume vol =
        fused_sphere(r, test::sphere_of_eyes(20, 1.0, Eigen::Vector3d::Zero()));
    const Intrinsics K = make_intrinsics(640, 480, 525);
    const auto T = look_at({0.3, -0.4, -0.8}, {0.02, 0.0, 0.01});
    const DepthImage truth = render_depth(test::sphere(Eigen::Vector3d::Zero(), r), K, T);
    const Comparison c = compare_sphere(raycast(vol, K, T), truth, r);
    ASSERT_GT(c.expected, 50000);
    EXPECT_GT(double(c.hits) / c.expected, 0.95);
    EXPECT_LT(double(c.false_hits) / c.expected, 0.02);
    EXPECT_LT(median(c.depth_error), 1.5e-3);
    EXPECT_LT(median(c.normal_error_deg), 4.0);
    EXPECT_LT(percentile(c.normal_error_deg, 0.95), 12.0);
}

TEST(RaycastTsdf, PreviousPredictionGivesTheSameResult) {
    const double r = 0.3;
    const tsdf::Volume vol = fused_sphere(r, front_eyes());
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    const auto T0 = look_at({0.0, -0.1, -0.9}, Eigen::Vector3d::Zero());
    const Prediction first = raycast(vol, K, T0);
    // Same pose, and a pose 2 cm and ~1 degree away, both ranged by `first`.
    for (const auto& T : {T0, look_at({0.02, -0.11, -0.89}, {0.01, 0.0, 0.0})}) {
        const Prediction plain = raycast(vol, K, T);
        const Prediction ranged = raycast(vol, K, T, {}, &first);
        int hits = 0, differ = 0;
        for (size_t i = 0; i < plain.depth.size(); ++i) {
            const bool a = plain.depth.data[i] > 0, b = ranged.depth.data[i] > 0;
            hits += a;
            // Rays that graze the surface can cross zero more than once within a voxel or two;
            // a different start may then pick another of those crossings.
            if (a != b || (a && std::abs(plain.depth.data[i] - ranged.depth.data[i]) > 2e-4)) {
                ++differ;
            }
        }
        EXPECT_GT(hits, 20000);
        EXPECT_LT(differ, hits / 200);
    }
    // In place, into the previous prediction itself: the same as into a fresh one.
    const auto T1 = look_at({0.02, -0.11, -0.89}, {0.01, 0.0, 0.0});
    const Prediction fresh = raycast(vol, K, T1, {}, &first);
    Prediction in_place = first;
    raycast_into(vol, K, T1, {}, &in_place, in_place);
    EXPECT_EQ(in_place.depth.data, fresh.depth.data);
    EXPECT_TRUE(in_place.T_world_camera.isApprox(T1));
    for (size_t i = 0; i < fresh.depth.size(); ++i) {
        ASSERT_EQ(valid(in_place.normals.data[i]), valid(fresh.normals.data[i]));
        if (valid(fresh.normals.data[i])) {
            ASSERT_EQ(in_place.normals.data[i], fresh.normals.data[i]);
            ASSERT_EQ(in_place.vertices.data[i], fresh.vertices.data[i]);
        }
    }
}

// The depth just fused at the raycast's pose is a range estimate like the previous prediction,
// and where neither sees a surface no ray is cast.
TEST(RaycastTsdf, FusedDepthStartsRaysAndNoneLeavesThePixelEmpty) {
    const tsdf::Volume vol = fused_sphere(0.3, front_eyes());
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    const auto T = look_at({0.02, -0.11, -0.89}, {0.01, 0.0, 0.0});
    const Prediction plain = raycast(vol, K, T);
    // The estimate 1.5 cm off the surface (within the truncation band, either side), and
    // nothing on the right half of the image.
    Image<float> fused(K.width, K.height, 0.0f);
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width / 2; ++u) {
            const float d = plain.depth(u, v);
            if (d > 0) fused(u, v) = d + ((u + v) % 2 ? 0.015f : -0.015f);
        }
    }
    Prediction ranged;
    raycast_into(vol, K, T, {}, nullptr, ranged, &fused);
    int hits_left = 0, lost = 0, moved = 0, hits_right = 0;
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width; ++u) {
            const float a = plain.depth(u, v), b = ranged.depth(u, v);
            if (u >= K.width / 2) {
                hits_right += b > 0;
                continue;
            }
            hits_left += a > 0;
            if ((a > 0) != (b > 0)) {
                ++lost;
            } else if (a > 0 && std::abs(a - b) > 1e-3) {
                ++moved;  // a grazing ray's other crossing, within a voxel or two
            }
        }
    }
    EXPECT_GT(hits_left, 10000);
    EXPECT_LT(lost, hits_left / 1000);
    EXPECT_LT(moved, hits_left / 200);
    EXPECT_EQ(hits_right, 0);
    // Without the fused depth every ray is cast: the right half is found again.
    Prediction all;
    raycast_into(vol, K, T, {}, nullptr, all, nullptr);
    EXPECT_EQ(all.depth.data, plain.depth.data);
    // A fused depth of another size than the prediction is refused.
    const Image<float> small(K.width / 2, K.height / 2, 0.0f);
    EXPECT_THROW(raycast_into(vol, K, T, {}, nullptr, ranged, &small), std::invalid_argument);
}

TEST(RaycastTsdf, WallDepthNormalAndColour) {
    const Intrinsics K = make_intrinsics(320, 240, 262.5);
    tsdf::Volume vol;
    const Eigen::Vector3d n = Eigen::Vector3d(0.2, 0.1, -1.0).normalized();
    const Eigen::Vector3d on_plane(0, 0, 1.5);
    const auto wall = test::plane(n, n.dot(on_plane));
    for (const auto& eye : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.1, 0, 0.05)}) {
        const auto T = look_at(eye, on_plane);
        const auto depth = render_depth(wall, K, T);
        const auto color = test::render_color(depth, K, T, [](const Eigen::Vector3d& p) {
            return p.y() < 0 ? Rgb8(250, 200, 0) : Rgb8(0, 50, 100);
        });
        vol.integrate(depth, color, K, T);
    }
    const auto T = look_at({0.05, 0.02, 0.02}, on_plane);
    const DepthImage truth = render_depth(wall, K, T);
    const Prediction pred = raycast(vol, K, T);
    std::vector<double> err;
    int colour_checked = 0;
    for (int v = 0; v < K.height; ++v) {
        for (int u = 0; u < K.width; ++u) {
            if (pred.depth(u, v) <= 0) continue;
            err.push_back(std::abs(double(pred.depth(u, v)) - truth(u, v)));
            EXPECT_GT(pred.normals(u, v).cast<double>().dot(n), 0.995);
            const Eigen::Vector3f p = pred.vertices(u, v);
            if (std::abs(p.y()) < 0.03f) continue;
            const Rgb8 c = pred.color(u, v);
            const Rgb8 want = p.y() < 0 ? Rgb8(250, 200, 0) : Rgb8(0, 50, 100);
            EXPECT_LE((c.cast<int>() - want.cast<int>()).cwiseAbs().maxCoeff(), 1);
            ++colour_checked;
        }
    }
    ASSERT_GT(err.size(), size_t(0.9 * K.width * K.height));
    EXPECT_LT(median(err), 1e-3);
    EXPECT_GT(colour_checked, 10000);
    RaycastConfig no_colour;
    no_colour.compute_color = false;
    const Prediction grey = raycast(vol, K, T, no_colour);
    EXPECT_EQ(grey.color(K.width / 2, 10), Rgb8(0, 0, 0));
    EXPECT_EQ(grey.depth(K.width / 2, 10), pred.depth(K.width / 2, 10));
}

TEST(RaycastTsdf, BackSideAndEmptyVolumeGiveNoHits) {
    const Intrinsics K = make_intrinsics(160, 120, 131.25);
    tsdf::Volume vol;
    {
        const Prediction none = raycast(vol, K, Eigen::Isometry3d::Identity());
        EXPECT_EQ(std::count_if(none.depth.data.begin(), none.depth.data.end(),
                                [](float d) { return d > 0; }),
                  0);
        EXPECT_FALSE(valid(none.vertices(10, 10)));
    }
    vol.integrate(render_depth(test::plane({0, 0, 1}, 1.0), K, Eigen::Isometry3d::Identity()), {},
                  K, Eigen::Isometry3d::Identity());
    const Prediction front = raycast(vol, K, Eigen::Isometry3d::Identity());
    EXPECT_GT(std::count_if(front.depth.data.begin(), front.depth.data.end(),
                            [](float d) { return d > 0; }),
              K.width * K.height * 9 / 10);
    // From behind the wall, looking back at it: only its back (- to +) is there.
    const Prediction back = raycast(vol, K, look_at({0, 0, 2.0}, {0, 0, 0}));
    EXPECT_EQ(std::count_if(back.depth.data.begin(), back.depth.data.end(),
                            [](float d) { return d > 0; }),
              0);
}

}  // namespace
}  // namespace vscan::raycast
