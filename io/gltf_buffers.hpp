#pragma once
/// @brief Internal to io/ (gltf_io.cpp, gltf_skin.cpp, gltf_morph.cpp): a glTF model with a single
/// binary buffer, built view by view (each 4-byte aligned) with tightly packed accessors; the
/// vertex attributes, animation channels and checks the .glb writers share; the atomic .glb
/// output. Includes tiny_gltf.h, which only vscan_io links: not for other modules.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <tiny_gltf.h>
#include <Eigen/Geometry>

#include "io/file_util.hpp"

namespace vscan::gltf {

[[noreturn]] inline void fail(const std::string& path, const std::string& what) {
    throw std::invalid_argument("cannot write '" + path + "': " + what);
}

/// Animation times are written as float relative to the first: time k must be finite and, so
/// rounded, still after time k - 1.
inline void check_time(const std::string& path, const std::vector<double>& times, size_t k) {
    if (!std::isfinite(times[k]))
        fail(path, "animation time " + std::to_string(k) + " is not finite");
    if (k > 0 && !(float(times[k] - times[0]) > float(times[k - 1] - times[0])))
        fail(path, "animation times must increase (time " + std::to_string(k) + ")");
}

/// The seconds of `times` from the first, as written.
inline std::vector<float> from_first(const std::vector<double>& times) {
    std::vector<float> out(times.size());
    for (size_t k = 0; k < times.size(); ++k) out[k] = float(times[k] - times[0]);
    return out;
}

/// Makes `n` (x y z) a unit normal, as glTF's NORMAL must be (the validator rejects others); a
/// zero or non-finite one becomes +z.
inline void normalise(float* n) {
    const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
    if (!std::isfinite(len) || len < 1e-12) {
        n[0] = 0, n[1] = 0, n[2] = 1;
        return;
    }
    for (int i = 0; i < 3; ++i) n[i] = float(n[i] / len);
}

/// Translation keys as x y z floats.
inline std::vector<float> translation_keys(const std::vector<Eigen::Vector3d>& translations) {
    std::vector<float> keys(3 * translations.size());
    for (size_t k = 0; k < translations.size(); ++k)
        for (int c = 0; c < 3; ++c) keys[3 * k + size_t(c)] = float(translations[k][c]);
    return keys;
}

/// Quaternion keys as x y z w floats: normalised, and each kept in the hemisphere of the one
/// before (q and -q are the same rotation), so that interpolation between keys takes the short
/// way in every viewer. `rotation(k)` is key k, for k < count.
template <class Rotation>
std::vector<float> rotation_keys(size_t count, Rotation&& rotation) {
    std::vector<float> keys(4 * count);
    Eigen::Quaterniond previous = Eigen::Quaterniond::Identity();
    for (size_t k = 0; k < count; ++k) {
        Eigen::Quaterniond q = Eigen::Quaterniond(rotation(k)).normalized();
        if (k > 0 && q.coeffs().dot(previous.coeffs()) < 0) q.coeffs() *= -1.0;
        previous = q;
        for (int c = 0; c < 4; ++c) keys[4 * k + size_t(c)] = float(q.coeffs()[c]);
    }
    return keys;
}

// The writers hand their callers' vectors of Eigen::Vector3f, Eigen::Vector3<uint8_t> and
// std::array<uint32_t, 3> straight to positions(), normals(), colors() and triangles().
static_assert(sizeof(Eigen::Vector3f) == 12 && sizeof(Eigen::Vector3<uint8_t>) == 3 &&
              sizeof(std::array<uint32_t, 3>) == 12);

struct Builder {
    tinygltf::Model model;
    std::vector<unsigned char> buffer;

    /// Appends `bytes` of `data` to the buffer as a new view. target 0: none (animation and
    /// inverse-bind-matrix data must not have one).
    int view(const void* data, size_t bytes, int target, size_t stride = 0) {
        return view_filled(bytes, target, stride, [&](unsigned char* out) {
            if (bytes) std::memcpy(out, data, bytes);
        });
    }

    /// A new view of `bytes` that fill(out) writes in place in the buffer: no temporary copy
    /// of a large attribute (a scan's mesh has millions of vertices).
    template <class Fill>
    int view_filled(size_t bytes, int target, size_t stride, Fill&& fill) {
        tinygltf::BufferView view;
        view.buffer = 0;
        view.byteOffset = buffer.size();
        view.byteLength = bytes;
        view.byteStride = stride;
        view.target = target;
        buffer.resize(buffer.size() + (bytes + 3) / 4 * 4, 0);
        fill(buffer.data() + view.byteOffset);
        model.bufferViews.push_back(view);
        return int(model.bufferViews.size()) - 1;
    }

    int accessor(int view, int component, int type, size_t count, bool normalized = false) {
        tinygltf::Accessor accessor;
        accessor.bufferView = view;
        accessor.byteOffset = 0;
        accessor.componentType = component;
        accessor.type = type;
        accessor.count = count;
        accessor.normalized = normalized;
        model.accessors.push_back(accessor);
        return int(model.accessors.size()) - 1;
    }

    /// A tightly packed float accessor of `count` elements of `type` at `data`.
    int floats(const float* data, size_t size, int type, size_t count, int target = 0) {
        return accessor(view(data, 4 * size, target), TINYGLTF_COMPONENT_TYPE_FLOAT, type, count);
    }
    int floats(const std::vector<float>& data, int type, size_t count, int target = 0) {
        return floats(data.data(), data.size(), type, count, target);
    }

    // ---- vertex attributes ------------------------------------------------------------------

    /// `count` x y z float triples, with the min and max that POSITION and position morph
    /// targets must state.
    int positions(const float* xyz, size_t count) {
        std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -lo[0]);
        for (size_t i = 0; i < count; ++i)
            for (size_t c = 0; c < 3; ++c) {
                lo[c] = std::min(lo[c], double(xyz[3 * i + c]));
                hi[c] = std::max(hi[c], double(xyz[3 * i + c]));
            }
        const int a =
            floats(xyz, 3 * count, TINYGLTF_TYPE_VEC3, count, TINYGLTF_TARGET_ARRAY_BUFFER);
        model.accessors[size_t(a)].minValues = lo;
        model.accessors[size_t(a)].maxValues = hi;
        return a;
    }

    /// `count` normals (x y z floats), written normalised.
    int normals(const float* xyz, size_t count) {
        const int v =
            view_filled(12 * count, TINYGLTF_TARGET_ARRAY_BUFFER, 0, [&](unsigned char* out) {
                for (size_t i = 0; i < count; ++i) {
                    float n[3] = {xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
                    normalise(n);
                    std::memcpy(out + 12 * i, n, 12);
                }
            });
        return accessor(v, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, count);
    }

    /// `count` 8-bit RGB colours as a normalised COLOR_0. Vertex attribute elements start on
    /// 4-byte boundaries, so each is padded to a stride of 4.
    int colors(const uint8_t* rgb, size_t count) {
        const int v =
            view_filled(4 * count, TINYGLTF_TARGET_ARRAY_BUFFER, 4, [&](unsigned char* out) {
                for (size_t i = 0; i < count; ++i) std::memcpy(out + 4 * i, rgb + 3 * i, 3);
            });
        return accessor(v, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, count, true);
    }

    /// The primitive's triangles (`count` uint32 vertex indices, three a triangle); without any
    /// its vertices are drawn as points.
    void triangles(tinygltf::Primitive& primitive, const void* indices, size_t count) {
        if (count == 0) {
            primitive.mode = TINYGLTF_MODE_POINTS;
            return;
        }
        primitive.indices =
            accessor(view(indices, 4 * count, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                     TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, count);
        primitive.mode = TINYGLTF_MODE_TRIANGLES;
    }

    // ---- animation --------------------------------------------------------------------------

    /// The key times of an animation's samplers (an input must state its min and max).
    int key_times(const std::vector<float>& times) {
        const int a = floats(times, TINYGLTF_TYPE_SCALAR, times.size());
        model.accessors[size_t(a)].minValues = {double(times.front())};
        model.accessors[size_t(a)].maxValues = {double(times.back())};
        return a;
    }

    /// Adds to `animation` a linear sampler from the key times `input` to `values` (`count`
    /// elements of `type`) and its channel to `path` ("rotation", "weights", ...) of `node`.
    void channel(tinygltf::Animation& animation, int input, const std::vector<float>& values,
                 int type, size_t count, int node, const char* path) {
        tinygltf::AnimationSampler sampler;
        sampler.input = input;
        sampler.output = floats(values, type, count);
        sampler.interpolation = "LINEAR";
        animation.samplers.push_back(sampler);
        tinygltf::AnimationChannel channel;
        channel.sampler = int(animation.samplers.size()) - 1;
        channel.target_node = node;
        channel.target_path = path;
        animation.channels.push_back(channel);
    }

    /// The model's one scene, of the nodes `roots`.
    void scene(std::vector<int> roots) {
        tinygltf::Scene scene;
        scene.nodes = std::move(roots);
        model.scenes.push_back(scene);
        model.defaultScene = 0;
    }

    /// Sets the asset and writes the .glb atomically: the JSON chunk from tinygltf (the model
    /// without its buffer, whose one entry is added to the JSON here), then the binary chunk
    /// straight from `buffer`. tinygltf's own GLB writer copies the buffer first, which for a
    /// scan's mesh is tens of MB at the export's peak (docs/SCANNER.md, memory).
    void write(const std::string& path) {
        model.asset.version = "2.0";
        model.asset.generator = "vscan";
        model.buffers.clear();
        std::ostringstream json_stream;
        tinygltf::TinyGLTF writer;
        if (!writer.WriteGltfSceneToStream(&model, json_stream, false, false) ||
            json_stream.str().empty() || json_stream.str().front() != '{') {
            throw std::runtime_error("cannot encode glTF for '" + path + "'");
        }
        std::string json = json_stream.str();
        if (!buffer.empty()) {
            json.insert(1, "\"buffers\":[{\"byteLength\":" + std::to_string(buffer.size()) + "}]" +
                               (json.size() > 2 ? "," : ""));
        }
        json.resize((json.size() + 3) / 4 * 4, ' ');  // chunks are 4-byte aligned
        buffer.resize((buffer.size() + 3) / 4 * 4, 0);
        const uint64_t total =
            12 + 8 + uint64_t(json.size()) + (buffer.empty() ? 0 : 8 + uint64_t(buffer.size()));
        if (total > UINT32_MAX) {
            throw std::runtime_error("cannot write '" + path + "': over the 4 GiB limit of .glb");
        }
        write_atomically(path, [&](const std::string& tmp) {
            std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
            if (!out) throw std::runtime_error("cannot open '" + tmp + "' for writing");
            auto u32 = [&](uint32_t v) {  // little-endian, as glTF requires
                const unsigned char b[4] = {uint8_t(v), uint8_t(v >> 8), uint8_t(v >> 16),
                                            uint8_t(v >> 24)};
                out.write(reinterpret_cast<const char*>(b), 4);
            };
            out.write("glTF", 4);
            u32(2);
            u32(uint32_t(total));
            u32(uint32_t(json.size()));
            u32(0x4E4F534A);  // "JSON"
            out.write(json.data(), std::streamsize(json.size()));
            if (!buffer.empty()) {
                u32(uint32_t(buffer.size()));
                u32(0x004E4942);  // "BIN"
                out.write(reinterpret_cast<const char*>(buffer.data()),
                          std::streamsize(buffer.size()));
            }
            out.close();
            if (!out) throw std::runtime_error("error while writing '" + tmp + "'");
        });
        std::vector<unsigned char>().swap(buffer);
    }
};

}  // namespace vscan::gltf
