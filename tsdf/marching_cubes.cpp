// Marching cubes (Lorensen & Cline, SIGGRAPH 1987) over the active leaves of the TSDF, in
// parallel over leaves, with every vertex shared by all the cubes around its edge.
//
// Ownership makes the sharing deterministic without locks: a cube belongs to the leaf holding
// its min corner, and an edge (a vertex) to the leaf holding its lower end. Each leaf emits the
// vertices of the edges it owns and triangles that name their vertices by a global edge key
// (lower end, axis); one sort of the keys then numbers the vertices.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include "tsdf/grids.hpp"
#include "tsdf/marching_cubes_tables.hpp"
#include "tsdf/sampling.hpp"
#include "tsdf/volume.hpp"

namespace vscan::tsdf {
namespace {

constexpr int kBlock = kLeafDim + 1;  // a leaf plus its +x/+y/+z neighbour layer
constexpr int kKeyBits = 20;          // per axis: 2^20 voxels = 10 km at 1 cm
// Keep a vertex off the cube corners so that no two vertices coincide (exact zeros).
constexpr float kMinEdgeT = 1e-4f;

struct EdgeKeys {
    openvdb::Coord min;
    [[nodiscard]] uint64_t operator()(const openvdb::Coord& lower, int axis) const {
        return (uint64_t(lower.x() - min.x()) << (2 * kKeyBits + 2)) |
               (uint64_t(lower.y() - min.y()) << (kKeyBits + 2)) |
               (uint64_t(lower.z() - min.z()) << 2) | uint64_t(axis);
    }
};

struct Vertex {
    Eigen::Vector3f position, normal, color;
};

struct LeafMesh {
    std::vector<uint64_t> keys;  // one per vertex
    std::vector<Vertex> vertices;
    std::vector<std::array<uint64_t, 3>> triangles;  // edge keys
};

[[nodiscard]] constexpr int block_index(int x, int y, int z) {
    return (x * kBlock + y) * kBlock + z;
}

/// Distance values of a leaf and its neighbour layer, with a flag for "observed with at least
/// min_weight" per voxel.
struct Block {
    std::array<float, kBlock * kBlock * kBlock> value;
    std::array<uint8_t, kBlock * kBlock * kBlock> ok;
};

void load_block(const FloatLeaf& leaf, FloatAccessor& tsdf, FloatAccessor& weight, float min_weight,
                Block& b) {
    const openvdb::Coord o = leaf.origin();
    const FloatLeaf* wleaf = weight.probeConstLeaf(o);
    const float* tv = leaf.buffer().data();
    const float* wv = wleaf ? wleaf->buffer().data() : nullptr;
    const auto& mask = leaf.getValueMask();
    for (int x = 0; x < kBlock; ++x) {
        for (int y = 0; y < kBlock; ++y) {
            for (int z = 0; z < kBlock; ++z) {
                const int i = block_index(x, y, z);
                if (x < kLeafDim && y < kLeafDim && z < kLeafDim) {
                    const int n = (x << 6) | (y << 3) | z;
                    b.value[i] = tv[n];
                    b.ok[i] = mask.isOn(openvdb::Index(n)) && (!wv || wv[n] >= min_weight);
                } else {
                    const openvdb::Coord g = o.offsetBy(x, y, z);
                    const bool on = tsdf.probeValue(g, b.value[i]);
                    b.ok[i] = on && weight.getValue(g) >= min_weight;
                }
            }
        }
    }
}

/// Central-difference TSDF gradient at voxel g; one-sided next to unobserved voxels.
Eigen::Vector3f voxel_gradient(FloatAccessor& acc, const openvdb::Coord& g, float f) {
    Eigen::Vector3f grad = Eigen::Vector3f::Zero();
    for (int a = 0; a < 3; ++a) {
        openvdb::Coord p = g, m = g;
        p[a] += 1;
        m[a] -= 1;
        float fp = 0, fm = 0;
        const bool okp = acc.probeValue(p, fp), okm = acc.probeValue(m, fm);
        if (okp && okm) {
            grad[a] = 0.5f * (fp - fm);
        } else if (okp) {
            grad[a] = fp - f;
        } else if (okm) {
            grad[a] = f - fm;
        }
    }
    return grad;
}

Eigen::Vector3f voxel_color(ColorAccessor& acc, const openvdb::Coord& g) {
    return unpack_color(acc.getValue(g));
}

void mesh_leaf(const FloatLeaf& leaf, FloatAccessor& tsdf, FloatAccessor& weight,
               ColorAccessor& color, float min_weight, float voxel_size, const EdgeKeys& key,
               Block& b, LeafMesh& out) {
    load_block(leaf, tsdf, weight, min_weight, b);
    const openvdb::Coord o = leaf.origin();
    constexpr int kStep[3] = {kBlock * kBlock, kBlock, 1};

    // Vertices on the edges this leaf owns (lower end inside the leaf).
    for (int x = 0; x < kLeafDim; ++x) {
        for (int y = 0; y < kLeafDim; ++y) {
            for (int z = 0; z < kLeafDim; ++z) {
                const int i = block_index(x, y, z);
                if (!b.ok[i]) continue;
                const float f0 = b.value[i];
                for (int a = 0; a < 3; ++a) {
                    const int j = i + kStep[a];
                    if (!b.ok[j]) continue;
                    const float f1 = b.value[j];
                    if ((f0 < 0) == (f1 < 0)) continue;
                    const float t = std::clamp(f0 / (f0 - f1), kMinEdgeT, 1.0f - kMinEdgeT);
                    const openvdb::Coord g0 = o.offsetBy(x, y, z);
                    openvdb::Coord g1 = g0;
                    g1[a] += 1;
                    Vertex v;
                    v.position = Eigen::Vector3f(float(g0.x()), float(g0.y()), float(g0.z()));
                    v.position[a] += t;
                    v.position *= voxel_size;
                    const Eigen::Vector3f n = (1.0f - t) * voxel_gradient(tsdf, g0, f0) +
                                              t * voxel_gradient(tsdf, g1, f1);
                    const float len = n.norm();
                    v.normal = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f::Zero();
                    v.color = voxel_color(color, g0) * (1.0f - t) + voxel_color(color, g1) * t;
                    out.keys.push_back(key(g0, a));
                    out.vertices.push_back(v);
                }
            }
        }
    }

    // Cubes whose min corner is inside the leaf.
    const auto& table = mc::kCaseTable;
    for (int x = 0; x < kLeafDim; ++x) {
        for (int y = 0; y < kLeafDim; ++y) {
            for (int z = 0; z < kLeafDim; ++z) {
                int corner_index[8];
                int config = 0;
                for (int c = 0; c < 8; ++c) {
                    corner_index[c] =
                        block_index(x + mc::kCornerOffset[c][0], y + mc::kCornerOffset[c][1],
                                    z + mc::kCornerOffset[c][2]);
                    if (b.value[corner_index[c]] < 0) config |= 1 << c;
                }
                if (config == 0 || config == 255) continue;
                bool all_ok = true;
                for (int c = 0; c < 8 && all_ok; ++c) all_ok = b.ok[corner_index[c]] != 0;
                if (!all_ok) continue;
                const auto& tris = table.triangles[size_t(config)];
                for (int k = 0; tris[size_t(k)] >= 0; k += 3) {
                    std::array<uint64_t, 3> tri;
                    for (int m = 0; m < 3; ++m) {
                        const int e = tris[size_t(k + m)];
                        const int* lo = mc::kCornerOffset[mc::kEdgeCorners[e][0]];
                        tri[size_t(m)] =
                            key(o.offsetBy(x + lo[0], y + lo[1], z + lo[2]), mc::edge_axis(e));
                    }
                    out.triangles.push_back(tri);
                }
            }
        }
    }
}

Rgb8 to_rgb8(const Eigen::Vector3f& c) {
    Rgb8 r;
    for (int k = 0; k < 3; ++k) r[k] = uint8_t(std::clamp(c[k], 0.0f, 255.0f) + 0.5f);
    return r;
}

}  // namespace

MeshArrays Volume::extract_mesh_arrays(float min_weight) const {
    MeshArrays out;
    std::vector<const FloatLeaf*> leaves;
    tsdf->tree().getNodes(leaves);
    openvdb::CoordBBox bbox;
    if (leaves.empty() || !tsdf->tree().evalLeafBoundingBox(bbox)) return out;
    const openvdb::Coord extent = bbox.dim();
    if (extent.x() >= (1 << kKeyBits) - 1 || extent.y() >= (1 << kKeyBits) - 1 ||
        extent.z() >= (1 << kKeyBits) - 1) {
        throw std::runtime_error("tsdf::Volume::extract_mesh: volume spans more than 2^20 voxels");
    }
    const EdgeKeys key{bbox.min()};

    std::vector<LeafMesh> parts(leaves.size());
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leaves.size(), 16), [&](const auto& r) {
        FloatAccessor tsdf_acc(tsdf->tree());
        FloatAccessor weight_acc(weight->tree());
        ColorAccessor color_acc(color->tree());
        Block block;
        for (size_t i = r.begin(); i != r.end(); ++i) {
            if (leaves[i]->isEmpty()) continue;
            mesh_leaf(*leaves[i], tsdf_acc, weight_acc, color_acc, min_weight, config_.voxel_size,
                      key, block, parts[i]);
        }
    });

    // Number the vertices in leaf order (deterministic), then resolve triangle keys by sorting.
    size_t n_vertices = 0, n_triangles = 0;
    std::vector<size_t> vertex_offset(parts.size()), triangle_offset(parts.size());
    for (size_t i = 0; i < parts.size(); ++i) {
        vertex_offset[i] = n_vertices;
        triangle_offset[i] = n_triangles;
        n_vertices += parts[i].vertices.size();
        n_triangles += parts[i].triangles.size();
    }
    std::vector<std::pair<uint64_t, uint32_t>> index_of(n_vertices);
    tbb::parallel_for(size_t(0), parts.size(), [&](size_t i) {
        for (size_t k = 0; k < parts[i].keys.size(); ++k) {
            index_of[vertex_offset[i] + k] = {parts[i].keys[k], uint32_t(vertex_offset[i] + k)};
        }
    });
    tbb::parallel_sort(index_of.begin(), index_of.end());
    // Every key a triangle names is a cut edge with both ends observed, which its owner leaf
    // emitted; -1 marks the impossible miss, and such a triangle is dropped.
    std::vector<Eigen::Vector3i> triangles(n_triangles);
    tbb::parallel_for(size_t(0), parts.size(), [&](size_t i) {
        for (size_t k = 0; k < parts[i].triangles.size(); ++k) {
            Eigen::Vector3i& tri = triangles[triangle_offset[i] + k];
            for (int m = 0; m < 3; ++m) {
                const uint64_t edge = parts[i].triangles[k][size_t(m)];
                auto it = std::lower_bound(index_of.begin(), index_of.end(),
                                           std::pair<uint64_t, uint32_t>{edge, 0});
                tri[m] = (it != index_of.end() && it->first == edge) ? int(it->second) : -1;
            }
        }
    });
    // Each temporary goes as soon as it has been used: the mesh of a large map is hundreds of
    // MB, and the export's peak is the scan's (docs/SCANNER.md, memory).
    std::vector<std::pair<uint64_t, uint32_t>>().swap(index_of);
    for (LeafMesh& part : parts) {
        std::vector<uint64_t>().swap(part.keys);
        std::vector<std::array<uint64_t, 3>>().swap(part.triangles);
    }

    // Vertices on a cut edge whose cubes were all rejected (unobserved corner) stay unused.
    std::vector<int> new_index(n_vertices, -1);
    for (const auto& t : triangles) {
        if (t.minCoeff() < 0) continue;
        for (int m = 0; m < 3; ++m) new_index[size_t(t[m])] = 0;
    }
    const size_t used = size_t(std::count(new_index.begin(), new_index.end(), 0));
    out.positions.reserve(used);
    out.normals.reserve(used);
    out.colors.reserve(used);
    for (size_t i = 0; i < parts.size(); ++i) {
        for (size_t k = 0; k < parts[i].vertices.size(); ++k) {
            int& idx = new_index[vertex_offset[i] + k];
            if (idx < 0) continue;
            const Vertex& v = parts[i].vertices[k];
            idx = int(out.positions.size());
            out.positions.push_back(v.position);
            out.normals.push_back(v.normal);
            out.colors.push_back(to_rgb8(v.color));
        }
        std::vector<Vertex>().swap(parts[i].vertices);
    }
    out.triangles.reserve(triangles.size());
    for (const auto& t : triangles) {
        if (t.minCoeff() < 0) continue;
        out.triangles.emplace_back(new_index[size_t(t[0])], new_index[size_t(t[1])],
                                   new_index[size_t(t[2])]);
    }
    return out;
}

TriMesh Volume::extract_mesh(float min_weight) const {
    const MeshArrays arrays = extract_mesh_arrays(min_weight);
    TriMesh mesh;
    mesh.reserve(arrays.positions.size(), 3 * arrays.triangles.size() / 2, arrays.triangles.size());
    for (size_t i = 0; i < arrays.positions.size(); ++i) {
        const Eigen::Vector3f& p = arrays.positions[i];
        const Eigen::Vector3f& n = arrays.normals[i];
        const Rgb8& c = arrays.colors[i];
        const auto vh = mesh.add_vertex(TriMesh::Point(p.x(), p.y(), p.z()));
        mesh.set_normal(vh, TriMesh::Normal(n.x(), n.y(), n.z()));
        mesh.set_color(vh, TriMesh::Color(c[0], c[1], c[2]));
    }
    for (const Eigen::Vector3i& t : arrays.triangles) {
        const std::array<TriMesh::VertexHandle, 3> v{
            TriMesh::VertexHandle(t[0]), TriMesh::VertexHandle(t[1]), TriMesh::VertexHandle(t[2])};
        add_triangle_keep(mesh, v[0], v[1], v[2]);
    }
    return mesh;
}

}  // namespace vscan::tsdf
