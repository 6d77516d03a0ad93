#include "io/gltf_skin.hpp"

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "io/gltf_buffers.hpp"

namespace vscan {

namespace {

using gltf::Builder;
using gltf::fail;

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

/// The unit quaternion of `q`; throws when it is zero or not finite.
Eigen::Quaterniond unit(const Eigen::Quaterniond& q, const std::string& path,
                        const std::string& what) {
    const double norm = q.norm();
    if (!std::isfinite(norm) || norm < 1e-12) fail(path, what + " is zero or not finite");
    return Eigen::Quaterniond(q.coeffs() / norm);
}

/// Checks everything before anything is built, so that a bad input leaves no file behind.
void check(const std::string& path, const SkinnedMesh& mesh, const SkinAnimation& animation) {
    const size_t n = mesh.positions.size(), J = mesh.joints.size();
    if (J == 0) fail(path, "the skin has no joints");
    if (J > 65536) fail(path, std::to_string(J) + " joints (at most 65536)");
    for (size_t j = 0; j < J; ++j) {
        const SkinJoint& joint = mesh.joints[j];
        if (j == 0 && joint.parent != -1)
            fail(path, "joint 0 ('" + joint.name + "') must be the root (parent -1)");
        if (j > 0 && (joint.parent < 0 || size_t(joint.parent) >= j))
            fail(path, "joint " + std::to_string(j) + " ('" + joint.name + "') has parent " +
                           std::to_string(joint.parent) + " (must be an earlier joint)");
        if (!finite(joint.rest_translation))
            fail(path, "joint " + std::to_string(j) + " has a non-finite rest translation");
        unit(joint.rest_rotation, path, "the rest rotation of joint " + std::to_string(j));
    }
    if (n == 0) fail(path, "the mesh has no vertices");
    if (n >= std::numeric_limits<uint32_t>::max()) fail(path, "too many vertices");
    if (mesh.normals.size() != n)
        fail(path, std::to_string(n) + " vertices but " + std::to_string(mesh.normals.size()) +
                       " normals");
    if (!mesh.colors.empty() && mesh.colors.size() != n)
        fail(path, std::to_string(n) + " vertices but " + std::to_string(mesh.colors.size()) +
                       " colours");
    if (mesh.joint.size() != n)
        fail(path, std::to_string(n) + " vertices but " + std::to_string(mesh.joint.size()) +
                       " vertex joints");
    for (size_t i = 0; i < n; ++i) {
        if (!mesh.positions[i].allFinite())
            fail(path, "vertex " + std::to_string(i) + " has a non-finite position");
        if (mesh.joint[i] < 0 || size_t(mesh.joint[i]) >= J)
            fail(path, "vertex " + std::to_string(i) + " has joint " +
                           std::to_string(mesh.joint[i]) + " (the skin has " + std::to_string(J) +
                           ")");
    }
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
        for (uint32_t v : mesh.triangles[t])
            if (v >= n)
                fail(path, "triangle " + std::to_string(t) + " has vertex " + std::to_string(v) +
                               " (the mesh has " + std::to_string(n) + ")");

    const size_t K = animation.times.size();
    if (animation.rotations.size() != K || animation.root_translations.size() != K)
        fail(path, std::to_string(K) + " animation times but " +
                       std::to_string(animation.rotations.size()) + " rotation frames and " +
                       std::to_string(animation.root_translations.size()) + " root translations");
    for (size_t k = 0; k < K; ++k) {
        gltf::check_time(path, animation.times, k);
        if (animation.rotations[k].size() != J)
            fail(path, "animation frame " + std::to_string(k) + " has " +
                           std::to_string(animation.rotations[k].size()) + " rotations, the skin " +
                           std::to_string(J) + " joints");
        for (size_t j = 0; j < J; ++j)
            unit(animation.rotations[k][j], path,
                 "the rotation of joint " + std::to_string(j) + " in frame " + std::to_string(k));
        if (!finite(animation.root_translations[k]))
            fail(path, "the root translation of frame " + std::to_string(k) + " is not finite");
    }
}

/// Vertex attributes, indices and the primitive of the single mesh.
tinygltf::Primitive add_primitive(Builder& b, const SkinnedMesh& mesh) {
    const size_t n = mesh.positions.size();
    tinygltf::Primitive primitive;

    primitive.attributes["POSITION"] = b.positions(mesh.positions.front().data(), n);
    primitive.attributes["NORMAL"] = b.normals(mesh.normals.front().data(), n);
    if (!mesh.colors.empty())
        primitive.attributes["COLOR_0"] = b.colors(mesh.colors.front().data(), n);

    // One joint per vertex with weight 1; the unused slots are joint 0 with weight 0 (the
    // validator warns on a non-zero joint with zero weight).
    if (mesh.joints.size() <= 256) {
        std::vector<uint8_t> joints(4 * n, 0);
        for (size_t i = 0; i < n; ++i) joints[4 * i] = uint8_t(mesh.joint[i]);
        primitive.attributes["JOINTS_0"] =
            b.accessor(b.view(joints.data(), joints.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, n);
    } else {
        std::vector<uint16_t> joints(4 * n, 0);
        for (size_t i = 0; i < n; ++i) joints[4 * i] = uint16_t(mesh.joint[i]);
        primitive.attributes["JOINTS_0"] =
            b.accessor(b.view(joints.data(), 2 * joints.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, n);
    }
    std::vector<float> weights(4 * n, 0.0f);
    for (size_t i = 0; i < n; ++i) weights[4 * i] = 1.0f;
    primitive.attributes["WEIGHTS_0"] =
        b.floats(weights, TINYGLTF_TYPE_VEC4, n, TINYGLTF_TARGET_ARRAY_BUFFER);

    b.triangles(primitive, mesh.triangles.data(), 3 * mesh.triangles.size());
    return primitive;
}

/// The joint nodes (0..J-1, rest pose) and the skin with its inverse bind matrices.
void add_skin(Builder& b, const std::vector<SkinJoint>& joints) {
    const size_t J = joints.size();
    std::vector<Eigen::Isometry3d> global(J);
    std::vector<float> ibm(16 * J);
    for (size_t j = 0; j < J; ++j) {
        const SkinJoint& joint = joints[j];
        const Eigen::Quaterniond q = joint.rest_rotation.normalized();
        tinygltf::Node node;
        node.name = joint.name;
        node.translation = {joint.rest_translation.x(), joint.rest_translation.y(),
                            joint.rest_translation.z()};
        node.rotation = {q.x(), q.y(), q.z(), q.w()};
        b.model.nodes.push_back(node);
        if (j > 0) b.model.nodes[size_t(joint.parent)].children.push_back(int(j));

        Eigen::Isometry3d local = Eigen::Isometry3d::Identity();
        local.translate(joint.rest_translation);
        local.rotate(q);
        global[j] = j == 0 ? local : global[size_t(joint.parent)] * local;
        // Column-major, as Eigen stores it; the last row exactly (0, 0, 0, 1).
        Eigen::Matrix4f inverse = global[j].inverse(Eigen::Isometry).matrix().cast<float>();
        inverse.row(3) << 0.0f, 0.0f, 0.0f, 1.0f;
        std::memcpy(&ibm[16 * j], inverse.data(), 16 * sizeof(float));
    }
    tinygltf::Skin skin;
    skin.name = "skin";
    for (size_t j = 0; j < J; ++j) skin.joints.push_back(int(j));
    skin.skeleton = 0;
    skin.inverseBindMatrices = b.floats(ibm, TINYGLTF_TYPE_MAT4, J);  // no target, no stride
    b.model.skins.push_back(skin);
}

void add_animation(Builder& b, const SkinAnimation& animation, size_t J) {
    const size_t K = animation.times.size();
    const int input = b.key_times(gltf::from_first(animation.times));
    tinygltf::Animation gltf;
    gltf.name = "tracking";
    for (size_t j = 0; j < J; ++j) {
        const auto rotations =
            gltf::rotation_keys(K, [&](size_t k) { return animation.rotations[k][j]; });
        b.channel(gltf, input, rotations, TINYGLTF_TYPE_VEC4, K, int(j), "rotation");
    }
    b.channel(gltf, input, gltf::translation_keys(animation.root_translations), TINYGLTF_TYPE_VEC3,
              K, 0, "translation");
    b.model.animations.push_back(gltf);
}

}  // namespace

void write_glb_skinned(const std::string& path, const SkinnedMesh& mesh,
                       const SkinAnimation& animation) {
    check(path, mesh, animation);
    const size_t J = mesh.joints.size();
    Builder b;

    tinygltf::Mesh gltf_mesh;
    gltf_mesh.primitives.push_back(add_primitive(b, mesh));
    b.model.meshes.push_back(gltf_mesh);
    add_skin(b, mesh.joints);
    if (!animation.times.empty()) add_animation(b, animation, J);

    // The skinned mesh node sits at the scene root without a transform of its own (glTF ignores
    // it); the joint hierarchy is a second root of the scene.
    tinygltf::Node node;
    node.name = "mesh";
    node.mesh = 0;
    node.skin = 0;
    b.model.nodes.push_back(node);
    b.scene({int(J), 0});
    b.write(path);
}

}  // namespace vscan
