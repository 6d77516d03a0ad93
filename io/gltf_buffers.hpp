#pragma once
/// @brief Internal to io/ (gltf_skin.cpp, gltf_morph.cpp): a glTF model with a single binary
/// buffer, built view by view (each 4-byte aligned) with tightly packed accessors, and its
/// atomic .glb output. Includes tiny_gltf.h, which only vscan_io links: not for other modules.
#include <cstddef>
#include <fstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <tiny_gltf.h>

#include "io/file_util.hpp"

namespace vscan::gltf {

struct Builder {
    tinygltf::Model model;
    std::vector<unsigned char> buffer;

    /// Appends `bytes` of `data` to the buffer as a new view. target 0: none (animation and
    /// inverse-bind-matrix data must not have one).
    int view(const void* data, size_t bytes, int target, size_t stride = 0) {
        tinygltf::BufferView view;
        view.buffer = 0;
        view.byteOffset = buffer.size();
        view.byteLength = bytes;
        view.byteStride = stride;
        view.target = target;
        const auto* p = static_cast<const unsigned char*>(data);
        buffer.insert(buffer.end(), p, p + bytes);
        buffer.resize((buffer.size() + 3) / 4 * 4, 0);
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

    /// Sets the asset, hands the buffer to the model and writes the .glb atomically (streamed to
    /// the temporary file, no copy of the whole file in memory).
    void write(const std::string& path) {
        model.asset.version = "2.0";
        model.asset.generator = "vscan";
        tinygltf::Buffer gltf_buffer;
        gltf_buffer.data = std::move(buffer);
        buffer.clear();
        model.buffers.clear();
        model.buffers.push_back(std::move(gltf_buffer));
        write_atomically(path, [&](const std::string& tmp) {
            std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
            if (!out) throw std::runtime_error("cannot open '" + tmp + "' for writing");
            tinygltf::TinyGLTF writer;
            if (!writer.WriteGltfSceneToStream(&model, out, false, true))
                throw std::runtime_error("cannot encode glTF for '" + path + "'");
            out.close();
            if (!out) throw std::runtime_error("error while writing '" + tmp + "'");
        });
    }
};

}  // namespace vscan::gltf
