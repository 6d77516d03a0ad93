#pragma once
/// @brief The triangle mesh type shared by marching cubes, the writers and the renderer.
#include "io/openmesh_warnings.hpp"
VSCAN_OPENMESH_BEGIN
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
VSCAN_OPENMESH_END

namespace vscan {

struct MeshTraits : public OpenMesh::DefaultTraits {
    using Point = OpenMesh::Vec3f;
    using Normal = OpenMesh::Vec3f;
    using Color = OpenMesh::Vec3uc;
    VertexAttributes(OpenMesh::Attributes::Normal | OpenMesh::Attributes::Color);
};
/// Vertices carry position, normal and colour (8-bit RGB).
/// Builders that may produce non-manifold configurations (marching cubes) add a face whose
/// add_face() fails with fresh copies of its three vertices, so no triangle is lost.
using TriMesh = OpenMesh::TriMesh_ArrayKernelT<MeshTraits>;

/// @brief Adds triangle (a, b, c); when OpenMesh refuses it (non-manifold), adds it on fresh
/// copies of its three vertices (position, normal, colour) so that no triangle is lost.
/// Degenerate triangles (a repeated vertex) are dropped.
inline void add_triangle_keep(TriMesh& mesh, TriMesh::VertexHandle a, TriMesh::VertexHandle b,
                              TriMesh::VertexHandle c) {
    if (a == b || b == c || a == c) return;
    if (mesh.add_face(a, b, c).is_valid()) return;
    const TriMesh::VertexHandle original[3] = {a, b, c};
    TriMesh::VertexHandle copies[3];
    for (int k = 0; k < 3; ++k) {
        // By value: add_vertex may grow the property vectors that point() etc. refer into.
        const TriMesh::Point p = mesh.point(original[k]);
        const TriMesh::Normal n = mesh.normal(original[k]);
        const TriMesh::Color col = mesh.color(original[k]);
        copies[k] = mesh.add_vertex(p);
        mesh.set_normal(copies[k], n);
        mesh.set_color(copies[k], col);
    }
    mesh.add_face(copies[0], copies[1], copies[2]);
}

}  // namespace vscan
