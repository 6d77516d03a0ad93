#include <gtest/gtest.h>

#include "tests/temp_dir.hpp"

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/mesh_io.hpp"

namespace fs = std::filesystem;
using namespace vscan;

namespace {

using vscan::test_util::TempDir;

std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

/// A closed, coloured octahedron: 6 vertices with unit normals pointing outwards, 8 faces.
TriMesh octahedron() {
    TriMesh mesh;
    const TriMesh::Point p[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                 {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
    std::vector<TriMesh::VertexHandle> v;
    for (int i = 0; i < 6; ++i) {
        v.push_back(mesh.add_vertex(p[i] * 0.5f + TriMesh::Point(0.1f, 0.2f, 2.0f)));
        mesh.set_normal(v.back(), p[i]);
        mesh.set_color(v.back(), OpenMesh::Vec3uc(uint8_t(40 * i), uint8_t(255 - 30 * i), 7));
    }
    const int faces[8][3] = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                             {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
    for (const auto& f : faces) {
        EXPECT_TRUE(mesh.add_face(v[f[0]], v[f[1]], v[f[2]]).is_valid());
    }
    return mesh;
}

std::vector<std::array<int, 3>> face_list(const TriMesh& mesh) {
    std::vector<std::array<int, 3>> faces;
    for (const auto fh : mesh.faces()) {
        std::array<int, 3> f{};
        int k = 0;
        for (const auto vh : mesh.fv_range(fh)) f[size_t(k++)] = vh.idx();
        // Rotate so the smallest index comes first: a reader may start a face anywhere.
        std::rotate(f.begin(), std::min_element(f.begin(), f.end()), f.end());
        faces.push_back(f);
    }
    std::sort(faces.begin(), faces.end());
    return faces;
}

void expect_same_mesh(const TriMesh& a, const TriMesh& b, bool normals, bool colors) {
    ASSERT_EQ(a.n_vertices(), b.n_vertices());
    ASSERT_EQ(a.n_faces(), b.n_faces());
    for (const auto vh : a.vertices()) {
        const auto wh = b.vertex_handle(unsigned(vh.idx()));
        EXPECT_LT((a.point(vh) - b.point(wh)).norm(), 1e-6f) << vh.idx();
        if (normals) {
            EXPECT_LT((a.normal(vh) - b.normal(wh)).norm(), 1e-6f) << vh.idx();
        }
        if (colors) {
            EXPECT_EQ(a.color(vh), b.color(wh)) << vh.idx();
        }
    }
    EXPECT_EQ(face_list(a), face_list(b));
}

/// The JSON chunk of a .glb (header 12 bytes, then chunk length, type "JSON", payload).
nlohmann::json glb_json(const std::string& bytes) {
    EXPECT_GE(bytes.size(), 20u);
    EXPECT_EQ(bytes.substr(0, 4), "glTF");
    uint32_t version = 0, total = 0, json_length = 0;
    std::memcpy(&version, bytes.data() + 4, 4);
    std::memcpy(&total, bytes.data() + 8, 4);
    std::memcpy(&json_length, bytes.data() + 12, 4);
    EXPECT_EQ(version, 2u);
    EXPECT_EQ(total, bytes.size());
    EXPECT_EQ(total % 4, 0u);
    EXPECT_EQ(json_length % 4, 0u);
    EXPECT_EQ(bytes.substr(16, 4), "JSON");
    return nlohmann::json::parse(bytes.substr(20, json_length));
}

}  // namespace

TEST(MeshIo, PlyRoundTrip) {
    TempDir dir("mesh_ply");
    const TriMesh mesh = octahedron();
    write_ply(dir.file("m.ply"), mesh);
    EXPECT_EQ(dir.entries(), 1u);
    const std::string bytes = slurp(dir.file("m.ply"));
    EXPECT_NE(bytes.find("format binary_little_endian 1.0"), std::string::npos);
    EXPECT_NE(bytes.find("property list uchar int vertex_indices"), std::string::npos);
    const size_t header = bytes.find("end_header\n") + 11;
    EXPECT_EQ(bytes.size() - header, 6u * 27u + 8u * 13u);  // packed records, nothing else
    expect_same_mesh(mesh, read_mesh(dir.file("m.ply")), true, true);
}

TEST(MeshIo, GlbRoundTrip) {
    TempDir dir("mesh_glb");
    const TriMesh mesh = octahedron();
    write_glb(dir.file("m.glb"), mesh);
    EXPECT_EQ(dir.entries(), 1u);
    expect_same_mesh(mesh, read_mesh(dir.file("m.glb")), true, true);
}

TEST(MeshIo, GlbStructure) {
    TempDir dir("mesh_glb_json");
    write_glb(dir.file("m.glb"), octahedron());
    const nlohmann::json j = glb_json(slurp(dir.file("m.glb")));
    EXPECT_EQ(j["asset"]["version"], "2.0");
    EXPECT_EQ(j["asset"]["generator"], "vscan");
    ASSERT_EQ(j["buffers"].size(), 1u);
    EXPECT_EQ(j["buffers"][0]["byteLength"].get<int>() % 4, 0);
    for (const auto& view : j["bufferViews"]) {
        EXPECT_TRUE(view.contains("target"));
        EXPECT_EQ(view.value("byteOffset", 0) % 4, 0);
        if (view.contains("byteStride")) {
            EXPECT_EQ(view["byteStride"].get<int>() % 4, 0);
        }
    }
    const auto& primitive = j["meshes"][0]["primitives"][0];
    EXPECT_EQ(primitive.value("mode", 4), 4);
    const auto& accessors = j["accessors"];
    const auto& position = accessors[primitive["attributes"]["POSITION"].get<int>()];
    EXPECT_EQ(position["componentType"], 5126);
    EXPECT_EQ(position["type"], "VEC3");
    EXPECT_EQ(position["count"], 6);
    const std::vector<double> min = position["min"], max = position["max"];
    EXPECT_NEAR(min[0], -0.4, 1e-6);
    EXPECT_NEAR(max[0], 0.6, 1e-6);
    EXPECT_NEAR(min[2], 1.5, 1e-6);
    EXPECT_NEAR(max[2], 2.5, 1e-6);
    const auto& normal = accessors[primitive["attributes"]["NORMAL"].get<int>()];
    EXPECT_EQ(normal["componentType"], 5126);
    const auto& color = accessors[primitive["attributes"]["COLOR_0"].get<int>()];
    EXPECT_EQ(color["componentType"], 5121);
    EXPECT_EQ(color["type"], "VEC3");
    EXPECT_EQ(color["normalized"], true);
    const auto& indices = accessors[primitive["indices"].get<int>()];
    EXPECT_EQ(indices["componentType"], 5125);
    EXPECT_EQ(indices["type"], "SCALAR");
    EXPECT_EQ(indices["count"], 24);
}

TEST(MeshIo, GlbWithoutFacesIsPointsAndNormalsAreUnit) {
    TempDir dir("mesh_glb_points");
    TriMesh cloud;
    const float bad[3][3] = {{0, 0, 0}, {std::nanf(""), 0, 0}, {0, 3, 4}};
    for (int i = 0; i < 3; ++i) {
        const auto vh = cloud.add_vertex(TriMesh::Point(float(i), 0, 0));
        cloud.set_normal(vh, TriMesh::Normal(bad[i][0], bad[i][1], bad[i][2]));
        cloud.set_color(vh, OpenMesh::Vec3uc(1, 2, 3));
    }
    write_glb(dir.file("p.glb"), cloud);
    const nlohmann::json j = glb_json(slurp(dir.file("p.glb")));
    const auto& primitive = j["meshes"][0]["primitives"][0];
    EXPECT_EQ(primitive["mode"], 0);
    EXPECT_FALSE(primitive.contains("indices"));
    const TriMesh back = read_mesh(dir.file("p.glb"));
    ASSERT_EQ(back.n_vertices(), 3u);
    EXPECT_EQ(back.n_faces(), 0u);
    for (const auto vh : back.vertices()) {
        EXPECT_NEAR(back.normal(vh).norm(), 1.0f, 1e-6f);
        EXPECT_EQ(back.color(vh), OpenMesh::Vec3uc(1, 2, 3));
    }
    EXPECT_LT((back.normal(back.vertex_handle(2)) - TriMesh::Normal(0, 0.6f, 0.8f)).norm(), 1e-6f);
}

TEST(MeshIo, DeletedElementsAreSkippedWithCompactIndices) {
    TempDir dir("mesh_deleted");
    TriMesh mesh = octahedron();
    mesh.request_vertex_status();
    mesh.request_edge_status();
    mesh.request_face_status();
    mesh.delete_vertex(
        mesh.vertex_handle(4));  // the +z apex and its 4 faces; no garbage collection
    ASSERT_EQ(mesh.n_vertices(), 6u);
    for (const char* name : {"d.ply", "d.glb"}) {
        write_mesh(dir.file(name), mesh);
        const TriMesh back = read_mesh(dir.file(name));
        ASSERT_EQ(back.n_vertices(), 5u) << name;
        ASSERT_EQ(back.n_faces(), 4u) << name;
        // Vertex 5 (the -z apex) moved to index 4 and every face uses it.
        EXPECT_LT((back.point(back.vertex_handle(4)) - mesh.point(mesh.vertex_handle(5))).norm(),
                  1e-6f);
        for (const auto fh : back.faces()) {
            bool uses_apex = false;
            for (const auto vh : back.fv_range(fh)) uses_apex |= vh.idx() == 4;
            EXPECT_TRUE(uses_apex) << name;
        }
    }
}

TEST(MeshIo, WriteMeshDispatchesByExtension) {
    TempDir dir("mesh_dispatch");
    const TriMesh mesh = octahedron();
    for (const char* name : {"m.ply", "m.GLB", "m.obj", "m.off"}) {
        write_mesh(dir.file(name), mesh);
        const TriMesh back = read_mesh(dir.file(name));
        const bool off = std::string(name) == "m.off";
        expect_same_mesh(mesh, back, false, off);
    }
    EXPECT_EQ(dir.entries(), 4u);
    EXPECT_THROW(write_mesh(dir.file("m.xyz"), mesh), std::invalid_argument);
}

TEST(MeshIo, ReadErrorsNameTheFile) {
    TempDir dir("mesh_errors");
    auto expect_named = [](const std::string& path) {
        try {
            (void)read_mesh(path);
            ADD_FAILURE() << "no exception for " << path;
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        }
    };
    expect_named(dir.file("missing.ply"));
    std::ofstream(dir.file("garbage.ply")) << "this is not a ply file\n";
    expect_named(dir.file("garbage.ply"));
    std::ofstream(dir.file("garbage.glb")) << "glTF but not really";
    expect_named(dir.file("garbage.glb"));
    std::ofstream(dir.file("mesh.txt")) << "v 0 0 0\n";
    expect_named(dir.file("mesh.txt"));
}

TEST(MeshIo, ReadsStanfordModelsWhenPresent) {
    const fs::path dir = fs::path(VSCAN_SHARED_DATA) / "stanford_models";
    if (!fs::exists(dir / "bunny.off")) GTEST_SKIP() << "no " << dir;
    const TriMesh bunny = read_mesh((dir / "bunny.off").string());
    EXPECT_GT(bunny.n_vertices(), 100u);
    EXPECT_GT(bunny.n_faces(), 100u);
    // No normals in the file: computed from faces, so unit length.
    EXPECT_NEAR(bunny.normal(bunny.vertex_handle(0)).norm(), 1.0f, 1e-4f);
}

// Three triangles on one edge make it non-manifold: the third goes onto copies of its vertices,
// which must carry the originals' position, normal and colour even when adding them grows the
// mesh's property arrays (a reference into them would dangle; this once gave 1e26 coordinates).
TEST(MeshIo, NonManifoldTriangleIsKeptOnExactCopies) {
    TriMesh mesh;  // no reserve(): every add_vertex may reallocate
    std::vector<TriMesh::VertexHandle> v;
    for (int i = 0; i < 5; ++i) {
        v.push_back(mesh.add_vertex(TriMesh::Point(float(i), float(i * i), 0.5f * float(i))));
        mesh.set_normal(v.back(), TriMesh::Normal(0, 0, 1));
        mesh.set_color(v.back(), TriMesh::Color(uint8_t(10 * i), 20, 30));
    }
    for (int rep = 0; rep < 64; ++rep) {  // many copies, so the arrays do grow
        add_triangle_keep(mesh, v[0], v[1], v[2]);
        add_triangle_keep(mesh, v[1], v[0], v[3]);
        add_triangle_keep(mesh, v[0], v[1], v[4]);
    }
    add_triangle_keep(mesh, v[2], v[2], v[3]);  // degenerate: dropped
    EXPECT_EQ(mesh.n_faces(), 3u * 64u);
    for (const auto f : mesh.faces()) {
        for (const auto vh : mesh.fv_range(f)) {
            const TriMesh::Point p = mesh.point(vh);
            const int i = int(std::lround(p[0]));
            ASSERT_GE(i, 0);
            ASSERT_LT(i, 5);
            EXPECT_EQ(p, TriMesh::Point(float(i), float(i * i), 0.5f * float(i)));
            EXPECT_EQ(mesh.normal(vh), TriMesh::Normal(0, 0, 1));
            EXPECT_EQ(mesh.color(vh), TriMesh::Color(uint8_t(10 * i), 20, 30));
        }
    }
}
