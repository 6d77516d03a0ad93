// OpenMesh's IO headers must come before the mesh type so its readers/writers register. They
// pull in OpenMesh's property templates, so they get the same warning guard as io/mesh.hpp.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/IO/MeshIO.hh>
#pragma GCC diagnostic pop

#include "io/mesh_io.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>
#include <stdexcept>

#include <tiny_gltf.h>

#include "io/file_util.hpp"

namespace vscan {

namespace fs = std::filesystem;

namespace {

/// Colour given to vertices of a file that has none (a neutral light grey).
const OpenMesh::Vec3uc kDefaultColor(200, 200, 200);

std::string lowercase_extension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return ext;
}

/// The mesh as flat arrays, skipping elements marked deleted (a mesh edited without
/// garbage_collection() still holds them), so every writer sees the same compact indexing.
struct FlatMesh {
    std::vector<float> positions, normals;  // 3 per vertex
    std::vector<uint8_t> colors;            // 3 per vertex
    std::vector<uint32_t> indices;          // 3 per triangle
    [[nodiscard]] size_t vertex_count() const { return positions.size() / 3; }
};

FlatMesh flatten(const TriMesh& mesh) {
    FlatMesh flat;
    std::vector<uint32_t> remap(mesh.n_vertices(), std::numeric_limits<uint32_t>::max());
    const bool status = mesh.has_vertex_status();
    uint32_t next = 0;
    for (const auto vh : mesh.all_vertices()) {
        if (status && mesh.status(vh).deleted()) continue;
        remap[vh.idx()] = next++;
        const auto& p = mesh.point(vh);
        flat.positions.insert(flat.positions.end(), {p[0], p[1], p[2]});
        const auto n = mesh.has_vertex_normals() ? mesh.normal(vh) : OpenMesh::Vec3f(0, 0, 0);
        flat.normals.insert(flat.normals.end(), {n[0], n[1], n[2]});
        const auto c = mesh.has_vertex_colors() ? mesh.color(vh) : kDefaultColor;
        flat.colors.insert(flat.colors.end(), {c[0], c[1], c[2]});
    }
    const bool face_status = mesh.has_face_status();
    for (const auto fh : mesh.all_faces()) {
        if (face_status && mesh.status(fh).deleted()) continue;
        uint32_t tri[3];
        int k = 0;
        for (const auto vh : mesh.fv_range(fh)) {
            if (k < 3) tri[k] = remap[vh.idx()];
            ++k;
        }
        if (k != 3) continue;  // TriMesh faces are triangles; be safe with anything else
        flat.indices.insert(flat.indices.end(), {tri[0], tri[1], tri[2]});
    }
    return flat;
}

/// Appends a value's bytes in little-endian order (PLY "binary_little_endian", glTF).
template <class T>
void put_le(std::string& out, T value) {
    static_assert(std::is_trivially_copyable_v<T>);
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    if constexpr (std::endian::native == std::endian::big) std::reverse(bytes, bytes + sizeof(T));
    out.append(bytes, sizeof(T));
}

void write_with_openmesh(const std::string& path, const TriMesh& mesh, const std::string& ext) {
    OpenMesh::IO::Options options;
    if (mesh.has_vertex_normals()) options += OpenMesh::IO::Options::VertexNormal;
    // OBJ has no standard vertex colours, so OpenMesh only writes them for OFF.
    if (mesh.has_vertex_colors() && ext == ".off") options += OpenMesh::IO::Options::VertexColor;
    std::ostringstream stream;
    if (!OpenMesh::IO::write_mesh(mesh, stream, ext, options, 9)) {
        throw std::runtime_error("cannot write mesh '" + path + "' as " + ext);
    }
    write_file_atomically(path, stream.str());
}

// ---- glTF -----------------------------------------------------------------------------------

/// Unit normal for glTF (the validator rejects non-unit NORMAL); degenerate ones become +z.
void normalise(float* n) {
    const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
    if (!std::isfinite(len) || len < 1e-12) {
        n[0] = 0, n[1] = 0, n[2] = 1;
        return;
    }
    for (int i = 0; i < 3; ++i) n[i] = float(n[i] / len);
}

int add_view(tinygltf::Model& model, std::vector<unsigned char>& buffer, const void* data,
             size_t bytes, int target, size_t stride = 0) {
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = buffer.size();
    view.byteLength = bytes;
    view.byteStride = stride;
    view.target = target;
    const auto* p = static_cast<const unsigned char*>(data);
    buffer.insert(buffer.end(), p, p + bytes);
    buffer.resize((buffer.size() + 3) / 4 * 4, 0);  // keep every view 4-byte aligned
    model.bufferViews.push_back(view);
    return int(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int component, int type, size_t count,
                 bool normalized = false) {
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

std::string encode_glb(const TriMesh& mesh, const std::string& path) {
    FlatMesh flat = flatten(mesh);
    const size_t n = flat.vertex_count();
    for (float v : flat.positions) {
        if (!std::isfinite(v)) {
            throw std::invalid_argument("cannot write '" + path +
                                        "': mesh has non-finite vertex positions");
        }
    }
    for (size_t i = 0; i < n; ++i) normalise(&flat.normals[3 * i]);

    tinygltf::Model model;
    model.asset.version = "2.0";
    model.asset.generator = "vscan";
    tinygltf::Scene scene;
    if (n > 0) {
        std::vector<unsigned char> buffer;
        tinygltf::Primitive primitive;

        const int positions =
            add_view(model, buffer, flat.positions.data(), 12 * n, TINYGLTF_TARGET_ARRAY_BUFFER);
        const int pos =
            add_accessor(model, positions, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
        auto& accessor = model.accessors[pos];
        accessor.minValues.assign(3, std::numeric_limits<double>::infinity());
        accessor.maxValues.assign(3, -std::numeric_limits<double>::infinity());
        for (size_t i = 0; i < n; ++i) {
            for (int k = 0; k < 3; ++k) {
                accessor.minValues[k] =
                    std::min(accessor.minValues[k], double(flat.positions[3 * i + k]));
                accessor.maxValues[k] =
                    std::max(accessor.maxValues[k], double(flat.positions[3 * i + k]));
            }
        }
        primitive.attributes["POSITION"] = pos;

        const int normals =
            add_view(model, buffer, flat.normals.data(), 12 * n, TINYGLTF_TARGET_ARRAY_BUFFER);
        primitive.attributes["NORMAL"] =
            add_accessor(model, normals, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);

        // glTF requires vertex attribute elements to start on 4-byte boundaries, so the three
        // colour bytes of each vertex are padded to a stride of 4.
        std::vector<uint8_t> rgbx(4 * n, 0);
        for (size_t i = 0; i < n; ++i) std::memcpy(&rgbx[4 * i], &flat.colors[3 * i], 3);
        const int colors =
            add_view(model, buffer, rgbx.data(), rgbx.size(), TINYGLTF_TARGET_ARRAY_BUFFER, 4);
        primitive.attributes["COLOR_0"] = add_accessor(
            model, colors, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC3, n, true);

        if (!flat.indices.empty()) {
            const int indices =
                add_view(model, buffer, flat.indices.data(), 4 * flat.indices.size(),
                         TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
            primitive.indices = add_accessor(model, indices, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                                             TINYGLTF_TYPE_SCALAR, flat.indices.size());
            primitive.mode = TINYGLTF_MODE_TRIANGLES;
        } else {
            primitive.mode = TINYGLTF_MODE_POINTS;
        }

        tinygltf::Buffer gltf_buffer;
        gltf_buffer.data = std::move(buffer);
        model.buffers.push_back(std::move(gltf_buffer));

        tinygltf::Mesh gltf_mesh;
        gltf_mesh.primitives.push_back(primitive);
        model.meshes.push_back(gltf_mesh);
        tinygltf::Node node;
        node.mesh = 0;
        model.nodes.push_back(node);
        scene.nodes.push_back(0);
    }
    // An empty mesh is a file with an asset and nothing else: tinygltf writes a scene without
    // nodes as `null`, which the validator rejects.
    if (!scene.nodes.empty()) {
        model.scenes.push_back(scene);
        model.defaultScene = 0;
    }

    std::ostringstream stream;
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToStream(&model, stream, false, true)) {
        throw std::runtime_error("cannot encode glTF for '" + path + "'");
    }
    return stream.str();
}

/// Reads accessor element `i` as floats (normalised integers mapped to [0, 1]).
void read_element(const tinygltf::Model& model, const tinygltf::Accessor& accessor, size_t i,
                  float* out, int components) {
    const tinygltf::BufferView& view = model.bufferViews.at(size_t(accessor.bufferView));
    const tinygltf::Buffer& buffer = model.buffers.at(size_t(view.buffer));
    const int stride = accessor.ByteStride(view);
    const size_t offset = view.byteOffset + accessor.byteOffset + i * size_t(stride);
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    if (stride <= 0 || size <= 0 || offset + size_t(size) * components > buffer.data.size()) {
        throw std::runtime_error("accessor reads past the end of its buffer");
    }
    const unsigned char* p = buffer.data.data() + offset;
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
    const tinygltf::BufferView& view = model.bufferViews.at(size_t(accessor.bufferView));
    const tinygltf::Buffer& buffer = model.buffers.at(size_t(view.buffer));
    const int stride = accessor.ByteStride(view);
    const size_t offset = view.byteOffset + accessor.byteOffset + i * size_t(stride);
    const int size = tinygltf::GetComponentSizeInBytes(uint32_t(accessor.componentType));
    if (stride <= 0 || size <= 0 || offset + size_t(size) > buffer.data.size()) {
        throw std::runtime_error("index accessor reads past the end of its buffer");
    }
    const unsigned char* p = buffer.data.data() + offset;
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

/// Reads the first mesh of a .glb (as written by write_glb; node transforms are ignored).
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

}  // namespace

void write_ply(const std::string& path, const TriMesh& mesh) {
    const FlatMesh flat = flatten(mesh);
    const size_t n = flat.vertex_count();
    const size_t f = flat.indices.size() / 3;
    std::string out =
        "ply\nformat binary_little_endian 1.0\ncomment generated by vscan\n"
        "element vertex " +
        std::to_string(n) +
        "\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        "element face " +
        std::to_string(f) + "\nproperty list uchar int vertex_indices\nend_header\n";
    out.reserve(out.size() + n * 27 + f * 13);
    for (size_t i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k) put_le(out, flat.positions[3 * i + k]);
        for (int k = 0; k < 3; ++k) put_le(out, flat.normals[3 * i + k]);
        out.append(reinterpret_cast<const char*>(&flat.colors[3 * i]), 3);
    }
    for (size_t t = 0; t < f; ++t) {
        out.push_back(char(3));
        for (int k = 0; k < 3; ++k) put_le(out, int32_t(flat.indices[3 * t + k]));
    }
    write_file_atomically(path, out);
}

void write_glb(const std::string& path, const TriMesh& mesh) {
    write_file_atomically(path, encode_glb(mesh, path));
}

void write_mesh(const std::string& path, const TriMesh& mesh) {
    const std::string ext = lowercase_extension(path);
    if (ext == ".ply") return write_ply(path, mesh);
    if (ext == ".glb") return write_glb(path, mesh);
    if (ext == ".obj" || ext == ".off") return write_with_openmesh(path, mesh, ext);
    throw std::invalid_argument("cannot write mesh '" + path + "': unknown extension '" + ext +
                                "' (use .ply, .glb, .obj or .off)");
}

TriMesh read_mesh(const std::string& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) {
        throw std::runtime_error("mesh file '" + path + "' does not exist");
    }
    const std::string ext = lowercase_extension(path);
    if (ext == ".glb") return read_glb(path);
    if (ext != ".ply" && ext != ".obj" && ext != ".off" && ext != ".stl") {
        throw std::runtime_error("cannot read mesh '" + path + "': unknown extension '" + ext +
                                 "' (use .ply, .obj, .off, .stl or .glb)");
    }
    TriMesh mesh;
    OpenMesh::IO::Options options;
    options += OpenMesh::IO::Options::VertexNormal;
    options += OpenMesh::IO::Options::VertexColor;
    if (!OpenMesh::IO::read_mesh(mesh, path, options)) {
        throw std::runtime_error("cannot read mesh '" + path + "' (unreadable or corrupt)");
    }
    if (!options.vertex_has_color()) {
        for (const auto vh : mesh.vertices()) mesh.set_color(vh, kDefaultColor);
    }
    if (!options.vertex_has_normal() && mesh.n_faces() > 0) {
        // Files without normals get area-weighted face normals averaged at the vertices.
        mesh.request_face_normals();
        mesh.update_normals();
        mesh.release_face_normals();
    }
    return mesh;
}

}  // namespace vscan
