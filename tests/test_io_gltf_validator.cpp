// Runs the Khronos glTF-Validator (installed by tools/setup.sh into .tools/) on our .glb output.
#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "io/gltf_morph.hpp"
#include "io/gltf_skin.hpp"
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

/// A hand-like skeleton: a wrist and five fingers of three joints each, a box (8 vertices, 12
/// triangles) around every bone; coloured when `colored`.
SkinnedMesh skinned_hand(bool colored) {
    SkinnedMesh mesh;
    const auto add_joint = [&](const std::string& name, int parent, const Eigen::Vector3d& t,
                               const Eigen::Quaterniond& q) {
        SkinJoint joint;
        joint.name = name;
        joint.parent = parent;
        joint.rest_translation = t;
        joint.rest_rotation = q;
        mesh.joints.push_back(joint);
        return int(mesh.joints.size()) - 1;
    };
    std::vector<Eigen::Isometry3d> global;
    add_joint("wrist", -1, Eigen::Vector3d(0.1, 0.2, 0.5), Eigen::Quaterniond::Identity());
    for (int f = 0; f < 5; ++f) {
        int parent = 0;
        for (int s = 0; s < 3; ++s) {
            const Eigen::Vector3d t =
                s == 0 ? Eigen::Vector3d(0.02 * (f - 2), 0.08, 0) : Eigen::Vector3d(0, 0.03, 0);
            const Eigen::Quaterniond q(Eigen::AngleAxisd(0.1 * (f - 2), Eigen::Vector3d::UnitZ()));
            parent = add_joint("finger" + std::to_string(f) + "_" + std::to_string(s), parent, t,
                               s == 0 ? q : Eigen::Quaterniond::Identity());
        }
    }
    for (size_t j = 0; j < mesh.joints.size(); ++j) {
        const SkinJoint& joint = mesh.joints[j];
        Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
        local.translate(joint.rest_translation);
        local.rotate(joint.rest_rotation);
        global.push_back(j == 0 ? local : global[size_t(joint.parent)] * local);
        // A box from the joint along its local +y, in the model frame.
        const auto base = uint32_t(mesh.positions.size());
        const double length = j == 0 ? 0.08 : 0.03, half = j == 0 ? 0.05 : 0.008;
        for (int i = 0; i < 8; ++i) {
            const Eigen::Vector3d corner((i & 1) ? half : -half, (i & 2) ? length : 0.0,
                                         (i & 4) ? half : -half);
            mesh.positions.push_back((global[j] * corner).cast<float>());
            mesh.normals.push_back(
                (global[j].linear() * (corner - Eigen::Vector3d(0, length / 2, 0))).cast<float>());
            if (colored) mesh.colors.emplace_back(uint8_t(15 * j), uint8_t(30 * i), 180);
            mesh.joint.push_back(int(j));
        }
        const uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                      {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
        for (const auto& q : quads) {
            mesh.triangles.push_back({base + q[0], base + q[1], base + q[2]});
            mesh.triangles.push_back({base + q[0], base + q[2], base + q[3]});
        }
    }
    return mesh;
}

/// `frames` poses curling the fingers and moving the wrist, at 30 Hz from t0.
SkinAnimation curl(const SkinnedMesh& mesh, int frames, double t0) {
    SkinAnimation animation;
    for (int k = 0; k < frames; ++k) {
        animation.times.push_back(t0 + k / 30.0);
        std::vector<Eigen::Quaterniond> rotations;
        for (size_t j = 0; j < mesh.joints.size(); ++j) {
            Eigen::Quaterniond q =
                mesh.joints[j].rest_rotation *
                Eigen::Quaterniond(Eigen::AngleAxisd(0.15 * k, Eigen::Vector3d::UnitX()));
            if ((j + size_t(k)) % 3 == 0) q.coeffs() *= -2.0;  // same rotation, not unit
            rotations.push_back(q);
        }
        animation.rotations.push_back(rotations);
        animation.root_translations.emplace_back(0.1 + 0.01 * k, 0.2, 0.5 - 0.005 * k);
    }
    return animation;
}

/// A face-like blendshape mesh: a curved, coloured n x n grid with 10 targets (one all zero).
MorphMesh morph_face(int n) {
    MorphMesh mesh;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const float x = float(i) / float(n - 1) - 0.5f, y = float(j) / float(n - 1) - 0.5f;
            mesh.positions.emplace_back(0.15f * x, 0.2f * y, 0.05f * std::cos(2.0f * x));
            mesh.normals.emplace_back(std::sin(2.0f * x), 0.0f, 1.0f);
            mesh.colors.emplace_back(uint8_t(220), uint8_t(180 + 5 * i), uint8_t(150 + 5 * j));
        }
    for (int j = 0; j + 1 < n; ++j)
        for (int i = 0; i + 1 < n; ++i) {
            const auto a = uint32_t(j * n + i), m = uint32_t(n);
            mesh.triangles.push_back({a, a + 1, a + m + 1});
            mesh.triangles.push_back({a, a + m + 1, a + m});
        }
    for (int t = 0; t < 10; ++t) {
        mesh.target_names.push_back("shape" + std::to_string(t));
        std::vector<Eigen::Vector3f> target;
        for (const Eigen::Vector3f& p : mesh.positions)
            target.push_back(t == 9 ? Eigen::Vector3f::Zero()
                                    : Eigen::Vector3f(0.01f * std::sin(float(t) + 20 * p.x()),
                                                      -0.02f * float(t % 3) * (p.y() + 0.1f),
                                                      0.005f * float(t) * p.x() * p.y()));
        mesh.targets.push_back(target);
    }
    return mesh;
}

/// `frames` frames at 30 Hz from t0: weights in [0, 1], the head moving and turning (keys in
/// alternating hemispheres, not unit) when `pose`.
MorphAnimation morph_talk(int frames, double t0, bool pose) {
    MorphAnimation animation;
    for (int k = 0; k < frames; ++k) {
        animation.times.push_back(t0 + k / 30.0);
        std::vector<float> weights;
        for (int t = 0; t < 10; ++t)
            weights.push_back(0.5f + 0.5f * std::sin(0.3f * float(k) + float(t)));
        animation.weights.push_back(weights);
        if (!pose) continue;
        animation.translations.emplace_back(0.01 * k, -0.02, 0.6 + 0.002 * k);
        Eigen::Quaterniond q(Eigen::AngleAxisd(0.05 * k, Eigen::Vector3d(0.2, 1, 0).normalized()));
        q.coeffs() *= k % 2 ? -1.5 : 1.0;
        animation.rotations.push_back(q);
    }
    return animation;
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

TEST(GltfValidator, SkinnedAnimationHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_skin");
    const SkinnedMesh hand = skinned_hand(true);
    write_glb_skinned(dir.file("hand.glb"), hand, curl(hand, 12, 3.5));
    expect_clean(dir.file("hand.glb"));
    const nlohmann::json report = validate(dir.file("hand.glb"));
    EXPECT_EQ(report["info"]["animationCount"], 1) << report.dump(2);
    EXPECT_EQ(report["info"]["hasSkins"], true) << report.dump(2);
    EXPECT_EQ(report["issues"]["numInfos"], 0) << report["issues"].dump(2);
    EXPECT_EQ(report["issues"]["numHints"], 0) << report["issues"].dump(2);

    // Still (no animation), without colours; and a single frame.
    const SkinnedMesh plain = skinned_hand(false);
    write_glb_skinned(dir.file("still.glb"), plain);
    expect_clean(dir.file("still.glb"));
    write_glb_skinned(dir.file("one.glb"), plain, curl(plain, 1, 0.0));
    expect_clean(dir.file("one.glb"));
    // Points only.
    SkinnedMesh points = plain;
    points.triangles.clear();
    write_glb_skinned(dir.file("points.glb"), points, curl(points, 3, 0.0));
    expect_clean(dir.file("points.glb"));
    // Over 256 joints: JOINTS_0 as unsigned shorts.
    SkinnedMesh many = plain;
    for (int j = 0; j < 250; ++j) {
        SkinJoint joint;
        joint.parent = int(many.joints.size()) - 1;
        joint.rest_translation = Eigen::Vector3d(0, 0.001, 0);
        many.joints.push_back(joint);
    }
    for (size_t i = 0; i < many.joint.size(); i += 2) many.joint[i] = int(many.joints.size()) - 1;
    write_glb_skinned(dir.file("many.glb"), many, curl(many, 4, 0.0));
    expect_clean(dir.file("many.glb"));
}

TEST(GltfValidator, MorphFaceHasNoErrorsOrWarnings) {
    if (!have_validator())
        GTEST_SKIP() << "node or " << kModules / "gltf-validator"
                     << " missing";
    TempDir dir("gltf_validator_morph");
    const MorphMesh face = morph_face(12);
    const auto expect_spotless = [&](const std::string& file, int animations) {
        const nlohmann::json report = validate(file);
        const auto& issues = report["issues"];
        EXPECT_EQ(issues["numErrors"], 0) << issues.dump(2);
        EXPECT_EQ(issues["numWarnings"], 0) << issues.dump(2);
        EXPECT_EQ(issues["numInfos"], 0) << issues.dump(2);
        EXPECT_EQ(issues["numHints"], 0) << issues.dump(2);
        EXPECT_EQ(report["info"]["animationCount"], animations) << report.dump(2);
        EXPECT_EQ(report["info"]["hasMorphTargets"], true) << report.dump(2);
    };
    // Weights and the pose; weights only; no animation.
    write_glb_morph(dir.file("face.glb"), face, morph_talk(20, 1.7e9, true));
    expect_spotless(dir.file("face.glb"), 1);
    write_glb_morph(dir.file("weights.glb"), face, morph_talk(20, 0.0, false));
    expect_spotless(dir.file("weights.glb"), 1);
    write_glb_morph(dir.file("still.glb"), face);
    expect_spotless(dir.file("still.glb"), 0);
    // A single frame; rotation only; without normals, colours and names.
    write_glb_morph(dir.file("one.glb"), face, morph_talk(1, 3.0, true));
    expect_spotless(dir.file("one.glb"), 1);
    MorphAnimation turn = morph_talk(8, 0.0, true);
    turn.translations.clear();
    write_glb_morph(dir.file("turn.glb"), face, turn);
    expect_spotless(dir.file("turn.glb"), 1);
    MorphMesh plain = face;
    plain.normals.clear();
    plain.colors.clear();
    plain.target_names.clear();
    write_glb_morph(dir.file("plain.glb"), plain, morph_talk(5, 0.0, false));
    expect_spotless(dir.file("plain.glb"), 1);
    // Points only, with targets.
    MorphMesh points = face;
    points.triangles.clear();
    write_glb_morph(dir.file("points.glb"), points, morph_talk(5, 0.0, true));
    expect_clean(dir.file("points.glb"));
}
