#include "io/gltf_morph.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "io/gltf_buffers.hpp"

namespace vscan {

namespace {

using gltf::Builder;

// Vertex data goes into the buffer straight from the caller's vectors.
static_assert(sizeof(Eigen::Vector3f) == 12 && sizeof(std::array<uint32_t, 3>) == 12);

[[noreturn]] void fail(const std::string& path, const std::string& what) {
    throw std::invalid_argument("cannot write '" + path + "': " + what);
}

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
        if (!std::isfinite(animation.times[k]))
            fail(path, "animation time " + str(k) + " is not finite");
        // Written as float relative to the first: they must still increase once rounded.
        if (k > 0 && !(float(animation.times[k] - animation.times[0]) >
                       float(animation.times[k - 1] - animation.times[0])))
            fail(path, "animation times must increase (time " + str(k) + ")");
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

/// A tightly packed VEC3 float accessor of `v`, with the min and max that vertex positions and
/// position targets must have.
int vec3s(Builder& b, const std::vector<Eigen::Vector3f>& v, int target) {
    std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -lo[0]);
    for (const Eigen::Vector3f& p : v)
        for (int c = 0; c < 3; ++c) {
            lo[size_t(c)] = std::min(lo[size_t(c)], double(p[c]));
            hi[size_t(c)] = std::max(hi[size_t(c)], double(p[c]));
        }
    const int accessor =
        b.floats(v.front().data(), 3 * v.size(), TINYGLTF_TYPE_VEC3, v.size(), target);
    b.model.accessors[size_t(accessor)].minValues = lo;
    b.model.accessors[size_t(accessor)].maxValues = hi;
    return accessor;
}

/// Vertex attributes, indices and morph targets of the single primitive.
tinygltf::Primitive add_primitive(Builder& b, const MorphMesh& mesh) {
    const size_t n = mesh.positions.size();
    tinygltf::Primitive primitive;
    primitive.attributes["POSITION"] = vec3s(b, mesh.positions, TINYGLTF_TARGET_ARRAY_BUFFER);

    if (!mesh.normals.empty()) {
        // The validator rejects non-unit NORMAL; degenerate ones become +z (as write_glb).
        std::vector<float> normals(3 * n);
        for (size_t i = 0; i < n; ++i) {
            Eigen::Vector3d normal = mesh.normals[i].cast<double>();
            const double len = normal.norm();
            normal = std::isfinite(len) && len >= 1e-12 ? Eigen::Vector3d(normal / len)
                                                        : Eigen::Vector3d::UnitZ();
            for (int c = 0; c < 3; ++c) normals[3 * i + size_t(c)] = float(normal[c]);
        }
        primitive.attributes["NORMAL"] =
            b.floats(normals, TINYGLTF_TYPE_VEC3, n, TINYGLTF_TARGET_ARRAY_BUFFER);
    }

    if (!mesh.colors.empty()) {
        // Vertex attribute elements start on 4-byte boundaries: RGB padded to a stride of 4.
        std::vector<uint8_t> rgbx(4 * n, 0);
        for (size_t i = 0; i < n; ++i) std::memcpy(&rgbx[4 * i], mesh.colors[i].data(), 3);
        primitive.attributes["COLOR_0"] =
            b.accessor(b.view(rgbx.data(), rgbx.size(), TINYGLTF_TARGET_ARRAY_BUFFER, 4),
                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, n, true);
    }

    if (!mesh.triangles.empty()) {
        primitive.indices = b.accessor(b.view(mesh.triangles.data(), 12 * mesh.triangles.size(),
                                              TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                                       TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                                       3 * mesh.triangles.size());
        primitive.mode = TINYGLTF_MODE_TRIANGLES;
    } else {
        primitive.mode = TINYGLTF_MODE_POINTS;
    }

    // Dense targets, one view each: the validator wants min and max on POSITION targets.
    for (const auto& target : mesh.targets)
        primitive.targets.push_back({{"POSITION", vec3s(b, target, TINYGLTF_TARGET_ARRAY_BUFFER)}});
    return primitive;
}

void add_animation(Builder& b, const MorphAnimation& animation, size_t T) {
    const size_t K = animation.times.size();
    std::vector<float> times(K);
    for (size_t k = 0; k < K; ++k) times[k] = float(animation.times[k] - animation.times[0]);
    const int input = b.floats(times, TINYGLTF_TYPE_SCALAR, K);
    b.model.accessors[size_t(input)].minValues = {double(times.front())};
    b.model.accessors[size_t(input)].maxValues = {double(times.back())};

    tinygltf::Animation gltf;
    gltf.name = "tracking";
    auto add_channel = [&](const std::vector<float>& values, int type, size_t count,
                           const char* what) {
        tinygltf::AnimationSampler sampler;
        sampler.input = input;
        sampler.output = b.floats(values, type, count);
        sampler.interpolation = "LINEAR";
        gltf.samplers.push_back(sampler);
        tinygltf::AnimationChannel channel;
        channel.sampler = int(gltf.samplers.size()) - 1;
        channel.target_node = 0;
        channel.target_path = what;
        gltf.channels.push_back(channel);
    };
    if (T > 0) {
        // Frame-major: the T weights of key 0, then those of key 1, ...
        std::vector<float> weights;
        weights.reserve(K * T);
        for (const auto& frame : animation.weights)
            weights.insert(weights.end(), frame.begin(), frame.end());
        add_channel(weights, TINYGLTF_TYPE_SCALAR, K * T, "weights");
    }
    if (!animation.translations.empty()) {
        std::vector<float> translations(3 * K);
        for (size_t k = 0; k < K; ++k)
            for (int c = 0; c < 3; ++c)
                translations[3 * k + size_t(c)] = float(animation.translations[k][c]);
        add_channel(translations, TINYGLTF_TYPE_VEC3, K, "translation");
    }
    if (!animation.rotations.empty()) {
        std::vector<float> rotations(4 * K);
        Eigen::Quaterniond previous = Eigen::Quaterniond::Identity();
        for (size_t k = 0; k < K; ++k) {
            Eigen::Quaterniond q = animation.rotations[k].normalized();
            // q and -q are the same rotation: keep consecutive keys in one hemisphere so that
            // the interpolation between them takes the short way in every viewer.
            if (k > 0 && q.coeffs().dot(previous.coeffs()) < 0) q.coeffs() *= -1.0;
            previous = q;
            for (int c = 0; c < 4; ++c) rotations[4 * k + size_t(c)] = float(q.coeffs()[c]);
        }
        add_channel(rotations, TINYGLTF_TYPE_VEC4, K, "rotation");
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
    tinygltf::Scene scene;
    scene.nodes = {0};
    b.model.scenes.push_back(scene);
    b.model.defaultScene = 0;
    b.write(path);
}

}  // namespace vscan
