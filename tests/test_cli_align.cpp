// `vscan align` end to end: files in, transform out, errors that name the file.
#include <cstdio>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "icp/point_cloud.hpp"
#include "icp/registration.hpp"
#include "io/mesh_io.hpp"
#include "raycast/mesh_correspondence.hpp"
#include "run_command.hpp"
#include "temp_dir.hpp"

namespace vscan {
namespace {

const std::string kVscan = VSCAN_BINARY_DIR "/tools/vscan";

/// Runs a command, returns its exit code and stdout (stderr appended with 2>&1 by the caller).
int run(const std::string& cmd, std::string* out = nullptr) {
    return test_util::run_command(cmd, out);
}

/// A lumpy sphere as a triangle mesh (latitude-longitude grid), optionally moved by T.
TriMesh blob_mesh(const Eigen::Isometry3f& T, int rings = 60, int segments = 120) {
    TriMesh m;
    std::vector<TriMesh::VertexHandle> v;
    for (int i = 0; i <= rings; ++i)
        for (int j = 0; j < segments; ++j) {
            const float th = float(M_PI) * float(i) / float(rings);
            const float ph = 2.0f * float(M_PI) * float(j) / float(segments);
            const Eigen::Vector3f d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                                    std::cos(th));
            const float r = 1.0f + 0.25f * std::sin(3.0f * d.x() + 1.0f) * std::cos(2.0f * d.y()) +
                            0.15f * std::sin(5.0f * d.z() + 0.5f * d.x()) + 0.2f * d.x() * d.y();
            const Eigen::Vector3f p = T * (r * d);
            v.push_back(m.add_vertex({p.x(), p.y(), p.z()}));
        }
    for (int i = 0; i < rings; ++i)
        for (int j = 0; j < segments; ++j) {
            const int j1 = (j + 1) % segments;
            const auto a = v[size_t(i * segments + j)], b = v[size_t(i * segments + j1)];
            const auto c = v[size_t((i + 1) * segments + j)],
                       d = v[size_t((i + 1) * segments + j1)];
            add_triangle_keep(m, a, c, b);
            add_triangle_keep(m, b, c, d);
        }
    // Normals for the writers (the poles' degenerate triangles give none: +z there).
    m.request_face_normals();
    m.update_normals();
    for (auto vh : m.vertices()) {
        const auto n = m.normal(vh);
        if (!std::isfinite(n[0] + n[1] + n[2])) m.set_normal(vh, {0, 0, 1});
    }
    return m;
}

Eigen::Isometry3f test_transform() {
    Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
    T.linear() =
        Eigen::AngleAxisf(0.6f, Eigen::Vector3f(1, 2, 0.5f).normalized()).toRotationMatrix();
    T.translation() = Eigen::Vector3f(0.2f, -0.1f, 0.15f);
    return T;
}

/// A point cloud file: the vertices only, with 25 % uniform outliers.
void write_cloud_with_outliers(const std::string& path, const TriMesh& mesh) {
    TriMesh cloud;
    for (auto v : mesh.vertices()) cloud.add_vertex(mesh.point(v));
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-1.6f, 1.6f);
    const size_t n = mesh.n_vertices() / 4;
    for (size_t i = 0; i < n; ++i) cloud.add_vertex({u(rng), u(rng), u(rng)});
    write_mesh(path, cloud);
}

TEST(CliAlign, RecoversTheTransformAndWritesIt) {
    test_util::TempDir dir("cli_align");
    const Eigen::Isometry3f T = test_transform();  // target = T * source
    write_cloud_with_outliers(dir.file("source.ply"), blob_mesh(Eigen::Isometry3f::Identity()));
    write_mesh(dir.file("target.obj"), blob_mesh(T, 70, 130));
    std::string out;
    const std::string cmd = kVscan + " align " + dir.file("source.ply") + " " +
                            dir.file("target.obj") + " -o " + dir.file("aligned.ply") +
                            " --output-transform " + dir.file("T.txt") + " --json";
    ASSERT_EQ(run(cmd, &out), 0) << out;
    const auto j = nlohmann::json::parse(out);
    Eigen::Matrix4d M;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) M(r, c) = j["transform"][r][c];
    const Eigen::Matrix3d dR = M.topLeftCorner<3, 3>().transpose() * T.linear().cast<double>();
    EXPECT_LT(Eigen::AngleAxisd(dR).angle() * 180.0 / M_PI, 0.2);
    EXPECT_LT((M.topRightCorner<3, 1>() - T.translation().cast<double>()).norm(), 0.005);
    EXPECT_GT(j["inlier_ratio"].get<double>(), 0.5);
    EXPECT_GT(j["iterations"].get<int>(), 0);

    // Four lines of four numbers, equal to the printed transform.
    std::ifstream in(dir.file("T.txt"));
    Eigen::Matrix4d F;
    for (int i = 0; i < 16; ++i) ASSERT_TRUE(in >> F(i / 4, i % 4));
    EXPECT_LT((F - M).norm(), 1e-6);
    const TriMesh aligned = read_mesh(dir.file("aligned.ply"));
    EXPECT_GT(aligned.n_vertices(), 0u);

    // --init with the answer, and the plain-text report.
    ASSERT_EQ(run(kVscan + " align " + dir.file("source.ply") + " " + dir.file("target.obj") +
                      " --init " + dir.file("T.txt") + " --method point --max-iterations 10",
                  &out),
              0)
        << out;
    EXPECT_NE(out.find("transform (source -> target)"), std::string::npos);
    EXPECT_NE(out.find("inlier ratio"), std::string::npos);
}

TEST(CliAlign, ErrorsNameTheFile) {
    test_util::TempDir dir("cli_align_errors");
    std::string out;
    const std::string missing = dir.file("missing.ply");
    write_mesh(dir.file("t.ply"), blob_mesh(Eigen::Isometry3f::Identity(), 10, 20));
    EXPECT_NE(run(kVscan + " align " + missing + " " + dir.file("t.ply") + " 2>&1", &out), 0);
    EXPECT_NE(out.find("vscan align: error"), std::string::npos) << out;
    EXPECT_NE(out.find(missing), std::string::npos) << out;

    std::ofstream(dir.file("bad.txt")) << "1 0 0\n0 1\n";
    EXPECT_NE(run(kVscan + " align " + dir.file("t.ply") + " " + dir.file("t.ply") + " --init " +
                      dir.file("bad.txt") + " 2>&1",
                  &out),
              0);
    EXPECT_NE(out.find(dir.file("bad.txt")), std::string::npos) << out;
    EXPECT_NE(out.find("16 numbers"), std::string::npos) << out;
}

// The Embree adapter as a registration target: exact closest points on the triangles.
TEST(MeshTarget, RegistersAgainstTheTriangleMesh) {
    const Eigen::Isometry3f T = test_transform();
    const TriMesh target = blob_mesh(Eigen::Isometry3f::Identity(), 80, 160);
    const raycast::MeshScene scene(target);
    const raycast::MeshCorrespondence search(scene);
    icp::PointCloud source;
    const TriMesh moved = blob_mesh(T, 50, 90);
    for (auto v : moved.vertices()) {
        const auto& p = moved.point(v);
        source.points.emplace_back(p[0], p[1], p[2]);
    }
    // From 10 deg off the answer T^-1 (source = T * target), point-to-plane on the mesh.
    Eigen::Isometry3d T0 = T.inverse().cast<double>();
    T0.linear() =
        Eigen::AngleAxisd(0.17, Eigen::Vector3d::UnitZ()).toRotationMatrix() * T0.linear();
    icp::IcpConfig c;
    c.max_distance = 0.5f;
    c.kernel.scale = 0.2f;
    c.max_iterations = 40;
    const icp::Result r = icp::register_rigid(source, search, T0, c);
    const Eigen::Isometry3d expected = T.inverse().cast<double>();
    EXPECT_LT(Eigen::AngleAxisd(r.transform.linear().transpose() * expected.linear()).angle() *
                  180.0 / M_PI,
              0.05);
    EXPECT_LT((r.transform.translation() - expected.translation()).norm(), 1e-3);
    EXPECT_LT(r.rmse, 1e-3);  // the vertices lie on a finer tessellation of the same surface
}

}  // namespace
}  // namespace vscan
