// Marching cubes (Lorensen & Cline, SIGGRAPH 1987) over the active leaves of the TSDF, in
// parallel over leaves, with every vertex shared by all the cubes around its edge.
//
// Ownership makes the sharing deterministic without locks: a cube belongs to the leaf holding
// its min corner, and an edge (a vertex) to the leaf holding its lower end. Each leaf emits the
// vertices of the edges it owns and triangles that name their vertices by a global edge key
// (lower end, axis); one sort of the keys then numbers the vertices.
#include <algorithm>
#include <array>
#include <climits>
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

/// What one leaf contributes, compact: a large map's mesh has millions of vertices, and these
/// temporaries set the peak memory of the export (docs/SCANNER.md). Vertices in the order the
/// leaf emits them; a triangle corner is the leaf's own vertex (index >= 0), or, for an edge that
/// a neighbour leaf owns, -1 - k for that edge's key foreign[k] (kMissing: none, never seen). Only
/// the vertices on the leaf's lower faces (an end coordinate 0 in the leaf) can be a neighbour's
/// corner: their keys are kept.
struct LeafMesh {
    std::vector<Eigen::Vector3f> positions, normals;
    std::vector<Rgb8> colors;
    std::vector<std::array<int32_t, 3>> triangles;
    std::vector<uint64_t> foreign;                     ///< keys of the neighbours' edges used
    std::vector<std::pair<uint64_t, int32_t>> shared;  ///< (key, own index) on the lower faces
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

Rgb8 to_rgb8(const Eigen::Vector3f& c) {
    Rgb8 r;
    for (int k = 0; k < 3; ++k) r[k] = uint8_t(std::clamp(c[k], 0.0f, 255.0f) + 0.5f);
    return r;
}

constexpr int32_t kMissing = INT32_MIN;  ///< a triangle corner without a vertex (never seen)

/// A leaf's own edges (lower end inside it): per (x, y, z, axis), its vertex index or -1.
using OwnEdges = std::array<int32_t, kLeafDim * kLeafDim * kLeafDim * 3>;

[[nodiscard]] constexpr int own_edge(int x, int y, int z, int axis) {
    return (((x * kLeafDim) + y) * kLeafDim + z) * 3 + axis;
}

/// Meshes one leaf into `out` (cleared first; its vectors keep their capacity, so one scratch
/// LeafMesh per thread serves every leaf and each part is copied out at its exact size).
void mesh_leaf(const FloatLeaf& leaf, FloatAccessor& tsdf, FloatAccessor& weight,
               ColorAccessor& color, float min_weight, float voxel_size, const EdgeKeys& key,
               Block& b, OwnEdges& own, LeafMesh& out) {
    out.positions.clear();
    out.normals.clear();
    out.colors.clear();
    out.triangles.clear();
    out.foreign.clear();
    out.shared.clear();
    load_block(leaf, tsdf, weight, min_weight, b);
    const openvdb::Coord o = leaf.origin();
    constexpr int kStep[3] = {kBlock * kBlock, kBlock, 1};
    own.fill(-1);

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
                    Eigen::Vector3f position(float(g0.x()), float(g0.y()), float(g0.z()));
                    position[a] += t;
                    const Eigen::Vector3f n = (1.0f - t) * voxel_gradient(tsdf, g0, f0) +
                                              t * voxel_gradient(tsdf, g1, f1);
                    const float len = n.norm();
                    const int32_t index = int32_t(out.positions.size());
                    own[size_t(own_edge(x, y, z, a))] = index;
                    if (x == 0 || y == 0 || z == 0) out.shared.emplace_back(key(g0, a), index);
                    out.positions.push_back(position * voxel_size);
                    out.normals.push_back(len > 0 ? Eigen::Vector3f(n / len)
                                                  : Eigen::Vector3f::Zero());
                    out.colors.push_back(
                        to_rgb8(voxel_color(color, g0) * (1.0f - t) + voxel_color(color, g1) * t));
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
                    std::array<int32_t, 3> tri;
                    for (int m = 0; m < 3; ++m) {
                        const int e = tris[size_t(k + m)];
                        const int* lo = mc::kCornerOffset[mc::kEdgeCorners[e][0]];
                        const int ex = x + lo[0], ey = y + lo[1], ez = z + lo[2];
                        const int axis = mc::edge_axis(e);
                        if (ex < kLeafDim && ey < kLeafDim && ez < kLeafDim) {
                            // Both ends observed and the signs differ: the vertex exists.
                            const int32_t v = own[size_t(own_edge(ex, ey, ez, axis))];
                            tri[size_t(m)] = v >= 0 ? v : kMissing;
                        } else {
                            tri[size_t(m)] = -1 - int32_t(out.foreign.size());
                            out.foreign.push_back(key(o.offsetBy(ex, ey, ez), axis));
                        }
                    }
                    out.triangles.push_back(tri);
                }
            }
        }
    }
}

/// A copy of a scratch part at its exact size.
LeafMesh exact_copy(const LeafMesh& m) {
    LeafMesh c;
    c.positions.assign(m.positions.begin(), m.positions.end());
    c.normals.assign(m.normals.begin(), m.normals.end());
    c.colors.assign(m.colors.begin(), m.colors.end());
    c.triangles.assign(m.triangles.begin(), m.triangles.end());
    c.foreign.assign(m.foreign.begin(), m.foreign.end());
    c.shared.assign(m.shared.begin(), m.shared.end());
    return c;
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
        OwnEdges own;
        LeafMesh scratch;
        for (size_t i = r.begin(); i != r.end(); ++i) {
            if (leaves[i]->isEmpty()) continue;
            mesh_leaf(*leaves[i], tsdf_acc, weight_acc, color_acc, min_weight, config_.voxel_size,
                      key, block, own, scratch);
            if (!scratch.positions.empty() || !scratch.triangles.empty())
                parts[i] = exact_copy(scratch);
        }
    });

    // Number the vertices in leaf order (deterministic); the neighbours' edges are found by
    // key among the vertices on the leaves' lower faces, sorted once.
    size_t n_vertices = 0, n_shared = 0;
    std::vector<size_t> vertex_offset(parts.size());
    for (size_t i = 0; i < parts.size(); ++i) {
        vertex_offset[i] = n_vertices;
        n_vertices += parts[i].positions.size();
        n_shared += parts[i].shared.size();
    }
    if (n_vertices >= size_t(INT32_MAX)) {
        throw std::runtime_error("tsdf::Volume::extract_mesh: more than 2^31 vertices");
    }
    std::vector<std::pair<uint64_t, int32_t>> shared;
    shared.reserve(n_shared);
    for (size_t i = 0; i < parts.size(); ++i) {
        for (const auto& [k, index] : parts[i].shared)
            shared.emplace_back(k, int32_t(vertex_offset[i]) + index);
        std::vector<std::pair<uint64_t, int32_t>>().swap(parts[i].shared);
    }
    tbb::parallel_sort(shared.begin(), shared.end());
    // Every key a triangle names is a cut edge with both ends observed, which its owner leaf
    // emitted; -1 marks the impossible miss, and such a triangle is dropped.
    tbb::parallel_for(size_t(0), parts.size(), [&](size_t i) {
        const int32_t offset = int32_t(vertex_offset[i]);
        for (auto& tri : parts[i].triangles) {
            for (int32_t& c : tri) {
                if (c == kMissing) {
                    c = -1;
                    continue;
                }
                if (c >= 0) {
                    c += offset;
                    continue;
                }
                const uint64_t edge = parts[i].foreign[size_t(-1 - c)];
                auto it = std::lower_bound(shared.begin(), shared.end(),
                                           std::pair<uint64_t, int32_t>{edge, INT32_MIN});
                c = (it != shared.end() && it->first == edge) ? it->second : -1;
            }
        }
        std::vector<uint64_t>().swap(parts[i].foreign);
    });
    std::vector<std::pair<uint64_t, int32_t>>().swap(shared);

    // Vertices on a cut edge whose cubes were all rejected (unobserved corner) stay unused.
    std::vector<int32_t> new_index(n_vertices, -1);
    size_t n_triangles = 0;
    for (const LeafMesh& part : parts) {
        for (const auto& t : part.triangles) {
            if (std::min({t[0], t[1], t[2]}) < 0) continue;
            for (int m = 0; m < 3; ++m) new_index[size_t(t[size_t(m)])] = 0;
            ++n_triangles;
        }
    }
    const size_t used = size_t(std::count(new_index.begin(), new_index.end(), 0));
    out.positions.reserve(used);
    out.normals.reserve(used);
    out.colors.reserve(used);
    for (size_t i = 0; i < parts.size(); ++i) {
        LeafMesh& part = parts[i];
        for (size_t k = 0; k < part.positions.size(); ++k) {
            int32_t& idx = new_index[vertex_offset[i] + k];
            if (idx < 0) continue;
            idx = int32_t(out.positions.size());
            out.positions.push_back(part.positions[k]);
            out.normals.push_back(part.normals[k]);
            out.colors.push_back(part.colors[k]);
        }
        std::vector<Eigen::Vector3f>().swap(part.positions);
        std::vector<Eigen::Vector3f>().swap(part.normals);
        std::vector<Rgb8>().swap(part.colors);
    }
    // Each temporary goes as soon as it has been used: the mesh of a large map is hundreds of
    // MB, and the export's peak is the scan's (docs/SCANNER.md, memory).
    out.triangles.reserve(n_triangles);
    for (LeafMesh& part : parts) {
        for (const auto& t : part.triangles) {
            if (std::min({t[0], t[1], t[2]}) < 0) continue;
            out.triangles.emplace_back(new_index[size_t(t[0])], new_index[size_t(t[1])],
                                       new_index[size_t(t[2])]);
        }
        std::vector<std::array<int32_t, 3>>().swap(part.triangles);
    }
    return out;
}

TriMesh Volume::extract_mesh(float min_weight) const {
    return to_trimesh(extract_mesh_arrays(min_weight));
}

TriMesh to_trimesh(const MeshArrays& arrays) {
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
