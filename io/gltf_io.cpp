// glTF 2.0 binary (.glb) of a TriMesh: write_glb, write_glb_animation (io/mesh_io.hpp) and the
// reader read_mesh uses for .glb.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "io/gltf_buffers.hpp"
#include "io/mesh_formats.hpp"
#include "io/mesh_io.hpp"

namespace vscan {

namespace {

/// write_glb's model: the mesh as the one primitive (POSITION, unit NORMAL, COLOR_0; triangles,
/// or points without faces) of node 0, the scene's only node. An empty mesh leaves the model
/// without any: tinygltf writes a scene without nodes as `null`, which the validator rejects.
void add_mesh(gltf::Builder& b, const MeshView& mesh, const std::string& path) {
    const size_t n = mesh.vertices;
    for (size_t i = 0; i < 3 * n; ++i)
        if (!std::isfinite(mesh.positions[i]))
            gltf::fail(path, "mesh has non-finite vertex positions");
    if (n == 0) return;
    // The whole buffer at once: grown view by view it would be copied at each doubling.
    b.buffer.reserve(b.buffer.size() + 28 * n + 12 * mesh.triangles + 16);
    tinygltf::Primitive primitive;
    primitive.attributes["POSITION"] = b.positions(mesh.positions, n);
    primitive.attributes["NORMAL"] = b.normals(mesh.normals, n);
    primitive.attributes["COLOR_0"] = b.colors(mesh.colors, n);
    b.triangles(primitive, mesh.indices, 3 * mesh.triangles);

    tinygltf::Mesh gltf_mesh;
    gltf_mesh.primitives.push_back(primitive);
    b.model.meshes.push_back(gltf_mesh);
    tinygltf::Node node;
    node.mesh = 0;
    b.model.nodes.push_back(node);
    b.scene({0});
}

void add_mesh(gltf::Builder& b, const TriMesh& mesh, const std::string& path) {
    add_mesh(b, io_detail::view_of(io_detail::flatten(mesh)), path);
}

/// Where element `i` of an accessor starts, and the bytes of each of its values.
struct Element {
    const unsigned char* bytes;
    int size;
};

/// Element `i` of `accessor`, checked to hold `components` values within its buffer (`what`
/// names the accessor in the error).
Element locate(const tinygltf::Model& model, const tinygltf::Accessor& accessor, size_t i,
               int components, const char* what) {
    const tinygltf::BufferView& view = model.bufferViews.at(size_t(accessor.bufferView));
    const tinygltf::Buffer& buffer = model.buffers.at(size_t(view.buffer));
    const int stride = accessor.ByteStride(view);
    const size_t offset = view.byteOffset + accessor.byteOffset + i * size_t(stride);
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    if (stride <= 0 || size <= 0 || offset + size_t(size) * components > buffer.data.size()) {
        throw std::runtime_error(std::string(what) + " reads past the end of its buffer");
    }
    return {buffer.data.data() + offset, size};
}

/// Reads accessor element `i` as floats (normalised integers mapped to [0, 1]).
void read_element(const tinygltf::Model& model, const tinygltf::Accessor& accessor, size_t i,
                  float* out, int components) {
    const Element element = locate(model, accessor, i, components, "accessor");
    const unsigned char* p = element.bytes;
    const int size = element.size;
    for (int k = 0; k < components; ++k, p += size) {
        switch (accessor.componentType) {
            case TINYGLTF_COMPONENT_TYPE_FLOAT:
                std::memcpy(&out[k], p, 4);
                break;
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
                out[k] = accessor.normalized ? float(*p) / 255.0f : float(*p);
                break;
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
                uint16_t v;
                std::memcpy(&v, p, 2);
                out[k] = accessor.normalized ? float(v) / 65535.0f : float(v);
                break;
            }
            case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
                uint32_t v;
                std::memcpy(&v, p, 4);
                out[k] = float(v);
                break;
            }
            default:
                throw std::runtime_error("unsupported accessor component type");
        }
    }
}

uint32_t read_index(const tinygltf::Model& model, const tinygltf::Accessor& accessor, size_t i) {
    const unsigned char* p = locate(model, accessor, i, 1, "index accessor").bytes;
    switch (accessor.componentType) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
            return *p;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            uint16_t v;
            std::memcpy(&v, p, 2);
            return v;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
            uint32_t v;
            std::memcpy(&v, p, 4);
            return v;
        }
        default:
            throw std::runtime_error("unsupported index component type");
    }
}

}  // namespace

void write_glb(const std::string& path, const TriMesh& mesh) {
    gltf::Builder b;
    add_mesh(b, mesh, path);
    b.write(path);
}

void write_glb(const std::string& path, const MeshView& mesh) {
    gltf::Builder b;
    add_mesh(b, mesh, path);
    b.write(path);
}

void write_glb_animation(const std::string& path, const TriMesh& mesh,
                         const std::vector<std::vector<Eigen::Vector3f>>& frames,
                         const std::vector<double>& times) {
    if (frames.size() != times.size())
        gltf::fail(path, std::to_string(frames.size()) + " frames but " +
                             std::to_string(times.size()) + " times");
    for (size_t k = 1; k < times.size(); ++k)
        if (!(times[k] > times[k - 1])) gltf::fail(path, "frame times must increase");
    if (mesh.has_vertex_status())
        for (auto v : mesh.all_vertices())
            if (mesh.status(v).deleted())
                gltf::fail(path, "the mesh has deleted vertices (collect its garbage first)");
    if (mesh.n_faces() == 0 || frames.empty()) {  // morph targets need triangles here: a still
        write_glb(path, mesh);
        return;
    }
    gltf::Builder b;
    add_mesh(b, mesh, path);
    const size_t n = mesh.n_vertices(), K = frames.size();
    // flatten() emits the vertices in index order (faces index them), so a target's deltas are
    // in vertex order too.
    tinygltf::Primitive& primitive = b.model.meshes.front().primitives.front();
    for (size_t k = 0; k < K; ++k) {
        if (frames[k].size() != n)
            gltf::fail(path, "frame " + std::to_string(k) + " has " +
                                 std::to_string(frames[k].size()) + " vertices, the mesh " +
                                 std::to_string(n));
        std::vector<float> delta(3 * n);
        for (auto v : mesh.vertices()) {
            const size_t i = size_t(v.idx());
            const auto& p = mesh.point(v);
            for (int c = 0; c < 3; ++c) {
                const float d = frames[k][i][c] - p[c];
                if (!std::isfinite(d))
                    gltf::fail(path, "frame " + std::to_string(k) + " has non-finite positions");
                delta[3 * i + size_t(c)] = d;
            }
        }
        primitive.targets.push_back({{"POSITION", b.positions(delta.data(), n)}});
    }
    b.model.meshes.front().weights.assign(K, 0.0);
    // One key per frame; at key k target k has weight 1 and the others 0 (linear in between).
    const int input = b.key_times(std::vector<float>(times.begin(), times.end()));
    std::vector<float> weights(K * K, 0.0f);
    for (size_t k = 0; k < K; ++k) weights[k * K + k] = 1.0f;
    tinygltf::Animation animation;
    animation.name = "deformation";
    b.channel(animation, input, weights, TINYGLTF_TYPE_SCALAR, K * K, 0, "weights");
    b.model.animations.push_back(animation);
    b.write(path);
}

namespace io_detail {

TriMesh read_glb(const std::string& path) {
    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string error, warning;
    if (!loader.LoadBinaryFromFile(&model, &error, &warning, path)) {
        throw std::runtime_error("cannot read glTF '" + path + "': " + error);
    }
    TriMesh mesh;
    if (model.meshes.empty()) return mesh;
    try {
        for (const tinygltf::Primitive& primitive : model.meshes.front().primitives) {
            const auto position = primitive.attributes.find("POSITION");
            if (position == primitive.attributes.end()) continue;
            const auto& pos = model.accessors.at(size_t(position->second));
            const tinygltf::Accessor* normal = nullptr;
            const tinygltf::Accessor* color = nullptr;
            if (auto it = primitive.attributes.find("NORMAL"); it != primitive.attributes.end()) {
                normal = &model.accessors.at(size_t(it->second));
            }
            if (auto it = primitive.attributes.find("COLOR_0"); it != primitive.attributes.end()) {
                color = &model.accessors.at(size_t(it->second));
            }
            std::vector<TriMesh::VertexHandle> handles(pos.count);
            for (size_t i = 0; i < pos.count; ++i) {
                float p[3], nrm[3] = {0, 0, 0}, rgba[4] = {0, 0, 0, 1};
                read_element(model, pos, i, p, 3);
                handles[i] = mesh.add_vertex(TriMesh::Point(p[0], p[1], p[2]));
                if (normal) read_element(model, *normal, i, nrm, 3);
                mesh.set_normal(handles[i], TriMesh::Normal(nrm[0], nrm[1], nrm[2]));
                OpenMesh::Vec3uc c = kDefaultColor;
                if (color) {
                    read_element(model, *color, i, rgba, color->type == TINYGLTF_TYPE_VEC4 ? 4 : 3);
                    const bool unit =
                        color->componentType == TINYGLTF_COMPONENT_TYPE_FLOAT || color->normalized;
                    for (int k = 0; k < 3; ++k) {
                        const float v = unit ? rgba[k] * 255.0f : rgba[k];
                        c[k] = uint8_t(std::clamp(std::lround(v), 0L, 255L));
                    }
                }
                mesh.set_color(handles[i], c);
            }
            if (primitive.mode != TINYGLTF_MODE_TRIANGLES || primitive.indices < 0) continue;
            const auto& idx = model.accessors.at(size_t(primitive.indices));
            for (size_t t = 0; t + 2 < idx.count; t += 3) {
                uint32_t v[3];
                for (int k = 0; k < 3; ++k) {
                    v[k] = read_index(model, idx, t + size_t(k));
                    if (v[k] >= handles.size()) throw std::runtime_error("index out of range");
                }
                add_triangle_keep(mesh, handles[v[0]], handles[v[1]], handles[v[2]]);
            }
        }
    } catch (const std::exception& e) {
        throw std::runtime_error("cannot read glTF '" + path + "': " + e.what());
    }
    return mesh;
}

}  // namespace io_detail

}  // namespace vscan
