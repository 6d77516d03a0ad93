// Runs the Khronos glTF-Validator (installed by tools/setup.sh into .tools/) on our .glb output.
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "io/mesh_io.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

using vscan::test_util::TempDir;

const fs::path kModules = fs::path(VSCAN_SOURCE_DIR) / ".tools" / "node_modules";
const fs::path kScript = fs::path(VSCAN_SOURCE_DIR) / "tests" / "validate_gltf.js";

bool have_validator() {
    return std::system("command -v node >/dev/null 2>&1") == 0 &&
           fs::exists(kModules / "gltf-validator") && fs::exists(kScript);
}

/// Runs the validator; returns its JSON report (stdout of tests/validate_gltf.js).
nlohmann::json validate(const std::string& file) {
    const std::string command =
        "node '" + kScript.string() + "' '" + kModules.string() + "' '" + file + "'";
    FILE* pipe = popen(command.c_str(), "r");
    if (!pipe) throw std::runtime_error("cannot run " + command);
    std::string output;
    char buffer[4096];
    for (size_t n; (n = fread(buffer, 1, sizeof buffer, pipe)) > 0;) output.append(buffer, n);
    pclose(pipe);
    return nlohmann::json::parse(output);
}

void expect_clean(const std::string& file) {
    const nlohmann::json report = validate(file);
    const auto& issues = report["issues"];
    EXPECT_EQ(issues["numErrors"], 0) << issues.dump(2);
    EXPECT_EQ(issues["numWarnings"], 0) << issues.dump(2);
}

/// A coloured, curved grid (n x n vertices) with some degenerate normals thrown in.
TriMesh colored_grid(int n) {
    TriMesh mesh;
    std::vector<TriMesh::VertexHandle> v;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const float x = float(i) / float(n - 1), y = float(j) / float(n - 1);
            const float z = 0.2f * std::sin(3.0f * x) * std::cos(2.0f * y);
            v.push_back(mesh.add_vertex(TriMesh::Point(x, y, z)));
            mesh.set_normal(v.back(), (i + j) % 7 == 0 ? TriMesh::Normal(0, 0, 0)
                                                       : TriMesh::Normal(-0.3f, 0.1f, 2.0f));
            mesh.set_color(v.back(), OpenMesh::Vec3uc(uint8_t(255 * x), uint8_t(255 * y), 128));
        }
    for (int j = 0; j + 1 < n; ++j)
        for (int i = 0; i + 1 < n; ++i) {
            const int a = j * n + i;
            mesh.add_face(v[size_t(a)], v[size_t(a + 1)], v[size_t(a + n + 1)]);
            mesh.add_face(v[size_t(a)], v[size_t(a + n + 1)], v[size_t(a + n)]);
        }
    return mesh;
}

}  // namespace

TEST(GltfValidator, TriangleMeshHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_mesh");
    write_glb(dir.file("grid.glb"), colored_grid(9));
    expect_clean(dir.file("grid.glb"));
}

TEST(GltfValidator, PointCloudHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_points");
    TriMesh cloud = colored_grid(5);
    cloud.request_face_status();
    cloud.request_edge_status();
    cloud.request_vertex_status();
    for (const auto fh : cloud.faces()) cloud.delete_face(fh, false);
    cloud.garbage_collection();
    ASSERT_EQ(cloud.n_faces(), 0u);
    ASSERT_EQ(cloud.n_vertices(), 25u);
    write_glb(dir.file("points.glb"), cloud);
    expect_clean(dir.file("points.glb"));
}

TEST(GltfValidator, EmptyMeshHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_empty");
    write_glb(dir.file("empty.glb"), TriMesh());
    expect_clean(dir.file("empty.glb"));
}

TEST(GltfValidator, MorphTargetAnimationHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_animation");
    const TriMesh mesh = colored_grid(6);
    std::vector<std::vector<Eigen::Vector3f>> frames;
    for (int k = 0; k < 4; ++k) {
        std::vector<Eigen::Vector3f> v;
        for (auto vh : mesh.vertices()) {
            const auto& p = mesh.point(vh);
            v.emplace_back(p[0], p[1], p[2] + 0.1f * float(k) * p[0]);
        }
        frames.push_back(v);
    }
    write_glb_animation(dir.file("anim.glb"), mesh, frames, {0.0, 0.1, 0.2, 0.3});
    expect_clean(dir.file("anim.glb"));
    const nlohmann::json report = validate(dir.file("anim.glb"));
    EXPECT_EQ(report["info"]["animationCount"], 1) << report.dump(2);
    // Bad times are refused before anything is written.
    EXPECT_THROW(write_glb_animation(dir.file("bad.glb"), mesh, frames, {0.0, 0.1, 0.1, 0.3}),
                 std::invalid_argument);
    EXPECT_FALSE(fs::exists(dir.file("bad.glb")));
}
