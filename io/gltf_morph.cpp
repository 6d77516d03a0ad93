#include "io/gltf_morph.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "io/gltf_buffers.hpp"

namespace vscan {

namespace {

using gltf::Builder;
using gltf::fail;

std::string str(size_t i) { return std::to_string(i); }

/// Whether `s` is well-formed UTF-8 (JSON strings must be; the encoder throws otherwise).
bool utf8(const std::string& s) {
    for (size_t i = 0; i < s.size();) {
        const auto c = uint8_t(s[i]);
        const size_t extra = c < 0x80           ? 0
                             : (c >> 5) == 0x6  ? 1
                             : (c >> 4) == 0xE  ? 2
                             : (c >> 3) == 0x1E ? 3
                                                : 4;
        if (extra == 4 || i + extra >= s.size()) return false;
        uint32_t code = extra == 0 ? c : c & (0x3Fu >> extra);
        for (size_t k = 1; k <= extra; ++k) {
            const auto d = uint8_t(s[i + k]);
            if ((d >> 6) != 0x2) return false;
            code = code << 6 | (d & 0x3Fu);
        }
        // Overlong forms, UTF-16 surrogates and code points past U+10FFFF are not UTF-8.
        static const uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
        if (code < kMin[extra] || (code >= 0xD800 && code <= 0xDFFF) || code > 0x10FFFF)
            return false;
        i += extra + 1;
    }
    return true;
}

/// The bytes of the binary chunk (every view padded to 4 bytes; all of them are multiples of 4).
size_t buffer_bytes(const MorphMesh& mesh, const MorphAnimation& animation) {
    const size_t n = mesh.positions.size(), T = mesh.targets.size(), K = animation.times.size();
    size_t bytes = 12 * n * (1 + T) + 12 * mesh.normals.size() + 4 * mesh.colors.size() +
                   12 * mesh.triangles.size();
    if (K > 0)
        bytes +=
            4 * K * (1 + T) + 12 * animation.translations.size() + 16 * animation.rotations.size();
    return bytes;
}

/// Checks everything before anything is built, so that a bad input leaves no file behind.
void check(const std::string& path, const MorphMesh& mesh, const MorphAnimation& animation) {
    const size_t n = mesh.positions.size(), T = mesh.targets.size();
    if (n == 0) fail(path, "the mesh has no vertices");
    if (n >= std::numeric_limits<uint32_t>::max()) fail(path, "too many vertices");
    if (!mesh.normals.empty() && mesh.normals.size() != n)
        fail(path, str(n) + " vertices but " + str(mesh.normals.size()) + " normals");
    if (!mesh.colors.empty() && mesh.colors.size() != n)
        fail(path, str(n) + " vertices but " + str(mesh.colors.size()) + " colours");
    for (size_t i = 0; i < n; ++i)
        if (!mesh.positions[i].allFinite())
            fail(path, "vertex " + str(i) + " has a non-finite position");
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
        for (uint32_t v : mesh.triangles[t])
            if (v >= n)
                fail(path, "triangle " + str(t) + " has vertex " + str(v) + " (the mesh has " +
                               str(n) + ")");
    if (!mesh.target_names.empty() && mesh.target_names.size() != T)
        fail(path, str(T) + " morph targets but " + str(mesh.target_names.size()) + " names");
    for (size_t t = 0; t < mesh.target_names.size(); ++t)
        if (!utf8(mesh.target_names[t]))
            fail(path, "the name of morph target " + str(t) + " is not UTF-8");
    for (size_t t = 0; t < T; ++t) {
        if (mesh.targets[t].size() != n)
            fail(path, "morph target " + str(t) + " has " + str(mesh.targets[t].size()) +
                           " displacements, the mesh " + str(n) + " vertices");
        for (size_t i = 0; i < n; ++i)
            if (!mesh.targets[t][i].allFinite())
                fail(path, "morph target " + str(t) + " has a non-finite displacement at vertex " +
                               str(i));
    }

    const size_t K = animation.times.size();
    if (animation.weights.size() != K)
        fail(path, str(K) + " animation times but " + str(animation.weights.size()) +
                       " frames of weights");
    if (!animation.translations.empty() && animation.translations.size() != K)
        fail(path, str(K) + " animation times but " + str(animation.translations.size()) +
                       " translations");
    if (!animation.rotations.empty() && animation.rotations.size() != K)
        fail(path,
             str(K) + " animation times but " + str(animation.rotations.size()) + " rotations");
    if (K > 0 && T == 0 && animation.translations.empty() && animation.rotations.empty())
        fail(path, "the animation has nothing to animate (no morph targets, no pose)");
    for (size_t k = 0; k < K; ++k) {
        gltf::check_time(path, animation.times, k);
        if (animation.weights[k].size() != T)
            fail(path, "animation frame " + str(k) + " has " + str(animation.weights[k].size()) +
                           " weights, the mesh " + str(T) + " morph targets");
        for (size_t t = 0; t < T; ++t)
            if (!std::isfinite(animation.weights[k][t]))
                fail(path, "the weight of morph target " + str(t) + " in frame " + str(k) +
                               " is not finite");
        if (!animation.translations.empty() && !animation.translations[k].allFinite())
            fail(path, "the translation of frame " + str(k) + " is not finite");
        if (!animation.rotations.empty()) {
            const double norm = animation.rotations[k].norm();
            if (!std::isfinite(norm) || norm < 1e-12)
                fail(path, "the rotation of frame " + str(k) + " is zero or not finite");
        }
    }
    // A .glb states its length in 32 bits; leave room for the JSON chunk (a few hundred bytes an
    // accessor) and the headers.
    const size_t json = 4096 + 512 * (T + mesh.target_names.size());
    size_t names = 0;
    for (const auto& name : mesh.target_names) names += 6 * name.size();  // \u escapes at most
    if (buffer_bytes(mesh, animation) + json + names > std::numeric_limits<uint32_t>::max())
        fail(path, "the file would exceed the 4 GiB limit of .glb");
}

/// Vertex attributes, indices and morph targets of the single primitive.
tinygltf::Primitive add_primitive(Builder& b, const MorphMesh& mesh) {
    const size_t n = mesh.positions.size();
    tinygltf::Primitive primitive;
    primitive.attributes["POSITION"] = b.positions(mesh.positions.front().data(), n);
    if (!mesh.normals.empty())
        primitive.attributes["NORMAL"] = b.normals(mesh.normals.front().data(), n);
    if (!mesh.colors.empty())
        primitive.attributes["COLOR_0"] = b.colors(mesh.colors.front().data(), n);
    b.triangles(primitive, mesh.triangles.data(), 3 * mesh.triangles.size());
    // Dense targets, one view each: the validator wants min and max on POSITION targets.
    for (const auto& target : mesh.targets)
        primitive.targets.push_back({{"POSITION", b.positions(target.front().data(), n)}});
    return primitive;
}

void add_animation(Builder& b, const MorphAnimation& animation, size_t T) {
    const size_t K = animation.times.size();
    const int input = b.key_times(gltf::from_first(animation.times));
    tinygltf::Animation gltf;
    gltf.name = "tracking";
    if (T > 0) {
        // Frame-major: the T weights of key 0, then those of key 1, ...
        std::vector<float> weights;
        weights.reserve(K * T);
        for (const auto& frame : animation.weights)
            weights.insert(weights.end(), frame.begin(), frame.end());
        b.channel(gltf, input, weights, TINYGLTF_TYPE_SCALAR, K * T, 0, "weights");
    }
    if (!animation.translations.empty())
        b.channel(gltf, input, gltf::translation_keys(animation.translations), TINYGLTF_TYPE_VEC3,
                  K, 0, "translation");
    if (!animation.rotations.empty()) {
        const auto rotations =
            gltf::rotation_keys(K, [&](size_t k) { return animation.rotations[k]; });
        b.channel(gltf, input, rotations, TINYGLTF_TYPE_VEC4, K, 0, "rotation");
    }
    b.model.animations.push_back(gltf);
}

}  // namespace

void write_glb_morph(const std::string& path, const MorphMesh& mesh,
                     const MorphAnimation& animation) {
    check(path, mesh, animation);
    const size_t T = mesh.targets.size();
    Builder b;
    b.buffer.reserve(buffer_bytes(mesh, animation));

    tinygltf::Mesh gltf_mesh;
    gltf_mesh.primitives.push_back(add_primitive(b, mesh));
    gltf_mesh.weights.assign(T, 0.0);
    if (!mesh.target_names.empty()) {
        tinygltf::Value::Array names;
        names.reserve(T);
        for (const auto& name : mesh.target_names) names.emplace_back(name);
        tinygltf::Value::Object extras;
        extras["targetNames"] = tinygltf::Value(std::move(names));
        gltf_mesh.extras = tinygltf::Value(std::move(extras));
    }
    b.model.meshes.push_back(std::move(gltf_mesh));
    if (!animation.times.empty()) add_animation(b, animation, T);

    tinygltf::Node node;
    node.name = "mesh";
    node.mesh = 0;
    b.model.nodes.push_back(node);
    b.scene({0});
    b.write(path);
}

}  // namespace vscan
