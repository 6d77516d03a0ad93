// MeshScene (Embree): rendered depth, normals, colours against analytic values; closest-point
// queries against hand-computed distances and brute force.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "raycast/mesh_raycast.hpp"
#include "test_cameras.hpp"

namespace {

using vscan::Intrinsics;
using vscan::TriMesh;
using vscan::raycast::MeshScene;
using Vec3 = Eigen::Vector3f;

Intrinsics test_camera() { return vscan::test_util::pinhole(640, 480, 500); }

TriMesh::VertexHandle add_vertex(TriMesh& m, const Vec3& p, const Vec3& n,
                                 const OpenMesh::Vec3uc& c) {
    const auto vh = m.add_vertex(TriMesh::Point(p.x(), p.y(), p.z()));
    m.set_normal(vh, TriMesh::Normal(n.x(), n.y(), n.z()));
    m.set_color(vh, c);
    return vh;
}

// Axis-aligned box with outward faces (counter-clockwise seen from outside), one quad (two
// triangles) per side with its own vertices so that vertex normals are the face normals.
TriMesh make_box(const Vec3& lo, const Vec3& hi, OpenMesh::Vec3uc color = {255, 0, 0}) {
    TriMesh m;
    for (int axis = 0; axis < 3; ++axis) {
        for (int side = 0; side < 2; ++side) {
            const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
            Vec3 n = Vec3::Zero();
            n[axis] = side ? 1.0f : -1.0f;
            Vec3 corner[4];
            const float s[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
            for (int k = 0; k < 4; ++k) {
                Vec3 p;
                p[axis] = side ? hi[axis] : lo[axis];
                p[a1] = s[k][0] ? hi[a1] : lo[a1];
                p[a2] = s[k][1] ? hi[a2] : lo[a2];
                corner[k] = p;
            }
            // (a1, a2, axis) is right-handed, so the order above is counter-clockwise seen
            // from +axis; reverse it for the negative side.
            TriMesh::VertexHandle vh[4];
            for (int k = 0; k < 4; ++k) vh[k] = add_vertex(m, corner[side ? k : 3 - k], n, color);
            m.add_face(vh[0], vh[1], vh[2]);
            m.add_face(vh[0], vh[2], vh[3]);
        }
    }
    return m;
}

// UV sphere with its poles on the z axis; smooth vertex normals.
TriMesh make_sphere(const Vec3& c, float r, int rings, int segments) {
    TriMesh m;
    std::vector<TriMesh::VertexHandle> vh;
    for (int i = 0; i <= rings; ++i) {
        const float th = float(M_PI) * float(i) / float(rings);
        for (int j = 0; j < segments; ++j) {
            const float ph = 2.0f * float(M_PI) * float(j) / float(segments);
            const Vec3 n(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            vh.push_back(add_vertex(m, c + r * n, n, {0, 255, 0}));
        }
    }
    auto id = [&](int i, int j) { return vh[size_t(i) * segments + (j % segments)]; };
    for (int i = 0; i < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            // Outward: counter-clockwise seen from outside.
            if (i > 0) m.add_face(id(i, j), id(i + 1, j), id(i, j + 1));
            if (i + 1 < rings) m.add_face(id(i, j + 1), id(i + 1, j), id(i + 1, j + 1));
        }
    return m;
}

Eigen::Isometry3d identity() { return Eigen::Isometry3d::Identity(); }

TEST(MeshRaycast, FrontoParallelBoxFaceDepth) {
    const MeshScene scene(make_box({-0.5f, -0.5f, 2.0f}, {0.5f, 0.5f, 3.0f}));
    EXPECT_EQ(scene.triangle_count(), 12u);
    const auto K = test_camera();
    const auto r = scene.render(K, identity());
    ASSERT_EQ(r.depth.width, 640);
    ASSERT_EQ(r.depth.height, 480);
    // The face z = 2 spans |x| <= 0.5 at 2 m: pixels within 125 of the centre.
    for (int v = 140; v < 340; v += 7)
        for (int u = 220; u < 420; u += 7) {
            ASSERT_NEAR(r.depth(u, v), 2.0f, 1e-4f) << u << "," << v;
            EXPECT_NEAR(r.normals(u, v).z(), -1.0f, 1e-5f);
            EXPECT_GE(r.face(u, v), 0);
            EXPECT_EQ(r.color(u, v), vscan::Rgb8(255, 0, 0));
        }
    EXPECT_NEAR(r.depth(320, 240), 2.0f, 1e-4f);
    // A corner pixel misses the box.
    EXPECT_EQ(r.depth(0, 0), 0.0f);
    EXPECT_EQ(r.face(0, 0), -1);
    EXPECT_FALSE(vscan::valid(r.normals(0, 0)));
    EXPECT_EQ(r.color(0, 0), vscan::Rgb8(0, 0, 0));
    // Edge of the face: u = 319.5 + 500 * 0.5 / 2 = 444.5, so 444 is in and 445 out.
    EXPECT_NEAR(r.depth(444, 240), 2.0f, 1e-4f);
    EXPECT_EQ(r.depth(445, 240), 0.0f);
}

TEST(MeshRaycast, PoseMovesTheCamera) {
    const MeshScene scene(make_box({1.5f, -0.5f, -0.5f}, {2.5f, 0.5f, 0.5f}));
    // Camera at (-0.5, 0, 0) looking along world +x: camera z = world x, camera x = world -y,
    // camera y = world -z (a proper rotation). The face x = 1.5 is 2 m ahead.
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    Eigen::Matrix3d R;
    R.col(0) = Eigen::Vector3d(0, -1, 0);
    R.col(1) = Eigen::Vector3d(0, 0, -1);
    R.col(2) = Eigen::Vector3d(1, 0, 0);
    T.linear() = R;
    T.translation() = Eigen::Vector3d(-0.5, 0, 0);
    const auto r = scene.render(test_camera(), T);
    EXPECT_NEAR(r.depth(320, 240), 2.0f, 1e-4f);
    EXPECT_NEAR(r.depth(400, 300), 2.0f, 1e-4f);
    EXPECT_NEAR(r.normals(400, 300).z(), -1.0f, 1e-5f);
}

TEST(MeshRaycast, SphereDepthMatchesRaySphereIntersection) {
    const Vec3 c(0.1f, -0.05f, 3.0f);
    const float radius = 0.5f;
    const MeshScene scene(make_sphere(c, radius, 180, 360));
    const auto K = test_camera();
    const auto r = scene.render(K, identity());
    // Inscribed polygon: the surface is at most r (1 - cos(pi / 180)) = 0.08 mm inside the
    // sphere, and lies between the sphere and that; allow 0.5 mm.
    int checked = 0;
    for (int v = 150; v < 330; v += 5)
        for (int u = 230; u < 420; u += 5) {
            const Vec3 d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0f);
            // |t d - c|^2 = r^2, nearest root.
            const float a = d.squaredNorm(), b = -2.0f * d.dot(c),
                        cc = c.squaredNorm() - radius * radius;
            const float disc = b * b - 4 * a * cc;
            if (disc < 0.05f) continue;  // skip grazing rays near the silhouette
            const float t = (-b - std::sqrt(disc)) / (2 * a);
            ASSERT_GT(r.depth(u, v), 0.0f) << u << "," << v;
            EXPECT_NEAR(r.depth(u, v), t, 5e-4f) << u << "," << v;
            // Interpolated normal ~ the sphere's normal at the hit.
            const Vec3 n_true = (t * d - c).normalized();
            EXPECT_GT(r.normals(u, v).dot(n_true), 0.999f);
            ++checked;
        }
    EXPECT_GT(checked, 500);
}

TEST(MeshRaycast, BackFaceCullingSeesThroughFromInside) {
    const MeshScene scene(make_box({-2, -2, -2}, {2, 2, 2}));
    const auto K = test_camera();
    const auto plain = scene.render(K, identity());
    EXPECT_NEAR(plain.depth(320, 240), 2.0f, 1e-4f);
    vscan::raycast::RenderOptions culled;
    culled.cull_back_faces = true;
    // Inside the box every face is seen from behind.
    const auto r = scene.render(K, identity(), culled);
    EXPECT_EQ(r.depth(320, 240), 0.0f);
    EXPECT_EQ(r.face(10, 10), -1);
    // From outside, the front face (z = -2, normal -z) is kept.
    Eigen::Isometry3d T = identity();
    T.translation() = Eigen::Vector3d(0, 0, -5);
    const auto r2 = scene.render(K, T, culled);
    EXPECT_NEAR(r2.depth(320, 240), 3.0f, 1e-4f);
}

TEST(MeshRaycast, DepthRangeOptions) {
    const MeshScene scene(make_box({-0.5f, -0.5f, 2.0f}, {0.5f, 0.5f, 3.0f}));
    vscan::raycast::RenderOptions o;
    o.min_depth = 2.5f;  // skips the front face: the back face at 3 m is seen from inside
    auto r = scene.render(test_camera(), identity(), o);
    EXPECT_NEAR(r.depth(320, 240), 3.0f, 1e-4f);
    EXPECT_NEAR(r.normals(320, 240).z(), -1.0f, 1e-5f);  // flipped to face the camera
    o.min_depth = 0;
    o.max_depth = 1.5f;
    r = scene.render(test_camera(), identity(), o);
    EXPECT_EQ(r.depth(320, 240), 0.0f);
}

TEST(MeshRaycast, MeshWithoutColoursRendersGrey) {
    TriMesh m = make_box({-0.5f, -0.5f, 2.0f}, {0.5f, 0.5f, 3.0f}, {0, 0, 0});
    const MeshScene scene(m);
    EXPECT_FALSE(scene.has_colors());
    EXPECT_TRUE(scene.has_vertex_normals());
    const auto r = scene.render(test_camera(), identity());
    EXPECT_EQ(r.color(320, 240), vscan::Rgb8(200, 200, 200));
}

TEST(MeshRaycast, EmptyMesh) {
    const MeshScene scene{TriMesh{}};
    const auto r = scene.render(test_camera(), identity());
    EXPECT_EQ(r.depth(320, 240), 0.0f);
    EXPECT_TRUE(std::isinf(scene.closest_point(Vec3::Zero())));
    EXPECT_FALSE(scene.occluded(Vec3::Zero(), Vec3::Ones()));
}

TEST(MeshRaycast, ClosestPointOnTriangleRegions) {
    using vscan::raycast::closest_point_on_triangle;
    const Vec3 a(0, 0, 0), b(1, 0, 0), c(0, 1, 0);
    auto near = [](const Vec3& x, const Vec3& y) { return (x - y).norm() < 1e-6f; };
    EXPECT_TRUE(near(closest_point_on_triangle({0.2f, 0.2f, 0.5f}, a, b, c), {0.2f, 0.2f, 0}));
    EXPECT_TRUE(near(closest_point_on_triangle({0.5f, -0.3f, 0.4f}, a, b, c), {0.5f, 0, 0}));
    EXPECT_TRUE(near(closest_point_on_triangle({-0.3f, 0.5f, 0}, a, b, c), {0, 0.5f, 0}));
    EXPECT_TRUE(near(closest_point_on_triangle({1, 1, 0}, a, b, c), {0.5f, 0.5f, 0}));
    EXPECT_TRUE(near(closest_point_on_triangle({-0.3f, -0.4f, 0}, a, b, c), a));
    EXPECT_TRUE(near(closest_point_on_triangle({2, -0.5f, 1}, a, b, c), b));
    EXPECT_TRUE(near(closest_point_on_triangle({-0.1f, 3, -1}, a, b, c), c));
    // Degenerate (collinear) triangle: the closest point of its segment.
    EXPECT_TRUE(near(closest_point_on_triangle({0.5f, 1, 0}, a, b, {2, 0, 0}), {0.5f, 0, 0}));
}

TEST(MeshRaycast, ClosestPointQueries) {
    TriMesh m;
    const auto v0 = add_vertex(m, {0, 0, 0}, {0, 0, 1}, {1, 1, 1});
    const auto v1 = add_vertex(m, {1, 0, 0}, {0, 0, 1}, {1, 1, 1});
    const auto v2 = add_vertex(m, {0, 1, 0}, {0, 0, 1}, {1, 1, 1});
    m.add_face(v0, v1, v2);
    const MeshScene scene(m);
    Vec3 q;
    int face = -7;
    // Above the face.
    EXPECT_NEAR(scene.closest_point({0.25f, 0.25f, 0.3f}, &q, &face), 0.3f, 1e-6f);
    EXPECT_NEAR((q - Vec3(0.25f, 0.25f, 0)).norm(), 0, 1e-6f);
    EXPECT_EQ(face, 0);
    // Near the edge v0-v1: 0.3 below it and 0.4 above the plane -> 0.5.
    EXPECT_NEAR(scene.closest_point({0.5f, -0.3f, 0.4f}, &q), 0.5f, 1e-6f);
    EXPECT_NEAR((q - Vec3(0.5f, 0, 0)).norm(), 0, 1e-6f);
    // Near the vertex v1: offset (0.3, -0.4, 1.2) -> 1.3.
    EXPECT_NEAR(scene.closest_point({1.3f, -0.4f, 1.2f}, &q), 1.3f, 1e-6f);
    EXPECT_NEAR((q - Vec3(1, 0, 0)).norm(), 0, 1e-6f);
    // Beyond the hypotenuse.
    EXPECT_NEAR(scene.closest_point({1, 1, 0}), std::sqrt(0.5f), 1e-6f);
}

TEST(MeshRaycast, ClosestPointMatchesBruteForce) {
    const TriMesh sphere = make_sphere({0.3f, 0.1f, -0.2f}, 0.7f, 24, 48);
    TriMesh m = make_box({1, 1, 1}, {1.5f, 2, 1.2f});
    // Merge the sphere into the box mesh.
    std::vector<TriMesh::VertexHandle> map;
    for (const auto vh : sphere.vertices()) {
        const auto& p = sphere.point(vh);
        map.push_back(add_vertex(m, {p[0], p[1], p[2]}, {0, 0, 1}, {0, 0, 0}));
    }
    for (const auto fh : sphere.faces()) {
        std::vector<TriMesh::VertexHandle> f;
        for (const auto vh : sphere.fv_range(fh)) f.push_back(map[vh.idx()]);
        m.add_face(f);
    }
    const MeshScene scene(m);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> U(-2.0f, 3.0f);
    for (int i = 0; i < 300; ++i) {
        const Vec3 p(U(rng), U(rng), U(rng));
        float best = std::numeric_limits<float>::infinity();
        for (const auto fh : m.faces()) {
            Vec3 t[3];
            int k = 0;
            for (const auto vh : m.fv_range(fh)) {
                const auto& x = m.point(vh);
                t[k++] = Vec3(x[0], x[1], x[2]);
            }
            best = std::min(
                best, (vscan::raycast::closest_point_on_triangle(p, t[0], t[1], t[2]) - p).norm());
        }
        Vec3 q;
        const float d = scene.closest_point(p, &q);
        ASSERT_NEAR(d, best, 1e-5f) << i;
        EXPECT_NEAR((q - p).norm(), d, 1e-5f);
    }
}

TEST(MeshRaycast, Occluded) {
    const MeshScene scene(make_box({-0.5f, -0.5f, 2.0f}, {0.5f, 0.5f, 3.0f}));
    EXPECT_TRUE(scene.occluded({0, 0, 0}, {0, 0, 5}));
    EXPECT_FALSE(scene.occluded({0, 0, 0}, {0, 0, 1.9f}));
    EXPECT_FALSE(scene.occluded({1, 0, 0}, {1, 0, 5}));
    // End point on the surface itself is not an occluder.
    EXPECT_FALSE(scene.occluded({0, 0, 0}, {0, 0, 2.0f}));
}

TEST(MeshRaycast, AutoViewpointFramesTheMesh) {
    const Vec3 lo(-0.3f, 0.2f, 1.0f), hi(0.9f, 0.6f, 1.4f);
    const TriMesh m = make_box(lo, hi);
    const MeshScene scene(m);
    const auto K = test_camera();
    for (const Vec3& up : {Vec3(0, -1, 0), Vec3(0, 0, 1)}) {
        const Eigen::Isometry3d T = vscan::raycast::auto_viewpoint(m, K, up);
        // All eight corners project into the image, in front of the camera.
        for (int k = 0; k < 8; ++k) {
            const Vec3 corner((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(),
                              (k & 4) ? hi.z() : lo.z());
            const Vec3 pc = (T.inverse() * corner.cast<double>()).cast<float>();
            float u, v;
            ASSERT_TRUE(K.project(pc, u, v));
            EXPECT_GE(u, 0);
            EXPECT_LT(u, K.width);
            EXPECT_GE(v, 0);
            EXPECT_LT(v, K.height);
        }
        // The box fills the picture: its hits span at least 90 % of the width or the height
        // (the fit is 95 % on the binding axis), centred within a few pixels.
        const auto r = scene.render(K, T);
        EXPECT_GT(r.depth(320, 240), 0.0f);
        int u0 = K.width, u1 = -1, v0 = K.height, v1 = -1;
        for (int v = 0; v < K.height; ++v)
            for (int u = 0; u < K.width; ++u)
                if (r.depth(u, v) > 0) {
                    u0 = std::min(u0, u), u1 = std::max(u1, u);
                    v0 = std::min(v0, v), v1 = std::max(v1, v);
                }
        EXPECT_TRUE(u1 - u0 + 1 >= 0.9 * K.width || v1 - v0 + 1 >= 0.9 * K.height)
            << u0 << ".." << u1 << " x " << v0 << ".." << v1;
        EXPECT_NEAR(0.5 * (u0 + u1), 0.5 * (K.width - 1), 0.03 * K.width);
        EXPECT_NEAR(0.5 * (v0 + v1), 0.5 * (K.height - 1), 0.03 * K.height);
        // Its image "up" (-y) is the world up.
        const Vec3 cam_up_world = -(T.linear() * Eigen::Vector3d::UnitY()).cast<float>();
        EXPECT_GT(cam_up_world.dot(up), 0.5f);
        // And from the front-upper-right: the camera sits above the centre.
        const Vec3 eye = T.translation().cast<float>();
        EXPECT_GT((eye - 0.5f * (lo + hi)).dot(up), 0.0f);
    }
    // Camera convention default: up is -y.
    const Eigen::Isometry3d T = vscan::raycast::auto_viewpoint(m, K);
    EXPECT_TRUE(T.isApprox(vscan::raycast::auto_viewpoint(m, K, Vec3(0, -1, 0))));
}

TEST(MeshRaycast, ShadeIsLambertPlusAmbient) {
    const MeshScene scene(make_box({-0.5f, -0.5f, 2.0f}, {0.5f, 0.5f, 3.0f}, {200, 100, 50}));
    const auto r = scene.render(test_camera(), identity());
    // Light straight from the camera: full intensity (0.3 ambient + 0.7 diffuse).
    auto img = vscan::raycast::shade(r, {0, 0, -1});
    EXPECT_EQ(img(320, 240), vscan::Rgb8(200, 100, 50));
    // Light at 60 degrees: 0.3 + 0.7 * 0.5 = 0.65.
    img = vscan::raycast::shade(r, {std::sqrt(3.0f), 0, -1});
    EXPECT_EQ(img(320, 240), vscan::Rgb8(130, 65, 33));
    // Background.
    EXPECT_EQ(img(0, 0), vscan::Rgb8(30, 30, 30));
}

}  // namespace
