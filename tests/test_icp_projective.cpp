// Projective point-to-plane ICP against analytic scenes with known poses (its pieces: the
// robust kernels in test_icp_kernels.cpp, the SE(3) exponential in test_icp_se3.cpp, the linear
// system and its reduction in test_icp_linear_system.cpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <iostream>
#include <limits>
#include <optional>
#include <random>
#include <vector>

#include <tbb/task_arena.h>

#include "icp/projective.hpp"
#include "test_cameras.hpp"

using namespace vscan;
using namespace vscan::icp;

namespace {

// ---------------------------------------------------------------------------------------------
// An analytic scene: a room corner (three orthogonal planes), a sphere and a rotated box,
// ray cast exactly per pixel.

struct Hit {
    double t = std::numeric_limits<double>::infinity();
    Eigen::Vector3d n = Eigen::Vector3d::Zero();  // world
};

struct Plane {
    Eigen::Vector3d n;  // unit
    double offset;      // n . x = offset
};

struct Box {
    Eigen::Matrix3d R;  // box frame -> world
    Eigen::Vector3d centre, half;
};

struct Scene {
    std::vector<Plane> planes;
    std::optional<std::pair<Eigen::Vector3d, double>> sphere;
    std::optional<Box> box;

    void intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, Hit& hit) const {
        for (const Plane& p : planes) {
            const double denom = p.n.dot(d);
            if (std::abs(denom) < 1e-12) continue;
            const double t = (p.offset - p.n.dot(o)) / denom;
            if (t > 1e-6 && t < hit.t) hit = {t, p.n};
        }
        if (sphere) {
            const Eigen::Vector3d oc = o - sphere->first;
            const double a = d.squaredNorm(), b = oc.dot(d),
                         c = oc.squaredNorm() - sphere->second * sphere->second;
            const double disc = b * b - a * c;
            if (disc > 0) {
                const double t = (-b - std::sqrt(disc)) / a;
                if (t > 1e-6 && t < hit.t) hit = {t, (o + t * d - sphere->first).normalized()};
            }
        }
        if (box) {  // slab test in the box frame
            const Eigen::Vector3d ob = box->R.transpose() * (o - box->centre);
            const Eigen::Vector3d db = box->R.transpose() * d;
            double t0 = -1e30, t1 = 1e30;
            int axis = -1;
            double sign = 0;
            for (int k = 0; k < 3; ++k) {
                if (std::abs(db[k]) < 1e-12) {
                    if (std::abs(ob[k]) > box->half[k]) return;
                    continue;
                }
                double ta = (-box->half[k] - ob[k]) / db[k], tb = (box->half[k] - ob[k]) / db[k];
                double s = -1;  // entering through the -half face
                if (ta > tb) {
                    std::swap(ta, tb);
                    s = 1;
                }
                if (ta > t0) {
                    t0 = ta;
                    axis = k;
                    sign = s;
                }
                t1 = std::min(t1, tb);
            }
            if (axis >= 0 && t0 <= t1 && t0 > 1e-6 && t0 < hit.t) {
                Eigen::Vector3d nb = Eigen::Vector3d::Zero();
                nb[axis] = sign;
                hit = {t0, box->R * nb};
            }
        }
    }
};

Scene corner_scene() {
    Scene s;
    s.planes = {{{0, 0, -1}, -3.0},   // back wall z = 3
                {{1, 0, 0}, -1.2},    // left wall x = -1.2
                {{0, -1, 0}, -1.0}};  // floor y = 1 (y points down)
    s.sphere = {{Eigen::Vector3d(0.35, 0.3, 2.2), 0.35}};
    s.box = Box{Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()).toRotationMatrix(),
                Eigen::Vector3d(-0.55, 0.8, 2.1), Eigen::Vector3d(0.25, 0.2, 0.2)};
    return s;
}

struct Maps {
    PointMap vertices, normals;  // camera frame
    Image<float> intensity;      // texture() at the hit, NaN where none
};

/// A smooth procedural texture in [0.2, 0.8] on world points, for the photometric term.
float texture(const Eigen::Vector3d& p) {
    return float(0.5 + 0.2 * std::sin(11.0 * p.x()) * std::cos(13.0 * p.y()) +
                 0.1 * std::sin(7.0 * p.z() + 5.0 * p.x()));
}

/// Renders camera-frame vertex and normal maps; depth noise (metres, along the ray) optional;
/// only row `only_row` when it is not negative (the others stay empty).
Maps render(const Scene& scene, const Intrinsics& K, const Eigen::Isometry3d& T_world_camera,
            double noise_sigma = 0, unsigned seed = 1, int only_row = -1) {
    Maps m{PointMap(K.width, K.height, invalid_point()),
           PointMap(K.width, K.height, invalid_point()),
           Image<float>(K.width, K.height, std::numeric_limits<float>::quiet_NaN())};
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, noise_sigma);
    const Eigen::Matrix3d R = T_world_camera.linear();
    const Eigen::Vector3d o = T_world_camera.translation();
    for (int v = only_row < 0 ? 0 : only_row; v < (only_row < 0 ? K.height : only_row + 1); ++v)
        for (int u = 0; u < K.width; ++u) {
            const Eigen::Vector3d dc((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
            Hit hit;
            scene.intersect(o, R * dc, hit);
            if (!std::isfinite(hit.t)) continue;
            const double z = hit.t + (noise_sigma > 0 ? noise(rng) : 0.0);
            Eigen::Vector3d n = R.transpose() * hit.n;
            if (n.dot(dc) > 0) n = -n;
            m.vertices(u, v) = (z * dc).cast<float>();
            m.normals(u, v) = n.cast<float>();
            m.intensity(u, v) = texture(o + hit.t * (R * dc));
        }
    return m;
}

PointMap to_world(const PointMap& map, const Eigen::Isometry3d& T, bool is_normal) {
    PointMap out = map;
    const Eigen::Matrix3f R = T.linear().cast<float>();
    const Eigen::Vector3f t = T.translation().cast<float>();
    for (auto& p : out.data)
        if (valid(p)) p = is_normal ? Eigen::Vector3f(R * p) : Eigen::Vector3f(R * p + t);
    return out;
}

using test_util::kinect;
/// A model (frame A, world frame) and a source pyramid (frame B, camera frame).
struct Problem {
    Intrinsics K;
    Eigen::Isometry3d T_model, T_source;
    PointMap model_vertices, model_normals;
    Image<float> model_intensity;
    std::vector<Maps> source;  // finest first

    [[nodiscard]] ProjectiveModel model(bool with_intensity = false) const {
        return {&model_vertices, &model_normals, K, T_model,
                with_intensity ? &model_intensity : nullptr};
    }
    [[nodiscard]] std::vector<SourceLevel> levels(bool with_intensity = false) const {
        std::vector<SourceLevel> l;
        for (const Maps& m : source)
            l.push_back({&m.vertices, &m.normals, with_intensity ? &m.intensity : nullptr});
        return l;
    }
};

Problem make_problem(const Scene& scene, const Eigen::Isometry3d& T_model,
                     const Eigen::Isometry3d& T_source, double noise = 0, int levels = 3) {
    Problem p;
    p.K = kinect();
    p.T_model = T_model;
    p.T_source = T_source;
    const Maps model = render(scene, p.K, T_model, noise, 7);
    p.model_vertices = to_world(model.vertices, T_model, false);
    p.model_normals = to_world(model.normals, T_model, true);
    p.model_intensity = model.intensity;
    for (int l = 0; l < levels; ++l)
        p.source.push_back(render(scene, p.K.level(l), T_source, noise, 100 + l));
    return p;
}

Eigen::Isometry3d pose_a() {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = (Eigen::AngleAxisd(0.08, Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(-0.06, Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
    T.translation() = Eigen::Vector3d(0.1, -0.1, 0.05);
    return T;
}

Eigen::Isometry3d pose_b() {  // a few cm and a few degrees from pose_a
    Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
    delta.linear() =
        Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d(0.3, 1.0, 0.2).normalized())
            .toRotationMatrix();
    delta.translation() = Eigen::Vector3d(0.03, -0.02, 0.04);
    return pose_a() * delta;
}

double translation_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return (a.translation() - b.translation()).norm();
}
double rotation_error_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 180.0 / M_PI;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Projective ICP

TEST(IcpProjective, RecoversKnownPoseNoiseless) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b());
    const Result res = align_projective(p.levels(), p.model(), p.T_model);
    const double dt = translation_error(res.transform, p.T_source);
    const double dr = rotation_error_deg(res.transform, p.T_source);
    std::cout << "noiseless: dt " << dt * 1e3 << " mm, dr " << dr << " deg, iterations "
              << res.iterations << ", inliers " << res.inliers << " (" << res.inlier_ratio
              << "), rmse " << res.rmse * 1e3 << " mm, min eig " << res.min_eigenvalue
              << ", condition " << res.condition << "\n";
    EXPECT_LT(dt, 1e-3);
    EXPECT_LT(dr, 0.05);
    EXPECT_TRUE(res.converged);
    EXPECT_GT(res.inlier_ratio, 0.8);
    EXPECT_LT(res.rmse, 2e-4);
    EXPECT_GT(res.min_eigenvalue, 1e-3);
    EXPECT_LT(res.condition, 1e3);
}

TEST(IcpProjective, RecoversKnownPoseInverseDirection) {
    const Problem p = make_problem(corner_scene(), pose_b(), pose_a());
    const Result res = align_projective(p.levels(), p.model(), p.T_model);
    EXPECT_LT(translation_error(res.transform, p.T_source), 1e-3);
    EXPECT_LT(rotation_error_deg(res.transform, p.T_source), 0.05);
    EXPECT_TRUE(res.converged);
}

TEST(IcpProjective, RecoversKnownPoseWithDepthNoise) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0.002);
    for (const bool inverse : {false, true}) {
        const Problem q = inverse ? make_problem(corner_scene(), pose_b(), pose_a(), 0.002) : p;
        const Result res = align_projective(q.levels(), q.model(), q.T_model);
        const double dt = translation_error(res.transform, q.T_source);
        const double dr = rotation_error_deg(res.transform, q.T_source);
        std::cout << "noise 2 mm" << (inverse ? " (inverse)" : "") << ": dt " << dt * 1e3
                  << " mm, dr " << dr << " deg, rmse " << res.rmse * 1e3 << " mm, iterations "
                  << res.iterations << (res.converged ? " (converged)" : "") << "\n";
        EXPECT_LT(dt, 3e-3);
        EXPECT_LT(dr, 0.2);
        EXPECT_GT(res.rmse, 1e-3);  // two noisy depths: about 2.8 mm x |cos| along the normal
        EXPECT_LT(res.rmse, 4e-3);
    }
}

// Depth noise that grows with distance (the Kinect's axial sigma(z) = 0.0012 + 0.0019 (z -
// 0.4)^2): weighting rows by sigma(1 m) / sigma(z) (ProjectiveIcpConfig::noise_weighting) is the
// inverse-variance estimator, so over several noise draws its pose error is smaller than the
// unweighted one's.
TEST(IcpProjective, NoiseWeightingLowersTheErrorUnderDepthDependentNoise) {
    const Problem clean = make_problem(corner_scene(), pose_a(), pose_b());
    ProjectiveIcpConfig plain, weighted;
    weighted.noise_weighting = 1.0f;
    double sum_plain = 0, sum_weighted = 0;
    const int draws = 6;
    for (int seed = 0; seed < draws; ++seed) {
        Problem p = clean;
        std::mt19937 rng(unsigned(seed) + 11);
        std::normal_distribution<float> unit(0.0f, 1.0f);
        for (Maps& level : p.source)
            for (auto& v : level.vertices.data) {
                if (!valid(v)) continue;
                const float zs = v.z() - 0.4f;
                const float sigma = 0.0012f + 0.0019f * zs * zs;
                v *= 1.0f + sigma * unit(rng) / v.z();  // along the ray, sigma in z
            }
        const Result a = align_projective(p.levels(), p.model(), p.T_model, plain);
        const Result b = align_projective(p.levels(), p.model(), p.T_model, weighted);
        const double ea = translation_error(a.transform, p.T_source);
        const double eb = translation_error(b.transform, p.T_source);
        std::cout << "draw " << seed << ": unweighted " << ea * 1e3 << " mm, weighted " << eb * 1e3
                  << " mm\n";
        sum_plain += ea * ea;
        sum_weighted += eb * eb;
    }
    const double rms_plain = std::sqrt(sum_plain / draws),
                 rms_weighted = std::sqrt(sum_weighted / draws);
    std::cout << "rms: unweighted " << rms_plain * 1e3 << " mm, weighted " << rms_weighted * 1e3
              << " mm\n";
    EXPECT_LT(rms_weighted, 0.9 * rms_plain);  // measured 0.85
    // Without noise the weighting changes nothing about the answer.
    const Result c = align_projective(clean.levels(), clean.model(), clean.T_model, weighted);
    EXPECT_LT(translation_error(c.transform, clean.T_source), 1e-3);
    EXPECT_LT(rotation_error_deg(c.transform, clean.T_source), 0.05);
}

TEST(IcpProjective, SinglePlaneIsReportedDegenerate) {
    Scene plane;
    plane.planes = {{Eigen::Vector3d(0.2, -0.3, -1.0).normalized(), -2.0}};
    const Problem p = make_problem(plane, pose_a(), pose_b());
    const Result res = align_projective(p.levels(), p.model(), p.T_model);
    const Result good = [] {
        const Problem c = make_problem(corner_scene(), pose_a(), pose_b());
        return align_projective(c.levels(), c.model(), c.T_model);
    }();
    std::cout << "plane: min eig " << res.min_eigenvalue << ", condition " << res.condition
              << " (corner: " << good.min_eigenvalue << ", " << good.condition << ")\n";
    EXPECT_GT(res.inliers, 100000u);
    EXPECT_LT(res.min_eigenvalue, 1e-6 * good.min_eigenvalue);
    EXPECT_GT(res.condition, 1e6);
    // The observable part is still right: the source lies on the model's plane.
    const Eigen::Vector3d n = plane.planes[0].n;
    const Eigen::Vector3d x = res.transform * Eigen::Vector3d(0.0, 0.0, 1.5);
    const Eigen::Vector3d x_true = p.T_source * Eigen::Vector3d(0.0, 0.0, 1.5);
    EXPECT_LT(std::abs(n.dot(x - x_true)), 1e-4);
}

// A textured plane seen alone: geometry fixes only the motion along its normal and the two
// tilts; the photometric term (intensity differences with image gradients) fixes the rest.
TEST(IcpProjective, PhotometricTermRecoversMotionAlongATexturedPlane) {
    Scene plane;
    plane.planes = {{Eigen::Vector3d(0.2, -0.3, -1.0).normalized(), -2.0}};
    const Problem p = make_problem(plane, pose_a(), pose_b());
    const Result geometric = align_projective(p.levels(true), p.model(true), p.T_model);
    ProjectiveIcpConfig config;
    config.color_weight = 1.0f;
    const Result combined = align_projective(p.levels(true), p.model(true), p.T_model, config);
    const double dt_geo = translation_error(geometric.transform, p.T_source);
    const double dt = translation_error(combined.transform, p.T_source);
    const double dr = rotation_error_deg(combined.transform, p.T_source);
    std::cout << "textured plane: geometry only dt " << dt_geo * 1e3 << " mm; with photometric dt "
              << dt * 1e3 << " mm, dr " << dr << " deg, iterations " << combined.iterations
              << ", min eig " << combined.min_eigenvalue << " (geometry only "
              << geometric.min_eigenvalue << ")\n";
    EXPECT_GT(dt_geo, 0.01);  // color_weight 0 (default): the intensity images are ignored
    EXPECT_LT(dt, 1e-3);
    EXPECT_LT(dr, 0.05);
    EXPECT_GT(combined.min_eigenvalue, 1e3 * geometric.min_eigenvalue);
    // inliers and rmse stay those of the geometric term.
    EXPECT_EQ(combined.inliers > 100000u, true);
    EXPECT_LT(combined.rmse, 2e-4);
}

// The second photometric term: the previous frame's intensity, pixel for pixel with the model
// (rendered at that frame's pose), fixes the same motion along a textured plane with no model
// colour at all; it is off at its default weight.
TEST(IcpProjective, PreviousFramesIntensityRecoversMotionAlongATexturedPlane) {
    Scene plane;
    plane.planes = {{Eigen::Vector3d(0.2, -0.3, -1.0).normalized(), -2.0}};
    const Problem p = make_problem(plane, pose_a(), pose_b());
    ProjectiveModel model = p.model(false);
    model.previous_intensity = &p.model_intensity;  // what the camera saw at T_model
    ProjectiveIcpConfig config;
    config.color_weight = 1.0f;  // no model colour: this term has nothing to read
    const Result off = align_projective(p.levels(true), model, p.T_model, config);
    config.frame_color_weight = 1.0f;
    const Result on = align_projective(p.levels(true), model, p.T_model, config);
    std::cout << "previous frame's intensity: dt "
              << translation_error(on.transform, p.T_source) * 1e3 << " mm (without it "
              << translation_error(off.transform, p.T_source) * 1e3 << " mm)\n";
    EXPECT_GT(translation_error(off.transform, p.T_source), 0.01);
    EXPECT_LT(translation_error(on.transform, p.T_source), 1e-3);
    EXPECT_LT(rotation_error_deg(on.transform, p.T_source), 0.05);
    // An image of another size is refused.
    const Image<float> small(10, 10, 0.5f);
    model.previous_intensity = &small;
    EXPECT_THROW((void)align_projective(p.levels(true), model, p.T_model, config),
                 std::invalid_argument);
}

// The photometric weight balances the two terms by their own residual variances, so the answer
// does not depend on the units of intensity: here the source's intensities are rendered 1 cm
// to the side of its geometry, the two terms disagree, and the answer is a compromise that
// color_weight (lambda) moves, but that scaling every intensity by 0.5 leaves where it was.
TEST(IcpProjective, PhotometricWeightBalancesTheTermsWhateverTheIntensityUnits) {
    Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0.002);
    Eigen::Isometry3d shifted = p.T_source;
    shifted.translation() += Eigen::Vector3d(0.01, 0.0, 0.0);
    for (size_t l = 0; l < p.source.size(); ++l)
        p.source[l].intensity = render(corner_scene(), p.K.level(int(l)), shifted).intensity;
    Problem half = p;
    for (float& i : half.model_intensity.data) i *= 0.5f;
    for (Maps& m : half.source)
        for (float& i : m.intensity.data) i *= 0.5f;

    const auto align = [](const Problem& q, float lambda) {
        ProjectiveIcpConfig config;
        config.color_weight = lambda;
        config.iterations = {40, 5, 4};  // to convergence: the comparison is of minima
        config.tolerance = 1e-8;
        return align_projective(q.levels(true), q.model(true), q.T_model, config).transform;
    };
    const Eigen::Isometry3d geometric = align(p, 0.0f);
    const Eigen::Isometry3d a = align(p, 5.0f), b = align(half, 5.0f);
    const Eigen::Isometry3d strong = align(p, 500.0f);
    std::cout << "geometry " << translation_error(geometric, p.T_source) * 1e3
              << " mm from the truth; lambda 5: " << translation_error(a, p.T_source) * 1e3
              << " mm (intensities x0.5: " << translation_error(a, b) * 1e3
              << " mm away); lambda 500: " << translation_error(strong, p.T_source) * 1e3
              << " mm\n";
    EXPECT_LT(translation_error(geometric, p.T_source), 1e-3);
    EXPECT_GT(translation_error(a, geometric), 5e-4);  // the photometric term counts
    // ... and its units do not (float rounding: 0.03 mm; a fixed weight, quartered by the
    // halving, would move the compromise by millimetres).
    EXPECT_LT(translation_error(a, b), 1e-4);
    EXPECT_LT(rotation_error_deg(a, b), 5e-3);
    // A larger lambda moves the answer further towards what the intensities say.
    EXPECT_GT(translation_error(strong, geometric), translation_error(a, geometric));
}

// Intensity images of the wrong size are refused.
// The fused colour of a TSDF model is least reliable at its depth discontinuities: voxels on a
// silhouette take colour from the background seen past it. Here a textured slab floats 1 m in
// front of a textured wall, and the model's colour on the slab's rim is the wall's (a one-pixel
// bleed on the left and top sides only, as a past pose error would leave it). Geometry alone
// barely fixes the slab's in-plane motion, so the colour decides it: without the
// discontinuity mask the bled rim pulls the estimate; with it (the default) the rim is not read.
TEST(IcpProjective, PhotometricTermDoesNotReadTheModelsDepthDiscontinuities) {
    Scene s;
    s.planes = {{{0, 0, -1}, -3.0}};  // wall z = 3
    s.box = Box{Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.05, 0.0, 2.0),
                Eigen::Vector3d(0.5, 0.4, 0.01)};
    Eigen::Isometry3d T_model = Eigen::Isometry3d::Identity(), T_source = T_model;
    T_source.translation() = Eigen::Vector3d(0.012, -0.008, 0.0);
    Problem p = make_problem(s, T_model, T_source);
    // The bleed: a slab pixel whose left or upper neighbour is on the wall takes its colour.
    const Problem clean = p;
    const auto range = [&](int u, int v) {
        return (p.model_vertices(u, v) - T_model.translation().cast<float>()).norm();
    };
    int bled = 0;
    for (int v = 1; v < p.K.height; ++v)
        for (int u = 1; u < p.K.width; ++u) {
            const float r = range(u, v);
            if (!std::isfinite(r)) continue;
            if (range(u - 1, v) > r + 0.5f) {
                p.model_intensity(u, v) = clean.model_intensity(u - 1, v);
                ++bled;
            } else if (range(u, v - 1) > r + 0.5f) {
                p.model_intensity(u, v) = clean.model_intensity(u, v - 1);
                ++bled;
            }
        }
    ASSERT_GT(bled, 400);
    const auto align = [](const Problem& q, float discontinuity) {
        ProjectiveIcpConfig config;
        config.color_weight = 5.0f;
        config.color_discontinuity = discontinuity;
        return align_projective(q.levels(true), q.model(true), q.T_model, config).transform;
    };
    const ProjectiveIcpConfig defaults;
    EXPECT_GT(defaults.color_discontinuity, 0.0f);  // on by default
    const double masked = translation_error(align(p, defaults.color_discontinuity), T_source);
    const double unmasked = translation_error(align(p, 0.0f), T_source);
    const double clean_masked =
        translation_error(align(clean, defaults.color_discontinuity), T_source);
    std::cout << bled << " rim pixels bled; error with the mask " << masked * 1e3 << " mm, without "
              << unmasked * 1e3 << " mm; clean colour, masked " << clean_masked * 1e3 << " mm\n";
    EXPECT_LT(masked, 0.5 * unmasked);
    EXPECT_LT(masked, 1e-3);
    EXPECT_LT(clean_masked, 1e-3);  // the mask costs the clean model nothing that matters
}

TEST(IcpProjective, PhotometricInputsMustMatchTheirMaps) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0, 1);
    const Image<float> small(10, 10, 0.5f);
    ProjectiveModel model = p.model(true);
    model.intensity = &small;
    ProjectiveIcpConfig config;
    config.color_weight = 1.0f;
    EXPECT_THROW((void)align_projective(p.levels(true), model, p.T_model, config),
                 std::invalid_argument);
    std::vector<SourceLevel> levels = p.levels(true);
    levels[0].intensity = &small;
    EXPECT_THROW((void)align_projective(levels, p.model(true), p.T_model, config),
                 std::invalid_argument);
}

TEST(IcpProjective, ResultIndependentOfThreadCount) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0.002);
    const auto run = [&](int threads) {
        tbb::task_arena arena(threads);
        Result r;
        arena.execute([&] { r = align_projective(p.levels(), p.model(), p.T_model); });
        return r;
    };
    const Result a = run(1), b = run(2), c = run(2);
    for (const Result* other : {&b, &c}) {
        EXPECT_EQ(std::memcmp(a.transform.matrix().data(), other->transform.matrix().data(),
                              sizeof(double) * 16),
                  0);
        EXPECT_EQ(a.iterations, other->iterations);
        EXPECT_EQ(a.inliers, other->inliers);
        EXPECT_EQ(std::memcmp(&a.rmse, &other->rmse, sizeof(double)), 0);
        EXPECT_EQ(std::memcmp(&a.min_eigenvalue, &other->min_eigenvalue, sizeof(double)), 0);
    }
    // The plain reduction differs only in rounding.
    ProjectiveIcpConfig fast;
    fast.deterministic = false;
    const Result d = align_projective(p.levels(), p.model(), p.T_model, fast);
    EXPECT_LT(translation_error(d.transform, a.transform), 1e-6);
    EXPECT_LT(rotation_error_deg(d.transform, a.transform), 1e-4);
}

TEST(IcpProjective, RejectsBadInput) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0, 1);
    ProjectiveModel m = p.model();
    EXPECT_THROW((void)align_projective({}, m, p.T_model), std::invalid_argument);
    m.K = m.K.level(1);
    EXPECT_THROW((void)align_projective(p.levels(), m, p.T_model), std::invalid_argument);
    m = p.model();
    m.normals = nullptr;
    EXPECT_THROW((void)align_projective(p.levels(), m, p.T_model), std::invalid_argument);
}

TEST(IcpProjective, NoOverlapIsNotConverged) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0, 1);
    Eigen::Isometry3d far = p.T_model;  // turned round: the source lies behind the model camera
    far.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Result res = align_projective(p.levels(), p.model(), far);
    EXPECT_FALSE(res.converged);
    EXPECT_EQ(res.inliers, 0u);
    EXPECT_LT(translation_error(res.transform, far), 1e-12);
}

// tolerance 0 runs every iteration it is given, at whichever level they are given.
TEST(IcpProjective, ZeroToleranceRunsEveryIteration) {
    const Problem p = make_problem(corner_scene(), pose_a(), pose_b(), 0.002);
    for (int level = 0; level < 3; ++level) {
        ProjectiveIcpConfig config;
        config.iterations = {0, 0, 0};
        config.iterations[size_t(level)] = 20;
        config.tolerance = 0;
        const Result r = align_projective(p.levels(), p.model(), p.T_source, config);
        EXPECT_EQ(r.iterations, 20) << "level " << level;
    }
}

// ---------------------------------------------------------------------------------------------
// Rolling shutter

namespace {

/// The camera pose of row v of h in a rolling-shutter frame: the middle row at T_mid, and the
/// camera moving at the constant velocity that brought it from T_previous (the frame before,
/// one frame interval earlier) to T_mid, rows read out over `readout` of that interval
/// (the motion model of icp::RollingShutter).
Eigen::Isometry3d row_pose(const Eigen::Isometry3d& T_previous, const Eigen::Isometry3d& T_mid,
                           double readout, int v, int h) {
    const Eigen::Isometry3d M = T_previous.inverse() * T_mid;
    const Eigen::AngleAxisd turn(M.rotation());
    const double tau = readout * ((v + 0.5) / h - 0.5);
    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
    D.linear() = Eigen::AngleAxisd(tau * turn.angle(), turn.axis()).toRotationMatrix();
    D.translation() = tau * M.translation();
    return T_mid * D;
}

/// Renders a rolling-shutter frame: each row from its own pose, in the middle row's camera
/// frame (how the sensor reports it: one image, one frame).
Maps render_rolling(const Scene& scene, const Intrinsics& K, const Eigen::Isometry3d& T_previous,
                    const Eigen::Isometry3d& T_mid, double readout) {
    Maps m = render(scene, K, T_mid);
    for (int v = 0; v < K.height; ++v) {
        const Eigen::Isometry3d T_row = row_pose(T_previous, T_mid, readout, v, K.height);
        const Maps row = render(scene, K, T_row, 0.0, 1, v);
        // The sensor reports each row's points in that row's own camera.
        for (int u = 0; u < K.width; ++u) {
            m.vertices(u, v) = row.vertices(u, v);
            m.normals(u, v) = row.normals(u, v);
        }
    }
    return m;
}

}  // namespace

TEST(IcpProjective, RollingShutterFrameIsTrackedToItsMiddleRowsPose) {
    // The camera turns 3 degrees and moves 5 cm between frames; this frame's rows are read out
    // over the whole interval, so its top and bottom rows see the scene from poses a full
    // frame's motion apart.
    const Scene scene = corner_scene();
    const Eigen::Isometry3d T_previous = pose_a(), T_mid = pose_b();
    Problem p = make_problem(scene, T_previous, T_mid, 0.0, 3);
    const double readout = 0.5;
    for (int l = 0; l < 3; ++l)
        p.source[size_t(l)] = render_rolling(scene, p.K.level(l), T_previous, T_mid, readout);

    const Result global = align_projective(p.levels(), p.model(), T_previous);
    const Result rolling = align_projective(p.levels(), p.model(), T_previous, {},
                                            RollingShutter{readout, T_previous});
    const double global_dt = translation_error(global.transform, T_mid);
    const double global_dr = rotation_error_deg(global.transform, T_mid);
    const double rolling_dt = translation_error(rolling.transform, T_mid);
    const double rolling_dr = rotation_error_deg(rolling.transform, T_mid);
    std::cout << "global shutter model: " << global_dt * 1e3 << " mm, " << global_dr
              << " deg; rolling: " << rolling_dt * 1e3 << " mm, " << rolling_dr << " deg\n";
    // Taken as a global-shutter frame, the skewed geometry biases the pose by millimetres;
    // modelled, the middle row's pose comes back as from a global-shutter frame.
    EXPECT_GT(global_dt, 3e-3);
    EXPECT_LT(rolling_dt, 1e-3);
    EXPECT_LT(rolling_dr, 0.05);
    EXPECT_LT(rolling.rmse, 1e-3);

    // A global-shutter frame is left as it was by readout 0.
    const Problem plain = make_problem(scene, T_previous, T_mid);
    const Result a = align_projective(plain.levels(), plain.model(), T_previous);
    const Result b = align_projective(plain.levels(), plain.model(), T_previous, {},
                                      RollingShutter{0.0, T_previous});
    EXPECT_TRUE(a.transform.isApprox(b.transform, 0.0));
}
