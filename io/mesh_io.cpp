// Mesh files in PLY, OBJ and OFF (written by vscan or through OpenMesh; read through OpenMesh,
// each file's header checked first), and write_mesh / read_mesh, which pick the format by the
// extension (.glb: gltf_io.cpp).
//
// OpenMesh's IO headers must come before the mesh type so its readers/writers register.
#include "io/openmesh_warnings.hpp"
VSCAN_OPENMESH_BEGIN
#include <OpenMesh/Core/IO/MeshIO.hh>
VSCAN_OPENMESH_END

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

#include "io/file_util.hpp"
#include "io/mesh_formats.hpp"

namespace vscan {

namespace fs = std::filesystem;

using io_detail::FlatMesh;
using io_detail::flatten;
using io_detail::kDefaultColor;

std::string lowercase_extension(const std::string& path) {
    std::string ext = fs::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return ext;
}

namespace {

/// Appends a value's bytes in little-endian order (PLY "binary_little_endian").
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

/// The mesh OpenMesh reads into: TriMesh with float colours. With 8-bit colours OpenMesh's importer
/// casts a file's float colour straight to unsigned char (color_cast: `(unsigned char)(c * 255 +
/// 0.5)`), which is undefined behaviour for any value outside [0, 1] (found by fuzz_mesh_obj /
/// _off). Float to float is safe; to_byte_colors clamps.
struct ReadTraits : public MeshTraits {
    using Color = OpenMesh::Vec3f;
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

namespace io_detail {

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

}  // namespace io_detail

void write_ply(const std::string& path, const TriMesh& mesh) {
    write_ply(path, io_detail::view_of(flatten(mesh)));
}

void write_ply(const std::string& path, const MeshView& mesh) {
    const size_t n = mesh.vertices, f = mesh.triangles;
    const std::string header =
        "ply\nformat binary_little_endian 1.0\ncomment generated by vscan\n"
        "element vertex " +
        std::to_string(n) +
        "\nproperty float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        "element face " +
        std::to_string(f) + "\nproperty list uchar int vertex_indices\nend_header\n";
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream file(tmp, std::ios::binary | std::ios::trunc);
        if (!file) throw std::runtime_error("cannot open '" + tmp + "' for writing");
        file.write(header.data(), std::streamsize(header.size()));
        // Records go out in pieces of about 1 MiB: the file is never held whole in memory.
        constexpr size_t kPiece = size_t(1) << 20;
        std::string piece;
        piece.reserve(kPiece + 64);
        const auto flush = [&](bool last) {
            if (piece.size() < kPiece && !last) return;
            file.write(piece.data(), std::streamsize(piece.size()));
            piece.clear();
        };
        for (size_t i = 0; i < n; ++i) {
            for (int k = 0; k < 3; ++k) put_le(piece, mesh.positions[3 * i + k]);
            for (int k = 0; k < 3; ++k) put_le(piece, mesh.normals[3 * i + k]);
            piece.append(reinterpret_cast<const char*>(&mesh.colors[3 * i]), 3);
            flush(false);
        }
        for (size_t t = 0; t < f; ++t) {
            piece.push_back(char(3));
            for (int k = 0; k < 3; ++k) put_le(piece, int32_t(mesh.indices[3 * t + k]));
            flush(false);
        }
        flush(true);
        file.close();
        if (!file) throw std::runtime_error("error while writing '" + tmp + "'");
    });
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
    if (ext == ".glb") return io_detail::read_glb(path);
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
