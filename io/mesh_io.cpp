// OpenMesh's IO headers must come before the mesh type so its readers/writers register. They
// pull in OpenMesh's property templates, so they get the same warning guard as io/mesh.hpp.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <OpenMesh/Core/IO/MeshIO.hh>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include "io/mesh_io.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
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

tinygltf::Model gltf_model(const TriMesh& mesh, const std::string& path) {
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
    return model;
}

std::string serialise_glb(tinygltf::Model& model, const std::string& path) {
    std::ostringstream stream;
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToStream(&model, stream, false, true)) {
        throw std::runtime_error("cannot encode glTF for '" + path + "'");
    }
    return stream.str();
}

std::string encode_glb(const TriMesh& mesh, const std::string& path) {
    tinygltf::Model model = gltf_model(mesh, path);
    return serialise_glb(model, path);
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

// ---- declared sizes -------------------------------------------------------------------------
// OpenMesh reserves memory for the element counts a PLY or OFF header declares before reading a
// single element, so a corrupt or hostile header ("element vertex 4000000000") costs gigabytes
// or std::bad_alloc. The counts are checked against the bytes the file actually has first.

[[noreturn]] void declared_too_much(const std::string& path, const std::string& what,
                                    unsigned long long count, unsigned long long data_bytes) {
    throw std::runtime_error("cannot read mesh '" + path + "': header declares " +
                             std::to_string(count) + " " + what + " but only " +
                             std::to_string(data_bytes) + " bytes of data follow");
}

/// Bytes of one scalar PLY property type (0 when unknown).
int ply_type_size(std::string_view type) {
    if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
    if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
    if (type == "int" || type == "uint" || type == "float" || type == "int32" || type == "uint32" ||
        type == "float32")
        return 4;
    if (type == "double" || type == "float64") return 8;
    return 0;
}

/// Validates a PLY header line by line before OpenMesh parses it: OpenMesh 9 reads the header
/// token by token and crashes (SEGV in _PLYReader_::can_u_read) on a property declared before
/// any element, so only well-formed headers are passed on. Then bounds the declared counts.
void check_ply_header(const std::string& path, uintmax_t file_size) {
    std::ifstream in(path, std::ios::binary);
    auto bad = [&](size_t line, const std::string& why) {
        return std::runtime_error("cannot read mesh '" + path + "': PLY header line " +
                                  std::to_string(line) + ": " + why);
    };
    bool ascii = true;
    struct Element {
        std::string name;
        unsigned long long count = 0;
        unsigned long long min_bytes = 0;  // per element
    };
    std::vector<Element> elements;
    size_t header_bytes = 0, number = 0;
    bool ended = false;
    std::string line;
    // A real header is a few hundred bytes; 64 KiB of lines without end_header is not a PLY.
    while (header_bytes < 65536 && std::getline(in, line)) {
        header_bytes += line.size() + 1;
        ++number;
        std::istringstream stream(line);
        std::vector<std::string> w;
        for (std::string word; stream >> word;) w.push_back(word);
        const std::string keyword = w.empty() ? "" : w[0];
        if (number == 1) {
            if (keyword != "ply" || w.size() != 1) throw bad(number, "expected 'ply'");
            continue;
        }
        if (keyword == "comment" || keyword == "obj_info") continue;
        if (keyword == "end_header" && w.size() == 1) {
            ended = true;
            break;
        }
        if (keyword == "format" && w.size() == 3) {
            if (w[1] != "ascii" && w[1] != "binary_little_endian" && w[1] != "binary_big_endian")
                throw bad(number, "unknown format '" + w[1] + "'");
            // OpenMesh reads the version as a float and loops forever once that read fails.
            if (w[2] != "1.0" && w[2] != "1")
                throw bad(number, "version '" + w[2] + "' is not 1.0");
            ascii = w[1] == "ascii";
        } else if (keyword == "element" && w.size() == 3) {
            const std::string& count = w[2];
            if (count.find_first_not_of("0123456789") != std::string::npos || count.size() > 19)
                throw bad(number, "element '" + w[1] + "' has count '" + count + "'");
            if (w[1].find_first_not_of(
                    "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_") !=
                std::string::npos)
                throw bad(number, "element name '" + w[1] + "' is not a plain word");
            elements.push_back({w[1], std::stoull(count), 0});
        } else if (keyword == "property" && (w.size() == 3 || (w.size() == 5 && w[1] == "list"))) {
            if (elements.empty()) throw bad(number, "property before any element");
            const bool list = w[1] == "list";
            if (ply_type_size(w[1 + int(list)]) == 0 || (list && ply_type_size(w[3]) == 0))
                throw bad(number, "unknown property type in '" + line + "'");
            // ASCII: a digit and a separator at the least; binary: the scalar (or list count).
            elements.back().min_bytes += ascii ? 2u : unsigned(ply_type_size(w[1 + int(list)]));
        } else {
            throw bad(number, "unexpected '" + line.substr(0, 80) + "'");
        }
    }
    if (!ended) throw bad(number, "no end_header");
    const unsigned long long data = file_size > header_bytes ? file_size - header_bytes : 0;
    unsigned long long needed = 0;
    for (const Element& e : elements) {
        // An element without properties takes no bytes: bound its count by the data anyway.
        const unsigned long long per = std::max<unsigned long long>(1, e.min_bytes);
        // +1: the last ASCII value may lack its trailing newline.
        if (e.count > (data + 1) / per || needed + e.count * per > data + 1) {
            declared_too_much(path, e.name + " elements", e.count, data);
        }
        needed += e.count * per;
    }
}

/// OpenMesh 9's OBJ reader sets a face's normals and texture coordinates on the vertices the face
/// names before it checks that they exist (a heap overflow, found by fuzz_mesh_obj), and reads
/// any file `mtllib` names. So every v / vn / vt line must parse, every face index must name an
/// element defined above it, and a material library must be a regular file.
void check_obj(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    auto bad = [&](size_t line, const std::string& why) {
        return std::runtime_error("cannot read mesh '" + path + "': line " + std::to_string(line) +
                                  ": " + why);
    };
    long long count[3] = {0, 0, 0};  // v, vt, vn
    std::string line;
    for (size_t number = 1; std::getline(in, line); ++number) {
        std::istringstream stream(line);
        std::string keyword;
        stream >> keyword;
        auto numbers = [&](size_t lo, size_t hi) {
            size_t n = 0;
            for (std::string word; stream >> word; ++n) {
                char* end = nullptr;
                const double value = std::strtod(word.c_str(), &end);
                if (end != word.c_str() + word.size() || !std::isfinite(value))
                    throw bad(number, "'" + word.substr(0, 40) + "' is not a number");
            }
            if (n < lo || n > hi)
                throw bad(number, "'" + keyword + "' with " + std::to_string(n) + " values");
        };
        if (keyword == "v") {
            numbers(3, 7), ++count[0];
        } else if (keyword == "vt") {
            numbers(1, 3), ++count[1];
        } else if (keyword == "vn") {
            numbers(3, 3), ++count[2];
        } else if (keyword == "f") {
            for (std::string corner; stream >> corner;) {
                size_t start = 0;
                for (int part = 0; part < 3 && start <= corner.size(); ++part) {
                    const size_t slash = std::min(corner.find('/', start), corner.size());
                    const std::string index = corner.substr(start, slash - start);
                    start = slash + 1;
                    if (index.empty() && part > 0) continue;  // "1//2": no texture coordinate
                    char* end = nullptr;
                    const long long i = std::strtoll(index.c_str(), &end, 10);
                    const long long n = count[part == 0 ? 0 : part == 1 ? 1 : 2];
                    if (index.empty() || end != index.c_str() + index.size() || i == 0 || i > n ||
                        i < -n)
                        throw bad(number, "face corner '" + corner.substr(0, 40) +
                                              "' names an element not defined above it");
                    if (slash == corner.size()) break;
                }
            }
        } else if (keyword == "mtllib") {
            std::string library;
            std::getline(stream >> std::ws, library);
            while (!library.empty() && std::isspace((unsigned char)library.back()))
                library.pop_back();
            const fs::path lib = fs::path(path).parent_path() / library;
            std::error_code ec;
            if (fs::exists(lib, ec) && !fs::is_regular_file(lib, ec))
                throw bad(number, "material library '" + library + "' is not a regular file");
        }
    }
}

/// OpenMesh reads an OFF header as a magic line ("[ST][C][N][4][n]OFF [BINARY]") and the counts
/// from the next line; anything else on either is read as garbage counts (found by
/// fuzz_mesh_off: a 2.5 GB reserve). Only that exact shape is passed on, with bounded counts.
void check_off_counts(const std::string& path, uintmax_t file_size) {
    std::ifstream in(path, std::ios::binary);
    auto bad = [&](const std::string& why) {
        return std::runtime_error("cannot read mesh '" + path + "': OFF header " + why);
    };
    std::string line;
    auto words_of = [](const std::string& l) {
        std::istringstream stream(l);
        std::vector<std::string> w;
        for (std::string word; stream >> word;) w.push_back(word);
        return w;
    };
    if (!std::getline(in, line)) throw bad("is missing");
    const auto magic = words_of(line);
    const bool magic_ok = !magic.empty() && magic[0].size() >= 3 &&
                          magic[0].compare(magic[0].size() - 3, 3, "OFF") == 0 &&
                          magic[0].find_first_not_of("STCN4nOF") == std::string::npos &&
                          (magic.size() == 1 || (magic.size() == 2 && magic[1] == "BINARY"));
    if (!magic_ok) throw bad("line 1 is not '[ST][C][N][4][n]OFF [BINARY]'");
    if (magic.size() == 2) return;  // binary OFF keeps its counts in binary: OpenMesh bounds them
    std::vector<std::string> counts;
    while (std::getline(in, line)) {
        const size_t start = line.find_first_not_of(" \t\r");
        if (start == std::string::npos || line[start] == '#') continue;
        counts = words_of(line);
        break;
    }
    if (counts.size() != 3) throw bad("has no 'vertices faces edges' line");
    unsigned long long n[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k) {
        if (counts[size_t(k)].find_first_not_of("0123456789") != std::string::npos ||
            counts[size_t(k)].size() > 19)
            throw bad("count '" + counts[size_t(k)].substr(0, 40) + "' is not a number");
        n[k] = std::stoull(counts[size_t(k)]);
    }
    // Each vertex needs at least "0 0 0" and a separator, each face "0" and a separator.
    if (n[0] > file_size / 6) declared_too_much(path, "vertices", n[0], file_size);
    if (n[1] > file_size / 2) declared_too_much(path, "faces", n[1], file_size);
}

// ---- reading through OpenMesh --------------------------------------------------------------

/// The mesh OpenMesh reads into: float colours. With 8-bit colours OpenMesh's importer casts a
/// file's float colour straight to unsigned char (color_cast: `(unsigned char)(c * 255 + 0.5)`),
/// which is undefined behaviour for any value outside [0, 1] (found by fuzz_mesh_obj / _off).
/// Float to float is safe; to_byte_colors clamps.
struct ReadTraits : public OpenMesh::DefaultTraits {
    using Point = OpenMesh::Vec3f;
    using Normal = OpenMesh::Vec3f;
    using Color = OpenMesh::Vec3f;
    VertexAttributes(OpenMesh::Attributes::Normal | OpenMesh::Attributes::Color);
};
using ReadMesh = OpenMesh::TriMesh_ArrayKernelT<ReadTraits>;

uint8_t unit_to_byte(float v) {
    if (!(v > 0.0f)) return 0;  // also NaN
    if (v >= 1.0f) return 255;
    return uint8_t(std::lround(v * 255.0f));
}

TriMesh to_byte_colors(const ReadMesh& in, bool has_colors) {
    TriMesh out;
    out.reserve(in.n_vertices(), in.n_edges(), in.n_faces());
    for (const auto vh : in.all_vertices()) {
        const auto h = out.add_vertex(in.point(vh));
        out.set_normal(h, in.normal(vh));
        const auto& c = in.color(vh);
        out.set_color(h, has_colors ? OpenMesh::Vec3uc(unit_to_byte(c[0]), unit_to_byte(c[1]),
                                                       unit_to_byte(c[2]))
                                    : kDefaultColor);
    }
    for (const auto fh : in.faces()) {
        TriMesh::VertexHandle v[3];
        int k = 0;
        for (const auto vh : in.fv_range(fh))
            if (k < 3) v[k++] = out.vertex_handle(unsigned(vh.idx()));
        if (k == 3) add_triangle_keep(out, v[0], v[1], v[2]);
    }
    return out;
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

void write_glb_animation(const std::string& path, const TriMesh& mesh,
                         const std::vector<std::vector<Eigen::Vector3f>>& frames,
                         const std::vector<double>& times) {
    if (frames.size() != times.size())
        throw std::invalid_argument("cannot write '" + path +
                                    "': " + std::to_string(frames.size()) + " frames but " +
                                    std::to_string(times.size()) + " times");
    for (size_t k = 1; k < times.size(); ++k)
        if (!(times[k] > times[k - 1]))
            throw std::invalid_argument("cannot write '" + path + "': frame times must increase");
    if (mesh.has_vertex_status())
        for (auto v : mesh.all_vertices())
            if (mesh.status(v).deleted())
                throw std::invalid_argument(
                    "cannot write '" + path +
                    "': the mesh has deleted vertices (collect its garbage first)");
    if (mesh.n_faces() == 0 || frames.empty()) {  // morph targets need triangles here: a still
        write_glb(path, mesh);
        return;
    }
    tinygltf::Model model = gltf_model(mesh, path);
    const size_t n = mesh.n_vertices(), K = frames.size();
    // flatten() emits the vertices in index order (faces index them), so a target's deltas are
    // in vertex order too.
    std::vector<unsigned char>& buffer = model.buffers.front().data;
    tinygltf::Primitive& primitive = model.meshes.front().primitives.front();
    for (size_t k = 0; k < K; ++k) {
        if (frames[k].size() != n)
            throw std::invalid_argument("cannot write '" + path + "': frame " + std::to_string(k) +
                                        " has " + std::to_string(frames[k].size()) +
                                        " vertices, the mesh " + std::to_string(n));
        std::vector<float> delta(3 * n);
        std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -lo[0]);
        for (auto v : mesh.vertices()) {
            const size_t i = size_t(v.idx());
            const auto& p = mesh.point(v);
            for (int c = 0; c < 3; ++c) {
                const float d = frames[k][i][c] - p[c];
                if (!std::isfinite(d))
                    throw std::invalid_argument("cannot write '" + path + "': frame " +
                                                std::to_string(k) + " has non-finite positions");
                delta[3 * i + size_t(c)] = d;
                lo[size_t(c)] = std::min(lo[size_t(c)], double(d));
                hi[size_t(c)] = std::max(hi[size_t(c)], double(d));
            }
        }
        const int view =
            add_view(model, buffer, delta.data(), 4 * delta.size(), TINYGLTF_TARGET_ARRAY_BUFFER);
        const int acc =
            add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
        model.accessors[size_t(acc)].minValues = lo;
        model.accessors[size_t(acc)].maxValues = hi;
        primitive.targets.push_back({{"POSITION", acc}});
    }
    model.meshes.front().weights.assign(K, 0.0);
    // One key per frame; at key k target k has weight 1 and the others 0 (linear in between).
    std::vector<float> input(times.begin(), times.end()), output(K * K, 0.0f);
    for (size_t k = 0; k < K; ++k) output[k * K + k] = 1.0f;
    const int in_view = add_view(model, buffer, input.data(), 4 * K, 0);
    const int in =
        add_accessor(model, in_view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, K);
    model.accessors[size_t(in)].minValues = {double(input.front())};
    model.accessors[size_t(in)].maxValues = {double(input.back())};
    const int out_view = add_view(model, buffer, output.data(), 4 * output.size(), 0);
    const int out =
        add_accessor(model, out_view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, K * K);
    model.buffers.front().data = buffer;
    tinygltf::Animation animation;
    animation.name = "deformation";
    tinygltf::AnimationSampler sampler;
    sampler.input = in;
    sampler.output = out;
    sampler.interpolation = "LINEAR";
    animation.samplers.push_back(sampler);
    tinygltf::AnimationChannel channel;
    channel.sampler = 0;
    channel.target_node = 0;
    channel.target_path = "weights";
    animation.channels.push_back(channel);
    model.animations.push_back(animation);
    write_file_atomically(path, serialise_glb(model, path));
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
    const uintmax_t file_size = fs::file_size(path, ec);
    if (ec || file_size == 0) {
        throw std::runtime_error("cannot read mesh '" + path + "': the file is empty");
    }
    if (ext == ".ply") check_ply_header(path, file_size);
    if (ext == ".off") check_off_counts(path, file_size);
    if (ext == ".obj") check_obj(path);
    ReadMesh read_in;
    OpenMesh::IO::Options options;
    options += OpenMesh::IO::Options::VertexNormal;
    options += OpenMesh::IO::Options::VertexColor;
    bool read = false;
    try {
        read = OpenMesh::IO::read_mesh(read_in, path, options);
    } catch (const std::exception& e) {  // e.g. std::bad_alloc from a count the check missed
        throw std::runtime_error("cannot read mesh '" + path + "': " + e.what());
    }
    if (!read) {
        throw std::runtime_error("cannot read mesh '" + path + "' (unreadable or corrupt)");
    }
    TriMesh mesh = to_byte_colors(read_in, options.vertex_has_color());
    if (!options.vertex_has_normal() && mesh.n_faces() > 0) {
        // Files without normals get area-weighted face normals averaged at the vertices.
        mesh.request_face_normals();
        mesh.update_normals();
        mesh.release_face_normals();
    }
    return mesh;
}

}  // namespace vscan
